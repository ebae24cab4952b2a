"""AUTO_MISSION: the mission executor over local-NED items (PX4 ``mission.cpp`` / ``mission_block.cpp``).

NAV_WAYPOINT / NAV_LOITER_TIME (param1 hold s, param2 acceptance radius, param4 yaw deg), NAV_TAKEOFF, NAV_LAND
and NAV_RETURN_TO_LAUNCH are flown; a waypoint is reached within the acceptance radius and ``NAV_MC_ALT_RAD``.
Other (DO) commands are executed at once and reported reached, as PX4 does: DO_CHANGE_SPEED param2 > 0 sets the
ground speed of the following legs (-1 keeps it, -2 restores MPC_XY_CRUISE); the rest have no effect here.
Started on the ground it takes off first; after the last item it holds at the last waypoint (PX4 loiters) unless
the mission ended with a landing.
Progress is reported as :class:`MissionEvent` (MISSION_CURRENT, MISSION_ITEM_REACHED, finished).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import Enum, IntEnum

from mavlink_bridge.types import LandedState, Vec3
from plant_sitl.onboard.nav_modes import Hold, Land, NavMode, ReturnToLaunch, Takeoff
from plant_sitl.onboard.nav_trajectory import NAN, _fill, _fin, _Goto, _wrap_pi
from plant_sitl.onboard.position_control import NAN3, NavState, TrajectorySetpoint
from plant_sitl.parameters.px4_groups import _D2R, NavigatorParams


class NavCommand(IntEnum):
    """MAV_CMD values the mission executor flies."""

    NAV_WAYPOINT = 16
    NAV_LOITER_TIME = 19
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21
    NAV_TAKEOFF = 22
    DO_CHANGE_SPEED = 178


@dataclass(frozen=True, slots=True)
class MissionItem:
    """A mission item already in local NED (NaN components: keep the previous target's / current position)."""

    seq: int
    command: int
    position_ned_m: Vec3 = NAN3
    param1: float = NAN
    param2: float = NAN
    param3: float = NAN
    param4: float = NAN
    autocontinue: bool = True


class MissionEventKind(Enum):
    """What :class:`MissionExecutor` reports."""

    CURRENT_CHANGED = "current_changed"  # MISSION_CURRENT
    ITEM_REACHED = "item_reached"  # MISSION_ITEM_REACHED
    FINISHED = "finished"


@dataclass(frozen=True, slots=True)
class MissionEvent:
    """One mission event with the item's ``seq``."""

    kind: MissionEventKind
    seq: int


class MissionExecutor(NavMode):
    """AUTO_MISSION over local-NED items; reports events by callback and in :meth:`pop_events`."""

    def __init__(self, params: NavigatorParams | None = None, items: Sequence[MissionItem] = (),
                 home_ned_m: Vec3 = (0.0, 0.0, 0.0), on_item_reached: Callable[[int], None] | None = None,
                 on_current_changed: Callable[[int], None] | None = None) -> None:
        super().__init__(params)
        self.items, self.home_ned_m = tuple(items), home_ned_m
        self._on_reached, self._on_current = on_item_reached, on_current_changed
        self._events: list[MissionEvent] = []
        self.current_index = 0
        self._sub: NavMode | None = None
        self._goto: _Goto | None = None
        self._target: Vec3 = NAN3
        self._land_xy: tuple[float, float] = (NAN, NAN)
        self._hold_since = NAN
        self._speed_m_s = NAN  # DO_CHANGE_SPEED ground speed; NaN = MPC_XY_CRUISE

    @property
    def current_seq(self) -> int:
        """The ``seq`` of the current item (-1 for an empty mission)."""
        return self.items[min(self.current_index, len(self.items) - 1)].seq if self.items else -1

    def pop_events(self) -> list[MissionEvent]:
        """Events since the last call, oldest first."""
        events, self._events = self._events, []
        return events

    def set_current(self, index: int, state: NavState, time_s: float) -> None:
        """Jump to item ``index`` (MISSION_SET_CURRENT)."""
        try:
            self.done = False
            self._begin(max(0, min(int(index), len(self.items) - 1)), state, time_s)
        except Exception:  # in-flight code must not raise
            self.fault_count += 1

    def _start(self, state: NavState, time_s: float) -> None:
        self._target = state.position_ned_m
        self.done = False
        self._begin(0, state, time_s)

    def _emit(self, kind: MissionEventKind, seq: int) -> None:
        self._events.append(MissionEvent(kind, seq))
        callback = {MissionEventKind.ITEM_REACHED: self._on_reached,
                    MissionEventKind.CURRENT_CHANGED: self._on_current}.get(kind)
        if callback is not None:
            try:
                callback(seq)
            except Exception:  # a failing observer must not stop the mission
                self.fault_count += 1

    def _begin(self, index: int, st: NavState, t: float) -> None:
        if index >= len(self.items):
            self._finish(st, t)
            return
        self.current_index, item = index, self.items[index]
        self._emit(MissionEventKind.CURRENT_CHANGED, item.seq)
        self._sub, self._goto, self._hold_since = None, None, NAN
        self.landed_state_hint = LandedState.IN_AIR
        p, cmd = self.params, item.command
        pos = _fill(item.position_ned_m, self._target)
        if cmd == NavCommand.NAV_TAKEOFF:
            alt = self.home_ned_m[2] - pos[2] if _fin(item.position_ned_m[2]) else p.takeoff_alt_m
            self._sub = Takeoff(p, alt, self.home_ned_m)
        elif cmd == NavCommand.NAV_LAND:  # no position: land where the vehicle is
            x, y = item.position_ned_m[0], item.position_ned_m[1]
            self._land_xy = (x, y) if _fin(x) and _fin(y) else (st.position_ned_m[0], st.position_ned_m[1])
            self._goto = _Goto(st, t, (self._land_xy[0], self._land_xy[1], st.position_ned_m[2]), p)
        elif cmd == NavCommand.NAV_RETURN_TO_LAUNCH:
            self._sub = ReturnToLaunch(p, self.home_ned_m)
        elif cmd in (NavCommand.NAV_WAYPOINT, NavCommand.NAV_LOITER_TIME):
            self._target = pos
            if st.landed:  # PX4 takes off first when a mission starts on the ground
                alt = max(self.home_ned_m[2] - pos[2], p.takeoff_alt_m)
                self._sub = Takeoff(p, alt, self.home_ned_m)
            else:
                self._new_waypoint_goto(st, t)
        else:  # a DO command: PX4 executes it at once and reports it reached
            if cmd == NavCommand.DO_CHANGE_SPEED and _fin(item.param2) and item.param2 != -1.0:
                self._speed_m_s = item.param2 if item.param2 > 0.0 else NAN  # -2 (or <= 0): back to default
            self._emit(MissionEventKind.ITEM_REACHED, item.seq)
            self._begin(index + 1, st, t)
            return
        if self._sub is not None:
            self._sub.start(st, t)
            self.landed_state_hint = self._sub.landed_state_hint

    def _new_waypoint_goto(self, st: NavState, t: float) -> None:
        item = self.items[self.current_index]
        yaw = _wrap_pi(item.param4 * _D2R) if _fin(item.param4) else NAN
        self._goto = _Goto(st, t, self._target, self.params, yaw=yaw, speed=self._speed_m_s)

    def _finish(self, st: NavState, t: float) -> None:
        if not self.done:
            self.done = True
            self._emit(MissionEventKind.FINISHED, self.current_seq)
        if not isinstance(self._sub, Land | ReturnToLaunch):  # PX4 loiters at the last waypoint
            last = self._target if all(_fin(c) for c in self._target) and not st.landed else None
            self._sub = Hold(self.params, point_ned_m=last)
            self._sub.start(st, t)

    def _reached(self, st: NavState, t: float) -> None:
        item = self.items[self.current_index]
        self._emit(MissionEventKind.ITEM_REACHED, item.seq)
        if item.command in (NavCommand.NAV_LAND, NavCommand.NAV_RETURN_TO_LAUNCH):
            self._finish(st, t)  # PX4 ends the mission on the ground
        elif item.autocontinue:
            self._begin(self.current_index + 1, st, t)
        else:
            self._finish(st, t)

    def _update(self, state: NavState, time_s: float) -> TrajectorySetpoint:
        if not self.items:
            self.done = True
            return TrajectorySetpoint(state.position_ned_m, (0.0, 0.0, 0.0), NAN3, state.yaw_rad, 0.0)
        if self.done:
            return self._sub.update(state, time_s) if self._sub else self._fallback
        item, p = self.items[self.current_index], self.params
        cmd = item.command
        if self._sub is not None:  # takeoff, land, RTL, or the implicit takeoff before a waypoint
            sp = self._sub.update(state, time_s)
            self.landed_state_hint = self._sub.landed_state_hint
            if self._sub.done:
                if isinstance(self._sub, Takeoff) and cmd != NavCommand.NAV_TAKEOFF:
                    self._sub = None
                    self._new_waypoint_goto(state, time_s)
                else:
                    self._reached(state, time_s)
            return sp
        assert self._goto is not None
        if cmd == NavCommand.NAV_LAND:
            if self._goto.reached(state, time_s, wait_line=True):
                self._sub = Land(p, self.home_ned_m[2], self._land_xy)
                self._sub.start(state, time_s)
                self.landed_state_hint = LandedState.LANDING
            return self._goto.setpoint(time_s)
        sp = self._goto.setpoint(time_s)
        if not _fin(self._hold_since):
            radius = item.param2 if cmd == NavCommand.NAV_WAYPOINT else NAN
            if self._goto.reached(state, time_s, radius):
                self._hold_since = time_s
        hold_s = item.param1 if _fin(item.param1) and item.param1 > 0.0 else 0.0
        if _fin(self._hold_since) and time_s - self._hold_since >= hold_s:
            self._reached(state, time_s)
        return sp


__all__ = ["MissionEvent", "MissionEventKind", "MissionExecutor", "MissionItem", "NavCommand"]
