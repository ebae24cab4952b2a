"""Mission feasibility at upload against ``plant-sitl`` over real loopback UDP (issue 12 hole 6, issue 14).

The attack run uploaded a waypoint at latitude 200 deg and the vehicle flew north at cruise speed. Now, as
PX4's FeasibilityChecker (MIS_DIST_1WP, MIS_DIST_WPS, lat/lon range; see plant_sitl.server.mission_feasibility),
such plans are refused with a MISSION_ACK error and a critical STATUSTEXT, and the stored mission stays.
The upload is the plain MAVLink mission protocol, driven message by message as a GCS would.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from conftest import SitlProcess

from mavlink_bridge.geo import ned_to_geo
from mavlink_bridge.mavlink import mavlink2 as M
from mavlink_bridge.types import GeoPoint
from mavlink_bridge.vehicle_link import VehicleLink
from plant_sitl.server.vehicle import DEFAULT_HOME

pytestmark = pytest.mark.sitl
VEHICLE = (1, 1)
MISSION = M.MAV_MISSION_TYPE_MISSION


class Recorder:
    """Keeps every message of the mission protocol that a VehicleLink reads."""

    TYPES = frozenset({"MISSION_REQUEST_INT", "MISSION_ACK", "MISSION_COUNT", "MISSION_ITEM_INT"})

    def __init__(self, link: VehicleLink) -> None:
        self.messages: list[Any] = []
        original = link._dispatch

        def dispatch(msg: Any, now_s: float) -> None:
            if msg.get_type() in self.TYPES:
                self.messages.append(msg)
            original(msg, now_s)

        link._dispatch = dispatch  # type: ignore[method-assign]

    def of(self, kind: str, since: int) -> list[Any]:
        return [m for m in self.messages[since:] if m.get_type() == kind]


def item(seq: int, latitude_deg: float, longitude_deg: float, alt_m: float = 5.0) -> Any:
    return M.MAVLink_mission_item_int_message(
        *VEHICLE, seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT, 0, 1,
        0.0, 0.5, 0.0, math.nan, round(latitude_deg * 1e7), round(longitude_deg * 1e7), alt_m, MISSION,
    )  # fmt: skip


def at(north_m: float, east_m: float) -> GeoPoint:
    return ned_to_geo((north_m, east_m, 0.0), DEFAULT_HOME)


def waypoint_at(seq: int, north_m: float, east_m: float) -> Any:
    """A waypoint north_m / east_m from the SITL's default home."""
    point = at(north_m, east_m)
    return item(seq, point.latitude_deg, point.longitude_deg)


def upload(link: VehicleLink, rec: Recorder, items: list[Any]) -> int:
    """MISSION_COUNT, answer each MISSION_REQUEST_INT, return the MISSION_ACK type (bounded wait)."""
    start = len(rec.messages)
    link.link.send(M.MAVLink_mission_count_message(*VEHICLE, len(items), MISSION))
    served: set[int] = set()

    def serve() -> bool:
        for req in rec.of("MISSION_REQUEST_INT", start):
            if req.seq not in served and req.seq < len(items):
                served.add(req.seq)
                link.link.send(items[req.seq])
        return bool(rec.of("MISSION_ACK", start))

    assert link.wait_until(serve, 5.0), "no MISSION_ACK"
    return int(rec.of("MISSION_ACK", start)[0].type)


def download(link: VehicleLink, rec: Recorder) -> list[tuple[int, int]]:
    """(x, y) of every stored mission item."""
    start = len(rec.messages)
    link.link.send(M.MAVLink_mission_request_list_message(*VEHICLE, MISSION))
    assert link.wait_until(lambda: bool(rec.of("MISSION_COUNT", start)), 3.0)
    out: list[tuple[int, int]] = []
    for seq in range(rec.of("MISSION_COUNT", start)[0].count):
        mark = len(rec.messages)
        link.link.send(M.MAVLink_mission_request_int_message(*VEHICLE, seq, MISSION))
        assert link.wait_until(lambda mark=mark: bool(rec.of("MISSION_ITEM_INT", mark)), 3.0)
        got = rec.of("MISSION_ITEM_INT", mark)[0]
        out.append((int(got.x), int(got.y)))
    link.link.send(M.MAVLink_mission_ack_message(*VEHICLE, M.MAV_MISSION_ACCEPTED, MISSION))
    return out


def texts(link: VehicleLink) -> list[str]:
    return [t.text for t in link.telemetry.status_texts]


def test_unsafe_missions_are_refused_with_an_ack_error_and_a_statustext(sitl_process: SitlProcess) -> None:
    api = sitl_process.api_link(liveness_timeout_s=2.0)
    rec = Recorder(api)
    try:
        api.wait_for_vehicle(timeout_s=10.0)
        good = [waypoint_at(0, 10.0, 0.0), waypoint_at(1, 10.0, 10.0)]
        assert upload(api, rec, good) == M.MAV_MISSION_ACCEPTED
        stored = download(api, rec)
        assert len(stored) == 2

        # MIS_DIST_1WP = 900 m by default
        assert upload(api, rec, [waypoint_at(0, 1500.0, 0.0)]) == M.MAV_MISSION_ERROR
        assert api.wait_until(lambda: any("First waypoint too far away: 1500m, 900 max" in t for t in texts(api)), 3.0)

        hops = [waypoint_at(0, 100.0, 0.0), waypoint_at(1, 100.0, 1200.0)]  # MIS_DIST_WPS = 900 m by default
        assert upload(api, rec, hops) == M.MAV_MISSION_ERROR
        assert api.wait_until(lambda: any("Distance between waypoints too far" in t for t in texts(api)), 3.0)

        north_pole_plus = [waypoint_at(0, 100.0, 0.0), item(1, 200.0, DEFAULT_HOME.longitude_deg)]
        assert upload(api, rec, north_pole_plus) == M.MAV_MISSION_INVALID_PARAM5_X
        assert api.wait_until(lambda: any("item 2: latitude 200.0000000" in t for t in texts(api)), 3.0)

        assert upload(api, rec, [item(0, DEFAULT_HOME.latitude_deg, 200.0)]) == M.MAV_MISSION_INVALID_PARAM6_Y
        assert api.wait_until(lambda: any("item 1: longitude 200.0000000" in t for t in texts(api)), 3.0)

        assert download(api, rec) == stored  # every refusal kept the good mission
    finally:
        api.close()


@pytest.mark.parametrize("sitl_process", [["--seed", "1", "--param", "MIS_DIST_1WP=0"]], indirect=True)
def test_mis_dist_1wp_zero_disables_the_first_waypoint_check(sitl_process: SitlProcess) -> None:
    api = sitl_process.api_link(liveness_timeout_s=2.0)
    rec = Recorder(api)
    try:
        api.wait_for_vehicle(timeout_s=10.0)
        assert upload(api, rec, [waypoint_at(0, 1500.0, 0.0)]) == M.MAV_MISSION_ACCEPTED
        assert upload(api, rec, [item(0, 200.0, 0.5)]) == M.MAV_MISSION_INVALID_PARAM5_X  # range is always checked
    finally:
        api.close()
