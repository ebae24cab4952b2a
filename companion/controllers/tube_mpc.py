"""Tube MPC outer loop (seed 003 §3.2): nominal MPC on tightened bounds + ancillary feedback.

Per axis, x = [p, v], x⁺ = A x + B u + w with w in the box W (the bounding box of the ZOH image
of |a| ≤ ``disturbance_accel_m_s2 + model_mismatch_accel_m_s2``). Each tick:

1. Nominal state x̄: propagated x̄⁺ = A x̄ + B ū (no disturbance; a missed tick holds ū, as
   the vehicle holds its setpoint). It starts at the first measured state and is re-initialised
   to x on :meth:`~TubeMpcController.reset`, after a gap longer than ``max_plan_shift_steps``,
   after an LQR or hover fallback, and when e = x − x̄ leaves ``reinit_scale`` · S (counted in
   :attr:`~TubeMpcController.reinit_counts`; on the linear model with w ∈ W this never happens).
2. Nominal MPC from x̄ — the condensed :class:`MpcQp` (terminal cost = DARE solution, no
   terminal set: feasibility rests on the soft velocity rows) with ū ∈ U ⊖ K S and v̄ ∈ X ⊖ S
   from :mod:`invariant_sets` (S = Raković's ε-outer mRPI approximation).
3. u = ū + K (x − x̄) − ŵ: K the ancillary discrete LQR gain (A_K = A + B K), ŵ the
   estimator's disturbance (optional: W then bounds its error). The nominal plans the net
   acceleration, so the input box is shifted by ŵ; where that box no longer contains 0 (ŵ or
   the hover thrust beyond the design), the axis falls back to the untightened box and
   ``log["tube_degraded_axes"]`` counts it (the guarantee is void there; the MPC's behaviour).
4. Seed 003 §3.1's attitude solver (u1x, u1y, u1z) → (φd, θd, u1) is the thrust-vector geometry
   of :func:`~companion.controllers.attitude_map.acceleration_to_attitude` (body z along the
   specific thrust, heading from the reference yaw, thrust normalised by hover thrust) — the same
   math, reused through :func:`~companion.controllers.base.acceleration_setpoint`.

Fallbacks as :mod:`mpc`: shifted nominal plan (with the tube feedback), LQR, level hover; never
raises. The jerk limit applies to ū only (K e is not rate-limited).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from companion.controllers.attitude_map import (
    DEFAULT_HOVER_THRUST,
    AttitudeLimits,
    MotionLimits,
    acceleration_bounds,
    usable_hover_thrust,
)
from companion.controllers.base import (
    SETPOINT_KINDS,
    ControlContext,
    ControllerConfigError,
    ControlOutput,
    FallbackLog,
    acceleration_setpoint,
    dataclass_from_config,
    hover_output,
)
from companion.controllers.invariant_sets import TranslationalTube, tighten, translational_tube
from companion.controllers.model import ModelConfig, TrackingWeights
from companion.controllers.mpc_qp import MpcPlan, MpcQp, dlqr
from companion.controllers.qp_solvers import SOLVERS, QpSolver, make_solver
from companion.trajectories import evaluate_stack
from mavlink_bridge.types import Vec3

_LOG = logging.getLogger(__name__)
AXES = ("n", "e", "d")


@dataclass(frozen=True, slots=True)
class TubeConfig:
    """Config table ``[tube]``: the disturbance bound, the ancillary gain and the tube policy."""

    disturbance_accel_m_s2: Vec3 = (0.5, 0.5, 0.5)
    model_mismatch_accel_m_s2: Vec3 = (0.5, 0.5, 0.5)
    gain_position: Vec3 = (50.0, 50.0, 50.0)
    gain_velocity: Vec3 = (5.0, 5.0, 5.0)
    gain_input: Vec3 = (1.0, 1.0, 1.0)
    epsilon: float = 1e-3
    reinit_scale: float = 1.0
    use_disturbance_estimate: bool = True

    def __post_init__(self) -> None:
        for name in ("disturbance_accel_m_s2", "model_mismatch_accel_m_s2", "gain_position", "gain_velocity"):
            if any(not (math.isfinite(v) and v >= 0.0) for v in getattr(self, name)):
                raise ValueError(f"tube.{name} must be finite and >= 0")
        if any(not (math.isfinite(v) and v > 0.0) for v in self.gain_input):
            raise ValueError("tube.gain_input must be > 0")
        if any(a + b <= 0.0 for a, b in zip(self.disturbance_accel_m_s2, self.model_mismatch_accel_m_s2, strict=True)):
            raise ValueError("tube: the total disturbance bound must be > 0 on every axis")
        if not (math.isfinite(self.epsilon) and self.epsilon > 0.0):
            raise ValueError(f"tube.epsilon must be > 0, got {self.epsilon}")
        if not self.reinit_scale >= 1.0:
            raise ValueError(f"tube.reinit_scale must be >= 1 (inf: never re-initialise), got {self.reinit_scale}")


@dataclass(frozen=True)
class TubeMpcConfig:
    """``configs/controllers/tube_mpc.toml`` (the MPC's keys plus ``[tube]``)."""

    horizon_steps: int = 20
    dt_s: float = 0.02
    solver: str = "daqp"
    solver_settings: Mapping[str, Any] = field(default_factory=dict)
    setpoint: str = "attitude"
    max_plan_shift_steps: int = 10
    slack_linear_weight: float = 1e4
    slack_quadratic_weight: float = 1e2
    model: ModelConfig = field(default_factory=ModelConfig)
    weights: TrackingWeights = field(default_factory=TrackingWeights)
    limits: MotionLimits = field(default_factory=MotionLimits)
    attitude: AttitudeLimits = field(default_factory=AttitudeLimits)
    tube: TubeConfig = field(default_factory=TubeConfig)

    def __post_init__(self) -> None:
        if self.horizon_steps < 1:
            raise ControllerConfigError(f"tube_mpc.horizon_steps must be >= 1, got {self.horizon_steps}")
        if not (math.isfinite(self.dt_s) and self.dt_s > 0.0):
            raise ControllerConfigError(f"tube_mpc.dt_s must be > 0, got {self.dt_s}")
        if self.solver not in SOLVERS:
            raise ControllerConfigError(f"tube_mpc.solver: unknown QP solver {self.solver!r}; known: {sorted(SOLVERS)}")
        if self.setpoint not in SETPOINT_KINDS:
            raise ControllerConfigError(f"tube_mpc.setpoint must be one of {SETPOINT_KINDS}, got {self.setpoint!r}")
        if self.model.attitude_lag:
            raise ControllerConfigError("tube_mpc.model.attitude_lag must be false: the tube is per [p, v] axis")


class TubeMpcController:
    """Tube MPC with attitude-setpoint output (see the module docstring).

    Args:
        config: Controller configuration.
        solver: Optional QP backend instance (tests inject failing ones).

    Raises:
        TubeSetError: The disturbance bound leaves no room inside a constraint (names axis, row).
    """

    def __init__(self, config: TubeMpcConfig | None = None, *, solver: QpSolver | None = None) -> None:
        cfg = config if config is not None else TubeMpcConfig()
        self.config = cfg
        self.model = model = cfg.model.build(cfg.dt_s)
        w, tc, N = cfg.weights, cfg.tube, cfg.horizon_steps
        Q, R, S = w.state_weight(model), w.input_weight(), w.rate_weight()
        jerk = cfg.limits.max_jerk_m_s3
        backend = solver if solver is not None else make_solver(cfg.solver, cfg.solver_settings)
        self.qp = MpcQp(
            model, N, Q, R, S, backend,
            rate_limit=np.full(3, jerk * cfg.dt_s) if math.isfinite(jerk) else None,
            velocity_limits=cfg.limits.velocity_limited,
            slack_weights=(cfg.slack_linear_weight, cfg.slack_quadratic_weight),
        )  # fmt: skip
        self.lqr_gain, _ = dlqr(model.A, model.B, Q, R)
        bound = np.add(tc.disturbance_accel_m_s2, tc.model_mismatch_accel_m_s2)
        weights = (np.array(tc.gain_position), np.array(tc.gain_velocity), np.array(tc.gain_input))
        self.tube: TranslationalTube = translational_tube(model, bound, weights, tc.epsilon, AXES)
        self.tube_gain = self.tube.gain
        self.input_margin = self.tube.input_margin
        self._kp = [float(self.tube_gain[j, j]) for j in range(3)]
        self._kv = [float(self.tube_gain[j, j + 3]) for j in range(3)]
        v_lo, v_hi = cfg.limits.velocity_box()
        margin = self.tube.velocity_margin
        tight = [tighten(a, "velocity", v_lo[j], v_hi[j], margin[j], "m/s") for j, a in enumerate(AXES)]
        self.velocity_bounds = (np.array([t[0] for t in tight]), np.array([t[1] for t in tight]))
        if cfg.limits.velocity_limited:
            self.qp.set_velocity_bounds(*self.velocity_bounds)
        lo, hi = acceleration_bounds(DEFAULT_HOVER_THRUST, cfg.attitude, cfg.limits)
        for j, a in enumerate(AXES):  # the setup check; in flight the hover thrust may move them
            tighten(a, "acceleration", lo[j], hi[j], float(self.input_margin[j]), "m/s^2")
        self._u_lo, self._u_hi = np.zeros(3), np.zeros(3)  # full box (LQR fallback)
        self._ubar_lo, self._ubar_hi = np.zeros(3), np.zeros(3)  # tightened, shifted by ŵ
        self._bounds_key: tuple[float, ...] = ()
        self._bounds_log: dict[str, float] = {}
        self._faults = FallbackLog(_LOG)
        self._fail_next = 0
        self._times = cfg.dt_s * np.arange(N + 1, dtype=float)
        self._x = np.zeros(6)
        self._z = np.zeros(9)
        self._xbar, self._ubar = self._z[:6], self._z[6:]
        self._ab = np.hstack([model.A, model.B])
        self._x_next = np.zeros(6)
        self.tube_exits = 0
        self.reinit_counts: dict[str, int] = {}
        self._bounds(DEFAULT_HOVER_THRUST, np.zeros(3))
        zeros = np.zeros(3)
        self.qp.update(np.zeros((N, 6)), np.zeros((N, 3)), zeros, x0=np.zeros(6), disturbance_ned_m_s2=zeros)
        self.reset()

    @classmethod
    def from_config(cls, config: Mapping[str, Any]) -> TubeMpcController:
        """Build from a config table (the ``controller`` key, if present, must be "tube_mpc")."""
        table = dict(config)
        name = table.pop("controller", "tube_mpc")
        if name != "tube_mpc":
            raise ControllerConfigError(f"config is for controller {name!r}, not 'tube_mpc'")
        return cls(dataclass_from_config(TubeMpcConfig, table, "tube_mpc"))

    def reset(self) -> None:
        """Drop the plan and the nominal state (re-initialised at the next step); cold-start."""
        self._plan: MpcPlan | None = None
        self._plan_time_s = math.nan
        self._z[:] = 0.0  # [x̄ (6), ū (3)]
        self._xbar_valid = False
        self._xbar_time_s = math.nan
        self._pending_reinit = "start"
        self._w_hat = np.zeros(3)
        self._last_yaw = 0.0
        try:
            self.qp.solver.reset()
        except Exception:  # a reset must not raise either
            _LOG.exception("QP solver reset failed")

    @property
    def fallback_count(self) -> int:
        """Ticks on which a fallback was used."""
        return self._faults.count

    @property
    def fallback_counts(self) -> dict[str, int]:
        """Fallback ticks by reason."""
        return dict(self._faults.by_kind)

    @property
    def nominal_state(self) -> np.ndarray | None:
        """x̄ (6,) [p, v] NED, or None before the first step / after a reset."""
        return self._xbar.copy() if self._xbar_valid else None

    def fail_next_solve(self, count: int = 1) -> None:
        """Treat the next ``count`` solves as failed (to exercise the fallback path)."""
        self._fail_next += count

    def in_tube(self, error: np.ndarray, scale: float = 1.0) -> bool:
        """Whether e = x − x̄ (6,) lies in scale · S (S = S_n × S_e × S_d)."""
        return self.tube.contains(error, scale)

    def _bounds(self, hover: float, w_hat: np.ndarray) -> None:
        key = (hover, *w_hat.tolist())
        if key == self._bounds_key:
            return
        lo, hi = acceleration_bounds(hover, self.config.attitude, self.config.limits)
        self._u_lo[:], self._u_hi[:] = lo, hi
        tl = self._u_lo + self.input_margin + w_hat
        th = self._u_hi - self.input_margin + w_hat
        # ŵ (or the hover thrust) beyond the design bound: the tightened box cannot hold the
        # vehicle; that axis runs on the MPC's full box (no guarantee there) instead of drifting
        degraded = (tl >= 0.0) | (th <= 0.0)
        self._ubar_lo[:] = np.where(degraded, self._u_lo + w_hat, tl)
        self._ubar_hi[:] = np.where(degraded, self._u_hi + w_hat, th)
        self.qp.set_input_bounds(self._ubar_lo, self._ubar_hi)
        self._bounds_key = key
        self._bounds_log["tube_degraded_axes"] = float(np.count_nonzero(degraded))
        v_lo, v_hi = self.velocity_bounds
        for j, axis in enumerate(AXES):  # logged every tick: built only when the bounds move
            self._bounds_log[f"tube_u_lo_{axis}"] = float(self._ubar_lo[j])
            self._bounds_log[f"tube_u_hi_{axis}"] = float(self._ubar_hi[j])
            self._bounds_log[f"tube_v_lo_{axis}"] = float(v_lo[j])
            self._bounds_log[f"tube_v_hi_{axis}"] = float(v_hi[j])

    def _reinit(self, x: np.ndarray, t_s: float, reason: str) -> None:
        self._xbar[:] = x
        self._xbar_valid, self._xbar_time_s = True, t_s
        self.reinit_counts[reason] = self.reinit_counts.get(reason, 0) + 1

    def _invalidate(self, reason: str) -> None:
        self._xbar_valid, self._pending_reinit = False, reason

    def _advance_nominal(self, t_s: float) -> None:
        """x̄ at t_s: k = elapsed ticks of x̄⁺ = A x̄ + B ū (ū held); invalid after a long gap."""
        if not self._xbar_valid:
            return
        k = round((t_s - self._xbar_time_s) / self.config.dt_s)
        if not 0 <= k <= self.config.max_plan_shift_steps:
            self._invalidate("time_gap")
            return
        for _ in range(k):  # [A B] @ [x̄; ū] in one product (d = 0 for translational_model)
            np.matmul(self._ab, self._z, out=self._x_next)
            np.add(self._x_next, self.model.d, out=self._xbar)
        self._xbar_time_s = t_s if k else self._xbar_time_s

    def step(self, ctx: ControlContext) -> ControlOutput:
        """One tube-MPC tick; never raises."""
        cfg = self.config
        hover = usable_hover_thrust(ctx.hover_thrust_normalized)
        yaw, stack, error, reason = self._last_yaw, None, None, "exception"
        try:
            self._advance_nominal(ctx.time_s)
            p, v, wd = ctx.state.position_ned_m, ctx.state.velocity_ned_m_s, ctx.disturbance_accel_ned_m_s2
            if not math.isfinite(p[0] + p[1] + p[2] + v[0] + v[1] + v[2]):
                reason = "non_finite_state"
                raise FloatingPointError(reason)
            if cfg.tube.use_disturbance_estimate and math.isfinite(wd[0] + wd[1] + wd[2]):
                self._w_hat[:] = wd
            x = self.model.state_vector(ctx.state, out=self._x)
            if not self._xbar_valid:
                self._reinit(x, ctx.time_s, self._pending_reinit)
            error = x - self._xbar
            e = error.tolist()
            error_norm = math.sqrt(sum(c * c for c in e))
            inside = self.tube.contains(e)
            if not inside:
                self.tube_exits += 1
                if not self.tube.contains(e, cfg.tube.reinit_scale):
                    self._reinit(x, ctx.time_s, "left_tube")
                    error[:] = 0.0
                    e = [0.0] * 6
            qp = self.qp
            qp.x0[:] = self._xbar
            qp.disturbance[:] = 0.0  # the nominal system is disturbance-free
            stack = evaluate_stack(ctx.reference, ctx.time_s + self._times)
            yaw = float(stack[0, 0, 3])
            self._bounds(hover, self._w_hat)
            qp.update_from_stack(stack, self._ubar)
            if self._fail_next > 0:
                self._fail_next -= 1
                reason = "solver_failed"
                raise RuntimeError("forced solver failure")
            plan = qp.solve()
            ubar = plan.inputs[0]
            if not (plan.status_ok and np.isfinite(ubar).all()):
                reason = "solver_failed"
                raise RuntimeError(f"QP status {plan.status}")
            ub, wh, kp, kv = ubar.tolist(), self._w_hat.tolist(), self._kp, self._kv
            un, ue, ud = (ub[j] - wh[j] + kp[j] * e[j] + kv[j] * e[j + 3] for j in range(3))
            setpoint, achieved, tilt = acceleration_setpoint((un, ue, ud), yaw, hover, cfg.attitude, cfg.setpoint)
        except Exception as exc:
            if reason == "exception":
                _LOG.debug("tube MPC step raised", exc_info=exc)
            return self._fallback(ctx, reason, stack, error, yaw, hover)
        self._plan, self._plan_time_s = plan, ctx.time_s
        self._ubar[:] = ubar
        self._last_yaw = yaw
        log = {
            "solve_time_s": plan.solve_time_s,
            "iterations": float(plan.iterations),
            "qp_objective": plan.cost,
            "slack": plan.slack,
            "u0_n": un,
            "u0_e": ue,
            "u0_d": ud,
            "ubar_n": float(ubar[0]),
            "ubar_e": float(ubar[1]),
            "ubar_d": float(ubar[2]),
            "tilt_rad": tilt,
            "fallback": 0.0,
            "tube_error_norm": error_norm,
            "in_tube": 1.0 if inside else 0.0,
            "tube_exits": float(self.tube_exits),
        }
        log.update(self._bounds_log)
        return ControlOutput(setpoint, achieved, None, log)

    def _fallback(
        self,
        ctx: ControlContext,
        reason: str,
        stack: np.ndarray | None,
        error: np.ndarray | None,
        yaw: float,
        hover: float,
    ) -> ControlOutput:
        """Shifted nominal plan (+ K e), else LQR on the full box, else level hover."""
        cfg = self.config
        try:
            self.qp.solver.reset()
        except Exception:
            _LOG.exception("QP solver reset failed")
        try:
            u: np.ndarray | None = None
            code = 1.0
            if self._plan is not None:
                k = round((ctx.time_s - self._plan_time_s) / cfg.dt_s)
                if 1 <= k <= min(cfg.horizon_steps - 1, cfg.max_plan_shift_steps):
                    ubar = self._plan.inputs[k]
                    feedback = self.tube_gain @ error if error is not None and np.isfinite(error).all() else 0.0
                    u = ubar - self._w_hat + feedback
                    self._ubar[:] = ubar  # the nominal follows its own plan
                    kind = "shifted_plan"
            x = self._x
            fresh = error is not None and np.isfinite(x).all() and np.isfinite(self._w_hat).all()
            if u is None and stack is not None and fresh and np.isfinite(stack[0]).all():
                x_ref, u_ff = self.model.reference_point(stack[0], self._w_hat)
                self._bounds(hover, self._w_hat)
                u = np.clip(u_ff - self.lqr_gain @ (x - x_ref), self._u_lo, self._u_hi)
                kind, code = "lqr", 2.0
                self._invalidate("fallback")
                self._ubar[:] = u + self._w_hat
            if u is None or not np.isfinite(u).all():
                raise FloatingPointError("no finite fallback input")
            label = f"{reason}:{kind}"
            self._faults.record(label, ctx.time_s)
            un, ue, ud = (float(c) for c in u)
            setpoint, achieved, tilt = acceleration_setpoint((un, ue, ud), yaw, hover, cfg.attitude, cfg.setpoint)
            log = {"fallback": code, "u0_n": un, "u0_e": ue, "u0_d": ud, "tilt_rad": tilt}
            return ControlOutput(setpoint, achieved, label, log)
        except Exception:
            label = f"{reason}:hover"
            self._faults.record(label, ctx.time_s)
            self._invalidate("fallback")
            self._ubar[:] = 0.0
            return hover_output(yaw, hover, cfg.setpoint, label)


__all__ = ["AXES", "TubeConfig", "TubeMpcConfig", "TubeMpcController"]
