"""SET_ACTUATOR_CONTROL_TARGET (139) <-> :class:`ActuatorTarget`, as PX4 up to v1.13 read it in OFFBOARD.

MAVLink common.xml: ``controls[8]`` normed to -1..+1 (0 neutral; a single-direction motor's throttle 0..1), and
``group_mlx`` the actuator control group; "standard mapping for attitude controls (group 0): roll, pitch, yaw,
throttle, flaps, spoilers, airbrakes, landing gear. Load a pass-through mixer to repurpose them as generic
outputs." PX4 v1.13 ``MavlinkReceiver::handle_message_set_actuator_control_target`` takes the message when its
target is the vehicle or 0, publishes groups 0-3 as ``actuator_controls_0..3`` only while offboard control is
enabled, and counts every such message as offboard proof of life; v1.14 removed it (direct actuator control moved
to ROS 2 ``ActuatorMotors``). PX4 does not check the values; this codec refuses non-finite ones and values outside
the message's -1..+1 (counted and announced by the vehicle, never flown), as the other setpoint codecs do.

Used by both sides: the companion encodes (``encode_actuator_target``), plant-sitl decodes
(``decode_actuator_target``), so only this package imports the dialect.

SERVO_OUTPUT_RAW (36), what the motors were given: PX4 streams ``actuator_outputs`` as PWM microseconds
(``servoN_raw``), a motor's normalised command u in [0, 1] as PWM_MAIN_MIN + u (PWM_MAIN_MAX - PWM_MAIN_MIN), PX4's
defaults 1000 / 2000 us, and PWM_MAIN_DISn (900 us) while disarmed. :func:`servo_raw_us` is the vehicle's side,
:func:`motor_commands_of_servo_raw` the companion's (an MHE needs the outputs the vehicle applied).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

from mavlink_bridge.mavlink import MAVLinkMessage, mavlink2

N_CONTROLS = 8
FLIGHT_CONTROL_GROUP = 0
"""PX4 group 0 (flight control): roll, pitch, yaw, throttle, ... (or the motors, behind a pass-through mixer)."""
PX4_GROUPS = range(4)
"""The groups PX4 v1.13 published from this message (0 flight control, 1 alternate, 2 gimbal, 3 manual)."""


PWM_MIN_US, PWM_MAX_US, PWM_DISARMED_US = 1000, 2000, 900
"""PX4 PWM_MAIN_MIN / PWM_MAIN_MAX / PWM_MAIN_DISn defaults."""


def servo_raw_us(motor_commands: tuple[float, ...], armed: bool) -> list[int]:
    """servo1..16_raw for motor commands in [0, 1] (PX4 order); the unused outputs are 0."""
    span = PWM_MAX_US - PWM_MIN_US
    values = [round(PWM_MIN_US + span * min(1.0, max(0.0, u))) if armed else PWM_DISARMED_US for u in motor_commands]
    return values + [0] * (16 - len(values))


def motor_commands_of_servo_raw(msg: Any, motors: int = 4) -> tuple[float, ...] | None:
    """The normalised commands of a SERVO_OUTPUT_RAW's first ``motors`` outputs; None while disarmed or unset."""
    raw = [int(getattr(msg, f"servo{i + 1}_raw")) for i in range(motors)]
    if any(r < PWM_MIN_US or r > PWM_MAX_US for r in raw):
        return None
    return tuple((r - PWM_MIN_US) / (PWM_MAX_US - PWM_MIN_US) for r in raw)


class ActuatorFault(StrEnum):
    """Why an actuator target is refused (a closed set: bounded counters and STATUSTEXT keys)."""

    GROUP = "unsupported actuator group"
    VALUE = "actuator control not finite or outside [-1, 1]"


@dataclass(frozen=True, slots=True)
class ActuatorTarget:
    """One SET_ACTUATOR_CONTROL_TARGET: the group and its 8 controls."""

    group: int
    controls: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.controls) != N_CONTROLS:
            raise ValueError(f"an actuator target has {N_CONTROLS} controls, got {len(self.controls)}")


@dataclass(frozen=True, slots=True)
class ActuatorRejected:
    """A refused actuator target and why (text with the first offending value)."""

    reason: str
    fault: ActuatorFault


def encode_actuator_target(
    controls: tuple[float, ...] | list[float], time_usec: int, target_system: int, target_component: int, group: int = 0
) -> MAVLinkMessage:
    """The message for ``controls`` (up to 8; the rest are 0). Raises ValueError on a bad value or group."""
    values = [float(v) for v in controls]
    if len(values) > N_CONTROLS:
        raise ValueError(f"at most {N_CONTROLS} actuator controls, got {len(values)}")
    bad = next((v for v in values if not (math.isfinite(v) and -1.0 <= v <= 1.0)), None)
    if bad is not None:
        raise ValueError(f"actuator control {bad!r} is not a finite value in [-1, 1]")
    if group not in PX4_GROUPS:
        raise ValueError(f"actuator group {group!r} is not one of PX4's 0-3")
    values += [0.0] * (N_CONTROLS - len(values))
    return mavlink2.MAVLink_set_actuator_control_target_message(
        int(time_usec), int(group), int(target_system), int(target_component), values
    )


def decode_actuator_target(
    msg: Any, accepted_groups: range | tuple[int, ...] = PX4_GROUPS
) -> ActuatorTarget | ActuatorRejected:
    """Validate a received SET_ACTUATOR_CONTROL_TARGET (routing is the caller's, :func:`~.codec.targets_us`)."""
    group = int(msg.group_mlx)
    if group not in accepted_groups:
        return ActuatorRejected(f"actuator group {group} (flown: {list(accepted_groups)})", ActuatorFault.GROUP)
    controls = tuple(float(v) for v in msg.controls)
    for i, v in enumerate(controls):
        if not (math.isfinite(v) and -1.0 <= v <= 1.0):
            return ActuatorRejected(f"actuator control {i} = {v!r} not in [-1, 1]", ActuatorFault.VALUE)
    return ActuatorTarget(group, controls)


__all__ = [
    "FLIGHT_CONTROL_GROUP",
    "N_CONTROLS",
    "PWM_DISARMED_US",
    "PWM_MAX_US",
    "PWM_MIN_US",
    "PX4_GROUPS",
    "ActuatorFault",
    "ActuatorRejected",
    "ActuatorTarget",
    "decode_actuator_target",
    "encode_actuator_target",
    "motor_commands_of_servo_raw",
    "servo_raw_us",
]
