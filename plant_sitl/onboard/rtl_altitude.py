"""Return altitude of a multicopter RTL with PX4's altitude cone (navigator ``rtl.cpp``).

PX4 ``RTL::calculate_return_alt_from_cone_half_angle`` (``computeReturnAltitude`` since v1.18, same arithmetic),
heights above the destination (home here), ``d`` the horizontal distance to it:

* RTL_CONE_ANG = 0: no cone, max(current, RTL_RETURN_ALT).
* d <= NAV_ACC_RAD: 2·d (over the destination there is no need to climb).
* otherwise RTL_RETURN_ALT, lowered inside RTL_MIN_DIST to the cone, d / tan(clamp(RTL_CONE_ANG, 1, 89) deg), and
  never below 2·NAV_ACC_RAD (so the vehicle does not touch the ground while still moving horizontally).
* Finally the vehicle never descends to return: below the current height it keeps the current height, and the
  result is capped at RTL_RETURN_ALT.
"""

from __future__ import annotations

import math


def rtl_return_altitude_m(
    distance_m: float,
    current_altitude_m: float,
    return_alt_m: float,
    cone_half_angle_deg: float,
    min_dist_m: float,
    acceptance_radius_m: float,
) -> float:
    """Return height above the destination, PX4's cone rule (module docstring)."""
    if not cone_half_angle_deg > 0.0:
        return max(current_altitude_m, return_alt_m)
    altitude = return_alt_m
    if distance_m <= acceptance_radius_m:
        altitude = 2.0 * distance_m
    else:
        if distance_m <= min_dist_m:
            cone = math.radians(min(max(cone_half_angle_deg, 1.0), 89.0))
            altitude = min(distance_m / math.tan(cone), altitude)
        altitude = max(altitude, 2.0 * acceptance_radius_m)
    return current_altitude_m if altitude < current_altitude_m else min(altitude, return_alt_m)


__all__ = ["rtl_return_altitude_m"]
