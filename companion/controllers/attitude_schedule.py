"""Attitude setpoints from a time schedule, the companion side of seed 000's attitude-rig experiments.

On the TCMPC paper's rig (Fig 14, ``SIM_ATT_RIG = 1``) nothing moves but the attitude, so the companion's job is
the paper's: send the attitude commands of the experiment (section IV.B: a 15 deg yaw pulse with roll and pitch
at zero, or sinusoidal attitude tracking) to the onboard attitude loop at the stream rate, over
SET_ATTITUDE_TARGET, with a constant collective. Each channel (roll, pitch, yaw) is one of:

* ``zero``;
* ``pulse``: ``amplitude_deg`` from ``start_s`` for ``duration_s`` (then back to 0);
* ``sine``: ``amplitude_deg sin(2 pi (t - start_s) / period_s + phase_deg)`` from ``start_s`` on (0 before).

``t`` is the segment time (``ControlContext.time_s``); while the stream is primed (``setpoint_applied`` False) the
setpoint is level. The collective is ``thrust`` or, when it is ``-1``, MPC_THR_HOVER [chosen: the rotors turn at
their hover speed, so the rig's efforts and Omega_r are the hovering vehicle's]. The position and its reference
are ignored (the rig pins the vehicle). Never raises.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.controllers.base import ControlContext, ControllerBase, ControllerConfigError, ControlOutput
from mavlink_bridge.frames import euler_to_quat
from mavlink_bridge.types import ZERO3, AttitudeSetpoint

KINDS = ("zero", "pulse", "sine")


@dataclass(frozen=True)
class ChannelSchedule:
    """One Euler channel's command."""

    kind: str
    amplitude_deg: float
    start_s: float
    duration_s: float
    period_s: float
    phase_deg: float

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ControllerConfigError(f"attitude_schedule: kind must be one of {KINDS}, got {self.kind!r}")
        numbers = (self.amplitude_deg, self.start_s, self.duration_s, self.period_s, self.phase_deg)
        if not all(math.isfinite(v) for v in numbers) or self.period_s <= 0.0 or self.duration_s < 0.0:
            raise ControllerConfigError("attitude_schedule: finite numbers, period_s > 0 and duration_s >= 0 needed")

    def angle_rad(self, t_s: float) -> float:
        """The commanded angle at segment time ``t_s``."""
        if self.kind == "zero" or t_s < self.start_s:
            return 0.0
        if self.kind == "pulse":
            return math.radians(self.amplitude_deg) if t_s < self.start_s + self.duration_s else 0.0
        arg = 2.0 * math.pi * (t_s - self.start_s) / self.period_s + math.radians(self.phase_deg)
        return math.radians(self.amplitude_deg) * math.sin(arg)


@dataclass(frozen=True)
class AttitudeScheduleConfig:
    """``configs/controllers/attitude_schedule.toml``."""

    thrust: float
    roll: ChannelSchedule
    pitch: ChannelSchedule
    yaw: ChannelSchedule

    def __post_init__(self) -> None:
        if not (self.thrust == -1.0 or 0.0 <= self.thrust <= 1.0):
            raise ControllerConfigError("attitude_schedule.thrust must be in [0, 1] or -1 (MPC_THR_HOVER)")


class AttitudeScheduleController(ControllerBase[AttitudeScheduleConfig]):
    """The schedule as SET_ATTITUDE_TARGET setpoints."""

    NAME = "attitude_schedule"
    CONFIG = AttitudeScheduleConfig

    def reset(self) -> None:
        """Nothing to forget (the schedule is a function of time)."""

    def angles_rad(self, t_s: float) -> tuple[float, float, float]:
        """(roll, pitch, yaw) commanded at segment time ``t_s``."""
        c = self.config
        return (c.roll.angle_rad(t_s), c.pitch.angle_rad(t_s), c.yaw.angle_rad(t_s))

    def step(self, ctx: ControlContext) -> ControlOutput:
        """The setpoint of this tick."""
        c = self.config
        thrust = ctx.hover_thrust_normalized if c.thrust < 0.0 else c.thrust
        if not (math.isfinite(thrust) and 0.0 <= thrust <= 1.0):
            thrust = 0.5
        t = ctx.time_s if math.isfinite(ctx.time_s) else 0.0
        roll, pitch, yaw = self.angles_rad(t) if ctx.setpoint_applied else (0.0, 0.0, 0.0)
        setpoint = AttitudeSetpoint(euler_to_quat(roll, pitch, yaw), thrust)
        log = {"roll_sp_rad": roll, "pitch_sp_rad": pitch, "yaw_sp_rad": yaw, "fallback": 0.0}
        return ControlOutput(setpoint, ZERO3, None, log)


__all__ = ["AttitudeScheduleConfig", "AttitudeScheduleController", "ChannelSchedule"]
