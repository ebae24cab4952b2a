"""Offboard rules of the SitlVehicle, in simulated time (px4_mavlink_facts.md §3, §4; ecosystem §C.7).

OFFBOARD needs a live stream (last valid setpoint younger than COM_OF_LOSS_T); setpoints act only
in OFFBOARD; each setpoint type moves the vehicle the way PX4 would; invalid setpoints are
rejected, counted, announced and are not proof of life; on loss the vehicle leaves OFFBOARD
within COM_OF_LOSS_T and runs COM_OBL_RC_ACT / NAV_RCL_ACT after COM_FAIL_ACT_T.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from conftest import SimRig

from mavlink_bridge import commands
from mavlink_bridge.frames import euler_to_quat, quat_to_euler
from mavlink_bridge.mavlink import mavlink2 as M
from mavlink_bridge.types import AttitudeSetpoint, FlightMode, PositionTarget
from plant_sitl.server.telemetry_messages import build

NAN = math.nan
LEVEL = (1.0, 0.0, 0.0, 0.0)
TEMP_REJECTED = M.MAV_RESULT_TEMPORARILY_REJECTED
# MAVSDK's SET_POSITION_TARGET_LOCAL_NED type masks (facts §4).
MASK_POSITION, MASK_VELOCITY, MASK_POS_VEL, MASK_ACCELERATION = 2552, 2503, 2496, 3135


def hover_thrust(rig: SimRig) -> float:
    return float(rig.vehicle.params.get("MPC_THR_HOVER"))


def position_target(
    mask: int,
    p: tuple[float, float, float] = (NAN, NAN, NAN),
    v: tuple[float, float, float] = (NAN, NAN, NAN),
    a: tuple[float, float, float] = (NAN, NAN, NAN),
    yaw: float = 0.0,
    frame: int = M.MAV_FRAME_LOCAL_NED,
    target: tuple[int, int] = (1, 1),
) -> Any:
    return M.MAVLink_set_position_target_local_ned_message(0, *target, frame, mask, *p, *v, *a, yaw, 0.0)


def attitude_target(
    q: tuple[float, ...],
    thrust: float,
    mask: int = 7,
    rates: tuple[float, float, float] = (0, 0, 0),
    target: tuple[int, int] = (1, 1),
) -> Any:
    return M.MAVLink_set_attitude_target_message(0, *target, mask, list(q), *rates, thrust)


def raw(make: Any) -> Any:
    """A setpoint source that sends a prebuilt (or freshly built) message each tick."""

    def send(rig: SimRig) -> None:
        rig.api_link.send(make(rig) if callable(make) else make)  # type: ignore[operator]

    return send


def airborne(rig: SimRig, altitude_m: float = 3.0) -> None:
    rig.takeoff(altitude_m)


def hold_here(rig: SimRig) -> PositionTarget:
    p = rig.truth.position_ned_m
    return PositionTarget(position_ned_m=(p[0], p[1], p[2]), yaw_rad=0.0)


# Entering OFFBOARD ---------------------------------------------------------------------------
def test_offboard_refused_without_a_stream_and_accepted_with_one(rig: SimRig) -> None:
    start = rig.now
    ack = rig.set_mode(FlightMode.OFFBOARD)
    assert ack.result == TEMP_REJECTED and rig.mode() == FlightMode.HOLD
    assert any("No offboard signal" in t for t in rig.statustexts(start))
    setpoint = AttitudeSetpoint(LEVEL, 0.0)
    rig.run(0.3, setpoint)
    assert rig.set_mode(FlightMode.OFFBOARD, setpoint).accepted and rig.mode() == FlightMode.OFFBOARD


def test_a_stale_stream_does_not_count(make_rig) -> None:  # type: ignore[no-untyped-def]
    rig = make_rig({"COM_OF_LOSS_T": 0.5})
    rig.run(0.3, AttitudeSetpoint(LEVEL, 0.0))
    rig.run(0.6)  # last setpoint now older than COM_OF_LOSS_T
    assert rig.set_mode(FlightMode.OFFBOARD).result == TEMP_REJECTED


def test_offboard_takeoff_from_the_ground_with_a_position_setpoint(rig: SimRig) -> None:
    target = PositionTarget(position_ned_m=(0.0, 0.0, -2.0), yaw_rad=0.0)
    rig.start_offboard(target)
    assert rig.command(commands.arm(), target).accepted  # arming in OFFBOARD with a live stream
    rig.run(8.0, target)
    assert rig.mode() == FlightMode.OFFBOARD
    assert rig.truth.position_ned_m == pytest.approx((0.0, 0.0, -2.0), abs=0.15)


def test_setpoints_only_act_in_offboard(rig: SimRig) -> None:
    airborne(rig)
    ignored = rig.vehicle.counters.setpoints_ignored_not_offboard
    fly_north = PositionTarget(velocity_ned_m_s=(2.0, 0.0, 0.0), yaw_rad=0.0)
    rig.run(3.0, fly_north)
    assert rig.mode() == FlightMode.HOLD
    assert rig.vehicle.counters.setpoints_ignored_not_offboard - ignored >= 140  # 50 Hz for 3 s
    assert math.hypot(*rig.truth.position_ned_m[:2]) < 0.2 and math.hypot(*rig.truth.velocity_ned_m_s) < 0.2
    assert rig.set_mode(FlightMode.OFFBOARD, fly_north).accepted
    rig.run(3.0, fly_north)
    assert rig.truth.velocity_ned_m_s[0] > 1.3  # on its way to 2 m/s (see the velocity test for the lag)


# Each setpoint type moves the vehicle the PX4 way --------------------------------------------
def test_position_setpoint_goes_there(rig: SimRig) -> None:
    airborne(rig)
    rig.start_offboard(hold_here(rig))
    target = PositionTarget(position_ned_m=(5.0, -3.0, -4.0), yaw_rad=math.radians(90))
    rig.run(10.0, target)
    assert rig.truth.position_ned_m == pytest.approx((5.0, -3.0, -4.0), abs=0.15)
    assert quat_to_euler(rig.truth.attitude_wxyz)[2] == pytest.approx(math.radians(90), abs=0.05)


def test_mavsdk_position_mask_with_nan_fields(rig: SimRig) -> None:
    airborne(rig)
    source = raw(position_target(MASK_POSITION, p=(3.0, 2.0, -3.0), yaw=0.0))
    rig.start_offboard(source)
    rig.run(8.0, source)
    assert rig.truth.position_ned_m == pytest.approx((3.0, 2.0, -3.0), abs=0.15)


def test_velocity_setpoint_north_one_metre_per_second(rig: SimRig) -> None:
    airborne(rig)
    source = raw(position_target(MASK_VELOCITY, v=(1.0, 0.0, 0.0), yaw=0.0))
    rig.start_offboard(source)
    rig.run(2.0, source)
    v_early = rig.truth.velocity_ned_m_s[0]
    # PX4's velocity PID (MPC_XY_VEL_P_ACC 1.8, I 0.4) against SIH's 1 N/(m/s) drag on 1 kg: P + drag reach
    # ~80 % at once and the integrator closes the rest with tau ~ (P + drag) / I = 7 s.
    assert 0.6 < v_early < 1.0
    rig.run(13.0, source)
    v = rig.truth.velocity_ned_m_s
    assert v[0] == pytest.approx(1.0, abs=0.06) and v[0] > v_early and abs(v[1]) < 0.05 and abs(v[2]) < 0.05
    assert rig.altitude_m == pytest.approx(3.0, abs=0.3)


def test_velocity_in_body_ned_is_rotated_by_yaw(rig: SimRig) -> None:
    airborne(rig)
    rig.start_offboard(PositionTarget(position_ned_m=rig.truth.position_ned_m, yaw_rad=math.radians(90)))
    rig.run(4.0, PositionTarget(position_ned_m=rig.truth.position_ned_m, yaw_rad=math.radians(90)))
    forward = raw(position_target(1479, v=(1.0, 0.0, 0.0), frame=M.MAV_FRAME_BODY_NED))  # MAVSDK velocity_body
    rig.run(4.0, forward)
    v = rig.truth.velocity_ned_m_s
    assert 0.7 < v[1] < 1.05 and abs(v[0]) < 0.1  # facing east: forward is east


def test_acceleration_setpoint(rig: SimRig) -> None:
    airborne(rig, 5.0)
    rig.start_offboard(hold_here(rig))
    source = raw(position_target(MASK_ACCELERATION, a=(1.0, 0.0, 0.0)))
    v0 = rig.truth.velocity_ned_m_s[0]
    rig.run(2.0, source)
    # PX4 tilts for the commanded 1 m/s^2 in still air; drag k then gives v = (a m / k)(1 - exp(-k t / m)).
    m, k = rig.vehicle.airframe.mass_kg, rig.vehicle.airframe.drag.linear_n_s_m[0]
    expected = 1.0 * m / k * (1.0 - math.exp(-k * 2.0 / m))
    assert rig.truth.velocity_ned_m_s[0] - v0 == pytest.approx(expected, abs=0.12)
    assert rig.altitude_m == pytest.approx(5.0, abs=0.5)  # zero vertical acceleration: hover thrust


def test_position_plus_velocity_tracks_a_moving_point(rig: SimRig) -> None:
    airborne(rig)
    p0 = rig.truth.position_ned_m
    t0 = rig.now + 0.5  # start_offboard streams for 0.5 s first

    def moving(r: SimRig) -> Any:
        s = max(0.0, r.now - t0)
        return position_target(MASK_POS_VEL, p=(p0[0] + 1.0 * s, p0[1], -3.0), v=(1.0, 0.0, 0.0))

    source = raw(moving)
    rig.start_offboard(source)
    rig.run(6.0, source)
    expected_n = p0[0] + (rig.now - t0)
    assert rig.truth.position_ned_m[0] == pytest.approx(expected_n, abs=0.3)
    assert rig.truth.velocity_ned_m_s[0] == pytest.approx(1.0, abs=0.1)


def test_attitude_pitch_down_with_hover_thrust_accelerates_north(rig: SimRig) -> None:
    airborne(rig, 5.0)
    rig.start_offboard(hold_here(rig))
    q = euler_to_quat(0.0, math.radians(-10.0), 0.0)
    thrust = hover_thrust(rig)
    source = raw(attitude_target(q, thrust))  # MAVSDK set_attitude: mask 7
    rig.run(0.5, source)
    v_half = rig.truth.velocity_ned_m_s[0]
    rig.run(4.5, source)
    v = rig.truth.velocity_ned_m_s
    assert quat_to_euler(rig.truth.attitude_wxyz)[1] == pytest.approx(math.radians(-10.0), abs=math.radians(1.0))
    # Thrust m g tilted 10 deg gives g tan(10 deg) = 1.73 m/s^2 forward; drag k v balances it at m g tan / k.
    m, k = rig.vehicle.airframe.mass_kg, rig.vehicle.airframe.drag.linear_n_s_m[0]
    terminal = m * 9.81 * math.tan(math.radians(10.0)) / k
    assert 0.1 < v_half < v[0] and v[0] == pytest.approx(terminal, rel=0.12)
    assert abs(v[1]) < 0.2
    assert rig.altitude_m > 3.5  # only cos(10 deg) of the weight is carried: a slow sink


def test_body_rates_with_thrust(rig: SimRig) -> None:
    airborne(rig, 5.0)
    rig.start_offboard(hold_here(rig))
    thrust = hover_thrust(rig)
    rig.run(0.5, raw(attitude_target(LEVEL, thrust, mask=128, rates=(0.5, 0.0, 0.0))))  # MAVSDK set_attitude_rate
    roll = quat_to_euler(rig.truth.attitude_wxyz)[0]
    assert roll == pytest.approx(0.25, abs=0.08)
    rig.run(0.3, raw(attitude_target(LEVEL, thrust, mask=128, rates=(0.0, 0.0, 0.0))))
    assert quat_to_euler(rig.truth.attitude_wxyz)[0] == pytest.approx(roll, abs=0.08)  # zero rate holds the angle
    assert rig.truth.velocity_ned_m_s[1] > 0.3  # rolled right: drifting east
    assert rig.mode() == FlightMode.OFFBOARD
    # PX4: rates-only offboard has no attitude control flag, so base_mode drops STABILIZE.
    assert build("HEARTBEAT", rig.vehicle.snapshot()).base_mode == 129
    rig.run(0.1, raw(attitude_target(LEVEL, thrust)))
    assert build("HEARTBEAT", rig.vehicle.snapshot()).base_mode == 145


def test_quaternion_normalised_within_tolerance_rejected_beyond(rig: SimRig) -> None:
    airborne(rig, 5.0)
    rig.start_offboard(hold_here(rig))
    thrust = hover_thrust(rig)
    q = euler_to_quat(math.radians(8.0), 0.0, 0.0)
    rejected = rig.vehicle.counters.setpoints_rejected
    rig.run(1.0, raw(attitude_target(tuple(1.05 * c for c in q), thrust)))
    assert rig.vehicle.counters.setpoints_rejected == rejected
    assert quat_to_euler(rig.truth.attitude_wxyz)[0] == pytest.approx(math.radians(8.0), abs=math.radians(1.0))
    rig.run(0.4, raw(attitude_target(tuple(1.5 * c for c in q), thrust)))
    assert rig.vehicle.counters.setpoints_rejected - rejected >= 19
    assert any("quaternion norm" in t for t in rig.statustexts(rig.now - 0.5))


# Invalid setpoints ---------------------------------------------------------------------------
INVALID = [
    pytest.param(lambda: attitude_target((NAN, 0, 0, 0), 0.5), "non-finite quaternion", id="nan-quaternion"),
    pytest.param(lambda: attitude_target(LEVEL, math.inf), "thrust", id="inf-thrust"),
    pytest.param(lambda: attitude_target(LEVEL, 1.7), "thrust", id="thrust-above-1"),
    pytest.param(lambda: attitude_target(LEVEL, -0.2), "thrust", id="negative-thrust"),
    pytest.param(
        lambda: attitude_target(LEVEL, 0.5, mask=128, rates=(NAN, 0, 0)), "non-finite body rates", id="nan-rates"
    ),
    pytest.param(lambda: attitude_target(LEVEL, 0.5, mask=7 | 64), "THROTTLE_IGNORE", id="no-thrust"),
    pytest.param(lambda: position_target(MASK_POSITION, p=(NAN, 0.0, -3.0)), "non-finite position", id="nan-position"),
    pytest.param(
        lambda: position_target(MASK_VELOCITY, v=(math.inf, 0.0, 0.0)), "non-finite velocity", id="inf-velocity"
    ),
    pytest.param(lambda: position_target(MASK_POSITION, p=(1.0, 0.0, -3.0), yaw=NAN), "non-finite yaw", id="nan-yaw"),
    pytest.param(
        lambda: position_target(MASK_POSITION, p=(1.0, 0.0, -3.0), frame=M.MAV_FRAME_GLOBAL_INT),
        "coordinate frame",
        id="unsupported-frame",
    ),
    pytest.param(lambda: position_target(0xFFF, p=(1.0, 0.0, -3.0)), "no position", id="everything-ignored"),
]


@pytest.mark.parametrize(("make", "reason"), INVALID)
def test_invalid_setpoints_are_rejected_and_are_not_proof_of_life(rig: SimRig, make: Any, reason: str) -> None:
    msg = make()  # type: ignore[operator]
    rig.run(0.5, raw(msg))
    c = rig.vehicle.counters
    assert c.setpoints_rejected >= 24 and c.setpoints_accepted == 0
    assert len(c.rejection_reasons) == 1 and sum(c.rejection_reasons.values()) == c.setpoints_rejected
    texts = [t for t in rig.statustexts() if "setpoint rejected" in t]
    assert len(texts) == 1 and reason in texts[0]  # announced with its detail, 1 per second per category
    assert rig.set_mode(FlightMode.OFFBOARD, raw(msg)).result == TEMP_REJECTED


@pytest.mark.parametrize(("make", "reason"), INVALID[:3] + INVALID[6:8])
def test_invalid_setpoints_in_flight_lead_to_the_failsafe_not_to_a_crash(
    make_rig,
    make: Any,  # type: ignore[no-untyped-def]
    reason: str,
) -> None:
    rig = make_rig({"COM_FAIL_ACT_T": 0.0, "NAV_RCL_ACT": 1})  # straight to Hold
    airborne(rig)
    rig.start_offboard(hold_here(rig))
    switched_at = rig.now
    assert rig.wait_until(lambda: rig.mode() != FlightMode.OFFBOARD, 2.0, raw(make()))  # type: ignore[operator]
    assert rig.now - switched_at == pytest.approx(1.0, abs=0.05)  # COM_OF_LOSS_T after the last valid one
    assert rig.mode() == FlightMode.HOLD
    rig.run(3.0, raw(make()))  # type: ignore[operator]
    assert rig.altitude_m == pytest.approx(3.0, abs=0.3) and math.hypot(*rig.truth.velocity_ned_m_s) < 0.3


def test_attitude_without_thrust_does_not_keep_offboard_alive(make_rig) -> None:  # type: ignore[no-untyped-def]
    rig = make_rig({"COM_FAIL_ACT_T": 0.0, "NAV_RCL_ACT": 1})
    airborne(rig)
    thrust = hover_thrust(rig)
    rig.start_offboard(raw(attitude_target(LEVEL, thrust)))
    t_last_valid = rig.now
    no_thrust = raw(attitude_target(LEVEL, thrust, mask=7 | 64))
    assert rig.wait_until(lambda: rig.mode() != FlightMode.OFFBOARD, 2.0, no_thrust)
    assert rig.now - t_last_valid == pytest.approx(1.0, abs=0.05)


def test_setpoints_for_another_system_or_component_are_ignored(rig: SimRig) -> None:
    for target in ((2, 1), (1, 2), (7, 0)):
        rig.run(0.3, raw(position_target(MASK_POSITION, p=(0.0, 0.0, -2.0), target=target)))
    assert rig.vehicle.counters.foreign_target >= 42 and rig.vehicle.counters.setpoints_accepted == 0
    assert rig.set_mode(FlightMode.OFFBOARD).result == TEMP_REJECTED
    rig.run(0.3, raw(position_target(MASK_POSITION, p=(0.0, 0.0, -2.0), target=(0, 0))))  # broadcast counts
    assert rig.vehicle.counters.setpoints_accepted >= 14


# Loss of the stream --------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("params", "sequence"),
    [
        pytest.param({}, [FlightMode.HOLD, FlightMode.RTL], id="default-hold-then-return"),
        pytest.param({"COM_FAIL_ACT_T": 0.0}, [FlightMode.RTL], id="return-at-once"),
        pytest.param({"COM_OBL_RC_ACT": 4, "COM_FAIL_ACT_T": 0.0}, [FlightMode.LAND], id="land"),
        pytest.param({"COM_OBL_RC_ACT": 5}, [FlightMode.HOLD], id="hold"),
        pytest.param({"NAV_RCL_ACT": 3, "COM_FAIL_ACT_T": 1.0}, [FlightMode.HOLD, FlightMode.LAND], id="rc-loss-land"),
        pytest.param(
            {"COM_OF_LOSS_T": 0.3, "COM_OBL_RC_ACT": 3}, [FlightMode.HOLD, FlightMode.RTL], id="short-timeout-return"
        ),
    ],
)
def test_stream_loss_leaves_offboard_within_com_of_loss_t_and_does_not_crash(
    make_rig,
    params: dict[str, float],
    sequence: list[FlightMode],  # type: ignore[no-untyped-def]
) -> None:
    rig = make_rig({"RTL_RETURN_ALT": 5.0, **params})
    airborne(rig, 4.0)
    target = PositionTarget(position_ned_m=(6.0, 0.0, -4.0), yaw_rad=0.0)
    rig.start_offboard(target)
    rig.run(5.0, target)
    last_setpoint = rig.now - 0.02
    loss_t = float(rig.vehicle.params.get("COM_OF_LOSS_T"))
    fail_act_t = float(rig.vehicle.params.get("COM_FAIL_ACT_T"))
    assert rig.wait_until(lambda: rig.mode() != FlightMode.OFFBOARD, loss_t + 0.5)
    left_after = rig.now - last_setpoint
    print(f"\nleft OFFBOARD {left_after:.3f} s after the last setpoint (COM_OF_LOSS_T {loss_t:g} s)")
    assert loss_t - 0.03 <= left_after <= loss_t + 0.03, left_after
    assert any("offboard control lost" in t for t in rig.statustexts(rig.now - 0.1))
    modes = [rig.mode()]
    track = {"min_alt": rig.altitude_m, "max_descent": 0.0, "final_since": math.inf}

    def observe() -> bool:
        if rig.mode() != modes[-1]:
            modes.append(rig.mode())
            if len(sequence) == 2 and modes == sequence:  # the action after COM_FAIL_ACT_T in Hold
                assert rig.now - last_setpoint == pytest.approx(loss_t + fail_act_t, abs=0.05)
        if not rig.vehicle.control.landed:
            track["min_alt"] = min(track["min_alt"], rig.altitude_m)
            track["max_descent"] = max(track["max_descent"], rig.truth.velocity_ned_m_s[2])
        if len(modes) >= len(sequence) and track["final_since"] == math.inf:
            track["final_since"] = rig.now
        if sequence[-1] == FlightMode.HOLD:
            return rig.now - track["final_since"] > 3.0  # watched it hover
        if sequence[-1] == FlightMode.RTL:  # home and coming down
            return math.hypot(*rig.truth.position_ned_m[:2]) < 1.0 and rig.altitude_m < 3.0
        return not rig.vehicle.commander.armed  # landed and auto-disarmed

    assert rig.wait_until(observe, fail_act_t + 20.0, rate_hz=20.0), (modes, rig.truth.position_ned_m)
    assert modes[: len(sequence)] == sequence, modes
    assert track["max_descent"] < 2.0  # PX4 land/return descent speeds, never a fall
    if sequence[-1] == FlightMode.HOLD:
        assert rig.vehicle.commander.armed and track["min_alt"] > 3.5  # still hovering


ABSURD = {  # finite, so they pass the decoders (PX4 has no bound either; the companion must bound its outputs)
    "huge-rates": lambda th: attitude_target(LEVEL, th, mask=128, rates=(3.4e38, -1e30, 1e9)),
    "huge-velocity": lambda th: position_target(MASK_VELOCITY, v=(-4.4e18, 65536.5, -3.5e30)),
    "huge-acceleration": lambda th: position_target(MASK_ACCELERATION, a=(4.3e26, 0.0, 3.4e38)),
    "far-position": lambda th: position_target(MASK_POSITION, p=(1e9, 0.0, -10.0)),
}


def test_absurd_but_finite_setpoints_keep_the_state_finite_and_the_vehicle_recovers(rig: SimRig) -> None:
    airborne(rig, 10.0)
    rig.start_offboard(hold_here(rig))
    for name, make in ABSURD.items():
        rig.run(0.3, raw(make(hover_thrust(rig))))
        t = rig.truth
        assert all(math.isfinite(c) for c in (*t.position_ned_m, *t.velocity_ned_m_s, *t.attitude_wxyz)), name
        rig.run(4.0, PositionTarget(position_ned_m=(0.0, 0.0, -10.0), yaw_rad=0.0))
        assert rig.truth.position_ned_m == pytest.approx((0.0, 0.0, -10.0), abs=0.5), name
        assert rig.mode() == FlightMode.OFFBOARD
