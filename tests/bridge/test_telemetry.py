from __future__ import annotations

import math

import pytest
from fake_px4 import wire
from hypothesis import given
from hypothesis import strategies as st

from mavlink_bridge.frames import euler_to_quat
from mavlink_bridge.mavlink import MAV_SYS_STATUS_PREARM_CHECK, mavlink2
from mavlink_bridge.px4_mode import base_mode_of, custom_mode_of
from mavlink_bridge.telemetry import Telemetry
from mavlink_bridge.types import Address, FlightMode, LandedState

M = mavlink2

# HEARTBEAT.custom_mode values as PX4 sends them (facts file §1).
PX4_MODES = [
    (50593792, FlightMode.HOLD),
    (33816576, FlightMode.TAKEOFF),
    (100925440, FlightMode.LAND),
    (84148224, FlightMode.RTL),
    (67371008, FlightMode.MISSION),
    (393216, FlightMode.OFFBOARD),
    (196608, FlightMode.POSCTL),
    (131072, FlightMode.ALTCTL),
    (65536, FlightMode.MANUAL),
    (458752, FlightMode.STABILIZED),
    (327680, FlightMode.ACRO),
    (4 << 16, FlightMode.MISSION),  # AUTO with sub 0 is Mission in PX4's commander
    (10 << 16, FlightMode.UNKNOWN),  # TERMINATION has no FlightMode
]


def heartbeat(base_mode: int, custom_mode: int, autopilot: int = M.MAV_AUTOPILOT_PX4) -> object:
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, autopilot, base_mode, custom_mode, 3, 3)


def feed(tel: Telemetry, msg: object, now_s: float = 0.0, src: tuple[int, int] = (1, 1)) -> bool:
    return tel.handle(wire(msg, *src), now_s)


def test_accessors_are_none_until_data_arrives() -> None:
    tel = Telemetry()
    assert tel.state is None and tel.status is None and tel.battery is None and tel.home is None
    assert tel.health is None and tel.global_position is None and tel.attitude_target is None
    assert tel.vehicle_time_s is None and tel.last_seen_s("HEARTBEAT") is None and tel.count("HEARTBEAT") == 0


def test_state_merges_local_position_and_quaternion() -> None:
    tel = Telemetry()
    feed(tel, M.MAVLink_local_position_ned_message(2000, 1.0, -2.0, -3.0, 0.5, 0.25, -0.125))
    assert tel.state is None  # no attitude yet
    q = euler_to_quat(0.1, -0.2, 1.5)
    feed(tel, M.MAVLink_attitude_quaternion_message(2010, *q, 0.01, 0.02, 0.03, [0, 0, 0, 0]))
    state = tel.state
    assert state is not None
    assert state.position_ned_m == (1.0, -2.0, -3.0)
    assert state.velocity_ned_m_s == (0.5, 0.25, -0.125)
    assert state.attitude_wxyz == pytest.approx(q, abs=1e-6)  # float32 on the wire
    assert state.body_rates_frd_rad_s == pytest.approx((0.01, 0.02, 0.03), abs=1e-7)
    assert state.time_s == pytest.approx(2.0)  # the older part's stamp
    assert tel.vehicle_time_s == pytest.approx(2.01)


@pytest.mark.parametrize(("custom_mode", "mode"), PX4_MODES)
def test_mode_decode_for_every_px4_mode_value(custom_mode: int, mode: FlightMode) -> None:
    tel = Telemetry()
    feed(tel, heartbeat(M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_SAFETY_ARMED, custom_mode), 3.0)
    status = tel.status
    assert status is not None
    assert status.mode is mode
    assert status.armed
    assert status.time_s == 3.0


@given(st.sampled_from([m for m in FlightMode if m is not FlightMode.UNKNOWN]), st.booleans())
def test_mode_and_armed_round_trip_through_heartbeat(mode: FlightMode, armed: bool) -> None:
    tel = Telemetry()
    feed(tel, heartbeat(base_mode_of(mode, armed), custom_mode_of(mode)))
    assert tel.status is not None
    assert (tel.status.mode, tel.status.armed) == (mode, armed)


def test_mode_ignored_without_custom_mode_flag() -> None:
    tel = Telemetry()
    feed(tel, heartbeat(M.MAV_MODE_FLAG_SAFETY_ARMED, 393216))
    assert tel.status is not None and tel.status.mode is FlightMode.UNKNOWN and tel.status.armed


def test_only_the_autopilot_counts() -> None:
    tel = Telemetry(Address(1, 1))
    assert not feed(tel, heartbeat(1, 393216), src=(255, 190))  # a GCS
    assert not feed(tel, heartbeat(1, 393216), src=(1, 191))  # ourselves / another component
    assert not feed(tel, M.MAVLink_local_position_ned_message(1, 9, 9, 9, 0, 0, 0), src=(2, 1))
    assert tel.status is None and tel.count("HEARTBEAT") == 0 and tel.foreign_messages == 3
    feed(tel, M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
    assert tel.status is None  # an autopilot-INVALID heartbeat is not vehicle status


def test_landed_state_and_in_air() -> None:
    tel = Telemetry()
    feed(tel, heartbeat(1, 393216))
    for value, in_air in [(1, False), (3, True), (2, True), (4, True), (0, False), (9, False)]:
        feed(tel, M.MAVLink_extended_sys_state_message(0, value))
        assert tel.status is not None and tel.status.in_air is in_air
    assert tel.status is not None and tel.status.landed_state is LandedState.UNDEFINED  # unknown value 9


def test_battery_status_and_sys_status_fallback() -> None:
    tel = Telemetry()
    sys_status = M.MAVLink_sys_status_message(0, 0, 0, 0, 12600, 150, 80, 0, 0, 0, 0, 0, 0)
    feed(tel, sys_status)
    assert tel.battery is not None
    assert (tel.battery.voltage_v, tel.battery.current_a, tel.battery.remaining_fraction) == pytest.approx(
        (12.6, 1.5, 0.8)
    )
    cells = [4100, 4100, 4000] + [65535] * 7
    feed(tel, M.MAVLink_battery_status_message(0, 0, 0, 2500, cells, -1, 0, 0, 55, 0, 0, [0, 0, 0, 0], 0, 0))
    assert tel.battery.voltage_v == pytest.approx(12.2)
    assert math.isnan(tel.battery.current_a)
    assert tel.battery.remaining_fraction == pytest.approx(0.55)
    feed(tel, sys_status)  # once BATTERY_STATUS was seen, SYS_STATUS no longer overrides it
    assert tel.battery.voltage_v == pytest.approx(12.2)


def test_health_bits_as_mavsdk_reads_them() -> None:
    tel = Telemetry()
    gyro, accel, mag, gps = 1, 2, 4, 32
    rc = M.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
    present = gyro | accel | mag | gps | rc
    health = gyro | accel | mag | gps | MAV_SYS_STATUS_PREARM_CHECK
    feed(tel, M.MAVLink_sys_status_message(present, present, health, 0, 65535, -1, -1, 0, 0, 0, 0, 0, 0))
    h = tel.health
    assert h is not None
    assert h.gyro_ok and h.accel_ok and h.mag_ok and h.global_position_ok and h.local_position_ok
    assert h.is_armable and not h.rc_ok
    assert not h.home_position_ok and not h.all_ok
    assert tel.battery is not None and math.isnan(tel.battery.voltage_v)
    feed(tel, M.MAVLink_home_position_message(473977420, 85455940, 488000, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0, 0))
    assert tel.health is not None and tel.health.all_ok
    feed(tel, M.MAVLink_sys_status_message(present, present, gyro | accel, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0))
    assert tel.health is not None and not tel.health.is_armable and not tel.health.mag_ok


def test_home_and_global_position_units() -> None:
    tel = Telemetry()
    feed(
        tel, M.MAVLink_home_position_message(473977420, 85455940, 488123, 1.0, 2.0, 3.0, [1, 0, 0, 0], 0, 0, 0, 0), 7.0
    )
    home = tel.home
    assert home is not None and home.time_s == 7.0
    assert (home.position.latitude_deg, home.position.longitude_deg) == pytest.approx((47.397742, 8.545594), abs=1e-7)
    assert home.position.altitude_amsl_m == pytest.approx(488.123)
    assert home.local_ned_m == (1.0, 2.0, 3.0)
    feed(tel, M.MAVLink_global_position_int_message(5000, 473977420, 85455940, 490500, 2500, 150, -20, 5, 65535))
    gp = tel.global_position
    assert gp is not None
    assert gp.relative_altitude_m == pytest.approx(2.5) and gp.position.altitude_amsl_m == pytest.approx(490.5)
    assert gp.velocity_ned_m_s == pytest.approx((1.5, -0.2, 0.05))
    assert math.isnan(gp.heading_deg)


def test_attitude_target_feedback() -> None:
    tel = Telemetry()
    feed(tel, M.MAVLink_attitude_target_message(1500, 0, [1, 0, 0, 0], 0.1, 0.2, 0.3, 0.55))
    at = tel.attitude_target
    assert at is not None
    assert at.time_s == 1.5 and at.thrust_normalized == pytest.approx(0.55) and at.attitude_wxyz == (1, 0, 0, 0)
    assert at.body_rates_frd_rad_s == pytest.approx((0.1, 0.2, 0.3))


def test_statustext_log_is_bounded_and_reassembles_chunks() -> None:
    tel = Telemetry(statustext_maxlen=3)
    for i in range(5):
        feed(tel, M.MAVLink_statustext_message(6, f"msg {i}".encode(), 0, 0), float(i))
    assert [t.text for t in tel.status_texts] == ["msg 2", "msg 3", "msg 4"]
    first = "x" * 50
    feed(tel, M.MAVLink_statustext_message(4, first.encode(), 7, 0), 9.0)
    feed(tel, M.MAVLink_statustext_message(4, b"tail", 7, 1), 9.0)
    time_s, severity, text = tel.status_texts[-1]
    assert (time_s, severity, text) == (9.0, 4, first + "tail")


def test_odometry_with_body_velocity_is_rotated_to_ned() -> None:
    tel = Telemetry()
    q = euler_to_quat(0.0, 0.0, math.pi / 2)  # facing east
    msg = M.MAVLink_odometry_message(
        3_000_000, M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_FRD, 1.0, 2.0, -3.0, list(q), 2.0, 0.0, 0.0,
        0.0, 0.0, 0.1, [math.nan] * 21, [math.nan] * 21, 0, 1, 100,
    )  # fmt: skip
    feed(tel, msg)
    state = tel.state
    assert state is not None
    assert state.velocity_ned_m_s == pytest.approx((0.0, 2.0, 0.0), abs=1e-6)  # forward = east
    assert state.position_ned_m == (1.0, 2.0, -3.0) and state.time_s == 3.0


@pytest.mark.parametrize(
    ("child_frame", "expected"),
    [(1, (2.0, 0.0, 0.0)), (20, (0.0, 2.0, 0.0)), (8, (0.0, 2.0, 0.0)), (4, None)],  # 4: ENU is not accepted
)
def test_odometry_velocity_frames(child_frame: int, expected: tuple[float, float, float] | None) -> None:
    tel = Telemetry()
    q = euler_to_quat(0.0, 0.0, math.pi / 2)
    msg = M.MAVLink_odometry_message(
        1_000_000, 18, child_frame, 0.0, 0.0, 0.0, list(q), 2.0, 0.0, 0.0,
        0.0, 0.0, 0.0, [math.nan] * 21, [math.nan] * 21, 0, 1, 100,
    )  # fmt: skip
    feed(tel, msg)
    if expected is None:
        assert tel.state is None
    else:
        assert tel.state is not None and tel.state.velocity_ned_m_s == pytest.approx(expected, abs=1e-6)


def test_attitude_euler_is_used_only_without_quaternion() -> None:
    tel = Telemetry()
    feed(tel, M.MAVLink_local_position_ned_message(100, 0, 0, 0, 0, 0, 0))
    feed(tel, M.MAVLink_attitude_message(100, 0.0, 0.0, 1.0, 0, 0, 0))
    assert tel.state is not None and tel.state.attitude_wxyz == pytest.approx(euler_to_quat(0, 0, 1.0), abs=1e-6)
    feed(tel, M.MAVLink_attitude_quaternion_message(110, 1, 0, 0, 0, 0, 0, 0, [0, 0, 0, 0]))
    feed(tel, M.MAVLink_attitude_message(120, 0.0, 0.0, 1.0, 0, 0, 0))
    assert tel.state is not None and tel.state.attitude_wxyz == (1.0, 0.0, 0.0, 0.0)


def test_vehicle_time_tracks_latest_stamp_and_detects_reboot() -> None:
    tel = Telemetry()
    feed(tel, M.MAVLink_attitude_message(10_000, 0, 0, 0, 0, 0, 0))
    feed(tel, M.MAVLink_local_position_ned_message(9_990, 0, 0, 0, 0, 0, 0))  # slightly older stream: jitter
    assert tel.vehicle_time_s == 10.0 and tel.vehicle_reboots == 0
    feed(tel, M.MAVLink_home_position_message(0, 0, 0, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0, 1_000_000))  # old stamp
    assert tel.vehicle_time_s == 10.0
    feed(tel, M.MAVLink_attitude_message(500, 0, 0, 0, 0, 0, 0))
    assert tel.vehicle_time_s == 0.5 and tel.vehicle_reboots == 1


def test_counts_and_last_seen() -> None:
    tel = Telemetry()
    for t in (1.0, 2.0, 3.5):
        feed(tel, heartbeat(1, 393216), t)
    assert tel.count("HEARTBEAT") == 3 and tel.last_seen_s("HEARTBEAT") == 3.5 and tel.last_message_s == 3.5
    assert tel.message_counts == {"HEARTBEAT": 3}
