"""The takeoff altitude PX4's navigator flies to (``takeoff.cpp`` ``Takeoff::set_takeoff_position``).

With a valid home, the minimum is the current altitude + MIS_TAKEOFF_ALT. A requested altitude (NAV_TAKEOFF
param7, AMSL) below it is raised to it, with the critical STATUSTEXT "Using minimum takeoff altitude: X m" when
it was more than 0.1 m below (MAVProxy's ``takeoff 5`` sends 5 m AMSL). Without a request (NaN param7, or a plain
switch to TAKEOFF mode: PX4 invalidates the takeoff triplet once it is used) the minimum is used and the same
text goes out as info. A result below the current altitude is raised to it ("Already higher than takeoff
altitude"). Altitudes here are metres above home, the request is AMSL.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mavlink_bridge.mavlink import mavlink2

_M = mavlink2


@dataclass(frozen=True, slots=True)
class TakeoffAltitude:
    """The resolved target above home and the STATUSTEXTs (severity, text) PX4 sends about it."""

    altitude_m: float
    texts: tuple[tuple[int, str], ...] = ()


def resolve_takeoff_altitude(
    requested_amsl_m: float, home_amsl_m: float, current_altitude_m: float, min_takeoff_alt_m: float
) -> TakeoffAltitude:
    """PX4's takeoff altitude above home for a NAV_TAKEOFF param7 (NaN: none) at ``current_altitude_m``."""
    minimum = current_altitude_m + min_takeoff_alt_m
    text = f"Using minimum takeoff altitude: {min_takeoff_alt_m:.2f} m"
    texts: list[tuple[int, str]] = []
    if math.isfinite(requested_amsl_m):
        altitude = requested_amsl_m - home_amsl_m
        if altitude < minimum:
            if altitude < minimum - 0.1:
                texts.append((_M.MAV_SEVERITY_CRITICAL, text))
            altitude = minimum
    else:
        altitude = minimum
        texts.append((_M.MAV_SEVERITY_INFO, text))
    if altitude < current_altitude_m:
        altitude = current_altitude_m
        texts.append((_M.MAV_SEVERITY_CRITICAL, "Already higher than takeoff altitude"))
    return TakeoffAltitude(altitude, tuple(texts))


__all__ = ["TakeoffAltitude", "resolve_takeoff_altitude"]
