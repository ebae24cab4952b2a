"""SET_POSITION_TARGET_LOCAL_NED with per-axis ignore bits, as PX4 treats them (ignored axis = NaN).

The client is pymavlink through mavlink_bridge: a raw message with type_mask 0xDE3 (x, y, vz, acceleration, yaw,
yaw rate ignored), i.e. "hold 4 m altitude, fly 1.5 m/s north", as ground-station scripts and ROS offboard
nodes send it. PX4 [mavlink_receiver.cpp ``handle_message_set_position_target_local_ned``] turns each ignored
field into NaN of ``trajectory_setpoint``, and the position controller mixes a z position with an xy velocity.
"""

from __future__ import annotations

import math

from conftest import SimRig

from mavlink_bridge.mavlink import mavlink2
from mavlink_bridge.types import FlightMode

M = mavlink2
MASK = 0xDE3


def _altitude_and_north_velocity(rig: SimRig) -> object:
    def send(r: SimRig) -> None:
        r.api.link.send(M.MAVLink_set_position_target_local_ned_message(
            int(r.now * 1000), 1, 1, M.MAV_FRAME_LOCAL_NED, MASK,
            math.nan, math.nan, -4.0, 1.5, 0.0, math.nan, math.nan, math.nan, math.nan, math.nan, math.nan))
    return send


def test_mask_0xde3_holds_altitude_and_flies_the_horizontal_velocity(rig: SimRig) -> None:
    rig.takeoff(2.5)
    send = _altitude_and_north_velocity(rig)
    accepted = rig.vehicle.counters.setpoints_accepted
    rig.run(0.5, send)
    assert rig.vehicle.counters.setpoints_accepted - accepted >= 20  # not "no position, velocity or acceleration"
    assert rig.set_mode(FlightMode.OFFBOARD, send).accepted
    rig.run(6.0, send)
    assert rig.mode() == FlightMode.OFFBOARD
    v = rig.truth.velocity_ned_m_s
    assert abs(v[0] - 1.5) < 0.3 and abs(v[1]) < 0.2, v
    assert abs(rig.altitude_m - 4.0) < 0.3  # climbed to the z position while flying north
    assert "no position" not in " ".join(rig.statustexts())
