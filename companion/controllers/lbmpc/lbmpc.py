"""Learning-based MPC (seed 002, Bouffard, Aswani & Tomlin, ICRA 2012): dual EKF + LBMPC QP each tick.

Each tick (40 Hz, N = 15 by default):

1. The measurement y = [x_N, θ, x_E, φ, x_D] (seed 002 eq. 2) from the vehicle state, in the model's
   heading frame (:mod:`lbmpc_frames`). The dual EKF's x̂ — predicted at the previous tick, seed 002's
   predictor form — is the QP's x̂_m (eq. 6); when ticks were missed it is propagated open-loop first.
2. The target x_s: the reference position at the tick, and the learned steady state there —
   u_s solves x_s = F_O(x_s, u_s) (trim angles and thrust of the learned model).
3. The QP (eqs. 5–8, :mod:`lbmpc_qp`, one per axis): cost on the learned model, constraints on the
   nominal one, ω with θ. Its first input ũ_m = K x̂_m + c_m is sent as SET_ATTITUDE_TARGET (commanded
   pitch and roll at the reference yaw, normalized thrust).
4. The EKF update (P₂, P₃, β̂ with bound()) with (y_m, ũ_m) gives x̂_{m+1} and the learned model
   (A + F, B + H, k + z) the next QP uses — only when the vehicle flies ũ_m
   (``ControlContext.setpoint_applied``); while the stream is primed in another mode x̂ restarts
   from the measurement each tick and β̂ is kept.

Called faster than 1/dt_s, the controller holds its last output on ticks that fall before the next
model step (a 50 Hz loop runs it at 40 Hz); after a gap longer than ``max_time_gap_s`` the estimator
restarts from the measurement. The flight's disturbance estimate and hover thrust are not used: the
oracle learns what the nominal model misses (its K_T ratio is ``log["thrust_gain_ratio"]``).

Fallbacks as the linear MPC (:mod:`companion.controllers.mpc.mpc`): on a failed solve, NaN or any exception
the previous plan shifted by the elapsed steps, then the per-axis LQR, then a level hover; counted,
logged, never raised. ``fail_next_solve(n)`` forces the next n solves to fail (tests).
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np

from companion.controllers.base import (
    ControlContext,
    ControllerBase,
    ControllerConfigError,
    ControlOutput,
    hover_output,
)
from companion.controllers.lbmpc.lbmpc_config import LbmpcConfig, LbmpcSetup, build_axis_problems
from companion.controllers.lbmpc.lbmpc_frames import HeadingFrame, command_setpoint, measure
from companion.controllers.lbmpc.lbmpc_model import LbmpcModel, build_model, load_model_params
from companion.controllers.lbmpc.lbmpc_qp import AxisQp, LearnedPrediction, learned_target
from companion.controllers.qp_solvers import QpSolver, make_solver, reset_quietly
from companion.estimators.dual_ekf import DualEkf
from companion.estimators.dual_ekf_math import PARAMETER_NAMES, seed_parametrization

_LOG = logging.getLogger(__name__)
_BETA_KEYS = tuple(f"beta_{i + 1}" for i in range(len(PARAMETER_NAMES)))


class LbmpcController(ControllerBase[LbmpcConfig]):
    """LBMPC with a dual-EKF oracle (see the module docstring).

    Args:
        config: Controller configuration.
        solvers: Optional QP backends, one per axis (N, E, D) (tests inject failing ones).
        model: Optional nominal model (default: ``config.model`` loaded and discretised at ``dt_s``).

    Raises:
        LbmpcModelError: The model file is missing or invalid.
        ObserverDesignError: K̂ is not shown to stabilise the observer over the β box.
        TerminalSetError: ω cannot be built.
    """

    NAME = "lbmpc"
    CONFIG = LbmpcConfig

    def __init__(
        self,
        config: LbmpcConfig | None = None,
        *,
        solvers: tuple[QpSolver, QpSolver, QpSolver] | None = None,
        model: LbmpcModel | None = None,
    ) -> None:
        super().__init__(config)
        cfg = self.config
        self.model = model if model is not None else build_model(load_model_params(cfg.model), cfg.dt_s)
        m = self.model
        self.oracle = seed_parametrization(m.A, m.B, m.dt_s)
        self.ekf = DualEkf(m.A, m.B, m.k, m.C, self.oracle, cfg.ekf)
        self.setup: LbmpcSetup = build_axis_problems(m, self.oracle, self.ekf.beta_min, self.ekf.beta_max, cfg)
        backends = (
            solvers if solvers is not None else tuple(make_solver(cfg.solver, cfg.solver_settings) for _ in range(3))
        )
        weights = (cfg.slack_linear_weight, cfg.slack_quadratic_weight)
        self.qps = tuple(
            AxisQp(p, cfg.horizon_steps, s, weights) for p, s in zip(self.setup.axes, backends, strict=True)
        )
        self._slices = [slice(p.states[0], p.states[-1] + 1) for p in self.setup.axes]
        if [list(range(sl.start, sl.stop)) for sl in self._slices] != [list(p.states) for p in self.setup.axes]:
            raise ControllerConfigError("lbmpc: the axis states must be contiguous blocks")
        self._prediction = LearnedPrediction(m.nx, m.nu, cfg.horizon_steps)
        self._u_lo = np.array([p.u_lo for p in self.setup.axes])
        self._u_hi = np.array([p.u_hi for p in self.setup.axes])
        self.ekf_restarts = 0
        self._frame = HeadingFrame()
        self._x_s = np.zeros(m.nx)
        self._u_s = m.hover_input.copy()
        self._u = m.hover_input.copy()
        self.reset()
        self._prediction.compute(m.A, m.B, m.k, m.equilibrium((0.0, 0.0, -1.0)))
        for qp, sl in zip(self.qps, self._slices, strict=True):  # set the solvers up now, not on the first tick
            pb = qp.problem
            x_s = np.zeros(qp.n)
            x_s[0] = -1.0 if pb.input_index == 2 else 0.0
            qp.update(
                x_s,
                self._prediction.markov[:, sl, pb.input_index],
                self._prediction.free[:, sl],
                x_s,
                self._u[pb.input_index],
            )
            qp.solve()
            qp.reset()

    def reset(self) -> None:
        """Drop plans and the estimate (the next step restarts the EKF from the measurement)."""
        self.ekf.initialized = False
        self._keep_beta = False
        self._t_model = math.nan
        self._plans: list[np.ndarray] | None = None
        self._plan_time_s = math.nan
        self._last: ControlOutput | None = None
        self._last_beta = np.full(self.ekf.p, np.nan)
        self._u[:] = self.model.hover_input
        for qp in self.qps:
            qp.reset()
            reset_quietly(qp.solver)

    # Introspection ------------------------------------------------------------------------------
    @property
    def beta(self) -> np.ndarray:
        """β̂ (copy)."""
        return self.ekf.beta.copy()

    @property
    def thrust_gain_ratio(self) -> float:
        """(B + H)₁₀,₃ / B₁₀,₃ (seed 002 Fig. 2)."""
        return self.ekf.thrust_gain_ratio

    @property
    def last_plan(self) -> np.ndarray | None:
        """ũ plan (N, 3) of the last successful solve."""
        return None if self._plans is None else np.column_stack(self._plans)

    @property
    def target_state(self) -> np.ndarray:
        """x_s of the last solve (heading frame, copy)."""
        return self._x_s.copy()

    @property
    def target_input(self) -> np.ndarray:
        """u_s of the last solve (copy)."""
        return self._u_s.copy()

    def solve_for(
        self, x_hat: np.ndarray, beta: np.ndarray, target_position: np.ndarray
    ) -> tuple[np.ndarray, dict[str, float]]:
        """Solve the QP for a given estimate and target (heading frame): first input and solve info.

        For tests and replays: it restarts the EKF at (x̂, β̂) (initial covariances). Raises on a failed
        solve, unlike :meth:`step`.
        """
        self.ekf.reset(np.asarray(x_hat, dtype=float), np.asarray(beta, dtype=float))
        self._targets(np.asarray(target_position, dtype=float))
        self._last_beta[:] = np.nan
        return self._solve()

    # Tick ---------------------------------------------------------------------------------------
    def step(self, ctx: ControlContext) -> ControlOutput:
        """One LBMPC tick; never raises."""
        t_start = time.perf_counter()
        yaw = self._frame.command_yaw_rad
        try:
            state = ctx.state
            t = state.time_s if math.isfinite(state.time_s) else ctx.time_s  # the measurement's time
            ref = ctx.reference.sample(ctx.time_s)
            yaw = ref.yaw_rad if math.isfinite(ref.yaw_rad) else yaw
        except Exception:
            _LOG.debug("LBMPC reference/state unusable", exc_info=True)
            return self._fallback(ctx, "exception", None, yaw)
        try:
            held = self._advance_estimate(t, ref.yaw_rad if math.isfinite(ref.yaw_rad) else 0.0)
            y, x_meas = measure(state, self._frame)
        except Exception:
            return self._fallback(ctx, "non_finite_state", None, yaw)
        if held and self._last is not None:
            out = self._last
            return ControlOutput(out.setpoint, out.acceleration_ned_m_s2, out.fallback, {**out.log, "held": 1.0})
        if not self.ekf.initialized:
            self.ekf.reset(x_meas, self.ekf.beta if self._keep_beta else None)
            self._keep_beta = True
        self._frame.command_yaw_rad = yaw
        reason = "exception"
        t_qp = time.perf_counter()
        try:
            target = self._frame.to_frame_position(ref.position_ned_m)
            self._targets(target)
            if self._fail_next > 0:
                self._fail_next -= 1
                reason = "solver_failed"
                raise RuntimeError("forced solver failure")
            u, info = self._solve()
        except Exception as exc:
            if reason == "exception":
                _LOG.debug("LBMPC step raised", exc_info=exc)
            if str(exc).startswith("QP status"):
                reason = "solver_failed"
            out = self._fallback(ctx, reason, y, yaw)
            self._last = out
            return out
        qp_time = time.perf_counter() - t_qp
        self._u[:] = u
        t_ekf = time.perf_counter()
        self._learn(y, ctx.setpoint_applied)
        ekf_time = time.perf_counter() - t_ekf
        setpoint, accel = command_setpoint(u, self._frame, self.model.params.k_t_m_s2)
        log = self._log(info, u)
        log.update(qp_time_s=qp_time, ekf_time_s=ekf_time, lbmpc_time_s=time.perf_counter() - t_start)
        out = ControlOutput(setpoint, accel, None, log)
        self._last = out
        return out

    def _advance_estimate(self, t: float, yaw: float) -> bool:
        """Bring x̂ to time t (True: t is before the next model step, hold the output).

        On the first tick, after a gap longer than ``max_time_gap_s``, when time runs backwards or a
        prediction fails, the EKF is marked for a restart from the measurement (β̂ kept after the
        first start) and the heading frame moves to the reference yaw.
        """
        dt = self.config.dt_s
        ekf = self.ekf
        if ekf.initialized and math.isfinite(self._t_model):
            k = round((t - self._t_model) / dt)
            if k < 0 and t - self._t_model > -1.5 * dt:
                return self._last is not None
            if 0 <= k <= round(self.config.max_time_gap_s / dt):
                for _ in range(k):
                    if not ekf.predict(self._u):
                        break
                    self._t_model += dt
                else:
                    return False
            self.ekf_restarts += 1
        ekf.initialized = False
        self._frame.reset(yaw)
        self._t_model = t
        self._plans = None
        return False

    def _learn(self, y: np.ndarray, applied: bool) -> None:
        """The EKF update with (y_m, ũ_m) — only if ũ_m is what the vehicle flies.

        While the stream is primed in another mode (``setpoint_applied`` False) ũ_m did not move the
        vehicle: no update (it would learn the other mode's control as model error); the next tick
        restarts x̂ from its measurement, β̂ kept.
        """
        if applied:
            self._update_estimate(y)
        else:
            self.ekf.initialized = False

    def _update_estimate(self, y: np.ndarray) -> None:
        if self.ekf.update(y, self._u):
            self._t_model += self.config.dt_s
            return
        self.ekf.restart_covariance()
        self.ekf.initialized = False  # the next tick restarts x̂ from its measurement
        self.ekf_restarts += 1

    def _targets(self, position: np.ndarray) -> None:
        """x_s, u_s: the learned model's steady state at the target position (seed 002: x_s = F_O(x_s, u_s))."""
        ekf = self.ekf
        learned_target(
            self.setup.axes, ekf.A_learned, ekf.B_learned, ekf.k_learned, position, self.model.hover_input,
            self._x_s, self._u_s,
        )  # fmt: skip

    def _solve(self) -> tuple[np.ndarray, dict[str, float]]:
        ekf = self.ekf
        new_hessian = not np.array_equal(ekf.beta, self._last_beta)
        u = np.zeros(3)
        plans = []
        solve_time = iterations = 0.0
        slack = 0.0
        thetas = []
        x_hat = ekf.x_hat
        pred = self._prediction
        pred.compute(ekf.A_learned, ekf.B_learned, ekf.k_learned, x_hat)
        for p, qp, sl in zip(self.setup.axes, self.qps, self._slices, strict=True):
            i = p.input_index
            qp.update(x_hat[sl], pred.markov[:, sl, i], pred.free[:, sl], self._x_s[sl], self._u_s[i])
            result = qp.solve(new_hessian)
            z = result.x
            if not (result.status_ok and math.isfinite(float(z.sum()))):
                raise RuntimeError(f"QP status {result.status} (axis {p.name})")
            plans.append(z[: qp.N].copy())
            u[i] = min(max(z[0], p.u_lo), p.u_hi)
            thetas.append(float(z[qp.N]))
            slack = max(slack, float(z[qp.N + 1]))
            solve_time += result.solve_time_s
            iterations += result.iterations
        self._last_beta[:] = ekf.beta
        self._plans = plans
        self._plan_time_s = self._t_model
        c0 = [float(u[p.input_index] - p.K @ x_hat[sl]) for p, sl in zip(self.setup.axes, self._slices, strict=True)]
        info = {
            "solve_time_s": solve_time,
            "iterations": iterations,
            "slack": slack,
            "theta_n": thetas[0],
            "theta_e": thetas[1],
            "theta_d": thetas[2],
            "c0_n": c0[0],
            "c0_e": c0[1],
            "c0_d": c0[2],
            "new_hessian": 1.0 if new_hessian else 0.0,
        }
        return u, info

    def _log(self, info: dict[str, float], u: np.ndarray) -> dict[str, float]:
        beta = self.ekf.beta.tolist()
        log = dict(zip(_BETA_KEYS, beta, strict=True))
        log.update(info)
        log.update(
            thrust_gain_ratio=1.0 + beta[6],
            u_pitch_rad=float(u[0]),
            u_roll_rad=float(u[1]),
            u_thrust=float(u[2]),
            x_hat_down_m=float(self.ekf.x_hat[8]),  # the x_D the QP starts from (eq. 6): the floor acts on it
            ekf_restarts=float(self.ekf_restarts),
            covariance_restarts=float(self.ekf.covariance_restarts),
            fallback=0.0,
            held=0.0,
        )
        return log

    def _fallback(self, ctx: ControlContext, reason: str, y: np.ndarray | None, yaw: float) -> ControlOutput:
        """Shifted previous plan, else the per-axis LQR, else level hover; the EKF keeps learning."""
        cfg = self.config
        for qp in self.qps:
            qp.reset()
        try:
            u: np.ndarray | None = None
            code, kind = 1.0, "shifted_plan"
            if self._plans is not None and y is not None:
                k = round((self._t_model - self._plan_time_s) / cfg.dt_s)
                if 1 <= k <= min(cfg.horizon_steps - 1, cfg.max_plan_shift_steps):
                    u = np.array([plan[k] for plan in self._plans])
            x_hat = self.ekf.x_hat
            if u is None and y is not None and self.ekf.initialized and np.all(np.isfinite(x_hat)):
                u = np.zeros(3)
                for p in self.setup.axes:
                    s, i = list(p.states), p.input_index
                    u[i] = self._u_s[i] + p.K @ (x_hat[s] - self._x_s[s])
                code, kind = 2.0, "lqr"
            if u is None or not np.all(np.isfinite(u)):
                raise FloatingPointError("no finite fallback input")
            u = np.clip(u, self._u_lo, self._u_hi)
            label = f"{reason}:{kind}"
            self._faults.record(label, ctx.time_s)
            self._u[:] = u
            assert y is not None
            self._learn(y, ctx.setpoint_applied)
            setpoint, accel = command_setpoint(u, self._frame, self.model.params.k_t_m_s2)
            log = self._log({}, u)
            log["fallback"] = code
            return ControlOutput(setpoint, accel, label, log)
        except Exception:
            label = f"{reason}:hover"
            self._faults.record(label, ctx.time_s)
            self._u[:] = self.model.hover_input
            self._plans = None
            if y is not None and self.ekf.initialized:
                try:
                    self._learn(y, ctx.setpoint_applied)
                except Exception:
                    self.ekf.initialized = False
            return hover_output(yaw, self.model.params.hover_thrust_normalized, "attitude", label)


__all__ = ["LbmpcController"]
