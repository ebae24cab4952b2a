"""Setpoint messages: our value types <-> SET_ATTITUDE_TARGET / SET_POSITION_TARGET_LOCAL_NED.

Decoding follows PX4 ``mavlink_receiver.cpp`` and adds the validation PX4 grew over time:

* SET_ATTITUDE_TARGET (82): attitude is used unless ATTITUDE_IGNORE (128); body rates are used
  when neither ROLL_RATE_IGNORE (1) nor PITCH_RATE_IGNORE (2) is set (PX4 ignores bit 4 here);
  thrust fills body -z (``fill_thrust`` for quadrotors). A setpoint with THROTTLE_IGNORE (64)
  carries no thrust and is **not** proof of life (PX4 PR #27627). Non-finite used fields or
  thrust outside [0, 1] are rejected (PX4 PR #3405); a quaternion within 10 % of unit norm is
  normalised, any other is rejected.
* SET_POSITION_TARGET_LOCAL_NED (84): frames LOCAL_NED (1) and BODY_NED (8) only; BODY_NED
  velocity is rotated by yaw only, acceleration by the full attitude, position is dropped.
  Ignore bits act per axis as in PX4: an ignored axis is NaN (mask 0xDE3 = altitude + horizontal
  velocity), a vector with all three axes ignored is ``None``; FORCE_SET with an acceleration is
  rejected; a message with no position, velocity or acceleration is invalid.

Decoders return a value or a :class:`Rejected` with the reason; they never raise on input.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

from mavlink_bridge.frames import quat_rotate, yaw_of
from mavlink_bridge.mavlink import MAVLinkMessage, mavlink2
from mavlink_bridge.types import Address, AttitudeSetpoint, PositionTarget, Quat, Vec3

_A = mavlink2
ATT_ROLL_RATE_IGNORE = _A.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
ATT_PITCH_RATE_IGNORE = _A.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
ATT_YAW_RATE_IGNORE = _A.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE
ATT_THROTTLE_IGNORE = _A.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE
ATT_ATTITUDE_IGNORE = _A.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
ATT_RATES_IGNORE = ATT_ROLL_RATE_IGNORE | ATT_PITCH_RATE_IGNORE | ATT_YAW_RATE_IGNORE

POS_IGNORE = (
    _A.POSITION_TARGET_TYPEMASK_X_IGNORE | _A.POSITION_TARGET_TYPEMASK_Y_IGNORE | _A.POSITION_TARGET_TYPEMASK_Z_IGNORE
)
VEL_IGNORE = (
    _A.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | _A.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | _A.POSITION_TARGET_TYPEMASK_VZ_IGNORE
)
ACC_IGNORE = (
    _A.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | _A.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | _A.POSITION_TARGET_TYPEMASK_AZ_IGNORE
)
FORCE_SET = _A.POSITION_TARGET_TYPEMASK_FORCE_SET
YAW_IGNORE = _A.POSITION_TARGET_TYPEMASK_YAW_IGNORE
YAW_RATE_IGNORE = _A.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE

_QUAT_NORM_TOLERANCE = 0.1
# Physical plausibility limits: finite but absurd setpoints (PX4 #27611 accepted vx = -1000 m/s)
# are rejected instead of being flown into saturation.
MAX_BODY_RATE_RAD_S = 35.0
MAX_POSITION_M = 1e6
MAX_VELOCITY_M_S = 100.0
MAX_ACCELERATION_M_S2 = 100.0
_LIMITS = {"position": MAX_POSITION_M, "velocity": MAX_VELOCITY_M_S, "acceleration": MAX_ACCELERATION_M_S2}


class SetpointFault(StrEnum):
    """What is wrong with a refused setpoint: a closed set, so counters and STATUSTEXT limits stay bounded."""

    NO_THRUST = "no thrust (THROTTLE_IGNORE)"
    THRUST_RANGE = "thrust outside [0, 1]"
    NOTHING_SET = "nothing set in type_mask"
    QUATERNION = "bad quaternion"
    BODY_RATES = "bad body rates"
    FRAME = "unsupported coordinate frame"
    FORCE = "force setpoint unsupported"
    POSITION = "bad position"
    VELOCITY = "bad velocity"
    ACCELERATION = "bad acceleration"
    YAW = "bad yaw"
    YAW_RATE = "bad yaw rate"
    NO_ATTITUDE = "no attitude estimate"


@dataclass(frozen=True, slots=True)
class Rejected:
    """A setpoint message that must not be acted on, why (text with values) and its category."""

    reason: str
    fault: SetpointFault


_FIELD_FAULT = {
    "position": SetpointFault.POSITION, "velocity": SetpointFault.VELOCITY, "acceleration": SetpointFault.ACCELERATION
}


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


def _vec(a: float, b: float, c: float) -> Vec3:
    return (float(a), float(b), float(c))


def _axes(values: tuple[float, float, float], mask: int, first_bit: int) -> Vec3 | None:
    """PX4 ``mavlink_receiver.cpp``: each ignored axis is NaN; None when all three are ignored."""
    if mask & (7 * first_bit) == 7 * first_bit:
        return None
    a, b, c = (math.nan if mask & (first_bit << i) else float(v) for i, v in enumerate(values))
    return (a, b, c)


def _axis_mask(values: Vec3 | None, first_bit: int) -> int:
    """type_mask ignore bits of a vector: all three when None, else one per NaN axis."""
    if values is None:
        return 7 * first_bit
    return sum(first_bit << i for i, v in enumerate(values) if math.isnan(v))


def encode_attitude_target(setpoint: AttitudeSetpoint, target: Address, time_boot_ms: int) -> MAVLinkMessage:
    """SET_ATTITUDE_TARGET for an attitude (+ optional rates) or rates-only setpoint."""
    mask = 0
    q: Quat = setpoint.attitude_wxyz if setpoint.attitude_wxyz is not None else (1.0, 0.0, 0.0, 0.0)
    if setpoint.attitude_wxyz is None:
        mask |= ATT_ATTITUDE_IGNORE
    rates = setpoint.body_rates_frd_rad_s
    if rates is None:
        mask |= ATT_RATES_IGNORE
        rates = (0.0, 0.0, 0.0)
    return _A.MAVLink_set_attitude_target_message(
        time_boot_ms & 0xFFFFFFFF,
        target.system_id,
        target.component_id,
        mask,
        list(q),
        rates[0],
        rates[1],
        rates[2],
        setpoint.thrust_normalized,
    )


def decode_attitude_target(msg: Any) -> AttitudeSetpoint | Rejected:
    """Validate a SET_ATTITUDE_TARGET as PX4 reads it."""
    mask = int(msg.type_mask)
    if mask & ATT_THROTTLE_IGNORE:
        return Rejected(
            "attitude setpoint without thrust (THROTTLE_IGNORE) is not proof of life", SetpointFault.NO_THRUST
        )
    thrust = float(msg.thrust)
    if not math.isfinite(thrust) or not 0.0 <= thrust <= 1.0:
        return Rejected(f"thrust {thrust} outside [0, 1]", SetpointFault.THRUST_RANGE)
    use_attitude = not mask & ATT_ATTITUDE_IGNORE
    use_rates = not mask & ATT_ROLL_RATE_IGNORE and not mask & ATT_PITCH_RATE_IGNORE
    if not use_attitude and not use_rates:
        return Rejected("neither attitude nor body rates are set in type_mask", SetpointFault.NOTHING_SET)
    attitude: Quat | None = None
    if use_attitude:
        q = [float(v) for v in msg.q]
        if not _finite(*q):
            return Rejected("non-finite quaternion", SetpointFault.QUATERNION)
        norm = math.sqrt(sum(v * v for v in q))
        if abs(norm - 1.0) > _QUAT_NORM_TOLERANCE:
            return Rejected(f"quaternion norm {norm:.3f} is not 1", SetpointFault.QUATERNION)
        attitude = (q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm)
    rates: Vec3 | None = None
    if use_rates or (use_attitude and not mask & ATT_YAW_RATE_IGNORE):
        r = _vec(msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate)
        if use_rates:
            if not _finite(*r):
                return Rejected("non-finite body rates", SetpointFault.BODY_RATES)
            if max(abs(v) for v in r) > MAX_BODY_RATE_RAD_S:
                return Rejected(f"body rate beyond {MAX_BODY_RATE_RAD_S} rad/s", SetpointFault.BODY_RATES)
            rates = r
        elif math.isfinite(r[2]) and abs(r[2]) <= MAX_BODY_RATE_RAD_S:
            # Attitude with yaw rate only: PX4 uses it as a world-z yaw-rate feed-forward.
            rates = (0.0, 0.0, r[2])
    return AttitudeSetpoint(attitude_wxyz=attitude, thrust_normalized=thrust, body_rates_frd_rad_s=rates)


def encode_position_target(setpoint: PositionTarget, target: Address, time_boot_ms: int) -> MAVLinkMessage:
    """SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_LOCAL_NED with the matching type_mask."""
    mask = 0
    nan3 = (math.nan, math.nan, math.nan)
    pos = setpoint.position_ned_m
    vel = setpoint.velocity_ned_m_s
    acc = setpoint.acceleration_ned_m_s2
    mask |= _axis_mask(pos, 1) | _axis_mask(vel, 8) | _axis_mask(acc, 64)
    if setpoint.yaw_rad is None:
        mask |= YAW_IGNORE
    if setpoint.yaw_rate_rad_s is None:
        mask |= YAW_RATE_IGNORE
    p, v, a = pos or nan3, vel or nan3, acc or nan3
    return _A.MAVLink_set_position_target_local_ned_message(
        time_boot_ms & 0xFFFFFFFF,
        target.system_id,
        target.component_id,
        _A.MAV_FRAME_LOCAL_NED,
        mask,
        p[0],
        p[1],
        p[2],
        v[0],
        v[1],
        v[2],
        a[0],
        a[1],
        a[2],
        setpoint.yaw_rad if setpoint.yaw_rad is not None else math.nan,
        setpoint.yaw_rate_rad_s if setpoint.yaw_rate_rad_s is not None else math.nan,
    )


def decode_position_target(msg: Any, attitude_wxyz: Quat | None = None) -> PositionTarget | Rejected:
    """Validate a SET_POSITION_TARGET_LOCAL_NED; BODY_NED needs the current attitude."""
    frame = int(msg.coordinate_frame)
    if frame not in (_A.MAV_FRAME_LOCAL_NED, _A.MAV_FRAME_BODY_NED):
        return Rejected(f"coordinate frame {frame} unsupported", SetpointFault.FRAME)
    mask = int(msg.type_mask)
    pos = _axes((msg.x, msg.y, msg.z), mask, 1)  # per-axis ignore bits: NaN axes, as PX4
    vel = _axes((msg.vx, msg.vy, msg.vz), mask, 8)
    acc = _axes((msg.afx, msg.afy, msg.afz), mask, 64)
    if acc is not None and mask & FORCE_SET:
        return Rejected("force setpoints (FORCE_SET) are not supported", SetpointFault.FORCE)
    yaw = None if mask & YAW_IGNORE else float(msg.yaw)
    yaw_rate = None if mask & YAW_RATE_IGNORE else float(msg.yaw_rate)
    for name, value, bit in (("position", pos, 1), ("velocity", vel, 8), ("acceleration", acc, 64)):
        used = [] if value is None else [v for i, v in enumerate(value) if not mask & (bit << i)]
        if not _finite(*used):
            return Rejected(f"non-finite {name}", _FIELD_FAULT[name])
        if used and max(abs(v) for v in used) > _LIMITS[name]:
            return Rejected(f"{name} beyond {_LIMITS[name]:g}", _FIELD_FAULT[name])
    if yaw is not None and not math.isfinite(yaw):
        return Rejected("non-finite yaw", SetpointFault.YAW)
    if yaw_rate is not None and not math.isfinite(yaw_rate):
        return Rejected("non-finite yaw rate", SetpointFault.YAW_RATE)
    if yaw_rate is not None and abs(yaw_rate) > MAX_BODY_RATE_RAD_S:
        return Rejected(f"yaw rate beyond {MAX_BODY_RATE_RAD_S} rad/s", SetpointFault.YAW_RATE)
    if frame == _A.MAV_FRAME_BODY_NED:
        if attitude_wxyz is None:
            return Rejected("BODY_NED setpoint but no attitude estimate", SetpointFault.NO_ATTITUDE)
        pos = None
        if vel is not None:
            psi = yaw_of(attitude_wxyz)
            c, s = math.cos(psi), math.sin(psi)
            vel = (c * vel[0] - s * vel[1], s * vel[0] + c * vel[1], vel[2])
        if acc is not None:
            acc = quat_rotate(attitude_wxyz, acc)
        if yaw is not None:
            yaw = yaw + yaw_of(attitude_wxyz)
    if pos is None and vel is None and acc is None:
        return Rejected("no position, velocity or acceleration set", SetpointFault.NOTHING_SET)
    return PositionTarget(
        position_ned_m=pos, velocity_ned_m_s=vel, acceleration_ned_m_s2=acc, yaw_rad=yaw, yaw_rate_rad_s=yaw_rate
    )


def targets_us(msg: Any, own: Address) -> bool:
    """MAVLink routing: a message is for us if its target system/component is ours or 0.

    Messages without target fields are broadcasts.
    """
    system = getattr(msg, "target_system", 0)
    component = getattr(msg, "target_component", 0)
    return system in (0, own.system_id) and component in (0, own.component_id)


__all__ = [
    "Rejected",
    "SetpointFault",
    "decode_attitude_target",
    "decode_position_target",
    "encode_attitude_target",
    "encode_position_target",
    "targets_us",
]
