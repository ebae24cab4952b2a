"""Seed 000's position TCMPC on the companion: Ts = 0.2 s, Delta-u augmented, velocity-constrained (eq 6-13).

The TCMPC paper splits its controller as PX4 companions do: the position loop at ``Ts,position = 0.2 s``
[paper Table 4, section IV.A: "the inner loop controller should be at least four times faster"] sends attitude +
thrust setpoints to the attitude loop at 0.02 s (onboard, ``SIM_INNER_LOOP 3``). Per NED axis:

* model [reading]: eq 1's translational rows with the sub-inputs of eq 2 taken as the commanded acceleration,
  ``p' = v``, ``v' = a - k v`` (``k = drag_per_s``, 0 = eq 1 exactly), zero-order hold at Ts. In acceleration
  inputs the translational model is linear and time-invariant, so re-linearising it at every sample (eq 4)
  returns the same matrices: the TCMPC's time variation lives in the attitude loop, and the condensed QP's
  Hessian and constraint matrix are built once;
* the velocity form of eq 6-7, ``Delta x(k+1) = A Delta x(k) + B Delta u(k)``, ``x(k+1) = x(k) + Delta x(k+1)``
  (its integrator makes the loop offset-free against a constant disturbance, so the estimator's disturbance is
  used only for the acceleration box), Np = 15, Nc = 3 [reading: Table 4 gives one Np, Nc for the TCMPC];
* cost eq 10-11 ``sum_i |p_ref(k+i) - p(k+i)|^2 + lambda |Delta u|^2`` with lambda_x = lambda_y = 0.2,
  lambda_z = 0.1 [paper Table 4];
* constraints: ``|v_x|, |v_y|, |v_z| <= 3 m/s`` over the horizon [paper eq 13]; the acceleration box the thrust
  and tilt limits leave (:func:`~companion.controllers.attitude_map.acceleration_bounds`, tilt pi/4 [paper eq 13],
  U1 in [0, 12] N [paper eq 12] = thrust 0..1 on tcmpc_handmade) on ``u(k-1) + cumulative Delta u``; ``|Delta u|
  <= max_jerk Ts`` [reading: eq 12's Delta U1 <= 0.5 N per 0.02 s over m = 0.655 kg is 38 m/s^3].
* solver [chosen]: DAQP (the companion's exact QP layer; 9 variables, the onboard loop is the Hildreth one).
  If the velocity rows are infeasible (the vehicle already faster than 3 m/s), the sample is re-solved without
  them and counted (``log["velocity_relaxed"]``).

``yaw_pulse_*`` adds section IV.A's yaw command (a 10 deg pulse) to the reference's yaw over a window of the
segment time (0 deg: none); the yaw is the attitude loop's, the position QP does not see it.

Between samples (the companion ticks at 50 Hz) the last acceleration is held and re-mapped to attitude + thrust
at the current yaw (zero-order hold of the 5 Hz loop).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

import numpy as np

from companion.controllers.attitude_map import AttitudeLimits, MotionLimits, acceleration_bounds, usable_hover_thrust
from companion.controllers.base import (
    ControlContext,
    ControllerBase,
    ControllerConfigError,
    ControlOutput,
    check_config,
)
from companion.controllers.qp_solvers import QpProblem, make_solver, reset_quietly
from companion.references import evaluate_stack

_LOG = logging.getLogger(__name__)


@dataclass(frozen=True)
class TcmpcPositionConfig:
    """``configs/controllers/tcmpc_position.toml``."""

    dt_s: float
    prediction_steps: int
    control_steps: int
    move_weights: tuple[float, float, float]
    drag_per_s: float
    solver: str
    setpoint: str
    yaw_pulse_deg: float
    yaw_pulse_start_s: float
    yaw_pulse_duration_s: float
    limits: MotionLimits
    attitude: AttitudeLimits

    def yaw_offset_rad(self, t_s: float) -> float:
        """The experiment's yaw command added to the reference's yaw (seed 000 section IV.A: a 10 deg pulse)."""
        start = self.yaw_pulse_start_s
        return math.radians(self.yaw_pulse_deg) if start <= t_s < start + self.yaw_pulse_duration_s else 0.0

    def __post_init__(self) -> None:
        check_config("tcmpc_position", step_s=("dt_s", self.dt_s), setpoint=self.setpoint, solver=self.solver)
        if not 1 <= self.control_steps <= self.prediction_steps:
            raise ControllerConfigError("tcmpc_position: need 1 <= control_steps <= prediction_steps")
        if any(not (math.isfinite(w) and w > 0.0) for w in self.move_weights) or not self.drag_per_s >= 0.0:
            raise ControllerConfigError("tcmpc_position: move_weights must be > 0 and drag_per_s >= 0")


def axis_model(dt_s: float, drag_per_s: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH ``(A, B)`` of ``p' = v, v' = a - k v`` over ``dt_s``."""
    k, t = drag_per_s, dt_s
    if k < 1e-9:
        return np.array([[1.0, t], [0.0, 1.0]]), np.array([t * t / 2.0, t])
    e = math.exp(-k * t)
    g = (1.0 - e) / k
    return np.array([[1.0, g], [0.0, e]]), np.array([(t - g) / k, g])


def condensed_axis(a: np.ndarray, b: np.ndarray, n_pred: int, n_ctrl: int) -> tuple[np.ndarray, np.ndarray]:
    """``Phi`` (Np x 2 x Nc) and the free-response map ``T_{i+1} - I`` (Np x 2 x 2) of the velocity form."""
    t = [np.eye(2)]
    for _ in range(n_pred):
        t.append(np.eye(2) + a @ t[-1])
    phi = np.zeros((n_pred, 2, n_ctrl))
    for i in range(1, n_pred + 1):
        for j in range(min(i, n_ctrl)):
            phi[i - 1, :, j] = t[i - j - 1] @ b
    free = np.array([t[i + 1] - np.eye(2) for i in range(n_pred)])
    return phi, free


class TcmpcPositionController(ControllerBase[TcmpcPositionConfig]):
    """The position TCMPC (see the module docstring); never raises in flight."""

    NAME = "tcmpc_position"
    CONFIG = TcmpcPositionConfig

    def __init__(self, config: TcmpcPositionConfig | None = None) -> None:
        super().__init__(config)
        cfg = self.config
        npred, nc = cfg.prediction_steps, cfg.control_steps
        a, b = axis_model(cfg.dt_s, cfg.drag_per_s)
        phi, self._free = condensed_axis(a, b, npred, nc)
        self._phi_p, self._phi_v = phi[:, 0, :], phi[:, 1, :]
        n = 3 * nc
        H = np.zeros((n, n))
        cum = np.tril(np.ones((nc, nc)))
        G = np.zeros((3 * nc + 3 * npred, n))
        for ax in range(3):
            s = slice(ax * nc, (ax + 1) * nc)
            H[s, s] = self._phi_p.T @ self._phi_p + cfg.move_weights[ax] * np.eye(nc)
            G[ax * nc : (ax + 1) * nc, s] = cum
            G[3 * nc + ax * npred : 3 * nc + (ax + 1) * npred, s] = self._phi_v
        self._n, self._nc, self._np = n, nc, npred
        jerk = cfg.limits.max_jerk_m_s3 * cfg.dt_s
        self._du = np.full(n, jerk if math.isfinite(jerk) else np.inf)
        lim = cfg.limits
        vh = lim.max_velocity_horizontal_m_s
        self._v_lo = np.array([-vh, -vh, -lim.max_velocity_up_m_s])
        self._v_hi = np.array([vh, vh, lim.max_velocity_down_m_s])
        self._H, self._G = H, G
        self.solver = make_solver(cfg.solver)
        self.solver.setup(QpProblem(H, np.zeros(n), G, np.full(n + G.shape[0], -1e9), np.full(n + G.shape[0], 1e9)))
        self.reset()

    def reset(self) -> None:
        """Forget u(k-1), x(k-1) and the held sample."""
        self._u_prev = np.zeros(3)
        self._x_prev: np.ndarray | None = None
        self._t_sample = -math.inf
        self._held: np.ndarray | None = None
        self._last_yaw = 0.0
        self.last_sample_s = math.nan
        """Wall time of the last sample's set-up + solve (what ``companion bench tcmpc_step`` times)."""
        reset_quietly(self.solver)

    def sample(self, x: np.ndarray, ref_p: np.ndarray, box: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, bool]:
        """One TCMPC sample: x = (p, v) per axis (3 x 2), ref_p (Np x 3) -> the new u(k) and whether v was relaxed."""
        dx = np.zeros((3, 2)) if self._x_prev is None else x - self._x_prev
        nc, npred, n = self._nc, self._np, self._n
        f = np.empty(n)
        lower = np.empty(n + self._G.shape[0])
        upper = np.empty_like(lower)
        lower[:n], upper[:n] = -self._du, self._du
        for ax in range(3):
            free = x[ax] + self._free @ dx[ax]  # (Np, 2): free response of p and v
            f[ax * nc : (ax + 1) * nc] = -self._phi_p.T @ (ref_p[:, ax] - free[:, 0])
            r = slice(n + ax * nc, n + (ax + 1) * nc)
            lower[r], upper[r] = box[0][ax] - self._u_prev[ax], box[1][ax] - self._u_prev[ax]
            v = slice(n + 3 * nc + ax * npred, n + 3 * nc + (ax + 1) * npred)
            lower[v], upper[v] = self._v_lo[ax] - free[:, 1], self._v_hi[ax] - free[:, 1]
        self.solver.update(f, lower, upper)
        res = self.solver.solve()
        relaxed = False
        if not res.status_ok:  # the velocity rows cannot hold (already too fast): drop them for this sample
            lower[n + 3 * nc :], upper[n + 3 * nc :] = -1e9, 1e9
            self.solver.update(f, lower, upper)
            res, relaxed = self.solver.solve(), True
        if not res.status_ok or not np.isfinite(res.x).all():
            raise FloatingPointError(f"QP status {res.status}")
        self._x_prev = x
        return self._u_prev + res.x[[0, nc, 2 * nc]], relaxed

    def step(self, ctx: ControlContext) -> ControlOutput:
        """Hold between samples; every Ts one sample; never raises."""
        cfg = self.config
        hover = usable_hover_thrust(ctx.hover_thrust_normalized)
        yaw = self._last_yaw
        try:
            w = ctx.disturbance_accel_ned_m_s2
            lo, hi = acceleration_bounds(hover, cfg.attitude, cfg.limits, list(w))
            due = ctx.time_s - self._t_sample >= cfg.dt_s - 1e-6 or self._held is None
            log: dict[str, float] = {"fallback": 0.0, "sample": float(due)}
            if due:
                t0 = time.perf_counter()
                s = ctx.state
                x = np.column_stack((s.position_ned_m, s.velocity_ned_m_s))
                stack = evaluate_stack(ctx.reference, ctx.time_s + cfg.dt_s * np.arange(1, self._np + 1))
                if not (np.isfinite(x).all() and np.isfinite(stack[:, 0, :4]).all()):
                    raise FloatingPointError("non-finite state or reference")
                yaw = float(stack[0, 0, 3]) + (cfg.yaw_offset_rad(ctx.time_s) if ctx.setpoint_applied else 0.0)
                u, relaxed = self.sample(x, stack[:, 0, :3], (np.array(lo), np.array(hi)))
                self.last_sample_s = time.perf_counter() - t0
                self._held, self._t_sample = np.clip(u, lo, hi), ctx.time_s
                log.update(solve_time_s=self.last_sample_s, velocity_relaxed=float(relaxed))
            held = self._held
            assert held is not None
            out = self._emit(held.tolist(), yaw, hover, cfg.attitude, cfg.setpoint, hi)
        except Exception as exc:
            _LOG.debug("tcmpc_position step raised", exc_info=exc)
            self.reset()
            return self._hover("tcmpc_failed:hover", ctx.time_s, yaw, hover, cfg.setpoint)
        if due:
            self._u_prev = np.array(out.acceleration_ned_m_s2)  # what the map realised (tilt and thrust limits)
        self._last_yaw = yaw
        out.log.update({**log, "u0_n": held[0], "u0_e": held[1], "u0_d": held[2]})
        return out


__all__ = ["TcmpcPositionConfig", "TcmpcPositionController", "axis_model", "condensed_axis"]
