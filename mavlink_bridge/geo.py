"""Local NED <-> WGS-84 around a reference point: PX4's azimuthal equidistant projection.

PX4 ``lib/geo`` ``MapProjection::project/reproject`` (the same formulas): exact enough for
the few-kilometre flights of SITL and motion-capture rooms.
"""

from __future__ import annotations

import math

from mavlink_bridge.types import GeoPoint, Vec3

EARTH_RADIUS_M = 6371000.0


def ned_to_geo(position_ned_m: Vec3, origin: GeoPoint) -> GeoPoint:
    """Local NED position (m) to latitude/longitude/AMSL altitude around origin."""
    x = position_ned_m[0] / EARTH_RADIUS_M
    y = position_ned_m[1] / EARTH_RADIUS_M
    c = math.hypot(x, y)
    lat0 = math.radians(origin.latitude_deg)
    lon0 = math.radians(origin.longitude_deg)
    sin_lat0, cos_lat0 = math.sin(lat0), math.cos(lat0)
    if c > 0.0:  # sin(c)/c stays accurate for tiny c; a larger cut-off snaps µm offsets to the origin
        sin_c, cos_c = math.sin(c), math.cos(c)
        lat = math.asin(cos_c * sin_lat0 + (x * sin_c * cos_lat0) / c)
        lon = lon0 + math.atan2(y * sin_c, c * cos_lat0 * cos_c - x * sin_lat0 * sin_c)
    else:
        lat, lon = lat0, lon0
    return GeoPoint(math.degrees(lat), math.degrees(lon), origin.altitude_amsl_m - position_ned_m[2])


def geo_to_ned(point: GeoPoint, origin: GeoPoint) -> Vec3:
    """Latitude/longitude/AMSL altitude to local NED (m) around origin."""
    lat0 = math.radians(origin.latitude_deg)
    lon0 = math.radians(origin.longitude_deg)
    lat = math.radians(point.latitude_deg)
    lon = math.radians(point.longitude_deg)
    cos_dlon = math.cos(lon - lon0)
    arg = max(-1.0, min(1.0, math.sin(lat0) * math.sin(lat) + math.cos(lat0) * math.cos(lat) * cos_dlon))
    c = math.acos(arg)
    k = c / math.sin(c) if abs(c) > 1e-12 else 1.0
    north = k * (math.cos(lat0) * math.sin(lat) - math.sin(lat0) * math.cos(lat) * cos_dlon) * EARTH_RADIUS_M
    east = k * math.cos(lat) * math.sin(lon - lon0) * EARTH_RADIUS_M
    return (north, east, origin.altitude_amsl_m - point.altitude_amsl_m)


__all__ = ["EARTH_RADIUS_M", "geo_to_ned", "ned_to_geo"]
