"""Cascaded PID outer loop in PX4's structure: position P → velocity PID → acceleration.

As PX4's ``PositionControl`` (mc_pos_control): v_sp = K_p (p_ref − p) + v_ref, limited to the
velocity limits (horizontal by norm); a_sp = K_vp e_v + ∫K_vi e_v − K_vd v̇ + a_ref − w, the D
term on the (low-passed) measured velocity derivative; a_sp is limited to the realisable box
and the integrator stops in a saturated direction (anti-windup) and is clamped. Defaults are
PX4's MPC_XY_P 0.95, MPC_Z_P 1.0, MPC_XY_VEL_P/I/D_ACC 1.8/0.4/0.2, MPC_Z_VEL_P/I/D_ACC 4/2/0.

The input-rate limit is the linear MPC's Δu constraint (PX4 MPC_JERK_MAX-like): a_sp may change by at most
``limits.max_jerk_m_s3 * nominal_dt_s`` per axis per tick from the previous tick's applied acceleration, then the
box holds (companion/controllers/input_rate.py; ``inf`` = none, PX4's velocity PID has no such limit). The
anti-windup treats the rate window as a saturation. Issue 13 rule 1: every row of one table flies with the same
limits (tilt, thrust, input rate).
"""

from __future__ import annotations

import logging
import math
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
from companion.controllers.input_rate import InputRateLimit
from companion.references import evaluate_stack

_LOG = logging.getLogger(__name__)


@dataclass(frozen=True)
class PidConfig:
    """``configs/controllers/pid.toml`` (gains per NED axis)."""

    position_p: tuple[float, float, float]
    velocity_p: tuple[float, float, float]
    velocity_i: tuple[float, float, float]
    velocity_d: tuple[float, float, float]
    integral_limit_m_s2: tuple[float, float, float]
    derivative_cutoff_hz: float
    nominal_dt_s: float
    setpoint: str
    limits: MotionLimits
    attitude: AttitudeLimits

    def __post_init__(self) -> None:
        check_config("pid", step_s=("nominal_dt_s", self.nominal_dt_s), setpoint=self.setpoint)
        for name in ("position_p", "velocity_p", "velocity_i", "velocity_d", "integral_limit_m_s2"):
            if any(not (math.isfinite(g) and g >= 0.0) for g in getattr(self, name)):
                raise ControllerConfigError(f"pid.{name} must be finite and >= 0")


class PidController(ControllerBase[PidConfig]):
    """PX4-like cascaded position/velocity controller."""

    NAME = "pid"
    CONFIG = PidConfig

    def __init__(self, config: PidConfig | None = None) -> None:
        super().__init__(config)
        cfg = self.config
        self._kp = np.array(cfg.position_p)
        self._kvp = np.array(cfg.velocity_p)
        self._kvi = np.array(cfg.velocity_i)
        self._kvd = np.array(cfg.velocity_d)
        self._i_lim = np.array(cfg.integral_limit_m_s2)
        self._rate = InputRateLimit(cfg.limits.max_jerk_m_s3, cfg.nominal_dt_s)
        self.reset()

    def reset(self) -> None:
        """Zero the integrator, the derivative filter and the previous input (level hover)."""
        self._integral = np.zeros(3)
        self._v_prev: np.ndarray | None = None
        self._v_dot = np.zeros(3)
        self._t_prev = math.nan
        self._last_yaw = 0.0
        self._rate.reset()

    @property
    def integral_m_s2(self) -> np.ndarray:
        """The velocity integrator state (acceleration units)."""
        return self._integral.copy()

    def _limit_velocity(self, v_sp: np.ndarray) -> np.ndarray:
        lim = self.config.limits
        h = math.hypot(v_sp[0], v_sp[1])
        if h > lim.max_velocity_horizontal_m_s:
            v_sp[:2] *= lim.max_velocity_horizontal_m_s / h
        v_sp[2] = min(max(v_sp[2], -lim.max_velocity_up_m_s), lim.max_velocity_down_m_s)
        return v_sp

    def step(self, ctx: ControlContext) -> ControlOutput:
        """One PID tick; never raises."""
        cfg = self.config
        hover = usable_hover_thrust(ctx.hover_thrust_normalized)
        yaw = self._last_yaw
        try:
            p = np.array(ctx.state.position_ned_m)
            v = np.array(ctx.state.velocity_ned_m_s)
            w = np.array(ctx.disturbance_accel_ned_m_s2)
            ref = evaluate_stack(ctx.reference, np.array([ctx.time_s]))[0]
            yaw = float(ref[0, 3])
            if not (np.isfinite(p).all() and np.isfinite(v).all() and np.isfinite(w).all()):
                raise FloatingPointError("non-finite state")
            dt = ctx.time_s - self._t_prev
            dt = cfg.nominal_dt_s if not math.isfinite(dt) else min(max(dt, 1e-3), 0.1)
            if self._v_prev is not None:
                alpha = dt / (dt + 1.0 / (2.0 * math.pi * cfg.derivative_cutoff_hz))
                self._v_dot += alpha * ((v - self._v_prev) / dt - self._v_dot)
            v_sp = self._limit_velocity(self._kp * (ref[0, :3] - p) + ref[1, :3])
            e_v = v_sp - v
            a_unsat = self._kvp * e_v + self._integral - self._kvd * self._v_dot + ref[2, :3] - w
            box_lo, box_hi = acceleration_bounds(hover, cfg.attitude, cfg.limits, w.tolist())
            lo, hi = self._rate.bounds(box_lo, box_hi)
            a_sp = np.clip(a_unsat, lo, hi)
            # anti-windup: no integration further into a saturated direction
            pushing = ((a_unsat > hi) & (e_v > 0.0)) | ((a_unsat < lo) & (e_v < 0.0))
            self._integral = np.clip(
                self._integral + np.where(pushing, 0.0, self._kvi * e_v * dt), -self._i_lim, self._i_lim
            )
            out = self._emit(a_sp.tolist(), yaw, hover, cfg.attitude, cfg.setpoint, box_hi)
        except Exception:
            self._rate.reset()  # level hover is this tick's applied input, as the MPC's hover fallback
            return self._hover("non_finite:hover", ctx.time_s, yaw, hover, cfg.setpoint)
        self._rate.record(out.acceleration_ned_m_s2)
        self._v_prev = v
        self._t_prev = ctx.time_s
        self._last_yaw = yaw
        return out


__all__ = ["PidConfig", "PidController"]
