"""The "PX4" baseline: the reference streamed as position setpoints to the vehicle's own controller.

Seed 003's real-flight table compares the tube MPC with PX4 itself. Here the companion does no
control at all: each tick it samples the reference at ``t`` and streams a
:class:`~mavlink_bridge.types.PositionTarget` with the position, the velocity feed-forward and
(optionally) the acceleration feed-forward and yaw, i.e. SET_POSITION_TARGET_LOCAL_NED in
MAV_FRAME_LOCAL_NED (MAVSDK's ``set_position_velocity_acceleration_ned``). The vehicle's
multicopter position controller (PX4 ``mc_pos_control``: position P → velocity PID →
acceleration → attitude, with its ``MPC_*`` parameters and limits) flies it in OFFBOARD.

``ControlOutput.acceleration_ned_m_s2`` (what the estimator takes as the applied input) is the
acceleration feed-forward: the companion does not know what the vehicle's controller adds.
The ``limits`` / ``attitude`` tables do not act on the flight — the vehicle enforces its own
``MPC_TILTMAX_AIR``, ``MPC_XY_VEL_MAX``... — they state the box a bench counts violations
against, and should match those parameters.

Never raises: a non-finite reference sample holds the last valid target (or the measured
position before there is one), counted in :attr:`Px4PositionController.fallback_count`.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from companion.controllers.attitude_map import AttitudeLimits, MotionLimits
from companion.controllers.base import (
    ControlContext,
    ControllerBase,
    ControlOutput,
)
from companion.references import evaluate_stack
from mavlink_bridge.types import ZERO3, PositionTarget

_LOG = logging.getLogger(__name__)


@dataclass(frozen=True)
class Px4PositionConfig:
    """``configs/controllers/px4.toml``."""

    velocity_feed_forward: bool
    acceleration_feed_forward: bool
    yaw_from_reference: bool
    limits: MotionLimits
    attitude: AttitudeLimits


class Px4PositionController(ControllerBase[Px4PositionConfig]):
    """Reference → PositionTarget (position + velocity + acceleration feed-forward + yaw)."""

    NAME = "px4"
    CONFIG = Px4PositionConfig

    def __init__(self, config: Px4PositionConfig | None = None) -> None:
        super().__init__(config)
        self._times = np.zeros(1)
        self.reset()

    def reset(self) -> None:
        """Forget the last valid target."""
        self._last: PositionTarget | None = None

    def step(self, ctx: ControlContext) -> ControlOutput:
        """The position target of this tick; never raises."""
        cfg = self.config
        try:
            self._times[0] = ctx.time_s
            (p, v, a) = evaluate_stack(ctx.reference, self._times)[0].tolist()
            if not all(math.isfinite(c) for c in (*p, *v, *a)):
                raise FloatingPointError("non-finite reference")
            yaw = p[3] if cfg.yaw_from_reference else None
            accel = (a[0], a[1], a[2]) if cfg.acceleration_feed_forward else None
            target = PositionTarget(
                position_ned_m=(p[0], p[1], p[2]),
                velocity_ned_m_s=(v[0], v[1], v[2]) if cfg.velocity_feed_forward else None,
                acceleration_ned_m_s2=accel,
                yaw_rad=yaw,
            )
        except Exception:
            return self._hold(ctx)
        self._last = target
        return ControlOutput(target, accel if accel is not None else ZERO3, None, {"fallback": 0.0})

    def _hold(self, ctx: ControlContext) -> ControlOutput:
        """The last valid target, else the measured position (level, zero velocity)."""
        reason = "bad_reference:hold"
        self._faults.record(reason, ctx.time_s)
        target = self._last
        if target is None:
            p = ctx.state.position_ned_m
            if all(math.isfinite(c) for c in p):
                target = PositionTarget(position_ned_m=p, velocity_ned_m_s=ZERO3)
            else:  # nothing to hold on to: stop moving, the vehicle keeps its altitude controller
                target = PositionTarget(velocity_ned_m_s=ZERO3)
        return ControlOutput(target, ZERO3, reason, {"fallback": 3.0})


__all__ = ["Px4PositionConfig", "Px4PositionController"]
