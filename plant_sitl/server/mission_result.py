"""Mission progress as PX4 reports it: the ``mission_result`` topic and MISSION_CURRENT's ``mission_state``.

PX4's navigator publishes ``mission_result`` (seq_current, seq_reached, finished); ``mavlink_mission.cpp`` turns
it into MISSION_CURRENT / MISSION_ITEM_REACHED on every MAVLink instance:

* ``get_mission_state``: with a mission (seq_total > 0), no item reached yet -> MISSION_STATE_NOT_STARTED (2);
  finished -> MISSION_STATE_COMPLETE (5); otherwise ACTIVE (3) in AUTO_MISSION, PAUSED (4) in AUTO_LOITER (Hold),
  else UNKNOWN (0). Without a mission: UNKNOWN.
* A new plan resets seq_reached to -1 and finished to false (navigator ``mission.cpp`` on a mission change).
* MISSION_ITEM_REACHED goes out once when seq_reached changes and is repeated with the 1 Hz MISSION_CURRENT
  another 10 times per instance (``_reached_sent_count``), so a client that missed one still sees it.

Every mission item is reached, DO items when they are executed (:mod:`plant_sitl.onboard.nav_mission`).
"""

from __future__ import annotations

from mavlink_bridge.mavlink import mavlink2
from mavlink_bridge.types import FlightMode

_M = mavlink2
MISSION_STATE_UNKNOWN = 0
MISSION_STATE_NOT_STARTED = 2
MISSION_STATE_ACTIVE = 3
MISSION_STATE_PAUSED = 4
MISSION_STATE_COMPLETE = 5
REACHED_REPEATS = 10


class MissionResult:
    """seq_reached / finished of the stored mission and the per-link MISSION_ITEM_REACHED repeats."""

    def __init__(self) -> None:
        self.seq_reached = -1
        self.finished = False
        self._repeats: dict[int, int] = {}

    def reset(self) -> None:
        """A new (or cleared) mission: nothing reached, not finished."""
        self.seq_reached = -1
        self.finished = False
        self._repeats.clear()

    def reached(self, seq: int) -> None:
        """The navigator reached item ``seq`` (its MISSION_ITEM_REACHED is sent by the caller)."""
        self.seq_reached = int(seq)
        self._repeats.clear()

    def current_changed(self) -> None:
        """The navigator started an item: a finished mission that is flown again is no longer finished."""
        self.finished = False

    def finish(self) -> None:
        """The navigator executed the last item."""
        self.finished = True

    def mission_state(self, total: int, mode: FlightMode) -> int:
        """MISSION_CURRENT.mission_state for a mission of ``total`` items while in ``mode`` (PX4 rules above)."""
        if total <= 0:
            return MISSION_STATE_UNKNOWN
        if self.seq_reached < 0:
            return MISSION_STATE_NOT_STARTED
        if self.finished:
            return MISSION_STATE_COMPLETE
        if mode == FlightMode.MISSION:
            return MISSION_STATE_ACTIVE
        if mode == FlightMode.HOLD:
            return MISSION_STATE_PAUSED
        return MISSION_STATE_UNKNOWN

    def repeat_reached(self, link_index: int) -> object | None:
        """MISSION_ITEM_REACHED to repeat on a link with its 1 Hz MISSION_CURRENT (at most 10 times), or None."""
        sent = self._repeats.get(link_index, 0)
        if self.seq_reached < 0 or sent >= REACHED_REPEATS:
            return None
        self._repeats[link_index] = sent + 1
        return _M.MAVLink_mission_item_reached_message(self.seq_reached)


__all__ = [
    "MISSION_STATE_ACTIVE",
    "MISSION_STATE_COMPLETE",
    "MISSION_STATE_NOT_STARTED",
    "MISSION_STATE_PAUSED",
    "MISSION_STATE_UNKNOWN",
    "MissionResult",
]
