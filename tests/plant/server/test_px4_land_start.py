"""MAV_CMD_DO_LAND_START as PX4's navigator answers it, sent as a GCS would (pymavlink through mavlink_bridge).

PX4 [navigator_main.cpp]: with a DO_LAND_START item in the mission the command is ACCEPTED and the mission
restarts from that item (a MISSION_START to commander: Mission mode); without one it is CANCELLED ("planned
mission landing not available").
"""

from __future__ import annotations

import math
from typing import Any

from conftest import SimRig
from test_vehicle_params_missions import VEHICLE, upload, waypoint

from mavlink_bridge import commands
from mavlink_bridge.geo import ned_to_geo
from mavlink_bridge.mavlink import mavlink2
from mavlink_bridge.types import FlightMode
from plant_sitl.server.vehicle_commands import MAV_RESULT_CANCELLED

M = mavlink2


def _item(rig: SimRig, seq: int, command: int, north_m: float = 0.0, east_m: float = 0.0, alt_m: float = 0.0) -> Any:
    g = ned_to_geo((north_m, east_m, 0.0), rig.config.home)
    return M.MAVLink_mission_item_int_message(
        *VEHICLE, seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command, 0, 1, 0.0, 0.0, 0.0, math.nan,
        round(g.latitude_deg * 1e7), round(g.longitude_deg * 1e7), alt_m, M.MAV_MISSION_TYPE_MISSION)


def test_do_land_start_jumps_to_the_mission_landing_sequence(rig: SimRig) -> None:
    rig.takeoff(3.0, settle=False)
    items = [waypoint(rig, 0, 30.0, 0.0, 5.0), waypoint(rig, 1, 30.0, 30.0, 5.0),
             _item(rig, 2, M.MAV_CMD_DO_LAND_START), waypoint(rig, 3, 0.0, 8.0, 4.0),
             _item(rig, 4, M.MAV_CMD_NAV_LAND, 0.0, 8.0)]
    assert upload(rig, items) == M.MAV_MISSION_ACCEPTED
    assert rig.command(commands.set_mode(FlightMode.MISSION, armed=True)).accepted
    rig.run(3.0)  # on the way to item 0
    start = rig.now
    ack = rig.command(commands.make_command(M.MAV_CMD_DO_LAND_START, []))
    assert ack.result == M.MAV_RESULT_ACCEPTED and rig.mode() == FlightMode.MISSION
    far_east = [0.0]

    def landed() -> bool:
        far_east[0] = max(far_east[0], rig.truth.position_ned_m[1])
        return not rig.vehicle.commander.armed

    assert rig.wait_until(landed, 60.0)
    reached = list(dict.fromkeys(m.seq for m in rig.api_messages("MISSION_ITEM_REACHED", start)))
    assert reached == [2, 3, 4], reached  # item 1 (30 m east) was never flown
    p = rig.truth.position_ned_m
    assert math.hypot(p[0], p[1] - 8.0) < 1.0 and far_east[0] < 9.0


def test_do_land_start_without_a_landing_sequence_is_cancelled(rig: SimRig) -> None:
    rig.takeoff(3.0, settle=False)
    assert upload(rig, [waypoint(rig, 0, 10.0, 0.0, 5.0)]) == M.MAV_MISSION_ACCEPTED
    ack = rig.command(commands.make_command(M.MAV_CMD_DO_LAND_START, []))
    assert ack.result == MAV_RESULT_CANCELLED and rig.mode() == FlightMode.HOLD
