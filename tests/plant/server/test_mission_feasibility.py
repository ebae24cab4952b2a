"""PX4 mission feasibility checks (plant_sitl.server.mission_feasibility) and the MissionServer hook, in process."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mavlink_bridge.geo import ned_to_geo
from mavlink_bridge.mavlink import mavlink2 as M
from mavlink_bridge.mavlink import new_codec
from mavlink_bridge.types import Address, GeoPoint
from plant_sitl.server.mission_feasibility import FeasibilityLimits, MissionRefusal, check_plan
from plant_sitl.server.mission_items import FENCE, MISSION, MissionItem
from plant_sitl.server.mission_protocol import MissionServer

HOME = GeoPoint(47.397742, 8.545594, 488.0)
LIMITS = FeasibilityLimits()
GLOBAL_REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def wp(seq: int, lat: float, lon: float, command: int = M.MAV_CMD_NAV_WAYPOINT, frame: int = GLOBAL_REL) -> MissionItem:
    scale = 1e7 if frame != M.MAV_FRAME_LOCAL_NED else 1e4
    return MissionItem(seq, frame, command, 0, 1, 0.0, 0.0, 0.0, math.nan, round(lat * scale), round(lon * scale), 5.0)


def wp_ned(seq: int, north_m: float, east_m: float, command: int = M.MAV_CMD_NAV_WAYPOINT) -> MissionItem:
    g = ned_to_geo((north_m, east_m, 0.0), HOME)
    return wp(seq, g.latitude_deg, g.longitude_deg, command)


def result(items: list[MissionItem], limits: FeasibilityLimits = LIMITS, mission_type: int = MISSION) -> int | None:
    refusal = check_plan(items, mission_type, HOME, limits)
    return None if refusal is None else refusal.result


def test_first_waypoint_distance_uses_mis_dist_1wp() -> None:
    assert result([wp_ned(0, 899.0, 0.0)]) is None
    refusal = check_plan([wp_ned(0, 0.0, 901.0)], MISSION, HOME, LIMITS)
    assert refusal == MissionRefusal(M.MAV_MISSION_ERROR, "First waypoint too far away: 901m, 900 max")
    assert result([wp_ned(0, 0.0, 5000.0)], FeasibilityLimits(0.0, 900.0)) is None  # 0 disables it


def test_distance_between_waypoints_uses_mis_dist_wps() -> None:
    items = [wp_ned(0, 500.0, 0.0), wp_ned(1, -450.0, 0.0)]
    assert result(items) == M.MAV_MISSION_ERROR
    assert result(items, FeasibilityLimits(900.0, 0.0)) is None
    assert result([wp_ned(0, 500.0, 0.0), wp_ned(1, -350.0, 0.0)]) is None


def test_items_without_a_position_are_skipped() -> None:
    takeoff_here = wp(0, 0.0, 0.0, M.MAV_CMD_NAV_TAKEOFF)  # QGC: lat = lon = 0 means "here"
    speed = wp(1, 0.0, 0.0, M.MAV_CMD_DO_CHANGE_SPEED, frame=M.MAV_FRAME_MISSION)
    assert result([takeoff_here, speed, wp_ned(2, 20.0, 0.0)]) is None
    assert result([wp(0, 0.0, 0.0, frame=M.MAV_FRAME_LOCAL_NED), wp(1, 1000.0, 0.0, frame=M.MAV_FRAME_LOCAL_NED)]) == (
        M.MAV_MISSION_ERROR
    )


@given(st.floats(-400.0, 400.0), st.floats(-400.0, 400.0))
def test_lat_lon_outside_the_globe_is_refused_naming_the_field(lat: float, lon: float) -> None:
    got = result([wp(0, lat, lon)], FeasibilityLimits(0.0, 0.0))
    if not -90.0 <= round(lat * 1e7) / 1e7 <= 90.0:
        assert got == M.MAV_MISSION_INVALID_PARAM5_X
    elif not -180.0 <= round(lon * 1e7) / 1e7 <= 180.0:
        assert got == M.MAV_MISSION_INVALID_PARAM6_Y
    else:
        assert got is None


def test_fence_and_rally_get_the_range_check_only() -> None:
    far_vertex = wp(0, 48.0, 9.0, command=5001)
    assert result([far_vertex], mission_type=FENCE) is None
    assert result([wp(0, 95.0, 9.0, command=5001)], mission_type=FENCE) == M.MAV_MISSION_INVALID_PARAM5_X


def _upload(server: MissionServer, items: list[MissionItem]) -> int:
    gcs = Address(255, 190)
    replies = server.handle(_wire(M.MAVLink_mission_count_message(1, 1, len(items), MISSION), gcs), 0.0)
    for it in items:
        msg = M.MAVLink_mission_item_int_message(
            1, 1, it.seq, it.frame, it.command, 0, 1, it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, 0
        )
        replies = server.handle(_wire(msg, gcs), 0.0)
    (ack,) = replies
    return int(ack.type)


def _wire(msg: object, src: Address) -> object:
    out = new_codec(1, 1).parse_buffer(msg.pack(new_codec(src.system_id, src.component_id)))  # type: ignore[attr-defined]
    assert out is not None and len(out) == 1
    return out[0]


def test_server_refusal_keeps_the_previous_plan() -> None:
    server = MissionServer(Address(1, 1), plan_checker=lambda t, items: check_plan(items, t, HOME, LIMITS))
    good = [wp_ned(0, 10.0, 0.0), wp_ned(1, 10.0, 10.0)]
    assert _upload(server, good) == M.MAV_MISSION_ACCEPTED
    assert _upload(server, [wp_ned(0, 2000.0, 0.0)]) == M.MAV_MISSION_ERROR
    assert [(i.x, i.y) for i in server.items()] == [(i.x, i.y) for i in good] and not server.busy
    with pytest.raises(ValueError, match="First waypoint too far away"):
        server.load([wp_ned(0, 2000.0, 0.0)])


def test_a_failing_checker_refuses_instead_of_raising() -> None:
    def broken(mission_type: int, items: object) -> MissionRefusal | None:
        raise RuntimeError("boom")

    server = MissionServer(Address(1, 1), plan_checker=broken)
    assert _upload(server, [wp_ned(0, 10.0, 0.0)]) == M.MAV_MISSION_ERROR
    assert server.count() == 0
