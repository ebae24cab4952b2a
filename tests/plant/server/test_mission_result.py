"""MissionResult: MISSION_CURRENT.mission_state and the MISSION_ITEM_REACHED repeats as PX4's mavlink_mission.cpp."""

from __future__ import annotations

from mavlink_bridge.types import FlightMode
from plant_sitl.server.mission_result import (
    MISSION_STATE_ACTIVE,
    MISSION_STATE_COMPLETE,
    MISSION_STATE_NOT_STARTED,
    MISSION_STATE_PAUSED,
    MISSION_STATE_UNKNOWN,
    REACHED_REPEATS,
    MissionResult,
)


def test_mission_state_follows_px4_get_mission_state() -> None:
    r = MissionResult()
    assert r.mission_state(0, FlightMode.MISSION) == MISSION_STATE_UNKNOWN  # no mission
    assert r.mission_state(8, FlightMode.MISSION) == MISSION_STATE_NOT_STARTED  # nothing reached yet
    r.reached(0)
    assert r.mission_state(8, FlightMode.MISSION) == MISSION_STATE_ACTIVE
    assert r.mission_state(8, FlightMode.HOLD) == MISSION_STATE_PAUSED
    assert r.mission_state(8, FlightMode.RTL) == MISSION_STATE_UNKNOWN
    r.finish()
    assert r.mission_state(8, FlightMode.HOLD) == MISSION_STATE_COMPLETE
    r.current_changed()  # flown again
    assert r.mission_state(8, FlightMode.MISSION) == MISSION_STATE_ACTIVE
    r.reset()  # a new plan
    assert r.mission_state(8, FlightMode.MISSION) == MISSION_STATE_NOT_STARTED


def test_last_reached_is_repeated_ten_times_per_link_and_again_after_a_new_one() -> None:
    r = MissionResult()
    assert r.repeat_reached(0) is None
    r.reached(3)
    sent = [r.repeat_reached(0) for _ in range(REACHED_REPEATS + 3)]
    assert [m.seq for m in sent if m is not None] == [3] * REACHED_REPEATS and sent[-1] is None
    assert r.repeat_reached(1) is not None  # each link has its own count
    r.reached(4)
    msg = r.repeat_reached(0)
    assert msg is not None and msg.seq == 4
