"""Fault-tolerant MPC of seed 004 §3.5 (Problem 2, Izadi et al. 2011b) on per-rotor PWM inputs.

Prediction model (eq. 67): the §2 model linearised about hover (:meth:`QballModel.linearised`) with the
effectiveness in it, x_{k+1} = A x_k + B diag(α) δu_k (A does not depend on α: every rotor carries
m g / 4 in hover whatever its α; only the PWM that produces it, the trim u_trim,i = m g / (4 α_i K),
and the input matrix do). Cost (eq. 59): Σ ‖x_j − x^d‖²_Q + ‖δu_j‖²_R + ‖x_N − x^d‖²_P with P the
discrete Riccati solution of the fault-free model (the quasi-infinite-horizon terminal cost of Chen &
Allgöwer, as §3.5.2 says; [chosen] not re-solved for α: the condensed QP is rebuilt for α̂ by a column
scaling only, B(α) = B(1) diag(α), so a new α̂ costs one H scaling and one QP set-up, not a Riccati solve);
input set (eq. 69): 0 ≤ u ≤ u_max. [chosen] The position error fed to the QP is clipped per axis to
``max_position_error_m`` (a simple reference governor: the linear model holds near hover only, and
from the ground to 4 m the unclipped 5 m error saturates every rotor and tips the vehicle over).
Condensed to a dense QP in the N·4 input moves and solved each step by the project's QP layer (DAQP).
With α fixed at 1 it is the plain MPC of Problem 1 / Algorithm 1,
the baseline of Fig. 11.

The motor thrusts (4 of the 16 states) are not measured: the controller runs the eq. 7 model on its
own commands and scales it by α̂. In flight nothing raises: a failed solve returns the trim PWM
(hover for the current α̂) and says so in :attr:`FtMpc.last_status`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from companion.controllers.qp_solvers import QpProblem, QpSolverError, make_solver
from companion.ftc.qball_model import N_STATE, QballModel, QballParams, check_alpha


@dataclass(frozen=True, slots=True)
class FtMpcConfig:
    """Rate, horizon and weights (state weights per block of three)."""

    dt_s: float = 0.02
    horizon: int = 20
    q_position: float = 40.0
    q_angle: float = 2.0
    q_velocity: float = 4.0
    q_rate: float = 0.2
    q_thrust: float = 0.0
    r_pwm: float = 2000.0
    relinearise_alpha_change: float = 0.002
    max_position_error_m: float = 1.0
    solver: str = "daqp"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt_s) and self.dt_s > 0):
            raise ValueError(f"FT-MPC dt_s must be positive, got {self.dt_s!r}")
        if self.horizon < 1:
            raise ValueError(f"FT-MPC horizon must be >= 1, got {self.horizon!r}")
        if min(self.q_position, self.q_angle, self.q_velocity, self.q_rate, self.q_thrust) < 0 or self.r_pwm <= 0:
            raise ValueError("FT-MPC weights must be >= 0 (r_pwm > 0)")
        if not self.max_position_error_m > 0:
            raise ValueError(f"FT-MPC max_position_error_m must be > 0, got {self.max_position_error_m!r}")


class FtMpc:
    """``step(state, reference)`` → PWM (4); ``set_alpha`` feeds the fault estimate (FT-MPC)."""

    def __init__(self, params: QballParams, config: FtMpcConfig | None = None) -> None:
        self.p = params
        self.cfg = config or FtMpcConfig()
        self._model = QballModel(params)
        self._solver = make_solver(self.cfg.solver)
        self._alpha = np.ones(4)
        self._alpha_model = np.full(4, np.nan)
        self._decay = math.exp(-params.motor_bandwidth_rad_s * self.cfg.dt_s)
        self._thrust_nominal = np.full(4, params.hover_thrust_per_rotor_n)
        cfg = self.cfg
        self._q = np.diag(
            np.repeat([cfg.q_position, cfg.q_angle, cfg.q_velocity, cfg.q_rate], 3).tolist() + [cfg.q_thrust] * 4
        )
        self._r = cfg.r_pwm * np.eye(4)
        self.last_status = "not run"
        self._condense_nominal()
        self._build(np.ones(4))

    @property
    def alpha(self) -> np.ndarray:
        """The α the prediction model uses (a copy)."""
        return self._alpha.copy()

    def set_alpha(self, alpha: np.ndarray) -> None:
        """Use ``alpha`` (e.g. the MHE's α̂) in the model; out-of-range values are clipped to [0.05, 1]."""
        a = np.asarray(alpha, dtype=float)
        if a.shape != (4,) or not np.all(np.isfinite(a)):
            self.last_status = f"ignored bad alpha {alpha!r}"
            return
        self._alpha = np.clip(a, 0.05, 1.0)

    def trim_pwm(self) -> np.ndarray:
        """Hover PWM for the current α (eq. 9 with eq. 65): m g / (4 α_i K)."""
        return np.asarray(self.p.hover_thrust_per_rotor_n / (self.p.motor_gain_n * self._alpha))

    def _condense_nominal(self) -> None:
        """Linearise at α = 1, solve the Riccati equation, condense (once: B(α) = B(1) diag(α))."""
        a_mat, b_mat = self._model.linearised(np.ones(4), self.cfg.dt_s)
        p_term = scipy.linalg.solve_discrete_are(a_mat, b_mat, self._q + 1e-9 * np.eye(N_STATE), self._r)
        n, m, hz = N_STATE, 4, self.cfg.horizon
        powers = [np.eye(n)]
        for _ in range(hz):
            powers.append(a_mat @ powers[-1])
        phi = np.vstack(powers[1:])  # (hz n, n)
        gamma = np.zeros((hz * n, hz * m))
        for j in range(hz):
            for i in range(j + 1):
                gamma[j * n : (j + 1) * n, i * m : (i + 1) * m] = powers[j - i] @ b_mat
        qbar = scipy.linalg.block_diag(*([self._q] * (hz - 1) + [p_term]))
        g1 = gamma.T @ qbar @ gamma
        self._g1 = 0.5 * (g1 + g1.T)
        self._f1 = 2.0 * gamma.T @ qbar @ phi
        self._rbar = np.kron(np.eye(hz), self._r)

    def _build(self, alpha: np.ndarray) -> None:
        """H(α) = 2 (D G1 D + R̄), D = I ⊗ diag(α); set the solver up (only when α moved)."""
        a = check_alpha(alpha)
        hz = self.cfg.horizon
        d = np.tile(a, hz)
        self._h = 2.0 * (self._g1 * np.outer(d, d) + self._rbar)
        self._f_gain = d[:, None] * self._f1
        self._alpha_model = a.copy()
        m = hz * 4
        self._solver.setup(QpProblem(self._h, np.zeros(m), np.zeros((0, m)), np.full(m, -1.0), np.full(m, 1.0)))

    def _thrust_estimate(self) -> np.ndarray:
        return np.asarray(self._alpha * self._thrust_nominal)

    def step(
        self,
        state: np.ndarray,
        reference: np.ndarray,
        *,
        reference_state: np.ndarray | None = None,
        feedforward_pwm: np.ndarray | None = None,
        pwm_max: np.ndarray | None = None,
    ) -> np.ndarray:
        """PWM for the measured rigid-body ``state`` (12) and ``reference`` = [x, y, z, ψ] (Algorithm 1).

        Tracking (a flatness plan, §3.6): ``reference_state`` (12) replaces the set-point state and
        ``feedforward_pwm`` the hover trim as the input the QP's moves are taken about; ``pwm_max`` caps each
        rotor's command below u_max (the plan's usable range). The model stays the hover linearisation.
        """
        x = np.asarray(state, dtype=float)
        ref = np.asarray(reference, dtype=float)
        trim = self.trim_pwm()
        if x.shape != (12,) or ref.shape != (4,) or not (np.all(np.isfinite(x)) and np.all(np.isfinite(ref))):
            self.last_status = "bad state or reference: trim PWM"
            return self._apply(trim)
        if np.max(np.abs(self._alpha - self._alpha_model)) > self.cfg.relinearise_alpha_change:
            try:
                self._build(self._alpha)
            except (ValueError, np.linalg.LinAlgError, QpSolverError) as exc:
                self.last_status = f"model rebuild failed ({exc}): trim PWM"
                return self._apply(trim)
        trim_model = self.p.hover_thrust_per_rotor_n / (self.p.motor_gain_n * self._alpha_model)
        thrust_ref = np.full(4, self.p.hover_thrust_per_rotor_n)
        if feedforward_pwm is not None and reference_state is not None:
            trim_model = np.clip(np.asarray(feedforward_pwm, dtype=float), 0.0, self.p.max_pwm)
            thrust_ref = self.p.motor_gain_n * self._alpha_model * trim_model
        err = np.concatenate([x, self._thrust_estimate()])
        if reference_state is not None:
            err[0:12] -= reference_state
        else:
            err[0:3] -= ref[0:3]
            err[5] -= ref[3]
        err[0:3] = np.clip(err[0:3], -self.cfg.max_position_error_m, self.cfg.max_position_error_m)
        err[5] = (err[5] + math.pi) % (2.0 * math.pi) - math.pi
        err[12:16] -= thrust_ref
        hz = self.cfg.horizon
        f = self._f_gain @ err
        cap = self.p.max_pwm if pwm_max is None else np.minimum(self.p.max_pwm, pwm_max)
        lower = np.tile(-trim_model, hz)
        upper = np.tile(np.maximum(cap - trim_model, 0.0), hz)
        self._solver.update(f, lower, upper)
        res = self._solver.solve()
        if not res.status_ok or not np.all(np.isfinite(res.x)):
            self.last_status = f"qp {res.status}: trim PWM"
            return self._apply(trim)
        self.last_status = "ok"
        return self._apply(np.minimum(trim_model + np.asarray(res.x[:4]), cap))

    def _apply(self, pwm: np.ndarray) -> np.ndarray:
        u = np.clip(pwm, 0.0, self.p.max_pwm)
        k_u = self.p.motor_gain_n * u
        self._thrust_nominal = k_u + (self._thrust_nominal - k_u) * self._decay
        return np.asarray(u)


__all__ = ["FtMpc", "FtMpcConfig"]
