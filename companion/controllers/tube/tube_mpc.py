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
   from :mod:`invariant_sets` (S = Raković's ε-outer mRPI approximation). The QP vectors come
   from the linear MPC's fast path: the reference preview as linear pieces and one cached
   product per trajectory segment (:meth:`MpcQp.update_from_pieces`, :mod:`mpc_maps`), the
   sampled stack (:meth:`MpcQp.update_from_preview`) for references without pieces — the
   same QP to rounding (tests/companion/controllers/tube/test_tube_mpc.py checks 1e-9). U is checked (and first set) at
   ``tube.design_hover_thrust`` (the vehicle's MPC_THR_HOVER); in flight it follows the
   context's hover thrust.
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
raises. The jerk limit applies to ū only (K e is not rate-limited). ``ControlOutput.log`` keeps
x̄ (``xbar_n`` ... ``xbar_vd``), ū, u, the tube membership and the moving bounds of every tick.
The configuration dataclasses live in :mod:`companion.controllers.tube.tube_mpc_config` (re-exported here).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable

import numpy as np

from companion.controllers.attitude_map import (
    acceleration_bounds,
    usable_hover_thrust,
)
from companion.controllers.base import (
    ControlContext,
    ControllerBase,
    ControlOutput,
    acceleration_setpoint,
)
from companion.controllers.model import dlqr
from companion.controllers.mpc.mpc_qp import MpcPlan, MpcQp, PlannedFromResult
from companion.controllers.qp_solvers import QpResult, QpSolver, make_solver, reset_quietly
from companion.controllers.tube.invariant_sets import TranslationalTube, tighten, translational_tube
from companion.controllers.tube.tube_mpc_config import TubeConfig, TubeMpcConfig
from companion.references import PreviewGrid, PreviewPiece, evaluate_preview
from mavlink_bridge.types import Vec3

_LOG = logging.getLogger(__name__)
AXES = ("n", "e", "d")


class TubeMpcController(PlannedFromResult, ControllerBase[TubeMpcConfig]):
    """Tube MPC with attitude-setpoint output (see the module docstring).

    Args:
        config: Controller configuration.
        solver: Optional QP backend instance (tests inject failing ones).

    Raises:
        TubeSetError: The disturbance bound leaves no room inside a constraint (names axis, row).
    """

    NAME = "tube_mpc"
    CONFIG = TubeMpcConfig

    def __init__(self, config: TubeMpcConfig | None = None, *, solver: QpSolver | None = None) -> None:
        super().__init__(config)
        cfg = self.config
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
        lo, hi = acceleration_bounds(tc.design_hover_thrust, cfg.attitude, cfg.limits)
        for j, a in enumerate(AXES):  # the setup check; in flight the hover thrust may move them
            tighten(a, "acceleration", lo[j], hi[j], float(self.input_margin[j]), "m/s^2")
        self._u_lo, self._u_hi = np.zeros(3), np.zeros(3)  # full box (LQR fallback)
        self._ubar_lo, self._ubar_hi = np.zeros(3), np.zeros(3)  # tightened, shifted by ŵ
        self._bounds_key: tuple[float, ...] = ()
        self._box_hover = math.nan
        self._disturbance_box = cfg.attitude.horizontal_box == "disturbance"
        self._box: tuple[Vec3, Vec3] = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        self._margin: list[float] = self.input_margin.tolist()
        self._bounds_log: dict[str, float] = {}
        for j, axis in enumerate(AXES):  # X ⊖ S: fixed
            self._bounds_log[f"tube_v_lo_{axis}"] = float(self.velocity_bounds[0][j])
            self._bounds_log[f"tube_v_hi_{axis}"] = float(self.velocity_bounds[1][j])
        self._times = cfg.dt_s * np.arange(N + 1, dtype=float)
        self._grid = PreviewGrid(self._times, self.qp.coords_buffer)  # the pieces land in the QP's slots
        self._qp_vectors = (self.qp.f, self.qp.lower, self.qp.upper)  # live buffers
        self._slack_index = N * model.nu if self.qp.soft else -1
        self._use_estimate = tc.use_disturbance_estimate
        self._reference: object = None
        self._reference_pieces: Callable[[float, PreviewGrid], tuple[PreviewPiece, ...] | None] | None = None
        self._x = np.zeros(6)
        self._z = np.zeros(9)
        self._xbar, self._ubar = self._z[:6], self._z[6:]
        self._ab = np.hstack([model.A, model.B])
        self._axis_coefficients = _axis_coefficients(model.A, model.B)
        self._d: list[float] = model.d.tolist()
        self._x_next = np.zeros(6)
        self.tube_exits = 0
        self.reinit_counts: dict[str, int] = {}
        self._bounds(tc.design_hover_thrust, np.zeros(3))
        zeros = np.zeros(3)
        self.qp.update(np.zeros((N, 6)), np.zeros((N, 3)), zeros, x0=np.zeros(6), disturbance_ned_m_s2=zeros)
        self.reset()

    def reset(self) -> None:
        """Drop the plan and the nominal state (re-initialised at the next step); cold-start."""
        self._plan: MpcPlan | None = None
        self._result: QpResult | None = None
        self._plan_time_s = math.nan
        self._z[:] = 0.0  # [x̄ (6), ū (3)]
        self._xbar_valid = False
        self._xbar_time_s = math.nan
        self._pending_reinit = "start"
        self._w_hat = np.zeros(3)
        self._last_yaw = 0.0
        reset_quietly(self.qp.solver)


    @property
    def nominal_state(self) -> np.ndarray | None:
        """x̄ (6,) [p, v] NED, or None before the first step / after a reset."""
        return self._xbar.copy() if self._xbar_valid else None

    def in_tube(self, error: np.ndarray, scale: float = 1.0) -> bool:
        """Whether e = x − x̄ (6,) lies in scale · S (S = S_n × S_e × S_d)."""
        return self.tube.contains(error, scale)

    def _bounds(self, hover: float, w_hat: np.ndarray) -> None:
        """Ū = (U ⊖ K S) + ŵ per axis (ŵ moves every tick, so this is float arithmetic).

        U moves with the hover thrust, and with ``horizontal_box = "disturbance"`` with ŵ too (the
        rectangle in the tilt cone that leaves equal room beyond |ŵ| on both horizontal axes).
        """
        w = w_hat.tolist()
        key = (hover, w[0], w[1], w[2])
        if key == self._bounds_key:
            return
        if hover != self._box_hover or self._disturbance_box:
            lo, hi = acceleration_bounds(hover, self.config.attitude, self.config.limits, w)
            self._u_lo[:], self._u_hi[:] = lo, hi
            self._box, self._box_hover = (lo, hi), hover
            self._bounds_log["u_box_n"], self._bounds_log["u_box_e"] = hi[0], hi[1]
        (lo, hi), m = self._box, self._margin
        b_lo, b_hi, degraded = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 0
        for j in range(3):
            tl, th = lo[j] + m[j] + w[j], hi[j] - m[j] + w[j]
            # ŵ (or the hover thrust) beyond the design bound: the tightened box cannot hold the
            # vehicle; that axis runs on the MPC's full box (no guarantee there) instead of drifting
            if tl >= 0.0 or th <= 0.0:
                tl, th, degraded = lo[j] + w[j], hi[j] + w[j], degraded + 1
            b_lo[j], b_hi[j] = tl, th
        self._ubar_lo[:], self._ubar_hi[:] = b_lo, b_hi
        self.qp.set_input_bounds(self._ubar_lo, self._ubar_hi)
        self._bounds_key = key
        log = self._bounds_log  # logged every tick: rewritten only when the bounds move
        log["tube_degraded_axes"] = float(degraded)
        log["tube_u_lo_n"], log["tube_u_lo_e"], log["tube_u_lo_d"] = b_lo
        log["tube_u_hi_n"], log["tube_u_hi_e"], log["tube_u_hi_d"] = b_hi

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
        if k and self._axis_coefficients is not None:  # per axis in floats (a few numpy calls cost more)
            (app, apv, avp, avv, bp, bv), d = self._axis_coefficients, self._d
            x, (u0, u1, u2) = self._xbar.tolist(), self._ubar.tolist()
            for _ in range(k):
                x = [
                    app[0] * x[0] + apv[0] * x[3] + bp[0] * u0 + d[0],
                    app[1] * x[1] + apv[1] * x[4] + bp[1] * u1 + d[1],
                    app[2] * x[2] + apv[2] * x[5] + bp[2] * u2 + d[2],
                    avp[0] * x[0] + avv[0] * x[3] + bv[0] * u0 + d[3],
                    avp[1] * x[1] + avv[1] * x[4] + bv[1] * u1 + d[4],
                    avp[2] * x[2] + avv[2] * x[5] + bv[2] * u2 + d[5],
                ]
            self._xbar[:] = x
        else:
            for _ in range(k):  # [A B] @ [x̄; ū] in one product
                np.matmul(self._ab, self._z, out=self._x_next)
                np.add(self._x_next, self.model.d, out=self._xbar)
        self._xbar_time_s = t_s if k else self._xbar_time_s

    def step(self, ctx: ControlContext) -> ControlOutput:
        """One tube-MPC tick; never raises."""
        cfg = self.config
        hover = ctx.hover_thrust_normalized
        if not 0.05 < hover < 0.95:
            hover = usable_hover_thrust(hover)
        yaw, error, reason, preview_ok = self._last_yaw, None, "exception", False
        try:
            self._advance_nominal(ctx.time_s)
            p, v, wd = ctx.state.position_ned_m, ctx.state.velocity_ned_m_s, ctx.disturbance_accel_ned_m_s2
            if not math.isfinite(p[0] + p[1] + p[2] + v[0] + v[1] + v[2]):
                reason = "non_finite_state"
                raise FloatingPointError(reason)
            if self._use_estimate and math.isfinite(wd[0] + wd[1] + wd[2]):
                self._w_hat[:] = wd
            x = self._x
            x[:] = (*p, *v)
            if not self._xbar_valid:
                self._reinit(x, ctx.time_s, self._pending_reinit)
            xb = self._xbar.tolist()
            e = [p[0] - xb[0], p[1] - xb[1], p[2] - xb[2], v[0] - xb[3], v[1] - xb[4], v[2] - xb[5]]
            error_norm = math.sqrt(sum(c * c for c in e))
            inside = self.tube.contains(e)
            if not inside:
                self.tube_exits += 1
                if not self.tube.contains(e, cfg.tube.reinit_scale):
                    self._reinit(x, ctx.time_s, "left_tube")
                    xb = self._xbar.tolist()
                    e = [0.0] * 6
            error = e
            self._bounds(hover, self._w_hat)  # before the update: u_prev is clipped to the new box
            self._update_qp(ctx, xb)
            preview_ok = True
            yaw = self.qp.reference_yaw
            solver = self.qp.solver
            solver.update(*self._qp_vectors)
            if self._fail_next > 0:
                self._fail_next -= 1
                reason = "solver_failed"
                raise RuntimeError("forced solver failure")
            result = solver.solve()
            un_bar, ue_bar, ud_bar = result[0][:3].tolist()
            if not (result[1] and math.isfinite(un_bar + ue_bar + ud_bar)):
                reason = "solver_failed"
                raise RuntimeError(f"QP status {result[5]}")
            wh, kp, kv = self._w_hat.tolist(), self._kp, self._kv
            un = un_bar - wh[0] + kp[0] * e[0] + kv[0] * e[3]
            ue = ue_bar - wh[1] + kp[1] * e[1] + kv[1] * e[4]
            ud = ud_bar - wh[2] + kp[2] * e[2] + kv[2] * e[5]
            setpoint, achieved, tilt = acceleration_setpoint((un, ue, ud), yaw, hover, cfg.attitude, cfg.setpoint)
        except Exception as exc:
            if reason == "exception":
                _LOG.debug("tube MPC step raised", exc_info=exc)
            stack = self.qp.reference_stack() if preview_ok else None
            err = np.array(error) if error is not None else None
            return self._fallback(ctx, reason, stack, err, yaw, hover)
        self._result, self._plan = result, None
        self._plan_time_s = ctx.time_s
        self._ubar[:] = (un_bar, ue_bar, ud_bar)
        self._last_yaw = yaw
        log = {
            "solve_time_s": result[3],
            "iterations": float(result[2]),
            "qp_objective": result[4],
            "slack": result[0].item(self._slack_index) if self._slack_index >= 0 else 0.0,
            "u0_n": un,
            "u0_e": ue,
            "u0_d": ud,
            "ubar_n": un_bar,
            "ubar_e": ue_bar,
            "ubar_d": ud_bar,
            "xbar_n": xb[0],
            "xbar_e": xb[1],
            "xbar_d": xb[2],
            "xbar_vn": xb[3],
            "xbar_ve": xb[4],
            "xbar_vd": xb[5],
            "tilt_rad": tilt,
            "fallback": 0.0,
            "tube_error_norm": error_norm,
            "in_tube": 1.0 if inside else 0.0,
            "tube_exits": float(self.tube_exits),
        }
        log.update(self._bounds_log)
        return ControlOutput(setpoint, achieved, None, log)

    def _update_qp(self, ctx: ControlContext, xbar: list[float]) -> None:
        """The nominal QP from x̄ (disturbance-free) on the reference preview, previous input ū.

        The preview comes as linear pieces where the trajectory has them
        (:meth:`MpcQp.update_from_pieces`, one cached product), else as a stack sampled on the
        same grid (:meth:`MpcQp.update_from_preview`); both give the same QP to rounding.
        """
        qp, reference = self.qp, ctx.reference
        if reference is not self._reference:  # look the preview method up once per trajectory
            self._reference = reference
            self._reference_pieces = getattr(reference, "preview_pieces", None)
        pieces = None if self._reference_pieces is None else self._reference_pieces(ctx.time_s, self._grid)
        if pieces is not None:  # x̄ and w = 0 (the nominal system is disturbance-free) in one write
            qp.update_from_pieces(pieces, self._ubar.tolist(), push=False, x0_disturbance=(*xbar, 0.0, 0.0, 0.0))
        else:
            qp.x0_disturbance[:] = (*xbar, 0.0, 0.0, 0.0)
            evaluate_preview(reference, ctx.time_s, self._grid, qp.stack_buffer)
            qp.update_from_preview(self._ubar.tolist(), push=False)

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
        reset_quietly(self.qp.solver)
        try:
            u: np.ndarray | None = None
            code = 1.0
            ubar = self._shifted_plan_input(ctx.time_s, cfg.dt_s, cfg.horizon_steps, cfg.max_plan_shift_steps)
            if ubar is not None:
                feedback = self.tube_gain @ error if error is not None and np.isfinite(error).all() else 0.0
                u = ubar - self._w_hat + feedback
                self._ubar[:] = ubar  # the nominal follows its own plan
                kind = "shifted_plan"
            x = self._x
            fresh = error is not None and np.isfinite(x).all() and np.isfinite(self._w_hat).all()
            if u is None and stack is not None and fresh and np.isfinite(stack[:2]).all():
                x_ref, u_ff = self.model.reference_point(stack[:2], self._w_hat)
                self._bounds(hover, self._w_hat)
                u = np.clip(u_ff - self.lqr_gain @ (x - x_ref), self._u_lo, self._u_hi)
                kind, code = "lqr", 2.0
                self._invalidate("fallback")
                self._ubar[:] = u + self._w_hat
            if u is None or not np.isfinite(u).all():
                raise FloatingPointError("no finite fallback input")
            label = f"{reason}:{kind}"
            self._faults.record(label, ctx.time_s)
            return self._emit(u, yaw, hover, cfg.attitude, cfg.setpoint, self._u_hi, label=label, code=code)
        except Exception:
            self._invalidate("fallback")
            self._ubar[:] = 0.0
            return self._hover(f"{reason}:hover", ctx.time_s, yaw, hover, cfg.setpoint)


def _axis_coefficients(A: np.ndarray, B: np.ndarray) -> tuple[list[float], ...] | None:
    """(A_pp, A_pv, A_vp, A_vv, B_p, B_v) per axis of the decoupled [p (3), v (3)] model, else None."""
    idx = np.arange(3)
    blocks = [A[idx, idx], A[idx, idx + 3], A[idx + 3, idx], A[idx + 3, idx + 3], B[idx, idx], B[idx + 3, idx]]
    rebuilt_a, rebuilt_b = np.zeros_like(A), np.zeros_like(B)
    rebuilt_a[idx, idx], rebuilt_a[idx, idx + 3] = blocks[0], blocks[1]
    rebuilt_a[idx + 3, idx], rebuilt_a[idx + 3, idx + 3] = blocks[2], blocks[3]
    rebuilt_b[idx, idx], rebuilt_b[idx + 3, idx] = blocks[4], blocks[5]
    if not (np.array_equal(rebuilt_a, A) and np.array_equal(rebuilt_b, B)):
        return None
    return tuple(b.tolist() for b in blocks)


__all__ = ["AXES", "TubeConfig", "TubeMpcConfig", "TubeMpcController"]
