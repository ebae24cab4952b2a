"""Telemetry builders: every message packs and parses, and carries PX4's field conventions."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mavlink_bridge.frames import euler_to_quat, quat_conjugate, quat_rotate, quat_to_euler
from mavlink_bridge.geo import ned_to_geo
from mavlink_bridge.mavlink import MAV_SYS_STATUS_PREARM_CHECK, new_codec
from mavlink_bridge.mavlink import mavlink2 as M
from mavlink_bridge.px4_mode import base_mode_of, custom_mode_of
from mavlink_bridge.types import FlightMode, GeoPoint, LandedState
from plant_sitl.server.streams import STREAMABLE
from plant_sitl.server.telemetry_messages import CAPABILITIES, VehicleSnapshot, autopilot_version, build

BUILT = sorted((STREAMABLE - {"TIMESYNC"}) | {"AUTOPILOT_VERSION"})
HOME = GeoPoint(47.397742, 8.545594, 488.0)


def wire(msg: Any) -> Any:
    out = new_codec(255, 190).parse_buffer(msg.pack(new_codec(1, 1)))
    assert out is not None and len(out) == 1
    assert out[0].get_type() == msg.get_type()
    return out[0]


def flying(**overrides: Any) -> VehicleSnapshot:
    values: dict[str, Any] = {
        "time_s": 12.345,
        "position_ned_m": (10.0, -5.0, -20.0),
        "velocity_ned_m_s": (1.0, 2.0, -0.5),
        "attitude_wxyz": euler_to_quat(0.1, -0.2, 2.0),
        "body_rates_frd_rad_s": (0.01, -0.02, 0.3),
        "armed": True,
        "mode": FlightMode.OFFBOARD,
        "landed_state": LandedState.IN_AIR,
        "system_status": M.MAV_STATE_ACTIVE,
        "home": HOME,
        "thrust_target": 0.55,
    }
    values.update(overrides)
    return VehicleSnapshot(**values)


@pytest.mark.parametrize("name", BUILT)
def test_every_builder_packs_and_parses(name: str) -> None:
    for snapshot in (VehicleSnapshot(time_s=0.0), flying()):
        msg = build(name, snapshot)
        assert msg is not None
        wire(msg)


def test_unknown_name_builds_nothing() -> None:
    assert build("NOT_A_MESSAGE", VehicleSnapshot(time_s=0.0)) is None
    assert build("TIMESYNC", VehicleSnapshot(time_s=0.0)) is None


@pytest.mark.parametrize(
    ("mode", "armed"),
    [
        (FlightMode.HOLD, False),
        (FlightMode.HOLD, True),
        (FlightMode.OFFBOARD, True),
        (FlightMode.RTL, True),
        (FlightMode.LAND, True),
        (FlightMode.TAKEOFF, True),
        (FlightMode.POSCTL, False),
        (FlightMode.MISSION, True),
    ],
)
def test_heartbeat_base_and_custom_mode(mode: FlightMode, armed: bool) -> None:
    hb = wire(build("HEARTBEAT", VehicleSnapshot(time_s=0.0, mode=mode, armed=armed)))
    assert hb.type == M.MAV_TYPE_QUADROTOR and hb.autopilot == M.MAV_AUTOPILOT_PX4
    assert hb.base_mode == base_mode_of(mode, armed)
    assert hb.custom_mode == custom_mode_of(mode)
    assert bool(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED) is armed
    assert hb.mavlink_version == 3


def test_heartbeat_px4_values() -> None:
    hb = wire(build("HEARTBEAT", VehicleSnapshot(time_s=0.0)))
    assert (hb.base_mode, hb.custom_mode, hb.system_status) == (29, 50593792, M.MAV_STATE_STANDBY)
    hb = wire(build("HEARTBEAT", flying()))
    assert (hb.base_mode, hb.custom_mode, hb.system_status) == (145, 393216, M.MAV_STATE_ACTIVE)


def test_attitude_quaternion_is_w_first() -> None:
    q = (0.7, 0.1, -0.5, 0.5)
    n = math.sqrt(sum(c * c for c in q))
    q = tuple(c / n for c in q)  # type: ignore[assignment]
    msg = wire(build("ATTITUDE_QUATERNION", flying(attitude_wxyz=q)))
    got = (msg.q1, msg.q2, msg.q3, msg.q4)
    assert all(math.isclose(a, b, abs_tol=1e-7) for a, b in zip(got, q, strict=True))
    assert (msg.rollspeed, msg.pitchspeed) == pytest.approx((0.01, -0.02), abs=1e-7)
    assert msg.time_boot_ms == 12345


def test_attitude_euler_matches_the_quaternion() -> None:
    s = flying()
    msg = wire(build("ATTITUDE", s))
    assert (msg.roll, msg.pitch, msg.yaw) == pytest.approx(quat_to_euler(s.attitude_wxyz), abs=1e-6)
    assert msg.yawspeed == pytest.approx(0.3, abs=1e-7)


def test_global_position_int_relative_alt_is_minus_z_in_mm() -> None:
    s = flying()
    msg = wire(build("GLOBAL_POSITION_INT", s))
    assert msg.relative_alt == 20_000
    assert msg.alt == round((HOME.altitude_amsl_m + 20.0) * 1000)
    g = ned_to_geo(s.position_ned_m, HOME)
    assert msg.lat == round(g.latitude_deg * 1e7) and msg.lon == round(g.longitude_deg * 1e7)
    assert (msg.vx, msg.vy, msg.vz) == (100, 200, -50)  # cm/s
    assert msg.hdg == round(math.degrees(2.0) * 100)
    assert 0 <= wire(build("GLOBAL_POSITION_INT", flying(attitude_wxyz=euler_to_quat(0, 0, -0.5)))).hdg < 36000


def test_local_position_ned_passes_through() -> None:
    msg = wire(build("LOCAL_POSITION_NED", flying()))
    assert (msg.x, msg.y, msg.z) == pytest.approx((10.0, -5.0, -20.0))
    assert (msg.vx, msg.vy, msg.vz) == pytest.approx((1.0, 2.0, -0.5))


def test_odometry_velocity_is_in_the_body_frame() -> None:
    s = flying()
    msg = wire(build("ODOMETRY", s))
    assert msg.frame_id == M.MAV_FRAME_LOCAL_NED and msg.child_frame_id == M.MAV_FRAME_BODY_FRD
    v_body = quat_rotate(quat_conjugate(s.attitude_wxyz), s.velocity_ned_m_s)
    assert (msg.vx, msg.vy, msg.vz) == pytest.approx(v_body, abs=1e-6)
    assert quat_rotate(s.attitude_wxyz, (msg.vx, msg.vy, msg.vz)) == pytest.approx(s.velocity_ned_m_s, abs=1e-5)
    assert list(msg.q) == pytest.approx(list(s.attitude_wxyz), abs=1e-7)
    assert math.isnan(msg.pose_covariance[0])  # unknown covariance
    assert msg.time_usec == 12_345_000


@pytest.mark.parametrize("can_arm", [True, False])
def test_sys_status_prearm_bit_only_when_can_arm(can_arm: bool) -> None:
    msg = wire(build("SYS_STATUS", VehicleSnapshot(time_s=0.0, can_arm=can_arm)))
    assert msg.onboard_control_sensors_present & MAV_SYS_STATUS_PREARM_CHECK
    assert bool(msg.onboard_control_sensors_health & MAV_SYS_STATUS_PREARM_CHECK) is can_arm
    # MAVSDK's health flags: gyro, accel, mag, GPS present and healthy.
    for bit in (
        M.MAV_SYS_STATUS_SENSOR_3D_GYRO,
        M.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
        M.MAV_SYS_STATUS_SENSOR_3D_MAG,
        M.MAV_SYS_STATUS_SENSOR_GPS,
    ):
        assert msg.onboard_control_sensors_present & bit and msg.onboard_control_sensors_health & bit


def test_sys_status_and_battery_units() -> None:
    s = VehicleSnapshot(time_s=0.0, battery_voltage_v=15.2, battery_remaining=0.42, battery_current_a=12.5)
    sys_status = wire(build("SYS_STATUS", s))
    assert sys_status.voltage_battery == 15200 and sys_status.battery_remaining == 42
    assert sys_status.current_battery == 1250  # cA
    battery = wire(build("BATTERY_STATUS", s))
    cells = [v for v in battery.voltages if v != 65535]
    assert sum(cells) == 15200  # MAVSDK sums voltages[] until 65535
    assert battery.battery_remaining == 42 and battery.current_battery == 1250


@pytest.mark.parametrize("landed", list(LandedState))
def test_extended_sys_state_landed_state(landed: LandedState) -> None:
    assert wire(build("EXTENDED_SYS_STATE", VehicleSnapshot(time_s=0.0, landed_state=landed))).landed_state == landed


def test_attitude_target_echoes_the_setpoint() -> None:
    q = euler_to_quat(0.0, 0.1, 0.2)
    msg = wire(build("ATTITUDE_TARGET", flying(attitude_target_wxyz=q, attitude_target_rates=(0.1, 0.2, 0.3))))
    assert list(msg.q) == pytest.approx(list(q), abs=1e-7)
    assert (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate) == pytest.approx((0.1, 0.2, 0.3))
    assert msg.thrust == pytest.approx(0.55) and msg.type_mask == 0


def test_position_target_masks_unknown_fields() -> None:
    msg = wire(build("POSITION_TARGET_LOCAL_NED", VehicleSnapshot(time_s=0.0)))
    assert msg.type_mask & 0b111111 == 0b111111  # no position, no velocity target
    msg = wire(build("POSITION_TARGET_LOCAL_NED", flying(position_target_ned_m=(1.0, 2.0, -3.0))))
    assert msg.type_mask & 0b111 == 0 and msg.type_mask & 0b111000 == 0b111000
    assert (msg.x, msg.y, msg.z) == pytest.approx((1.0, 2.0, -3.0))


def test_home_position_and_gps() -> None:
    home = wire(build("HOME_POSITION", VehicleSnapshot(time_s=0.0, home=HOME)))
    assert (home.latitude, home.longitude, home.altitude) == (473977420, 85455940, 488000)
    gps = wire(build("GPS_RAW_INT", flying()))
    assert gps.fix_type == M.GPS_FIX_TYPE_3D_FIX and gps.satellites_visible > 5
    assert gps.vel == int(math.hypot(1.0, 2.0) * 100)


def test_vfr_hud_and_highres_imu() -> None:
    hud = wire(build("VFR_HUD", flying()))
    assert hud.alt == pytest.approx(508.0) and hud.climb == pytest.approx(0.5)
    assert hud.groundspeed == pytest.approx(math.hypot(1.0, 2.0), rel=1e-6)
    assert hud.throttle == 55
    imu = wire(build("HIGHRES_IMU", VehicleSnapshot(time_s=1.0)))
    assert imu.zacc == pytest.approx(-9.80665)  # at rest: specific force is -g along body z (FRD)
    assert imu.pressure_alt == pytest.approx(488.0)
    assert 900 < imu.abs_pressure < 1013.25


def test_system_time_repeats_between_runs() -> None:
    a = wire(build("SYSTEM_TIME", VehicleSnapshot(time_s=2.5)))
    b = wire(build("SYSTEM_TIME", VehicleSnapshot(time_s=2.5)))
    assert a.time_unix_usec == b.time_unix_usec and a.time_boot_ms == 2500


def test_autopilot_version_capabilities() -> None:
    msg = wire(autopilot_version(VehicleSnapshot(time_s=0.0, uid=7)))
    assert msg.capabilities == CAPABILITIES == 59647  # PX4's, FTP included (plant_sitl.server.mavlink_ftp)
    assert msg.capabilities & M.MAV_PROTOCOL_CAPABILITY_MISSION_INT  # MAVSDK picks INT missions from this
    assert msg.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert msg.flight_sw_version >> 24 == 1 and msg.flight_sw_version & 0xFF == 255
    assert msg.uid == 7


def test_time_boot_ms_wraps() -> None:
    msg = wire(build("ATTITUDE", VehicleSnapshot(time_s=2**32 / 1000 + 1.0)))
    assert msg.time_boot_ms == 1000


@st.composite
def snapshots(draw: st.DrawFn) -> VehicleSnapshot:
    f = st.floats(-1e4, 1e4)
    v = st.floats(-50.0, 50.0)
    r = st.floats(-10.0, 10.0)
    return VehicleSnapshot(
        time_s=draw(st.floats(0.0, 1e6)),
        position_ned_m=(draw(f), draw(f), draw(st.floats(-1e4, 400.0))),
        velocity_ned_m_s=(draw(v), draw(v), draw(v)),
        attitude_wxyz=euler_to_quat(draw(st.floats(-3.1, 3.1)), draw(st.floats(-1.5, 1.5)), draw(st.floats(-3.1, 3.1))),
        body_rates_frd_rad_s=(draw(r), draw(r), draw(r)),
        armed=draw(st.booleans()),
        mode=draw(st.sampled_from([m for m in FlightMode if m is not FlightMode.UNKNOWN])),
        landed_state=draw(st.sampled_from(list(LandedState))),
        can_arm=draw(st.booleans()),
        battery_voltage_v=draw(st.floats(0.0, 60.0)),
        battery_remaining=draw(st.floats(0.0, 1.0)),
        battery_current_a=draw(st.floats(0.0, 300.0)),
        thrust_target=draw(st.floats(0.0, 1.0)),
        position_target_ned_m=draw(st.sampled_from([(math.nan,) * 3, (1.0, 2.0, -3.0)])),
    )


@given(snapshots())
def test_every_builder_packs_any_plausible_snapshot(snapshot: VehicleSnapshot) -> None:
    for name in BUILT:
        msg = build(name, snapshot)
        assert msg is not None
        wire(msg)


@given(snapshots())
def test_relative_alt_and_quaternion_for_any_snapshot(snapshot: VehicleSnapshot) -> None:
    gpi = wire(build("GLOBAL_POSITION_INT", snapshot))
    assert gpi.relative_alt == round(-snapshot.position_ned_m[2] * 1000)
    aq = wire(build("ATTITUDE_QUATERNION", snapshot))
    np.testing.assert_allclose([aq.q1, aq.q2, aq.q3, aq.q4], snapshot.attitude_wxyz, atol=1e-7)
