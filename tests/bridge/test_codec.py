"""Setpoint codec: round trips through real MAVLink frames, MAVSDK's masks, PX4's validation.

Round trips go encode -> pack -> parse -> decode, so values pass through float32: tolerances are
float32 ones (rel 1e-6). Facts: px4_mavlink_facts.md §4, ecosystem_reliability.md §C.7.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mavlink_bridge.codec import (
    ACC_IGNORE,
    ATT_ATTITUDE_IGNORE,
    ATT_PITCH_RATE_IGNORE,
    ATT_RATES_IGNORE,
    ATT_ROLL_RATE_IGNORE,
    ATT_THROTTLE_IGNORE,
    ATT_YAW_RATE_IGNORE,
    FORCE_SET,
    POS_IGNORE,
    VEL_IGNORE,
    YAW_IGNORE,
    YAW_RATE_IGNORE,
    Rejected,
    decode_attitude_target,
    decode_position_target,
    encode_attitude_target,
    encode_position_target,
    targets_us,
)
from mavlink_bridge.frames import euler_to_quat, quat_rotate
from mavlink_bridge.mavlink import mavlink2 as M
from mavlink_bridge.mavlink import new_codec
from mavlink_bridge.types import IDENTITY_WXYZ, Address, AttitudeSetpoint, PositionTarget, Quat, Vec3

VEHICLE = Address(1, 1)
F32 = 1e-6

f32 = st.floats(-1e4, 1e4, allow_nan=False, width=32)
vec3 = st.tuples(f32, f32, f32)
rate = st.floats(-20.0, 20.0, allow_nan=False, width=32)
rates3 = st.tuples(rate, rate, rate)
thrusts = st.floats(0.0, 1.0, width=32)
yaws = st.floats(-3.0, 3.0, width=32)


@st.composite
def unit_quats(draw: st.DrawFn) -> Quat:
    return euler_to_quat(
        draw(st.floats(-math.pi, math.pi)), draw(st.floats(-1.5, 1.5)), draw(st.floats(-math.pi, math.pi))
    )


def wire(msg: Any) -> Any:
    """Through a real MAVLink 2 frame and back."""
    out = new_codec(255, 190).parse_buffer(msg.pack(new_codec(1, 1)))
    assert out is not None and len(out) == 1
    return out[0]


def close3(a: tuple[float, ...] | None, b: tuple[float, ...] | None, tol: float = F32) -> bool:
    if a is None or b is None:
        return a is b
    return all(math.isclose(x, y, rel_tol=tol, abs_tol=tol) for x, y in zip(a, b, strict=True))


def att_msg(mask: int, q: Any = IDENTITY_WXYZ, rates: Vec3 = (0.0, 0.0, 0.0), thrust: float = 0.5) -> Any:
    return M.MAVLink_set_attitude_target_message(0, 1, 1, mask, list(q), rates[0], rates[1], rates[2], thrust)


def pos_msg(
    mask: int,
    frame: int = M.MAV_FRAME_LOCAL_NED,
    p: Vec3 = (0.0, 0.0, 0.0),
    v: Vec3 = (0.0, 0.0, 0.0),
    a: Vec3 = (0.0, 0.0, 0.0),
    yaw: float = 0.0,
    yaw_rate: float = 0.0,
) -> Any:
    return M.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask, *p, *v, *a, yaw, yaw_rate)


# SET_ATTITUDE_TARGET ---------------------------------------------------------------------------


@given(unit_quats(), thrusts)
def test_attitude_round_trip(q: Quat, thrust: float) -> None:
    msg = encode_attitude_target(AttitudeSetpoint(q, thrust), VEHICLE, 1000)
    assert msg.type_mask == ATT_RATES_IGNORE  # 7, as MAVSDK's set_attitude
    out = decode_attitude_target(wire(msg))
    assert isinstance(out, AttitudeSetpoint)
    assert out.attitude_wxyz is not None and close3(out.attitude_wxyz, q)
    assert math.isclose(out.thrust_normalized, thrust, abs_tol=1e-7)
    assert out.body_rates_frd_rad_s is None


@given(rates3, thrusts)
def test_rates_only_round_trip(rates: Vec3, thrust: float) -> None:
    msg = encode_attitude_target(AttitudeSetpoint(None, thrust, rates), VEHICLE, 1000)
    assert msg.type_mask == ATT_ATTITUDE_IGNORE  # 128, as MAVSDK's set_attitude_rate
    out = decode_attitude_target(wire(msg))
    assert isinstance(out, AttitudeSetpoint)
    assert out.attitude_wxyz is None
    assert close3(out.body_rates_frd_rad_s, rates)


@given(unit_quats(), rate, thrusts)
def test_attitude_plus_yaw_rate_round_trip(q: Quat, yaw_rate: float, thrust: float) -> None:
    out = decode_attitude_target(
        wire(encode_attitude_target(AttitudeSetpoint(q, thrust, (0.0, 0.0, yaw_rate)), VEHICLE, 0))
    )
    assert isinstance(out, AttitudeSetpoint)
    assert out.attitude_wxyz is not None and close3(out.attitude_wxyz, q)
    assert close3(out.body_rates_frd_rad_s, (0.0, 0.0, yaw_rate))


def test_attitude_with_only_the_yaw_rate_bit_clear_is_a_yaw_feed_forward() -> None:
    # Mask 3: roll/pitch rates ignored, yaw rate used: PX4's yaw_sp_move_rate.
    q = euler_to_quat(0.1, -0.2, 0.3)
    out = decode_attitude_target(att_msg(ATT_ROLL_RATE_IGNORE | ATT_PITCH_RATE_IGNORE, q, (5.0, 6.0, 0.4)))
    assert isinstance(out, AttitudeSetpoint)
    assert out.body_rates_frd_rad_s == (0.0, 0.0, pytest.approx(0.4))
    # A NaN yaw rate there just means "no feed-forward", like PX4.
    out = decode_attitude_target(att_msg(ATT_ROLL_RATE_IGNORE | ATT_PITCH_RATE_IGNORE, q, (0.0, 0.0, math.nan)))
    assert isinstance(out, AttitudeSetpoint) and out.body_rates_frd_rad_s is None


def test_rates_use_ignores_the_yaw_bit_like_px4() -> None:
    # PX4: body_rates = !(mask & 1) && !(mask & 2); bit 4 is not checked.
    out = decode_attitude_target(att_msg(ATT_ATTITUDE_IGNORE | ATT_YAW_RATE_IGNORE, rates=(0.1, 0.2, 0.3)))
    assert isinstance(out, AttitudeSetpoint) and close3(out.body_rates_frd_rad_s, (0.1, 0.2, 0.3))


def test_decode_mavsdk_attitude_packets() -> None:
    q = euler_to_quat(math.radians(5), math.radians(-10), math.radians(90))
    out = decode_attitude_target(wire(att_msg(7, q, thrust=0.6)))
    assert isinstance(out, AttitudeSetpoint) and close3(out.attitude_wxyz, q) and out.body_rates_frd_rad_s is None
    out = decode_attitude_target(wire(att_msg(128, rates=(0.0, 0.0, 1.0), thrust=0.6)))
    assert isinstance(out, AttitudeSetpoint) and out.attitude_wxyz is None


@pytest.mark.parametrize(
    ("msg", "reason"),
    [
        (att_msg(ATT_RATES_IGNORE | ATT_THROTTLE_IGNORE), "THROTTLE_IGNORE"),
        (att_msg(ATT_RATES_IGNORE, thrust=math.nan), "thrust"),
        (att_msg(ATT_RATES_IGNORE, thrust=math.inf), "thrust"),
        (att_msg(ATT_RATES_IGNORE, thrust=-0.01), "thrust"),
        (att_msg(ATT_RATES_IGNORE, thrust=1.01), "thrust"),
        (att_msg(ATT_RATES_IGNORE, q=(math.nan, 0.0, 0.0, 0.0)), "non-finite quaternion"),
        (att_msg(ATT_RATES_IGNORE, q=(1.0, math.inf, 0.0, 0.0)), "non-finite quaternion"),
        (att_msg(ATT_RATES_IGNORE, q=(0.0, 0.0, 0.0, 0.0)), "norm"),
        (att_msg(ATT_RATES_IGNORE, q=(1.2, 0.0, 0.0, 0.0)), "norm"),
        (att_msg(ATT_RATES_IGNORE, q=(0.85, 0.0, 0.0, 0.0)), "norm"),
        (att_msg(ATT_ATTITUDE_IGNORE, rates=(math.nan, 0.0, 0.0)), "non-finite body rates"),
        (att_msg(ATT_ATTITUDE_IGNORE, rates=(0.0, 0.0, math.inf)), "non-finite body rates"),
        (att_msg(ATT_ATTITUDE_IGNORE | ATT_RATES_IGNORE), "neither attitude nor body rates"),
        (att_msg(ATT_ATTITUDE_IGNORE | ATT_ROLL_RATE_IGNORE), "neither attitude nor body rates"),
    ],
)
def test_attitude_rejections(msg: Any, reason: str) -> None:
    out = decode_attitude_target(msg)
    assert isinstance(out, Rejected), out
    assert reason in out.reason


def test_nan_in_ignored_attitude_fields_is_fine() -> None:
    out = decode_attitude_target(att_msg(ATT_RATES_IGNORE, rates=(math.nan, math.nan, math.nan)))
    assert isinstance(out, AttitudeSetpoint)
    out = decode_attitude_target(att_msg(ATT_ATTITUDE_IGNORE, q=(math.nan,) * 4, rates=(0.1, 0.0, 0.0)))
    assert isinstance(out, AttitudeSetpoint) and out.attitude_wxyz is None


@pytest.mark.parametrize("scale", [0.91, 0.95, 1.0, 1.05, 1.09])
def test_quaternion_within_tolerance_is_normalised(scale: float) -> None:
    q = euler_to_quat(0.2, 0.1, -1.0)
    out = decode_attitude_target(att_msg(ATT_RATES_IGNORE, q=tuple(c * scale for c in q)))
    assert isinstance(out, AttitudeSetpoint) and out.attitude_wxyz is not None
    assert math.isclose(math.sqrt(sum(c * c for c in out.attitude_wxyz)), 1.0, abs_tol=1e-12)
    assert close3(out.attitude_wxyz, q, tol=1e-12)


@pytest.mark.parametrize("thrust", [0.0, 1.0])
def test_thrust_bounds_are_inclusive(thrust: float) -> None:
    assert isinstance(decode_attitude_target(att_msg(ATT_RATES_IGNORE, thrust=thrust)), AttitudeSetpoint)


# SET_POSITION_TARGET_LOCAL_NED ------------------------------------------------------------------


MAVSDK_CASES = [
    # (name, setpoint, MAVSDK type_mask) [MSDK offboard_impl.cpp]
    ("position_ned", PositionTarget(position_ned_m=(1.0, 2.0, -3.0), yaw_rad=0.5), 2552),
    ("velocity_ned", PositionTarget(velocity_ned_m_s=(0.5, -0.5, 0.1), yaw_rad=0.5), 2503),
    (
        "position_velocity_ned",
        PositionTarget(position_ned_m=(1.0, 2.0, -3.0), velocity_ned_m_s=(0.5, -0.5, 0.1), yaw_rad=0.5),
        2496,
    ),
    (
        "position_velocity_acceleration_ned",
        PositionTarget(
            position_ned_m=(1.0, 2.0, -3.0),
            velocity_ned_m_s=(0.5, -0.5, 0.1),
            acceleration_ned_m_s2=(0.1, 0.2, -0.3),
            yaw_rad=0.5,
        ),
        2048,
    ),
    ("acceleration_ned", PositionTarget(acceleration_ned_m_s2=(0.1, 0.2, -0.3)), 3135),
]


@pytest.mark.parametrize(("name", "setpoint", "mask"), MAVSDK_CASES, ids=[c[0] for c in MAVSDK_CASES])
def test_encoder_produces_mavsdk_masks(name: str, setpoint: PositionTarget, mask: int) -> None:
    msg = encode_position_target(setpoint, VEHICLE, 0)
    assert msg.type_mask == mask
    assert msg.coordinate_frame == M.MAV_FRAME_LOCAL_NED


@pytest.mark.parametrize(("name", "setpoint", "mask"), MAVSDK_CASES, ids=[c[0] for c in MAVSDK_CASES])
def test_decoder_reads_mavsdk_packets(name: str, setpoint: PositionTarget, mask: int) -> None:
    # MAVSDK fills the ignored fields with zeros, not NaN; the mask alone decides.
    p = setpoint.position_ned_m or (0.0, 0.0, 0.0)
    v = setpoint.velocity_ned_m_s or (0.0, 0.0, 0.0)
    a = setpoint.acceleration_ned_m_s2 or (0.0, 0.0, 0.0)
    out = decode_position_target(wire(pos_msg(mask, p=p, v=v, a=a, yaw=setpoint.yaw_rad or 0.0)))
    assert isinstance(out, PositionTarget)
    assert close3(out.position_ned_m, setpoint.position_ned_m)
    assert close3(out.velocity_ned_m_s, setpoint.velocity_ned_m_s)
    assert close3(out.acceleration_ned_m_s2, setpoint.acceleration_ned_m_s2)
    assert (out.yaw_rad is None) == (setpoint.yaw_rad is None)
    assert out.yaw_rate_rad_s is None


opt_vec3 = st.one_of(st.none(), vec3)
# Velocities and accelerations within the decoder's plausibility limits (100 m/s, 100 m/s^2).
physical = st.floats(-100.0, 100.0, allow_nan=False, width=32)
opt_phys3 = st.one_of(st.none(), st.tuples(physical, physical, physical))
opt_yaw = st.one_of(st.none(), yaws)


@given(opt_vec3, opt_phys3, opt_phys3, opt_yaw, st.one_of(st.none(), rate))
def test_position_target_round_trip(
    p: Vec3 | None, v: Vec3 | None, a: Vec3 | None, yaw: float | None, yaw_rate: float | None
) -> None:
    if p is None and v is None and a is None:
        return
    setpoint = PositionTarget(p, v, a, yaw, yaw_rate)
    out = decode_position_target(wire(encode_position_target(setpoint, VEHICLE, 0)))
    assert isinstance(out, PositionTarget)
    assert close3(out.position_ned_m, p) and close3(out.velocity_ned_m_s, v)
    assert close3(out.acceleration_ned_m_s2, a)
    assert close3(None if out.yaw_rad is None else (out.yaw_rad,), None if yaw is None else (yaw,))
    assert close3(
        None if out.yaw_rate_rad_s is None else (out.yaw_rate_rad_s,), None if yaw_rate is None else (yaw_rate,)
    )


def test_body_ned_velocity_rotates_by_yaw_only() -> None:
    # MAVSDK velocity_body: mask 1479, frame BODY_NED. Pitched and rolled vehicle facing east.
    attitude = euler_to_quat(0.3, -0.4, math.pi / 2)
    msg = pos_msg(1479, frame=M.MAV_FRAME_BODY_NED, p=(9.0, 9.0, 9.0), v=(1.0, 0.0, 0.5), yaw_rate=0.2)
    out = decode_position_target(msg, attitude)
    assert isinstance(out, PositionTarget)
    assert out.position_ned_m is None
    assert close3(out.velocity_ned_m_s, (0.0, 1.0, 0.5), tol=1e-9)  # forward -> east, vz unchanged
    assert out.yaw_rate_rad_s == pytest.approx(0.2)
    # Body right (y) goes south when facing east.
    out = decode_position_target(pos_msg(1479, frame=M.MAV_FRAME_BODY_NED, v=(0.0, 2.0, 0.0)), attitude)
    assert isinstance(out, PositionTarget) and close3(out.velocity_ned_m_s, (-2.0, 0.0, 0.0), tol=1e-9)


def test_body_ned_acceleration_rotates_by_full_attitude() -> None:
    attitude = euler_to_quat(0.3, -0.4, 1.0)
    out = decode_position_target(pos_msg(3135, frame=M.MAV_FRAME_BODY_NED, a=(1.0, 2.0, 3.0)), attitude)
    assert isinstance(out, PositionTarget)
    assert close3(out.acceleration_ned_m_s2, quat_rotate(attitude, (1.0, 2.0, 3.0)), tol=1e-9)


def test_body_ned_without_attitude_is_rejected() -> None:
    out = decode_position_target(pos_msg(1479, frame=M.MAV_FRAME_BODY_NED, v=(1.0, 0.0, 0.0)))
    assert isinstance(out, Rejected) and "attitude" in out.reason


def test_body_ned_position_only_is_empty() -> None:
    out = decode_position_target(pos_msg(2552, frame=M.MAV_FRAME_BODY_NED, p=(1.0, 0.0, 0.0)), IDENTITY_WXYZ)
    assert isinstance(out, Rejected) and "no position, velocity or acceleration" in out.reason


@pytest.mark.parametrize(
    "frame",
    [
        M.MAV_FRAME_GLOBAL,
        M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        M.MAV_FRAME_LOCAL_ENU,
        M.MAV_FRAME_LOCAL_OFFSET_NED,
        M.MAV_FRAME_BODY_OFFSET_NED,
        M.MAV_FRAME_GLOBAL_INT,
        M.MAV_FRAME_BODY_FRD,
        M.MAV_FRAME_LOCAL_FRD,
    ],
)
def test_unsupported_frames_are_rejected(frame: int) -> None:
    out = decode_position_target(pos_msg(2552, frame=frame, p=(1.0, 2.0, -3.0)), IDENTITY_WXYZ)
    assert isinstance(out, Rejected) and f"frame {frame}" in out.reason


@pytest.mark.parametrize(
    ("msg", "reason"),
    [
        (pos_msg(2552, p=(math.nan, 0.0, -1.0)), "non-finite position"),
        (pos_msg(2503, v=(0.0, math.inf, 0.0)), "non-finite velocity"),
        (pos_msg(3135, a=(0.0, 0.0, -math.inf)), "non-finite acceleration"),
        (pos_msg(2552, yaw=math.nan), "non-finite yaw"),
        (pos_msg(2552 & ~YAW_RATE_IGNORE, yaw_rate=math.inf), "non-finite yaw rate"),
        (pos_msg(3135 | FORCE_SET, a=(0.0, 0.0, 1.0)), "FORCE_SET"),
        (pos_msg(POS_IGNORE | VEL_IGNORE | ACC_IGNORE), "no position, velocity or acceleration"),
        (pos_msg(POS_IGNORE | VEL_IGNORE | ACC_IGNORE | YAW_RATE_IGNORE), "no position, velocity or acceleration"),
    ],
)
def test_position_target_rejections(msg: Any, reason: str) -> None:
    out = decode_position_target(msg)
    assert isinstance(out, Rejected), out
    assert reason in out.reason


def test_nan_in_ignored_position_fields_is_fine() -> None:
    # Our own encoder writes NaN into ignored fields.
    out = decode_position_target(pos_msg(2552, v=(math.nan,) * 3, a=(math.nan,) * 3, yaw_rate=math.nan))
    assert isinstance(out, PositionTarget) and out.velocity_ned_m_s is None


def test_force_set_without_acceleration_is_accepted() -> None:
    out = decode_position_target(pos_msg(2552 | FORCE_SET, p=(1.0, 2.0, -3.0)))
    assert isinstance(out, PositionTarget)


def test_partial_ignore_bits_make_only_those_axes_nan_as_px4() -> None:
    # 0xDE3: x, y, vz, acceleration, yaw and yaw rate ignored = altitude hold + horizontal velocity.
    out = decode_position_target(pos_msg(0xDE3, p=(9.0, 9.0, -3.0), v=(1.0, -0.5, 9.0)))
    assert isinstance(out, PositionTarget) and out.acceleration_ned_m_s2 is None and out.yaw_rad is None
    assert out.position_ned_m is not None and out.velocity_ned_m_s is not None
    assert [math.isnan(c) for c in out.position_ned_m] == [True, True, False] and out.position_ned_m[2] == -3.0
    assert out.velocity_ned_m_s[:2] == (1.0, -0.5) and math.isnan(out.velocity_ned_m_s[2])
    again = decode_position_target(wire(encode_position_target(out, VEHICLE, 0)))
    assert wire(encode_position_target(out, VEHICLE, 0)).type_mask == 0xDE3 and isinstance(again, PositionTarget)
    assert again.position_ned_m is not None and again.position_ned_m[2] == -3.0


def test_a_used_axis_must_still_be_finite() -> None:
    out = decode_position_target(pos_msg(0xDE3, p=(0.0, 0.0, math.nan), v=(1.0, 0.0, 0.0)))
    assert isinstance(out, Rejected) and "position" in out.reason


def test_time_boot_ms_wraps_to_uint32() -> None:
    msg = encode_attitude_target(AttitudeSetpoint(IDENTITY_WXYZ, 0.5), VEHICLE, 2**32 + 5)
    assert msg.time_boot_ms == 5
    msg2 = encode_position_target(PositionTarget(position_ned_m=(0.0, 0.0, -1.0)), VEHICLE, 2**32 + 7)
    assert msg2.time_boot_ms == 7
    assert wire(msg2).time_boot_ms == 7


def test_encoders_address_the_target() -> None:
    target = Address(42, 7)
    for msg in (
        encode_attitude_target(AttitudeSetpoint(IDENTITY_WXYZ, 0.5), target, 0),
        encode_position_target(PositionTarget(position_ned_m=(0.0, 0.0, -1.0)), target, 0),
    ):
        assert (msg.target_system, msg.target_component) == (42, 7)


# Never raise on input -----------------------------------------------------------------------------

any_float = st.floats(allow_nan=True, allow_infinity=True, width=32)


@given(st.integers(0, 255), st.tuples(*(any_float,) * 4), st.tuples(*(any_float,) * 3), any_float)
def test_attitude_decoder_never_raises(mask: int, q: Quat, rates: Vec3, thrust: float) -> None:
    out = decode_attitude_target(att_msg(mask, q, rates, thrust))
    assert isinstance(out, AttitudeSetpoint | Rejected)
    if isinstance(out, AttitudeSetpoint):
        assert 0.0 <= out.thrust_normalized <= 1.0
        values = (out.attitude_wxyz or ()) + (out.body_rates_frd_rad_s or ())
        assert all(math.isfinite(v) for v in values)


@given(
    st.integers(0, 65535),
    st.sampled_from([1, 8, 0, 7, 9, 12]),
    st.tuples(*(any_float,) * 11),
    st.one_of(st.none(), unit_quats()),
)
def test_position_decoder_never_raises(mask: int, frame: int, values: tuple[float, ...], att: Quat | None) -> None:
    msg = pos_msg(mask, frame, values[0:3], values[3:6], values[6:9], values[9], values[10])  # type: ignore[arg-type]
    out = decode_position_target(msg, att)
    assert isinstance(out, PositionTarget | Rejected)
    if isinstance(out, PositionTarget):
        for vec, bit in ((out.position_ned_m, 1), (out.velocity_ned_m_s, 8), (out.acceleration_ned_m_s2, 64)):
            assert vec is None or all(math.isfinite(c) or math.isnan(c) for c in vec)  # never inf
            if vec is not None and frame == M.MAV_FRAME_LOCAL_NED:  # NaN exactly on the ignored axes (PX4)
                assert [math.isnan(c) for c in vec] == [bool(mask & (bit << i)) for i in range(3)]


# Routing --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("target", "ours"),
    [
        ((0, 0), True),
        ((1, 1), True),
        ((1, 0), True),
        ((0, 1), True),
        ((2, 1), False),
        ((1, 2), False),
        ((2, 0), False),
        ((0, 2), False),
        ((255, 190), False),
    ],
)
def test_targets_us(target: tuple[int, int], ours: bool) -> None:
    msg = M.MAVLink_command_long_message(target[0], target[1], 400, 0, 1, 0, 0, 0, 0, 0, 0)
    assert targets_us(msg, VEHICLE) is ours


def test_message_without_target_is_a_broadcast() -> None:
    assert targets_us(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3), VEHICLE)


def test_masks_match_mavlink_bits() -> None:
    assert (ATT_ROLL_RATE_IGNORE, ATT_PITCH_RATE_IGNORE, ATT_YAW_RATE_IGNORE) == (1, 2, 4)
    assert (ATT_THROTTLE_IGNORE, ATT_ATTITUDE_IGNORE) == (64, 128)
    assert (POS_IGNORE, VEL_IGNORE, ACC_IGNORE) == (7, 56, 448)
    assert (FORCE_SET, YAW_IGNORE, YAW_RATE_IGNORE) == (512, 1024, 2048)


@pytest.mark.parametrize(
    ("field", "value", "reason"),
    [("vx", 1000.0, "velocity beyond"), ("afz", 1e30, "acceleration beyond"), ("x", 1e7, "position beyond")],
)
def test_absurd_but_finite_position_targets_are_rejected(field: str, value: float, reason: str) -> None:
    # PX4 #27611: vx = -1000 m/s was accepted and flown into saturation.
    target = PositionTarget(position_ned_m=(0.0, 0.0, 0.0), velocity_ned_m_s=(0.0, 0.0, 0.0),
                            acceleration_ned_m_s2=(0.0, 0.0, 0.0))
    msg = encode_position_target(target, VEHICLE, 0)
    setattr(msg, field, value)
    out = decode_position_target(msg)
    assert isinstance(out, Rejected) and reason in out.reason


def test_absurd_body_rates_are_rejected() -> None:
    msg = encode_attitude_target(AttitudeSetpoint(None, 0.5, (3.4e38, 0.0, 0.0)), VEHICLE, 0)
    out = decode_attitude_target(msg)
    assert isinstance(out, Rejected) and "body rate beyond" in out.reason
