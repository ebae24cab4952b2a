"""Mission progress as MAVSDK reads it: a 4-waypoint plan with ``speed_m_s`` (8 MAVLink items) finishes.

MAVSDK's Mission plugin adds a DO_CHANGE_SPEED after each waypoint whose ``speed_m_s`` is set, so the vehicle
stores 8 items. ``is_mission_finished()`` [MSDK plugins/mission/mission_impl.cpp] is true when MISSION_CURRENT's
``mission_state`` is COMPLETE (5), or, with state UNKNOWN, when MISSION_ITEM_REACHED reached the last item.
PX4 [mavlink_mission.cpp ``get_mission_state``] reports NOT_STARTED before the first reached item, ACTIVE while
in Mission mode, PAUSED in Hold and COMPLETE once finished, and marks every item reached, DO items when they
are executed. A raw GCS on the other link checks that it sees one consistent MISSION_CURRENT (total 8 once the
plan is there), even while MAVSDK uploads on the API link.
"""

from __future__ import annotations

import time

import pytest
from conftest import start_sitl
from px4_clients import RawGcs
from test_mavsdk_acceptance import SPEED, MavsdkPilot, mavsdk_port, sim, wait_for

from mavlink_bridge.geo import ned_to_geo
from mavlink_bridge.types import GeoPoint

pytestmark = pytest.mark.sitl
HOME = GeoPoint(47.397742, 8.545594, 488.0)
MISSION_STATE_ACTIVE, MISSION_STATE_COMPLETE = 3, 5


def _plan() -> object:
    from mavsdk.plugins.mission import MissionItem, MissionPlan

    corners = [(8.0, 0.0), (8.0, 8.0), (0.0, 8.0), (0.0, 0.0)]
    items = []
    for north, east in corners:
        p = ned_to_geo((north, east, 0.0), HOME)
        items.append(MissionItem(latitude_deg=p.latitude_deg, longitude_deg=p.longitude_deg,
                                 relative_altitude_m=5.0, speed_m_s=3.0, is_fly_through=False,
                                 acceptance_radius_m=1.0))
    return MissionPlan(items)


def test_mavsdk_mission_with_speed_items_finishes_with_every_item_reached() -> None:
    from mavsdk.plugins.mission import Mission

    port = mavsdk_port()
    with start_sitl("--speed-factor", str(SPEED), "--seed", "14", api_remote_port=port) as sitl:
        gcs = RawGcs(sitl)
        pilot = MavsdkPilot(port)
        mission = Mission(pilot.system)
        try:
            pilot.wait_healthy()
            upload_started = time.monotonic()
            mission.upload_mission(_plan())
            uploaded = time.monotonic()
            gcs.wait(lambda: any(m.total == 8 for m in gcs.of_type("MISSION_CURRENT", uploaded)), 3.0,
                     "MISSION_CURRENT with total 8 on the GCS link")
            pilot.action.arm()
            mission.start_mission()
            wait_for(lambda: pilot.mode() == "MISSION", 3.0, "Mission mode")
            gcs.wait(lambda: any(m.mission_state == MISSION_STATE_ACTIVE for m in gcs.of_type("MISSION_CURRENT")),
                     sim(10.0), "MISSION_CURRENT mission_state ACTIVE")
            wait_for(lambda: mission.is_mission_finished(), sim(60.0), "is_mission_finished()")
            progress = mission.mission_progress()
            assert (progress.current, progress.total) == (4, 4)

            reached = sorted({int(m.seq) for m in gcs.of_type("MISSION_ITEM_REACHED")})
            assert reached == list(range(8)), reached  # the DO_CHANGE_SPEED items too, and the last one
            states = [int(m.mission_state) for m in gcs.of_type("MISSION_CURRENT", uploaded)]
            assert states[-1] == MISSION_STATE_COMPLETE and MISSION_STATE_ACTIVE in states, states
            # One consistent MISSION_CURRENT per link: the plan's total, never "no mission" beside it.
            currents = gcs.of_type("MISSION_CURRENT", upload_started)
            assert {(m.get_srcSystem(), m.get_srcComponent()) for m in currents} == {(1, 1)}
            totals = [int(m.total) for m in currents]
            first_8 = totals.index(8)
            assert set(totals[:first_8]) <= {65535} and set(totals[first_8:]) == {8}, totals  # no alternation
            after = {int(m.total) for m in gcs.of_type("MISSION_CURRENT", uploaded)}
            assert after == {8}, after
            # DO_CHANGE_SPEED 3 m/s (item 1, after the first waypoint) was applied: the later legs were flown at
            # 3 m/s, not MPC_XY_CRUISE 5 m/s (the first leg is, as in PX4: the speed item follows its waypoint).
            changed = gcs.first_time("MISSION_ITEM_REACHED", lambda m: m.seq == 1)
            assert changed is not None
            speeds = [
                (m.vx**2 + m.vy**2) ** 0.5 / 100.0 for m in gcs.of_type("GLOBAL_POSITION_INT", changed + 0.5)
            ]
            assert 2.4 < max(speeds) < 3.5, max(speeds)
            print(f"\nMISSION_CURRENT (seq, state) on the GCS link: {[(m.seq, m.mission_state) for m in currents]}")
        finally:
            mission.destroy()
            pilot.close()
            gcs.close()
