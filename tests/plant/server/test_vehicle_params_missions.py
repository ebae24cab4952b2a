"""Parameter and mission protocols over MAVLink against the whole SitlVehicle (facts §8, §5).

PARAM_REQUEST_LIST starts with _HASH_CHECK and lists every parameter once; PARAM_SET changes the
vehicle's behaviour at once (wind, position gain); INT32 values travel bytewise in the float.
A three-waypoint mission (MISSION_ITEM_INT, GLOBAL_RELATIVE_ALT_INT) is uploaded, flown with
MISSION_ITEM_REACHED in order and MISSION_CURRENT, downloaded and cleared.
"""

from __future__ import annotations

import math
import struct
from typing import Any

import pytest
from conftest import SimRig

from mavlink_bridge import commands
from mavlink_bridge.frames import quat_to_euler
from mavlink_bridge.geo import ned_to_geo
from mavlink_bridge.mavlink import mavlink2 as M
from mavlink_bridge.params_client import ParamType
from mavlink_bridge.types import FlightMode, PositionTarget

VEHICLE = (1, 1)


def raw_param_bytes(msg: Any) -> bytes:
    """The four wire bytes of PARAM_VALUE.param_value (first payload field, MAVLink 2 zero-trimmed)."""
    buf = msg.get_msgbuf()  # type: ignore[attr-defined]
    return bytes(buf[10 : 10 + buf[1]])[:4].ljust(4, b"\x00")


def param_values(rig: SimRig, since_s: float) -> list[Any]:
    return rig.api_messages("PARAM_VALUE", since_s)


# Parameters ----------------------------------------------------------------------------------
def test_param_request_list_sends_hash_first_then_every_parameter_once(rig: SimRig) -> None:
    start = rig.now
    rig.api_link.send(M.MAVLink_param_request_list_message(*VEHICLE))
    n = len(rig.vehicle.params.names())
    assert rig.wait_until(lambda: len(param_values(rig, start)) >= n + 1, 10.0)
    rig.run(0.5)
    values = param_values(rig, start)
    first = values[0]
    assert (first.param_id, first.param_index, first.param_type) == ("_HASH_CHECK", 65535, M.MAV_PARAM_TYPE_UINT32)
    listed = values[1:]
    assert len(listed) == n
    assert sorted(v.param_index for v in listed) == list(range(n))
    assert {v.param_count for v in listed} == {n}
    assert {v.param_id for v in listed} == set(rig.vehicle.params.names())
    assert {v.param_type for v in listed} <= {M.MAV_PARAM_TYPE_INT32, M.MAV_PARAM_TYPE_REAL32}
    by_name = {v.param_id: v for v in listed}
    assert by_name["MIS_TAKEOFF_ALT"].param_value == pytest.approx(2.5)
    assert by_name["COM_OF_LOSS_T"].param_value == pytest.approx(1.0)


def test_param_request_list_is_answered_on_the_link_that_asked(rig: SimRig) -> None:
    rig.run(0.1)
    rig.drain_gcs()
    start = rig.now
    rig.gcs_link.send(M.MAVLink_param_request_list_message(*VEHICLE))
    rig.run(1.0)
    gcs_values = [m for t, m in rig.gcs_log if t > start and m.get_type() == "PARAM_VALUE"]
    gcs_values += [m for m in rig.drain_gcs() if m.get_type() == "PARAM_VALUE"]
    assert len(gcs_values) == len(rig.vehicle.params.names()) + 1
    assert param_values(rig, start) == []  # nothing of it on the API link


def test_param_request_list_for_another_system_is_ignored(rig: SimRig) -> None:
    start = rig.now
    rig.api_link.send(M.MAVLink_param_request_list_message(2, 1))
    rig.run(1.0)
    assert param_values(rig, start) == []


def test_param_read_by_name_and_by_index(rig: SimRig) -> None:
    start = rig.now
    rig.api_link.send(M.MAVLink_param_request_read_message(*VEHICLE, b"MPC_XY_P", -1))
    rig.run(0.1)
    (by_name,) = param_values(rig, start)
    assert by_name.param_id == "MPC_XY_P" and by_name.param_value == pytest.approx(0.95)
    start = rig.now
    rig.api_link.send(M.MAVLink_param_request_read_message(*VEHICLE, b"", by_name.param_index))
    rig.run(0.1)
    (by_index,) = param_values(rig, start)
    assert by_index.param_id == "MPC_XY_P"
    start = rig.now
    rig.api_link.send(M.MAVLink_param_request_read_message(*VEHICLE, b"NO_SUCH_PARAM", -1))
    rig.run(0.1)
    assert param_values(rig, start) == []  # PX4 sends PARAM_ERROR, which pymavlink 2.4.50 lacks


def test_int32_parameters_travel_bytewise(rig: SimRig) -> None:
    start = rig.now
    rig.api_link.send(M.MAVLink_param_request_read_message(*VEHICLE, b"SYS_AUTOSTART", -1))
    rig.run(0.1)
    (value,) = param_values(rig, start)
    assert value.param_type == M.MAV_PARAM_TYPE_INT32
    assert raw_param_bytes(value) == struct.pack("<i", 10040)  # not float(10040)
    assert rig.api.run_get_param("SYS_AUTOSTART") == 10040
    # MAVSDK-style set of an INT32 (NAV_RCL_ACT 3 = Land): the echo has the same type and bytes.
    assert rig.api.run_set_param("NAV_RCL_ACT", 3, param_type=ParamType.INT32) == 3
    assert rig.vehicle.params.get("NAV_RCL_ACT") == 3
    echo = [v for v in param_values(rig, start) if v.param_id == "NAV_RCL_ACT"][-1]
    assert echo.param_type == M.MAV_PARAM_TYPE_INT32 and raw_param_bytes(echo) == struct.pack("<i", 3)


def test_param_set_with_the_wrong_type_or_out_of_range_is_refused(rig: SimRig) -> None:
    start = rig.now
    rig.api_link.send(M.MAVLink_param_set_message(*VEHICLE, b"NAV_RCL_ACT", 3.0, M.MAV_PARAM_TYPE_REAL32))
    rig.api_link.send(M.MAVLink_param_set_message(*VEHICLE, b"COM_OF_LOSS_T", 1e6, M.MAV_PARAM_TYPE_REAL32))
    rig.api_link.send(M.MAVLink_param_set_message(0, 1, b"COM_OF_LOSS_T", 5.0, M.MAV_PARAM_TYPE_REAL32))  # sys 0
    rig.run(0.2)
    assert rig.vehicle.params.get("NAV_RCL_ACT") == 2 and rig.vehicle.params.get("COM_OF_LOSS_T") == 1.0
    echoes = {v.param_id: v for v in param_values(rig, start)}  # a refused set echoes the current value
    assert raw_param_bytes(echoes["NAV_RCL_ACT"]) == struct.pack("<i", 2)
    assert echoes["COM_OF_LOSS_T"].param_value == pytest.approx(1.0)


def test_param_set_wind_makes_the_hovering_vehicle_drift_and_lean_into_it(rig: SimRig) -> None:
    rig.takeoff(5.0)
    assert rig.set_param("SIM_WIND_N", 4.0) == pytest.approx(4.0)  # the air moves north at 4 m/s
    peak_north = [0.0]

    def track() -> bool:
        peak_north[0] = max(peak_north[0], rig.truth.position_ned_m[0])
        return False

    rig.run(12.0, until=track)
    assert peak_north[0] > 0.2  # blown downwind before the position loop catches it
    assert abs(rig.truth.position_ned_m[0]) < 0.3  # Hold pulls it back (velocity integrator)
    # Holding against k * 4 m/s of drag: tilt back (nose up, thrust to the south) by atan(k v / m g).
    m, k = rig.vehicle.airframe.mass_kg, rig.vehicle.airframe.drag.linear_n_s_m[0]
    pitch = quat_to_euler(rig.truth.attitude_wxyz)[1]
    assert pitch == pytest.approx(math.atan(k * 4.0 / (m * 9.81)), abs=math.radians(3.0))


# v_sp = MPC_XY_P * 5 m (1.5 and 4.75 m/s); the velocity loop reaches ~2/3 of it against SIH's drag.
@pytest.mark.parametrize(("xy_p", "peak_range"), [(0.3, (0.7, 1.6)), (0.95, (2.2, 4.9))])
def test_param_set_mpc_xy_p_sets_the_position_loop_gain(
    rig: SimRig, xy_p: float, peak_range: tuple[float, float]
) -> None:
    rig.takeoff(3.0)
    assert rig.set_param("MPC_XY_P", xy_p) == pytest.approx(xy_p)
    here = PositionTarget(position_ned_m=rig.truth.position_ned_m, yaw_rad=0.0)
    rig.start_offboard(here)
    step = PositionTarget(position_ned_m=(5.0, 0.0, -3.0), yaw_rad=0.0)  # a 5 m step: v_sp = MPC_XY_P * 5
    peak = [0.0]

    def track() -> bool:
        peak[0] = max(peak[0], math.hypot(*rig.truth.velocity_ned_m_s[:2]))
        return False

    rig.run(5.0, step, until=track)
    assert peak_range[0] < peak[0] < peak_range[1], peak[0]


# Missions ------------------------------------------------------------------------------------
def waypoint(rig: SimRig, seq: int, north_m: float, east_m: float, alt_m: float) -> Any:
    g = ned_to_geo((north_m, east_m, 0.0), rig.config.home)
    return M.MAVLink_mission_item_int_message(
        *VEHICLE, seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT, 0, 1,
        0.0, 0.5, 0.0, math.nan, round(g.latitude_deg * 1e7), round(g.longitude_deg * 1e7), alt_m,
        M.MAV_MISSION_TYPE_MISSION,
    )  # fmt: skip


def upload(rig: SimRig, items: list[Any]) -> int:
    """The MAVLink upload handshake; returns the MISSION_ACK type."""
    start = rig.now
    rig.api_link.send(M.MAVLink_mission_count_message(*VEHICLE, len(items), M.MAV_MISSION_TYPE_MISSION))
    served: list[int] = []

    def serve() -> bool:
        for req in rig.api_messages("MISSION_REQUEST_INT", start):
            if req.seq not in served:
                served.append(req.seq)
                rig.api_link.send(items[req.seq])
        return bool(rig.api_messages("MISSION_ACK", start))

    assert rig.wait_until(serve, 5.0)
    assert served == list(range(len(items)))
    return int(rig.api_messages("MISSION_ACK", start)[0].type)


def download(rig: SimRig) -> list[Any]:
    start = rig.now
    rig.api_link.send(M.MAVLink_mission_request_list_message(*VEHICLE, M.MAV_MISSION_TYPE_MISSION))
    assert rig.wait_until(lambda: bool(rig.api_messages("MISSION_COUNT", start)), 2.0)
    count = rig.api_messages("MISSION_COUNT", start)[0].count
    items: list[Any] = []
    for seq in range(count):
        rig.api_log.clear()
        rig.api_link.send(M.MAVLink_mission_request_int_message(*VEHICLE, seq, M.MAV_MISSION_TYPE_MISSION))
        assert rig.wait_until(lambda: bool(rig.api_messages("MISSION_ITEM_INT")), 2.0)
        items.append(rig.api_messages("MISSION_ITEM_INT")[0])
    rig.api_link.send(M.MAVLink_mission_ack_message(*VEHICLE, M.MAV_MISSION_ACCEPTED, M.MAV_MISSION_TYPE_MISSION))
    return items


WAYPOINTS = [(8.0, 0.0, 4.0), (8.0, 6.0, 5.0), (0.0, 6.0, 4.0)]


@pytest.mark.parametrize("start_with", ["mission_start", "do_set_mode"])
def test_three_waypoint_mission_is_flown_in_order(rig: SimRig, start_with: str) -> None:
    rig.takeoff(3.0, settle=False)
    items = [waypoint(rig, i, *wp) for i, wp in enumerate(WAYPOINTS)]
    assert upload(rig, items) == M.MAV_MISSION_ACCEPTED
    start = rig.now
    cmd = (
        commands.make_command(M.MAV_CMD_MISSION_START, [0.0, 2.0])
        if start_with == "mission_start"
        else commands.set_mode(FlightMode.MISSION, armed=True)
    )
    assert rig.command(cmd).accepted and rig.mode() == FlightMode.MISSION
    t_mode = rig.now
    assert rig.wait_until(lambda: bool(rig.api_messages("HEARTBEAT", t_mode)), 1.5)
    assert rig.api_messages("HEARTBEAT", t_mode)[0].custom_mode == 67371008  # AUTO/MISSION
    passed: list[int] = []

    def track() -> bool:
        p = rig.truth.position_ned_m
        for i, (n, e, alt) in enumerate(WAYPOINTS):
            if i not in passed and math.dist((p[0], p[1], -p[2]), (n, e, alt)) < 1.0:
                passed.append(i)
        return len(reached_seqs()) == 3

    def reached_seqs() -> list[int]:  # distinct, in order: PX4 repeats the last one with the 1 Hz MISSION_CURRENT
        return list(dict.fromkeys(m.seq for m in rig.api_messages("MISSION_ITEM_REACHED", start)))

    assert rig.wait_until(track, 60.0)
    reached = reached_seqs()
    assert reached == [0, 1, 2] and passed == [0, 1, 2]
    currents = [m.seq for m in rig.api_messages("MISSION_CURRENT", start)]
    assert currents == sorted(currents) and set(currents) >= {0, 1, 2}
    rig.run(4.0)  # PX4 loiters at the last item (no RTL item)
    p = rig.truth.position_ned_m
    assert math.dist((p[0], p[1], -p[2]), WAYPOINTS[-1]) < 0.5


def test_mission_download_and_clear(rig: SimRig) -> None:
    items = [waypoint(rig, i, *wp) for i, wp in enumerate(WAYPOINTS)]
    assert upload(rig, items) == M.MAV_MISSION_ACCEPTED
    got = download(rig)
    assert [(i.seq, i.frame, i.command, i.x, i.y, i.z) for i in got] == [
        (i.seq, i.frame, i.command, i.x, i.y, i.z)
        for i in items  # type: ignore[attr-defined]
    ]
    start = rig.now
    rig.api_link.send(M.MAVLink_mission_clear_all_message(*VEHICLE, M.MAV_MISSION_TYPE_MISSION))
    assert rig.wait_until(lambda: bool(rig.api_messages("MISSION_ACK", start)), 1.0)
    assert rig.api_messages("MISSION_ACK", start)[0].type == M.MAV_MISSION_ACCEPTED
    assert download(rig) == []
    assert rig.command(commands.make_command(M.MAV_CMD_MISSION_START, [0.0, 2.0])).result == M.MAV_RESULT_DENIED


@pytest.mark.parametrize("mission_type", [M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY])
def test_empty_fence_and_rally_plans_as_qgc_asks(rig: SimRig, mission_type: int) -> None:
    start = rig.now
    rig.api_link.send(M.MAVLink_mission_request_list_message(*VEHICLE, mission_type))
    rig.run(0.1)
    (count,) = rig.api_messages("MISSION_COUNT", start)
    assert (count.count, count.mission_type) == (0, mission_type)
