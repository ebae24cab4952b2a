"""The controllers of seed 004 Fig. 11 as :class:`~.rotor_flight.RotorController` s, and the flatness tracker of §4.6.

* ``plain_mpc``: the MPC of Problem 1 on the fault-free model (α = 1 throughout), the chapter's baseline.
* ``ft_mpc_known``: the FT-MPC of Problem 2 given the true α from the fault time on plus ``fdd_delay_s`` (FT-MPC
  "without MHE": a perfect fault report; [reading] of "FT-MPC without estimation", with 0 s delay by default).
* ``ft_mpc_mhe``: the FT-MPC fed every step by the α MHE (:class:`companion.ftc.mhe.AlphaMhe`) on the measured
  velocities/rates and the motor outputs the vehicle reports for the last interval (SERVO_OUTPUT_RAW; the PWM the
  companion sent stands in until the first report). [chosen] The MHE starts once the vehicle is 0.3 m up: on the
  ground the contact force, absent from its model, would read as lost effectiveness.

:class:`FlatTracker` (§3.6 flown): the FT-MPC tracking a :class:`~companion.ftc.flatness_reference.FlatnessReference`
with its flat feed-forward, rotor commands capped at the reading's usable bound (ρ-bound of eq. 85/87: the
actuator range the plan is allowed to use), α as the FDD reports it after its delay.
"""

from __future__ import annotations

import numpy as np

from companion.ftc.flatness_reference import FlatnessReference
from companion.ftc.ft_mpc import FtMpc, FtMpcConfig
from companion.ftc.mhe import AlphaMhe, MheConfig
from companion.ftc.qball_model import QballParams

CONTROLLERS = ("plain_mpc", "ft_mpc_known", "ft_mpc_mhe")
MHE_START_ALTITUDE_M = 0.3


class HoverController:
    """One of :data:`CONTROLLERS` regulating to ``reference`` = [x, y, z, ψ] (chapter frame)."""

    def __init__(
        self,
        params: QballParams,
        kind: str,
        reference: np.ndarray,
        *,
        fault_time_s: float,
        alpha_after: np.ndarray,
        fdd_delay_s: float = 0.0,
        mpc: FtMpcConfig | None = None,
        mhe: MheConfig | None = None,
    ) -> None:
        if kind not in CONTROLLERS:
            raise ValueError(f"unknown seed 004 controller {kind!r}; known: {list(CONTROLLERS)}")
        self.kind = kind
        self.p = params
        self.reference = np.asarray(reference, dtype=float)
        self.mpc = FtMpc(params, mpc or FtMpcConfig())
        self.mhe = AlphaMhe(params, mhe or MheConfig(dt_s=self.mpc.cfg.dt_s))
        self.fault_time_s, self.alpha_after, self.fdd_delay_s = fault_time_s, np.asarray(alpha_after), fdd_delay_s
        self._last_pwm: np.ndarray | None = None
        self.mhe_solve_s: list[float] = []

    def step(self, t_s: float, y: np.ndarray, applied_pwm: np.ndarray | None = None) -> np.ndarray:
        """PWM for flight time ``t_s``, measurement ``y`` and the reported outputs of the last interval."""
        if self.kind == "ft_mpc_known" and t_s + 1e-9 >= self.fault_time_s + self.fdd_delay_s:
            self.mpc.set_alpha(self.alpha_after)
        elif self.kind == "ft_mpc_mhe" and y[2] > MHE_START_ALTITUDE_M:
            est = self.mhe.step(y, applied_pwm if applied_pwm is not None else self._last_pwm)
            self.mhe_solve_s.append(est.solve_time_s)
            self.mpc.set_alpha(est.alpha)
        pwm = self.mpc.step(y, self.reference)
        self._last_pwm = pwm
        return pwm

    def alpha_estimate(self) -> np.ndarray:
        """The α the MPC flies with."""
        return self.mpc.alpha


class FlatTracker:
    """FT-MPC tracking a :class:`FlatnessReference` from flight time ``start_s`` (hover at its start before).

    The reference state is the flat map of §3.6.1 (θ = ẍ/g, φ = −ÿ/g, their rates from the jerk), the feed-forward
    the plan's rotor thrusts over K α̂ (eq. 72-73, 65). Rotor commands are capped at the usable range of the
    reading: u_i ≤ u_hover,i + ρ u_max, u_hover,i = m g / (4 α_i K) with the vehicle's true α_i ([reading]: the
    margin readings bound the manoeuvre part above hover). The FDD reports α ``fdd_delay_s`` after the fault
    ([reading]: the chapter's 0.5 s), and with ``replan`` the plan is re-planned then (§3.6.4). The report is the
    true α, or with ``fdd = "mhe"`` the α MHE's estimate at that time (run on the reported motor outputs from the
    plan's start), rounded to 0.01 ([chosen]: the planner then sees a clean fault, not the estimate's noise).
    """

    def __init__(
        self,
        params: QballParams,
        reference: FlatnessReference,
        *,
        start_s: float,
        fault_time_s: float,
        alpha_after: np.ndarray,
        fdd_delay_s: float,
        replan: bool,
        fdd: str = "truth",
        mpc: FtMpcConfig | None = None,
    ) -> None:
        if fdd not in ("truth", "mhe"):
            raise ValueError(f"fdd must be 'truth' or 'mhe', got {fdd!r}")
        self.p, self.reference, self.start_s = params, reference, start_s
        self.fdd = fdd
        self.mhe = AlphaMhe(params, MheConfig(dt_s=(mpc or FtMpcConfig()).dt_s))
        self.fdd_alpha: np.ndarray | None = None
        self._last_pwm: np.ndarray | None = None
        self.fault_time_s, self.alpha_after, self.fdd_delay_s = fault_time_s, np.asarray(alpha_after), fdd_delay_s
        self.replan = replan
        self.mpc = FtMpc(params, mpc or FtMpcConfig())
        self.replanned_t_f_s: float | None = None
        self.saturated: list[np.ndarray] = []  # per tick, per rotor: command at the usable bound
        self.reference_log: list[np.ndarray] = []  # per tick, the plan position flown (chapter frame)
        self.cap_log: list[np.ndarray] = []  # per tick, the usable bound of each rotor (PWM)

    def _cap(self, t_s: float) -> np.ndarray:
        alpha = self.alpha_after if t_s >= self.start_s + self.fault_time_s else np.ones(4)
        hover = self.p.hover_thrust_per_rotor_n / (self.p.motor_gain_n * alpha)
        return np.asarray(hover + self.reference.rho * self.p.max_pwm)

    def step(self, t_s: float, y: np.ndarray, applied_pwm: np.ndarray | None = None) -> np.ndarray:
        """PWM for flight time ``t_s`` (``applied_pwm``: the reported outputs, for the MHE as the FDD)."""
        tau = max(0.0, t_s - self.start_s)
        mhe_alpha = self.mhe.alpha
        if self.fdd == "mhe" and t_s >= self.start_s:
            mhe_alpha = self.mhe.step(y, applied_pwm if applied_pwm is not None else self._last_pwm).alpha
        if t_s - self.start_s + 1e-9 >= self.fault_time_s + self.fdd_delay_s and self.fdd_alpha is None:
            a = self.alpha_after if self.fdd == "truth" else np.round(mhe_alpha, 2)
            self.fdd_alpha = np.asarray(a, dtype=float)
            self.mpc.set_alpha(self.fdd_alpha)
            if self.replan:
                self.reference = self.reference.replanned(tau, (a[0], a[1], a[2], a[3]))
                self.replanned_t_f_s = self.reference.t_f_s
        plan, g = self.reference.plan, self.p.gravity_m_s2
        ref = np.empty(12)
        for i, (poly, sign) in enumerate(((plan.x, 1.0), (plan.y, 1.0), (plan.z, 1.0))):
            ref[i], ref[6 + i] = poly.derivative(0, tau), poly.derivative(1, tau) * sign
        ref[3], ref[9] = plan.x.derivative(2, tau) / g, plan.x.derivative(3, tau) / g
        ref[4], ref[10] = -plan.y.derivative(2, tau) / g, -plan.y.derivative(3, tau) / g
        ref[5], ref[11] = plan.psi.derivative(0, tau), plan.psi.derivative(1, tau)
        ff = plan.rotor_thrusts_n(self.p, tau)[:, 0] / (self.p.motor_gain_n * self.mpc.alpha)
        cap = self._cap(t_s)
        pwm = self.mpc.step(y, ref[[0, 1, 2, 5]], reference_state=ref, feedforward_pwm=ff, pwm_max=cap)
        self.saturated.append(pwm >= cap - 1e-9)
        self._last_pwm = pwm
        self.reference_log.append(ref[0:3].copy())
        self.cap_log.append(cap)
        return pwm

    def alpha_estimate(self) -> np.ndarray:
        """The α the MPC flies with (the FDD's report)."""
        return self.mpc.alpha


__all__ = ["CONTROLLERS", "MHE_START_ALTITUDE_M", "FlatTracker", "HoverController"]
