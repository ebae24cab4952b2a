"""Moving Horizon Estimator of the rotor effectiveness α_i (seed 004 §3.5.3 / §4.5, Izadi et al. 2011b).

Model (the §2 model, eq. 4, 7, 8, 65): the commanded PWM drives the nominal thrust T̃ = K ω/(s + ω) u
(known to the estimator, exactly discretised for a zero-order hold), the rotors deliver α ⊙ T̃, and the
linear and angular velocities ν = [ẋ, ẏ, ż, θ̇, φ̇, ψ̇] obey ν_{j+1} = ν_j + c_j + Φ_j α, where c_j
(gravity, drag, the gyroscopic products) and Φ_j (attitude-rotated lift and eq.-8 torques of the
interval-averaged T̃) are built from the measured attitude and rates.

MHE over the last N intervals: decision z = [ν_0 (the state at the start of the window), α]; predicted
ν_j = ν_0 + Σ_{i<j}(c_i + Φ_i α); cost Σ_j ‖ν_j − y_j‖²_W (W = sensor noise⁻²) plus the arrival cost
‖α − α̂_prev‖²_P; bounds 0 ≤ α_i ≤ 1 (Problem 2's α). A dense 10-variable QP each step through the
project's QP layer (companion/controllers/qp_solvers.py, DAQP by default). The estimated state at the
window end is ν_0 + Σ(c + Φ α).

In flight nothing raises: a non-finite measurement or a failed solve keeps the previous estimate and
says so in :attr:`AlphaEstimate.status`.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from companion.controllers.qp_solvers import QpProblem, QpSolverError, make_solver
from companion.ftc.qball_model import QballParams
from companion.ftc.qball_sim import SensorNoise

_BIG = 1e6


@dataclass(frozen=True, slots=True)
class MheConfig:
    """Window length, weights and solver of the α MHE."""

    dt_s: float = 0.02
    window: int = 25
    arrival_weight: float = 50.0
    noise: SensorNoise = field(default_factory=SensorNoise)
    solver: str = "daqp"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt_s) and self.dt_s > 0):
            raise ValueError(f"MHE dt_s must be positive, got {self.dt_s!r}")
        if self.window < 2:
            raise ValueError(f"MHE window must be at least 2 intervals, got {self.window!r}")
        if not (math.isfinite(self.arrival_weight) and self.arrival_weight >= 0):
            raise ValueError(f"MHE arrival_weight must be >= 0, got {self.arrival_weight!r}")


@dataclass(frozen=True, slots=True)
class AlphaEstimate:
    """α̂ (4), the window-end velocity/rate estimate (6), and what happened this step."""

    alpha: np.ndarray
    velocity_rates: np.ndarray
    status: str
    solve_time_s: float


class AlphaMhe:
    """Call :meth:`step` once per sample with the measurement and the PWM applied since the last one."""

    def __init__(self, params: QballParams, config: MheConfig | None = None) -> None:
        self.p = params
        self.cfg = config or MheConfig()
        cfg = self.cfg
        self._solver = make_solver(cfg.solver)
        self._decay = math.exp(-params.motor_bandwidth_rad_s * cfg.dt_s)
        # average over one ZOH interval of T̃(t) - K u: (T̃_k - K u) * (1 - e^{-w dt}) / (w dt)
        self._avg = (1.0 - self._decay) / (params.motor_bandwidth_rad_s * cfg.dt_s)
        self._thrust = np.full(4, params.hover_thrust_per_rotor_n)
        s = cfg.noise
        self._w = np.repeat([1.0 / s.velocity_m_s**2, 1.0 / s.rate_rad_s**2], 3)
        self._alpha = np.ones(4)
        self._nu_end = np.zeros(6)
        self._last_y: np.ndarray | None = None
        self._c: deque[np.ndarray] = deque(maxlen=cfg.window)
        self._phi: deque[np.ndarray] = deque(maxlen=cfg.window)
        self._y: deque[np.ndarray] = deque(maxlen=cfg.window + 1)
        jx, jy, jz = params.inertia_kg_m2
        L, kp = params.arm_length_m, params.yaw_torque_per_thrust_m
        self._torque = np.array([[L, -L, 0.0, 0.0], [0.0, 0.0, L, -L], [kp, kp, -kp, -kp]]) / np.array(
            [[jx], [jy], [jz]]
        )

    @property
    def alpha(self) -> np.ndarray:
        """The current estimate α̂ (a copy)."""
        return self._alpha.copy()

    def reset(self, alpha: np.ndarray | None = None) -> None:
        """Forget the window (keep or set α̂)."""
        self._c.clear()
        self._phi.clear()
        self._y.clear()
        self._last_y = None
        if alpha is not None:
            self._alpha = np.clip(np.asarray(alpha, dtype=float), 0.0, 1.0)

    def _advance_thrust(self, pwm: np.ndarray) -> np.ndarray:
        """Propagate T̃ over one ZOH interval of ``pwm``; return its interval average."""
        k_u = self.p.motor_gain_n * np.clip(pwm, 0.0, self.p.max_pwm)
        t_bar = k_u + (self._thrust - k_u) * self._avg
        self._thrust = k_u + (self._thrust - k_u) * self._decay
        return np.asarray(t_bar)

    def _interval_terms(self, y: np.ndarray, t_bar: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The terms c and Φ of the interval that starts at measurement ``y`` with mean nominal thrust ``t_bar``."""
        p, dt = self.p, self.cfg.dt_s
        th, ph, ps = y[3], y[4], y[5]
        dth, dph, dps = y[9], y[10], y[11]
        cph, sph, cth, sth, cps, sps = np.cos(ph), np.sin(ph), np.cos(th), np.sin(th), np.cos(ps), np.sin(ps)
        r3 = np.array([cph * sth * cps + sph * sps, cph * sth * sps - sph * cps, cph * cth])
        phi = np.empty((6, 4))
        phi[0:3] = dt / p.mass_kg * np.outer(r3, t_bar)
        phi[3:6] = dt * self._torque * t_bar
        jx, jy, jz = p.inertia_kg_m2
        kv, kw = p.linear_drag_n_s_m, p.rotational_drag_n_m_s_rad
        c = dt * np.array(
            [
                -kv[0] * y[6] / p.mass_kg,
                -kv[1] * y[7] / p.mass_kg,
                -kv[2] * y[8] / p.mass_kg - p.gravity_m_s2,
                ((jy - jz) * dph * dps - kw[0] * dth) / jx,
                ((jz - jx) * dth * dps - kw[1] * dph) / jy,
                ((jx - jy) * dth * dph - kw[2] * dps) / jz,
            ]
        )
        return c, phi

    def step(self, measurement: np.ndarray, pwm_applied: np.ndarray | None) -> AlphaEstimate:
        """Add measurement y_k (12 rigid-body states) and the PWM held over [k−1, k]; return α̂.

        ``pwm_applied`` is None only before the first command. A bad PWM or measurement resets the
        window (the thrust model keeps running on the last good PWM) and keeps α̂.
        """
        t_bar = None
        if pwm_applied is not None:
            u = np.asarray(pwm_applied, dtype=float)
            if u.shape != (4,) or not np.all(np.isfinite(u)):
                self.reset()
                return AlphaEstimate(self.alpha, self._nu_end.copy(), "bad pwm: window reset", 0.0)
            t_bar = self._advance_thrust(u)
        y = np.asarray(measurement, dtype=float)
        if y.shape != (12,) or not np.all(np.isfinite(y)):
            self.reset()
            return AlphaEstimate(self.alpha, self._nu_end.copy(), "bad measurement: window reset", 0.0)
        if t_bar is not None and self._last_y is not None:
            c, phi = self._interval_terms(self._last_y, t_bar)
            self._c.append(c)
            self._phi.append(phi)
        elif self._last_y is not None:  # no command this interval: the window cannot bridge it
            self.reset()
        self._last_y = y
        self._y.append(np.concatenate([y[6:9], y[9:12]]))
        if len(self._c) < 2 or len(self._y) != len(self._c) + 1:
            return AlphaEstimate(self.alpha, self._nu_end.copy(), "filling window", 0.0)
        return self._solve()

    def _solve(self) -> AlphaEstimate:
        n_int = len(self._c)
        c = np.asarray(self._c)
        phi = np.asarray(self._phi)
        ys = np.asarray(self._y)
        cum_c = np.vstack([np.zeros(6), np.cumsum(c, axis=0)])  # C_j, j = 0..N
        cum_s = np.concatenate([np.zeros((1, 6, 4)), np.cumsum(phi, axis=0)])  # S_j
        w = self._w
        b = ys - cum_c  # residual target: nu_0 + S_j alpha ≈ y_j - C_j
        ws = w[None, :, None] * cum_s  # W S_j
        h = np.zeros((10, 10))
        h[:6, :6] = np.diag(w * (n_int + 1))
        cross = ws.sum(axis=0)
        h[:6, 6:] = cross
        h[6:, :6] = cross.T
        h[6:, 6:] = np.einsum("jki,jkl->il", cum_s, ws) + self.cfg.arrival_weight * np.eye(4)
        f = np.zeros(10)
        f[:6] = -(w * b).sum(axis=0)
        f[6:] = -np.einsum("jki,jk->i", ws, b) - self.cfg.arrival_weight * self._alpha
        lower = np.concatenate([np.full(6, -_BIG), np.zeros(4)])
        upper = np.concatenate([np.full(6, _BIG), np.ones(4)])
        t0 = time.perf_counter()
        try:
            self._solver.setup(QpProblem(h, f, np.zeros((0, 10)), lower, upper))
            res = self._solver.solve()
        except (QpSolverError, ValueError, ArithmeticError) as exc:
            return AlphaEstimate(self.alpha, self._nu_end.copy(), f"qp error: {exc}", time.perf_counter() - t0)
        elapsed = time.perf_counter() - t0
        if not res.status_ok or not np.all(np.isfinite(res.x)):
            return AlphaEstimate(self.alpha, self._nu_end.copy(), f"qp {res.status}: kept previous", elapsed)
        z = np.asarray(res.x)
        self._alpha = np.clip(z[6:], 0.0, 1.0)
        self._nu_end = z[:6] + cum_c[-1] + cum_s[-1] @ self._alpha
        return AlphaEstimate(self.alpha, self._nu_end.copy(), "ok", elapsed)


__all__ = ["AlphaEstimate", "AlphaMhe", "MheConfig"]
