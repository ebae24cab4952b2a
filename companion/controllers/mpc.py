"""Linear MPC outer loop: state + reference preview → QP → first acceleration → attitude setpoint.

Each tick (design.md §6.7): model state from the estimate, reference sampled at
t + k·dt (k = 0..N) in one vectorised call, :meth:`MpcQp.update` (vectors only), warm-started
solve, first input u₀ through PX4's thrust-vector geometry (:mod:`attitude_map`). The
disturbance estimate enters as the model offset and is subtracted from the feed-forward, which
makes the MPC offset-free with a disturbance observer (Pannocchia & Rawlings 2003).

On a failed solve, NaN, or any exception the controller does not raise (upkie's
``MPCBalancer``): it applies the previous plan shifted by the elapsed steps, then the LQR on the
same model, then a level hover setpoint, and counts and logs each.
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
from companion.controllers.model import ModelConfig, PredictionModel, TrackingWeights
from companion.controllers.mpc_qp import MpcPlan, MpcQp, dlqr
from companion.controllers.qp_solvers import SOLVERS, QpSolver, make_solver
from companion.trajectories import evaluate_stack

_LOG = logging.getLogger(__name__)

DEFAULT_SOLVER = "daqp"


@dataclass(frozen=True)
class MpcConfig:
    """``configs/controllers/mpc.toml``."""

    horizon_steps: int = 20
    dt_s: float = 0.02
    solver: str = DEFAULT_SOLVER
    solver_settings: Mapping[str, Any] = field(default_factory=dict)
    setpoint: str = "attitude"
    max_plan_shift_steps: int = 10
    slack_linear_weight: float = 1e4
    slack_quadratic_weight: float = 1e2
    log_full_cost: bool = False
    model: ModelConfig = field(default_factory=ModelConfig)
    weights: TrackingWeights = field(default_factory=TrackingWeights)
    limits: MotionLimits = field(default_factory=MotionLimits)
    attitude: AttitudeLimits = field(default_factory=AttitudeLimits)

    def __post_init__(self) -> None:
        if self.horizon_steps < 1:
            raise ControllerConfigError(f"mpc.horizon_steps must be >= 1, got {self.horizon_steps}")
        if not (math.isfinite(self.dt_s) and self.dt_s > 0.0):
            raise ControllerConfigError(f"mpc.dt_s must be > 0, got {self.dt_s}")
        if self.solver not in SOLVERS:
            raise ControllerConfigError(f"mpc.solver: unknown QP solver {self.solver!r}; known: {sorted(SOLVERS)}")
        if self.setpoint not in SETPOINT_KINDS:
            raise ControllerConfigError(f"mpc.setpoint must be one of {SETPOINT_KINDS}, got {self.setpoint!r}")


class MpcController:
    """Linear MPC on a :class:`PredictionModel` with attitude-setpoint output.

    Args:
        config: Controller configuration.
        solver: Optional QP backend instance (tests inject failing ones); default from config.
    """

    def __init__(self, config: MpcConfig | None = None, *, solver: QpSolver | None = None) -> None:
        cfg = config if config is not None else MpcConfig()
        self.config = cfg
        self.model: PredictionModel = cfg.model.build(cfg.dt_s)
        w = cfg.weights
        Q, R, S = w.state_weight(self.model), w.input_weight(), w.rate_weight()
        jerk = cfg.limits.max_jerk_m_s3
        rate = np.full(3, jerk * cfg.dt_s) if math.isfinite(jerk) else None
        backend = solver if solver is not None else make_solver(cfg.solver, cfg.solver_settings)
        self.qp = MpcQp(
            self.model,
            cfg.horizon_steps,
            Q,
            R,
            S,
            backend,
            rate_limit=rate,
            velocity_limits=cfg.limits.velocity_limited,
            slack_weights=(cfg.slack_linear_weight, cfg.slack_quadratic_weight),
        )
        self.lqr_gain, _ = dlqr(self.model.A, self.model.B, Q, R)
        N = cfg.horizon_steps
        self._offsets = cfg.dt_s * np.arange(N + 1, dtype=float)
        if cfg.limits.velocity_limited:
            v_lo, v_hi = cfg.limits.velocity_box()
            self.qp.set_velocity_bounds(np.array(v_lo), np.array(v_hi))
        self._bounds_hover = math.nan
        self._x0_fresh = False
        self._u_min = np.zeros(3)
        self._u_max = np.zeros(3)
        self._faults = FallbackLog(_LOG)
        self._fail_next = 0
        # set the solver up now (a hover QP), not on the first flight tick
        self._bounds(DEFAULT_HOVER_THRUST)
        self.qp.update(np.zeros((N, self.model.nx)), np.zeros((N, 3)), np.zeros(3), x0=np.zeros(self.model.nx))
        self.reset()

    @classmethod
    def from_config(cls, config: Mapping[str, Any]) -> MpcController:
        """Build from a config table (the ``controller`` key, if present, must be "mpc")."""
        table = dict(config)
        name = table.pop("controller", "mpc")
        if name != "mpc":
            raise ControllerConfigError(f"config is for controller {name!r}, not 'mpc'")
        return cls(dataclass_from_config(MpcConfig, table, "mpc"))

    def reset(self) -> None:
        """Drop the plan and the previous input; cold-start the solver."""
        self._plan: MpcPlan | None = None
        self._plan_time_s = math.nan
        self._u_prev = np.zeros(3)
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
    def last_plan(self) -> MpcPlan | None:
        """The last successful plan."""
        return self._plan

    def fail_next_solve(self, count: int = 1) -> None:
        """Treat the next ``count`` solves as failed (to exercise the fallback path)."""
        self._fail_next += count

    def _bounds(self, hover: float) -> None:
        if hover != self._bounds_hover:
            lo, hi = acceleration_bounds(hover, self.config.attitude, self.config.limits)
            self._u_min[:] = lo
            self._u_max[:] = hi
            self.qp.set_input_bounds(self._u_min, self._u_max)
            self._bounds_hover = hover

    def step(self, ctx: ControlContext) -> ControlOutput:
        """One MPC tick; never raises."""
        cfg = self.config
        hover = usable_hover_thrust(ctx.hover_thrust_normalized)
        yaw = self._last_yaw
        stack: np.ndarray | None = None
        reason = "exception"
        self._x0_fresh = False
        try:
            state = ctx.state
            p, v, w = state.position_ned_m, state.velocity_ned_m_s, ctx.disturbance_accel_ned_m_s2
            if not math.isfinite(p[0] + p[1] + p[2] + v[0] + v[1] + v[2] + w[0] + w[1] + w[2]):
                reason = "non_finite_state"
                raise FloatingPointError(reason)
            qp = self.qp
            self.model.state_vector(state, out=qp.x0)
            qp.disturbance[:] = w
            self._x0_fresh = True
            stack = evaluate_stack(ctx.reference, ctx.time_s + self._offsets)
            yaw = float(stack[0, 0, 3])
            self._bounds(hover)
            qp.update_from_stack(stack, self._u_prev)
            if self._fail_next > 0:
                self._fail_next -= 1
                reason = "solver_failed"
                raise RuntimeError("forced solver failure")
            plan = qp.solve()
            un, ue, ud = plan.inputs[0].tolist()
            if not (plan.status_ok and math.isfinite(un + ue + ud)):
                reason = "solver_failed"
                raise RuntimeError(f"QP status {plan.status}")
            setpoint, achieved, tilt = acceleration_setpoint((un, ue, ud), yaw, hover, cfg.attitude, cfg.setpoint)
        except Exception as exc:
            if reason == "exception":
                _LOG.debug("MPC step raised", exc_info=exc)
            return self._fallback(ctx, reason, stack, yaw, hover)
        self._plan = plan
        self._plan_time_s = ctx.time_s
        self._u_prev[:] = achieved
        self._last_yaw = yaw
        log = {
            "solve_time_s": plan.solve_time_s,
            "iterations": float(plan.iterations),
            "qp_objective": plan.cost,
            "slack": plan.slack,
            "u0_n": un,
            "u0_e": ue,
            "u0_d": ud,
            "tilt_rad": tilt,
            "fallback": 0.0,
        }
        if cfg.log_full_cost:  # costs a few µs: the constant terms of the cost
            log["cost"] = self.qp.full_cost(plan)
        return ControlOutput(setpoint, achieved, None, log)

    def _fallback(
        self, ctx: ControlContext, reason: str, stack: np.ndarray | None, yaw: float, hover: float
    ) -> ControlOutput:
        """Shifted previous plan, else LQR, else level hover."""
        cfg = self.config
        try:
            self.qp.solver.reset()
        except Exception:
            _LOG.exception("QP solver reset failed")
        try:
            u: np.ndarray | None = None
            code = 1.0
            if self._plan is not None:
                k = int(round((ctx.time_s - self._plan_time_s) / cfg.dt_s))
                if 1 <= k <= min(cfg.horizon_steps - 1, cfg.max_plan_shift_steps):
                    u = self._plan.inputs[k]
                    kind = "shifted_plan"
            x0 = self.qp.x0
            w = self.qp.disturbance
            finite = self._x0_fresh and np.isfinite(x0).all() and np.isfinite(w).all()
            if u is None and stack is not None and finite and np.isfinite(stack[0]).all():
                x_ref, u_ff = self.model.reference_point(stack[0], w)
                self._bounds(hover)
                u = np.clip(u_ff - self.lqr_gain @ (x0 - x_ref), self._u_min, self._u_max)
                kind, code = "lqr", 2.0
            if u is None or not np.isfinite(u).all():
                raise FloatingPointError("no finite fallback input")
            label = f"{reason}:{kind}"
            self._faults.record(label, ctx.time_s)
            un, ue, ud = (float(c) for c in u)
            setpoint, achieved, tilt = acceleration_setpoint((un, ue, ud), yaw, hover, cfg.attitude, cfg.setpoint)
            self._u_prev[:] = achieved
            log = {"fallback": code, "u0_n": un, "u0_e": ue, "u0_d": ud, "tilt_rad": tilt}
            return ControlOutput(setpoint, achieved, label, log)
        except Exception:
            label = f"{reason}:hover"
            self._faults.record(label, ctx.time_s)
            self._u_prev[:] = 0.0
            return hover_output(yaw, hover, cfg.setpoint, label)


__all__ = ["DEFAULT_SOLVER", "MpcConfig", "MpcController"]
