"""Infinite-horizon discrete LQR on the MPC's prediction model, with input saturation.

u = clip(u_ff − K (x − x_ref), u_min, u_max), K from the discrete algebraic Riccati equation
for the same (A, B, Q, R) as the MPC. Two feed-forward forms (config ``feedforward``):

* ``"full"`` (default): u_ff = a_ref + k v_ref − w, the input that makes the reference a model
  trajectory. The LQR and the MPC then differ only by the horizon and the constraints (the
  unconstrained MPC with the Riccati terminal weight *is* this law). It is also the MPC's second
  fallback.
* ``"none"``: u_ff = −w, the textbook LQR regulator on the error to the moving reference point
  (offset-free through the disturbance estimate w, but no knowledge of where the reference is
  going). Our reading of the tube-MPC paper's "LQR" baseline (seed 003, §4.2: RMSE 0.410 m
  against MPC 0.141 m, settling 9.57 s): with full feed-forward it would equal its MPC.

The input-rate limit is the MPC's Δu constraint (PX4 MPC_JERK_MAX-like): u may change by at most
``limits.max_jerk_m_s3 * dt_s`` per axis per tick from the previous tick's applied input, then the box holds
(companion/controllers/input_rate.py; ``inf`` = none). Issue 13 rule 1: every row of one table flies with the
same limits (tilt, thrust, input rate).
"""

from __future__ import annotations

import logging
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
from companion.controllers.model import ModelConfig, TrackingWeights, dlqr
from companion.references import evaluate_stack

_LOG = logging.getLogger(__name__)

FEEDFORWARD_KINDS = ("full", "none")


@dataclass(frozen=True)
class LqrConfig:
    """``configs/controllers/lqr.toml``."""

    dt_s: float
    setpoint: str
    model: ModelConfig
    weights: TrackingWeights
    limits: MotionLimits
    attitude: AttitudeLimits
    feedforward: str

    def __post_init__(self) -> None:
        check_config("lqr", step_s=("dt_s", self.dt_s), setpoint=self.setpoint)
        if self.feedforward not in FEEDFORWARD_KINDS:
            raise ControllerConfigError(f"lqr.feedforward must be one of {FEEDFORWARD_KINDS}, got {self.feedforward!r}")


class LqrController(ControllerBase[LqrConfig]):
    """Saturated LQR tracking controller."""

    NAME = "lqr"
    CONFIG = LqrConfig

    def __init__(self, config: LqrConfig | None = None) -> None:
        super().__init__(config)
        cfg = self.config
        self.model = cfg.model.build(cfg.dt_s)
        w = cfg.weights
        self.gain, _ = dlqr(self.model.A, self.model.B, w.state_weight(self.model), w.input_weight())
        self._x0 = np.zeros(self.model.nx)
        self._last_yaw = 0.0
        self._rate = InputRateLimit(cfg.limits.max_jerk_m_s3, cfg.dt_s)

    def reset(self) -> None:
        """Forget the last yaw and the previous input (the next tick starts from level hover)."""
        self._last_yaw = 0.0
        self._rate.reset()

    def step(self, ctx: ControlContext) -> ControlOutput:
        """One LQR tick; never raises."""
        cfg = self.config
        hover = usable_hover_thrust(ctx.hover_thrust_normalized)
        yaw = self._last_yaw
        try:
            x = self.model.state_vector(ctx.state, out=self._x0)
            ref = evaluate_stack(ctx.reference, np.array([ctx.time_s, ctx.time_s + self.model.dt_s]))
            yaw = float(ref[0, 0, 3])
            w = np.asarray(ctx.disturbance_accel_ned_m_s2, dtype=float)
            x_ref, u_ff = self.model.reference_point(ref, w)
            if cfg.feedforward == "none":
                u_ff = -w
            lo, hi = acceleration_bounds(hover, cfg.attitude, cfg.limits, w.tolist())
            u_lo, u_hi = self._rate.bounds(lo, hi)
            u = np.clip(u_ff - self.gain @ (x - x_ref), u_lo, u_hi)
            if not np.isfinite(u).all():
                raise FloatingPointError("non-finite LQR input")
            out = self._emit(u.tolist(), yaw, hover, cfg.attitude, cfg.setpoint, hi)
        except Exception:
            self._rate.reset()  # level hover is this tick's applied input, as the MPC's hover fallback
            return self._hover("non_finite:hover", ctx.time_s, yaw, hover, cfg.setpoint)
        self._rate.record(out.acceleration_ned_m_s2)
        self._last_yaw = yaw
        return out


__all__ = ["FEEDFORWARD_KINDS", "LqrConfig", "LqrController"]
