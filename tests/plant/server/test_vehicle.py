"""SitlVehicle on MAVLink, in simulated time: HEARTBEAT, streams, REQUEST_MESSAGE, PING, TIMESYNC.

Expected values come from px4_mavlink_facts.md (§1 HEARTBEAT, §2 stream rates, §5 command path,
§8 TIMESYNC/PING), written out here rather than read from plant_sitl.server.streams, so the test checks
the vehicle against PX4 and not against itself.
"""

from __future__ import annotations

import itertools
import math
from collections import Counter
from typing import Any

import pytest
from conftest import SimRig

from mavlink_bridge import commands
from mavlink_bridge.mavlink import MAV_SYS_STATUS_PREARM_CHECK
from mavlink_bridge.mavlink import mavlink2 as M
from mavlink_bridge.types import AttitudeSetpoint, FlightMode

HOVER = AttitudeSetpoint(attitude_wxyz=(1.0, 0.0, 0.0, 0.0), thrust_normalized=0.5)

# PX4 ONBOARD-mode default rates (facts §2), the ones this SITL streams on the API link.
PX4_ONBOARD_HZ = {
    "HEARTBEAT": 1.0,
    "ATTITUDE": 100.0,
    "ATTITUDE_QUATERNION": 50.0,
    "HIGHRES_IMU": 50.0,
    "GLOBAL_POSITION_INT": 50.0,
    "LOCAL_POSITION_NED": 30.0,
    "ODOMETRY": 30.0,
    "TIMESYNC": 10.0,
    "ATTITUDE_TARGET": 10.0,
    "POSITION_TARGET_LOCAL_NED": 10.0,
    "VFR_HUD": 10.0,
    "SYS_STATUS": 5.0,
    "EXTENDED_SYS_STATE": 5.0,
    "SYSTEM_TIME": 1.0,
    "HOME_POSITION": 0.5,
    "BATTERY_STATUS": 0.5,
}
# PX4 SITL GCS link: NORMAL mode plus the 50 Hz extras of px4-rc.mavlink (facts §2).
PX4_GCS_HZ = {
    "HEARTBEAT": 1.0,
    "ATTITUDE": 50.0,
    "ATTITUDE_QUATERNION": 50.0,
    "LOCAL_POSITION_NED": 50.0,
    "GLOBAL_POSITION_INT": 50.0,
    "ATTITUDE_TARGET": 50.0,
    "POSITION_TARGET_LOCAL_NED": 50.0,
    "SYS_STATUS": 1.0,
    "EXTENDED_SYS_STATE": 1.0,
    "VFR_HUD": 4.0,
}
CUSTOM_MODE = {  # facts §1, "Resulting values"
    FlightMode.HOLD: 50593792,
    FlightMode.TAKEOFF: 33816576,
    FlightMode.LAND: 100925440,
    FlightMode.RTL: 84148224,
    FlightMode.MISSION: 67371008,
    FlightMode.OFFBOARD: 393216,
    FlightMode.POSCTL: 196608,
    FlightMode.ALTCTL: 131072,
}


def last_heartbeat(rig: SimRig, since_s: float) -> Any:
    beats = rig.api_messages("HEARTBEAT", since_s)
    assert beats, f"no HEARTBEAT since t = {since_s}"
    return beats[-1]


def next_heartbeat(rig: SimRig) -> Any:
    t0 = rig.now
    assert rig.wait_until(lambda: bool(rig.api_messages("HEARTBEAT", t0 + 1e-9)), 1.5)
    return last_heartbeat(rig, t0 + 1e-9)


def test_boot_heartbeat_is_px4_quadrotor_in_hold_standby(rig: SimRig) -> None:
    rig.run(1.0)
    hb = last_heartbeat(rig, 0.0)
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
    assert hb.get_header().msgId == M.MAVLINK_MSG_ID_HEARTBEAT
    assert (hb.type, hb.autopilot, hb.mavlink_version) == (M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 3)
    assert (hb.base_mode, hb.custom_mode, hb.system_status) == (29, CUSTOM_MODE[FlightMode.HOLD], M.MAV_STATE_STANDBY)


def test_heartbeat_armed_active_then_back_to_standby(rig: SimRig) -> None:
    rig.run(0.5)
    assert rig.command(commands.arm()).accepted
    hb = next_heartbeat(rig)
    assert (hb.base_mode, hb.custom_mode, hb.system_status) == (157, CUSTOM_MODE[FlightMode.HOLD], M.MAV_STATE_ACTIVE)
    assert rig.command(commands.disarm()).accepted
    hb = next_heartbeat(rig)
    assert (hb.base_mode, hb.system_status) == (29, M.MAV_STATE_STANDBY)


@pytest.mark.parametrize(
    ("mode", "base_armed"),
    [
        (FlightMode.TAKEOFF, 157),
        (FlightMode.LAND, 157),
        (FlightMode.RTL, 157),
        (FlightMode.POSCTL, 209),
        (FlightMode.ALTCTL, 209),
        (FlightMode.OFFBOARD, 145),
    ],
)
def test_heartbeat_base_and_custom_mode_per_mode(rig: SimRig, mode: FlightMode, base_armed: int) -> None:
    def sticks(r: SimRig) -> None:  # POSCTL/ALTCTL need a manual-control source (PX4 mode_req_manual_control)
        r.api.link.send(M.MAVLink_manual_control_message(1, 0, 0, 500, 0, 0))

    manual = mode in (FlightMode.POSCTL, FlightMode.ALTCTL)
    setpoint = HOVER if mode == FlightMode.OFFBOARD else sticks if manual else None
    rig.run(0.5, setpoint)
    assert rig.command(commands.arm(), setpoint).accepted
    assert rig.set_mode(mode, setpoint).accepted
    hb = next_heartbeat(rig)
    assert (hb.base_mode, hb.custom_mode, hb.system_status) == (base_armed, CUSTOM_MODE[mode], M.MAV_STATE_ACTIVE)


def _rates(log: list[tuple[float, Any]], start_s: float, end_s: float) -> Counter[str]:
    # TIMESYNC replies to the client's own requests are not part of the stream: count requests (tc1 = 0).
    return Counter(
        m.get_type()
        for t, m in log  # type: ignore[attr-defined]
        if start_s <= t < end_s and not (m.get_type() == "TIMESYNC" and m.tc1 != 0)  # type: ignore[attr-defined]
    )


def test_onboard_link_streams_at_px4_rates(rig: SimRig) -> None:
    rig.run(1.0)
    start = rig.now
    rig.run(2.0)
    counts = _rates(rig.api_log, start, start + 2.0)
    for name, hz in PX4_ONBOARD_HZ.items():
        expected = hz * 2.0
        assert abs(counts[name] - expected) <= max(1.0, 0.05 * expected), (name, counts[name], expected)


def test_gcs_link_streams_normal_profile_with_sitl_extras(rig: SimRig) -> None:
    rig.run(1.0)
    rig.drain_gcs()
    start = rig.now
    rig.run(2.0)
    rig.drain_gcs()
    counts = _rates(rig.gcs_log, start + 1e-9, start + 2.0 + 1e-6)  # one drain, stamped at its end
    for name, hz in PX4_GCS_HZ.items():
        expected = hz * 2.0
        assert abs(counts[name] - expected) <= max(1.0, 0.05 * expected), (name, counts[name], expected)
    for name in ("HIGHRES_IMU", "ODOMETRY", "TIMESYNC", "SYSTEM_TIME"):  # not in PX4's NORMAL list
        assert counts[name] == 0, name


def test_set_message_interval_changes_stops_and_restores_a_stream(rig: SimRig) -> None:
    rig.run(0.5)

    def rate_of(name: str) -> float:
        start = rig.now
        rig.run(2.0)
        return len(rig.api_messages(name, start + 1e-9)) / 2.0

    att = M.MAVLINK_MSG_ID_ATTITUDE
    assert rig.command(commands.set_message_interval(att, 10.0)).accepted
    assert rate_of("ATTITUDE") == pytest.approx(10.0, abs=0.5)
    assert rig.command(commands.set_message_interval(att, 0.0)).accepted  # 0 Hz -> interval -1: stop
    assert rate_of("ATTITUDE") == 0.0
    assert rig.command(commands.set_message_interval(att, None)).accepted  # interval 0: PX4 default
    assert rate_of("ATTITUDE") == pytest.approx(100.0, abs=1.0)
    assert rate_of("LOCAL_POSITION_NED") == pytest.approx(30.0, abs=1.0)  # others untouched
    # A GCS-link stream is per link: the API link's change does not reach it.
    rig.drain_gcs()
    assert len([m for t, m in rig.gcs_log if t >= rig.now - 2.0 and m.get_type() == "ATTITUDE"]) >= 95


@pytest.mark.parametrize(
    ("params", "result"),
    [
        ([M.MAVLINK_MSG_ID_HEARTBEAT, 2e5], M.MAV_RESULT_FAILED),  # HEARTBEAT's 1 Hz is fixed
        ([12345, 1e5], M.MAV_RESULT_FAILED),  # unknown message id
        ([M.MAVLINK_MSG_ID_ATTITUDE, 1e5, 3.0], M.MAV_RESULT_FAILED),  # finite non-zero param3
        ([M.MAVLINK_MSG_ID_ATTITUDE, 1e5, math.nan, math.nan], M.MAV_RESULT_ACCEPTED),  # NaN = unset
    ],
)
def test_set_message_interval_refusals(rig: SimRig, params: list[float], result: int) -> None:
    ack = rig.command(commands.make_command(M.MAV_CMD_SET_MESSAGE_INTERVAL, params))
    assert ack.result == result


def test_request_message_autopilot_version_before_the_ack(rig: SimRig) -> None:
    rig.run(0.2)
    start = rig.now
    assert rig.command(commands.request_message(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)).accepted
    wanted = ("AUTOPILOT_VERSION", "COMMAND_ACK")
    kinds = [m.get_type() for t, m in rig.api_log if t > start and m.get_type() in wanted]
    assert kinds[:2] == ["AUTOPILOT_VERSION", "COMMAND_ACK"]
    (version,) = rig.api_messages("AUTOPILOT_VERSION", start)
    needed = (  # facts, "Minimum set" 4
        M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
        | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    )  # fmt: skip
    assert version.capabilities & needed == needed
    assert version.capabilities & ~59647 == 0  # nothing PX4 does not claim
    assert version.flight_sw_version >> 24 == 1


def test_legacy_autopilot_capabilities_request(rig: SimRig) -> None:
    start = rig.now
    ack = rig.command(commands.make_command(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, [1.0]))
    assert ack.accepted and len(rig.api_messages("AUTOPILOT_VERSION", start)) == 1


@pytest.mark.parametrize("via_legacy", [False, True])
def test_request_home_position(rig: SimRig, via_legacy: bool) -> None:
    rig.run(0.1)
    start = rig.now
    cmd = (
        commands.make_command(M.MAV_CMD_GET_HOME_POSITION)
        if via_legacy
        else commands.request_message(M.MAVLINK_MSG_ID_HOME_POSITION)
    )
    assert rig.command(cmd).accepted
    home = rig.api_messages("HOME_POSITION", start)[0]
    h = rig.config.home
    assert (home.latitude, home.longitude) == (round(h.latitude_deg * 1e7), round(h.longitude_deg * 1e7))
    assert home.altitude == round(h.altitude_amsl_m * 1000)


def test_request_message_unknown_id_is_denied_with_one_ack(rig: SimRig) -> None:
    start = rig.now
    ack = rig.command(commands.request_message(40000))
    assert ack.result == M.MAV_RESULT_DENIED
    rig.run(0.5)
    assert len(rig.api_messages("COMMAND_ACK", start)) == 1


def test_ping_request_is_echoed_to_the_sender(rig: SimRig) -> None:
    rig.api_link.send(M.MAVLink_ping_message(123456789, 42, 0, 0))
    rig.api_link.send(M.MAVLink_ping_message(5, 7, 9, 9))  # a reply for someone else: not echoed
    rig.run(0.1)
    (pong,) = rig.api_messages("PING")
    assert (pong.time_usec, pong.seq, pong.target_system, pong.target_component) == (123456789, 42, 1, 191)


def test_timesync_request_gets_vehicle_time_in_ns(rig: SimRig) -> None:
    rig.run(1.0)
    sent_at = rig.now
    rig.api_link.send(M.MAVLink_timesync_message(0, 987654321))
    rig.run(0.05)
    replies = [m for m in rig.api_messages("TIMESYNC", sent_at) if m.ts1 == 987654321]
    assert len(replies) == 1
    assert replies[0].tc1 == pytest.approx(sent_at * 1e9, abs=0.02e9)


def test_vehicle_sends_timesync_requests_at_10hz_on_the_api_link(rig: SimRig) -> None:
    rig.run(1.0)
    requests = [m for m in rig.api_messages("TIMESYNC") if m.tc1 == 0]
    assert 9 <= len(requests) <= 11
    assert all(b.ts1 > a.ts1 for a, b in itertools.pairwise(requests))


def test_sys_status_and_extended_sys_state_for_mavsdk_health(rig: SimRig) -> None:
    rig.run(1.0)
    status = rig.api_messages("SYS_STATUS")[-1]
    gps = M.MAV_SYS_STATUS_SENSOR_GPS
    assert status.onboard_control_sensors_present & gps and status.onboard_control_sensors_health & gps
    assert status.onboard_control_sensors_health & MAV_SYS_STATUS_PREARM_CHECK  # is_armable
    assert rig.api_messages("EXTENDED_SYS_STATE")[-1].landed_state == M.MAV_LANDED_STATE_ON_GROUND
    health = rig.api.telemetry.health
    assert health is not None and health.all_ok and health.is_armable


def test_telemetry_reports_the_hovering_vehicle(rig: SimRig) -> None:
    rig.takeoff(3.0)
    rig.run(1.0)
    state = rig.api.state
    assert state is not None
    assert state.position_ned_m[2] == pytest.approx(-3.0, abs=0.2)
    gp = rig.api_messages("GLOBAL_POSITION_INT")[-1]
    assert gp.relative_alt == pytest.approx(3000, abs=200)
    assert gp.alt == pytest.approx((rig.config.home.altitude_amsl_m + 3.0) * 1000, abs=200)
    assert rig.api_messages("EXTENDED_SYS_STATE")[-1].landed_state == M.MAV_LANDED_STATE_IN_AIR
    att = rig.api_messages("ATTITUDE_QUATERNION")[-1]
    assert math.hypot(att.q1, att.q2, att.q3, att.q4) == pytest.approx(1.0, abs=1e-6)
    assert abs(att.q1) > 0.99  # level, facing north
