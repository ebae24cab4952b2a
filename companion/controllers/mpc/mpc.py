"""Linear MPC outer loop: state + reference preview → QP → first acceleration → attitude setpoint.

Each tick (design.md §6.7): model state from the estimate, the reference at t + k·dt
(k = 0..N) as linear preview pieces on a fixed grid (:func:`companion.references.preview_pieces`;
a plain stack for other trajectories), :meth:`MpcQp.update_from_pieces` (vectors only, one
cached product), warm-started solve, first input u₀ through PX4's thrust-vector geometry
(:mod:`attitude_map`). The disturbance estimate enters as the model offset and is subtracted
from the feed-forward, which makes the MPC offset-free with a disturbance observer
(Pannocchia & Rawlings 2003). The plan is made from the solver's result when asked for
(:attr:`MpcController.last_plan`), not every tick.

On a failed solve, NaN, or any exception the controller does not raise (upkie's
``MPCBalancer``): it applies the previous plan shifted by the elapsed steps, then the LQR on the
same model, then a level hover setpoint, and counts and logs each.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from companion.controllers.attitude_map import (
    DEFAULT_HOVER_THRUST,
    AttitudeLimits,
    MotionLimits,
    acceleration_bounds,
    usable_hover_thrust,
)
from companion.controllers.base import (
    ControlContext,
    ControllerBase,
    ControlOutput,
    acceleration_setpoint,
    check_config,
)
from companion.controllers.model import ModelConfig, PredictionModel, TrackingWeights, dlqr
from companion.controllers.mpc.mpc_qp import MpcPlan, MpcQp, PlannedFromResult
from companion.controllers.qp_solvers import QpResult, QpSolver, make_solver, reset_quietly
from companion.references import PreviewGrid, PreviewPiece, evaluate_preview

_LOG = logging.getLogger(__name__)

@dataclass(frozen=True)
class QpTrackingConfig:
    """The keys the linear MPC and the tube MPC share (``mpc.toml``, ``tube_mpc.toml``); ``NAME`` prefixes errors."""

    NAME: ClassVar[str] = "mpc"

    horizon_steps: int
    dt_s: float
    solver: str
    solver_settings: Mapping[str, Any]
    setpoint: str
    max_plan_shift_steps: int
    slack_linear_weight: float
    slack_quadratic_weight: float
    model: ModelConfig
    weights: TrackingWeights
    limits: MotionLimits
    attitude: AttitudeLimits

    def __post_init__(self) -> None:
        check_config(
            self.NAME,
            step_s=("dt_s", self.dt_s),
            setpoint=self.setpoint,
            solver=self.solver,
            horizon_steps=self.horizon_steps,
        )


@dataclass(frozen=True)
class MpcConfig(QpTrackingConfig):
    """``configs/controllers/mpc.toml``."""

    log_full_cost: bool


class MpcController(PlannedFromResult, ControllerBase[MpcConfig]):
    """Linear MPC on a :class:`PredictionModel` with attitude-setpoint output.

    Args:
        config: Controller configuration.
        solver: Optional QP backend instance (tests inject failing ones); default from config.
    """

    NAME = "mpc"
    CONFIG = MpcConfig

    def __init__(self, config: MpcConfig | None = None, *, solver: QpSolver | None = None) -> None:
        super().__init__(config)
        cfg = self.config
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
        self._grid = PreviewGrid(cfg.dt_s * np.arange(N + 1, dtype=float), self.qp.coords_buffer)
        self._offsets = self._grid.offsets_s
        # [p, v] state: x0 and w are written in one assignment from the state's tuples
        self._plain_state = not self.model.attitude_lag and self.model.nx == 6
        self._x0_w = self.qp.x0_disturbance
        self._log_full_cost = cfg.log_full_cost
        self._qp_vectors = (self.qp.f, self.qp.lower, self.qp.upper)  # live buffers
        self._slack_index = N * self.model.nu if self.qp.soft else -1
        self._reference: object = None
        self._reference_pieces: Callable[[float, PreviewGrid], tuple[PreviewPiece, ...] | None] | None = None
        if cfg.limits.velocity_limited:
            v_lo, v_hi = cfg.limits.velocity_box()
            self.qp.set_velocity_bounds(np.array(v_lo), np.array(v_hi))
        self._bounds_key: tuple[float, ...] = (math.nan,)
        self._disturbance_box = cfg.attitude.horizontal_box == "disturbance"
        self._x0_fresh = False
        self._u_min = np.zeros(3)
        self._u_max = np.zeros(3)
        # set the solver up now (a hover QP), not on the first flight tick
        self._bounds(DEFAULT_HOVER_THRUST)
        self.qp.update(np.zeros((N, self.model.nx)), np.zeros((N, 3)), np.zeros(3), x0=np.zeros(self.model.nx))
        self.reset()

    def reset(self) -> None:
        """Drop the plan and the previous input; cold-start the solver."""
        self._plan: MpcPlan | None = None
        self._result: QpResult | None = None
        self._plan_time_s = math.nan
        self._u_applied: tuple[float, float, float] = (0.0, 0.0, 0.0)  # last tick's achieved input
        self._last_yaw = 0.0
        reset_quietly(self.qp.solver)


    def _bounds(self, hover: float, w: Sequence[float] | None = None) -> None:
        """U at this hover thrust (and, with ``horizontal_box = "disturbance"``, this disturbance estimate)."""
        key = (hover, w[0], w[1]) if self._disturbance_box and w is not None else (hover,)
        if key != self._bounds_key:
            lo, hi = acceleration_bounds(hover, self.config.attitude, self.config.limits, w)
            self._u_min[:] = lo
            self._u_max[:] = hi
            self.qp.set_input_bounds(self._u_min, self._u_max)
            self._bounds_key = key

    def step(self, ctx: ControlContext) -> ControlOutput:
        """One MPC tick; never raises."""
        cfg = self.config
        hover = ctx.hover_thrust_normalized
        if not 0.05 < hover < 0.95:
            hover = usable_hover_thrust(hover)
        yaw = self._last_yaw
        preview_ok = False
        reason = "exception"
        self._x0_fresh = False
        try:
            state = ctx.state
            p, v, w = state.position_ned_m, state.velocity_ned_m_s, ctx.disturbance_accel_ned_m_s2
            if not math.isfinite(p[0] + p[1] + p[2] + v[0] + v[1] + v[2] + w[0] + w[1] + w[2]):
                reason = "non_finite_state"
                raise FloatingPointError(reason)
            qp = self.qp
            self._bounds(hover, w)
            reference = ctx.reference
            if reference is not self._reference:  # look the preview method up once per trajectory
                self._reference = reference
                self._reference_pieces = getattr(reference, "preview_pieces", None)
            pieces = None if self._reference_pieces is None else self._reference_pieces(ctx.time_s, self._grid)
            if pieces is not None and self._plain_state:  # x0, w and u_prev in one write
                qp.update_from_pieces(pieces, self._u_applied, push=False, x0_disturbance=(*p, *v, *w))
            else:
                if self._plain_state:
                    self._x0_w[:] = (*p, *v, *w)
                else:
                    self.model.state_vector(state, out=qp.x0)
                    qp.disturbance[:] = w
                if pieces is not None:
                    qp.update_from_pieces(pieces, self._u_applied, push=False)
                else:
                    evaluate_preview(reference, ctx.time_s, self._grid, qp.stack_buffer)
                    qp.update_from_preview(self._u_applied, push=False)
            self._x0_fresh = True
            preview_ok = True  # the LQR fallback can use the state and reference from here on
            yaw = qp.reference_yaw
            solver = qp.solver
            f, lower, upper = self._qp_vectors
            solver.update(f, lower, upper)  # qp.push(), the QP being set up since __init__
            if self._fail_next > 0:
                self._fail_next -= 1
                reason = "solver_failed"
                raise RuntimeError("forced solver failure")
            result = solver.solve()  # the plan is made from it when asked for (last_plan)
            x = result[0]
            un, ue, ud = x[:3].tolist()
            if not (result[1] and math.isfinite(un + ue + ud)):
                reason = "solver_failed"
                raise RuntimeError(f"QP status {result[5]}")
            slack = x.item(self._slack_index) if self._slack_index >= 0 and len(x) > self._slack_index else 0.0
            setpoint, achieved, tilt = acceleration_setpoint((un, ue, ud), yaw, hover, cfg.attitude, cfg.setpoint)
        except Exception as exc:
            if reason == "exception":
                _LOG.debug("MPC step raised", exc_info=exc)
            return self._fallback(ctx, reason, preview_ok, yaw, hover)
        self._result, self._plan = result, None
        self._plan_time_s = ctx.time_s
        self._u_applied = achieved
        self._last_yaw = yaw
        log = {
            "solve_time_s": result[3],
            "iterations": float(result[2]),
            "qp_objective": result[4],
            "slack": slack,
            "u0_n": un,
            "u0_e": ue,
            "u0_d": ud,
            "tilt_rad": tilt,
            "fallback": 0.0,
            "u_box_n": self._u_max.item(0),
            "u_box_e": self._u_max.item(1),
        }
        if self._log_full_cost:  # costs a few µs: the constant terms of the cost
            log["cost"] = self.qp.full_cost(self.qp.plan_from(result))
        return ControlOutput(setpoint, achieved, None, log)

    def _fallback(self, ctx: ControlContext, reason: str, preview_ok: bool, yaw: float, hover: float) -> ControlOutput:
        """Shifted previous plan, else LQR, else level hover."""
        cfg = self.config
        reset_quietly(self.qp.solver)
        try:
            code = 1.0
            u = self._shifted_plan_input(ctx.time_s, cfg.dt_s, cfg.horizon_steps, cfg.max_plan_shift_steps)
            kind = "shifted_plan"
            x0 = self.qp.x0
            w = self.qp.disturbance
            finite = self._x0_fresh and np.isfinite(x0).all() and np.isfinite(w).all()
            stack = self.qp.reference_stack() if preview_ok else None
            if u is None and stack is not None and finite and np.isfinite(stack[:2]).all():
                x_ref, u_ff = self.model.reference_point(stack[:2], w)
                self._bounds(hover, w.tolist())
                u = np.clip(u_ff - self.lqr_gain @ (x0 - x_ref), self._u_min, self._u_max)
                kind, code = "lqr", 2.0
            if u is None or not np.isfinite(u).all():
                raise FloatingPointError("no finite fallback input")
            label = f"{reason}:{kind}"
            self._faults.record(label, ctx.time_s)
            out = self._emit(u, yaw, hover, cfg.attitude, cfg.setpoint, self._u_max, label=label, code=code)
            self._u_applied = out.acceleration_ned_m_s2
            return out
        except Exception:
            self._u_applied = (0.0, 0.0, 0.0)
            return self._hover(f"{reason}:hover", ctx.time_s, yaw, hover, cfg.setpoint)


__all__ = ["MpcConfig", "MpcController", "QpTrackingConfig"]
