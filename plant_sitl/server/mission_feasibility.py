"""Mission feasibility checks at upload, after PX4's navigator ``FeasibilityChecker`` (MissionFeasibility/).

Checks, in item order, on a complete uploaded mission (plan type 0; fence and rally plans get the range check):

* **Latitude / longitude range** of every item in a global frame: latitude in [-90, 90] and longitude in
  [-180, 180] degrees. Refused with ``MAV_MISSION_INVALID_PARAM5_X`` / ``MAV_MISSION_INVALID_PARAM6_Y`` (the
  MAVLink result naming the field; MISSION_ITEM_INT carries them as degrees * 1e7, so 200 deg still fits an int32).
* **MIS_DIST_1WP**: the horizontal distance from home to the first item with a position must be below it
  (PX4 ``checkDistanceToFirstWaypoint``: ``dist < MIS_DIST_1WP`` passes; 0 or less disables the check).
* **MIS_DIST_WPS**: the distance between consecutive items with a position must not exceed it
  (PX4 ``checkDistancesBetweenWaypoints``; 0 or less disables it).

Both distance checks are refused with ``MAV_MISSION_ERROR``. The texts are PX4's STATUSTEXTs ("First waypoint too
far away: %dm, %d max", "Distance between waypoints too far: %d meters, %d max."). Difference from PX4, on
purpose: PX4 ACKs the upload and marks the mission invalid in the navigator (it then refuses to start it); here
the upload itself is refused, so an unsafe plan never replaces the stored one and the client learns it at once.

Items with lat = lon = 0 in a global frame carry no horizontal target (as for QGC's NAV_TAKEOFF) and are skipped
by the distance checks; local-frame items are metres from home. Distances are great-circle distances (PX4's
azimuthal equidistant projection in :mod:`mavlink_bridge.geo` keeps the distance to the origin exact).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from mavlink_bridge.geo import geo_to_ned
from mavlink_bridge.mavlink import mavlink2
from mavlink_bridge.types import GeoPoint
from plant_sitl.server.mission_items import MISSION, MissionItem

_M = mavlink2
GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})  # GLOBAL(_INT), GLOBAL_RELATIVE_ALT(_INT), GLOBAL_TERRAIN_ALT(_INT)
LOCAL_FRAMES = frozenset({1})  # LOCAL_NED, metres from home (the only local frame the navigator flies)
# PX4 MissionBlock::item_contains_position: waypoint, loiters, land, takeoff, loiter-to-alt, VTOL takeoff/land.
POSITION_COMMANDS = frozenset({16, 17, 18, 19, 21, 22, 31, 84, 85})


@dataclass(frozen=True, slots=True)
class MissionRefusal:
    """Why a plan is refused: the MAV_MISSION_RESULT for the MISSION_ACK and the STATUSTEXT."""

    result: int
    text: str


@dataclass(frozen=True, slots=True)
class FeasibilityLimits:
    """PX4 mission parameters (metres; 0 or less disables a check)."""

    max_first_waypoint_distance_m: float = 900.0  # MIS_DIST_1WP
    max_waypoint_distance_m: float = 900.0  # MIS_DIST_WPS


def range_refusal(item: MissionItem) -> MissionRefusal | None:
    """Latitude / longitude outside the globe in a global frame, else None."""
    if item.frame not in GLOBAL_FRAMES:
        return None
    lat_deg, lon_deg, _ = item.coordinates
    number = item.seq + 1  # PX4 counts items from 1 in its texts
    if not -90.0 <= lat_deg <= 90.0:
        return MissionRefusal(
            int(_M.MAV_MISSION_INVALID_PARAM5_X),
            f"Mission rejected: item {number}: latitude {lat_deg:.7f} outside -90..90",
        )
    if not -180.0 <= lon_deg <= 180.0:
        return MissionRefusal(
            int(_M.MAV_MISSION_INVALID_PARAM6_Y),
            f"Mission rejected: item {number}: longitude {lon_deg:.7f} outside -180..180",
        )
    return None


def horizontal_offset_m(item: MissionItem, home: GeoPoint) -> tuple[float, float] | None:
    """(north, east) of an item's position from home in metres, or None if it has no horizontal position."""
    if item.command not in POSITION_COMMANDS:
        return None
    a, b, _ = item.coordinates
    if item.frame in GLOBAL_FRAMES:
        if a == 0.0 and b == 0.0:
            return None
        north, east, _ = geo_to_ned(GeoPoint(a, b, home.altitude_amsl_m), home)
        return north, east
    if item.frame in LOCAL_FRAMES:
        return a, b
    return None


def check_plan(
    items: Sequence[MissionItem], mission_type: int, home: GeoPoint, limits: FeasibilityLimits
) -> MissionRefusal | None:
    """The first failed check of a complete plan (see the module docstring), or None if it is feasible."""
    for item in items:
        refusal = range_refusal(item)
        if refusal is not None:
            return refusal
    if mission_type != MISSION:
        return None
    previous: tuple[float, float] | None = None
    for item in items:
        here = horizontal_offset_m(item, home)
        if here is None:
            continue
        if previous is None:
            distance_m = math.hypot(*here)
            limit = limits.max_first_waypoint_distance_m
            if limit > 0.0 and not distance_m < limit:
                return MissionRefusal(
                    int(_M.MAV_MISSION_ERROR), f"First waypoint too far away: {distance_m:.0f}m, {limit:.0f} max"
                )
        else:
            distance_m = math.hypot(here[0] - previous[0], here[1] - previous[1])
            limit = limits.max_waypoint_distance_m
            if limit > 0.0 and distance_m > limit:
                return MissionRefusal(
                    int(_M.MAV_MISSION_ERROR),
                    f"Distance between waypoints too far: {distance_m:.0f} meters, {limit:.0f} max.",
                )
        previous = here
    return None


__all__ = [
    "GLOBAL_FRAMES",
    "LOCAL_FRAMES",
    "POSITION_COMMANDS",
    "FeasibilityLimits",
    "MissionRefusal",
    "check_plan",
    "horizontal_offset_m",
    "range_refusal",
]
