"""Local NED <-> WGS-84 around an origin (PX4 MapProjection)."""

from __future__ import annotations

import math

from hypothesis import given
from hypothesis import strategies as st

from mavlink_bridge.geo import EARTH_RADIUS_M, geo_to_ned, ned_to_geo
from mavlink_bridge.types import GeoPoint

ZURICH = GeoPoint(47.397742, 8.545594, 488.0)  # PX4 SITL home

origins = st.builds(
    GeoPoint,
    st.floats(-80.0, 80.0),
    st.floats(-180.0, 180.0),
    st.floats(-100.0, 5000.0),
)
offsets_m = st.tuples(st.floats(-1e4, 1e4), st.floats(-1e4, 1e4), st.floats(-1e3, 1e3))


@given(offsets_m, origins)
def test_round_trip_within_a_micrometre_over_10_km(p: tuple[float, float, float], origin: GeoPoint) -> None:
    back = geo_to_ned(ned_to_geo(p, origin), origin)
    assert all(abs(a - b) < 1e-6 for a, b in zip(p, back, strict=True)), (p, back)


@given(st.tuples(st.floats(-1e-5, 1e-5), st.floats(-1e-5, 1e-5), st.just(0.0)), origins)
def test_round_trip_of_tiny_offsets(p: tuple[float, float, float], origin: GeoPoint) -> None:
    # Offsets of micrometres used to snap to the origin.
    back = geo_to_ned(ned_to_geo(p, origin), origin)
    assert all(abs(a - b) < 1e-6 for a, b in zip(p, back, strict=True)), (p, back)


def test_origin_maps_to_zero() -> None:
    assert ned_to_geo((0.0, 0.0, 0.0), ZURICH) == ZURICH
    assert geo_to_ned(ZURICH, ZURICH) == (0.0, 0.0, 0.0)


def test_directions_and_altitude() -> None:
    north = ned_to_geo((1000.0, 0.0, 0.0), ZURICH)
    east = ned_to_geo((0.0, 1000.0, 0.0), ZURICH)
    up = ned_to_geo((0.0, 0.0, -10.0), ZURICH)
    assert north.latitude_deg > ZURICH.latitude_deg and math.isclose(north.longitude_deg, ZURICH.longitude_deg)
    assert east.longitude_deg > ZURICH.longitude_deg
    assert math.isclose(east.latitude_deg, ZURICH.latitude_deg, abs_tol=1e-6)
    assert up.altitude_amsl_m == ZURICH.altitude_amsl_m + 10.0  # NED z is down


def test_one_km_north_is_the_arc_length() -> None:
    north = ned_to_geo((1000.0, 0.0, 0.0), ZURICH)
    expected_deg = math.degrees(1000.0 / EARTH_RADIUS_M)
    assert math.isclose(north.latitude_deg - ZURICH.latitude_deg, expected_deg, rel_tol=1e-9)


def test_east_degrees_scale_with_cos_latitude() -> None:
    east = ned_to_geo((0.0, 1000.0, 0.0), ZURICH)
    expected_deg = math.degrees(1000.0 / EARTH_RADIUS_M) / math.cos(math.radians(ZURICH.latitude_deg))
    assert math.isclose(east.longitude_deg - ZURICH.longitude_deg, expected_deg, rel_tol=1e-6)


@given(st.floats(-1e4, 1e4), st.floats(-1e4, 1e4), origins)
def test_distance_is_preserved_from_the_origin(north: float, east: float, origin: GeoPoint) -> None:
    # Azimuthal equidistant: the great-circle distance from the origin equals the local distance.
    g = ned_to_geo((north, east, 0.0), origin)
    lat0, lat = math.radians(origin.latitude_deg), math.radians(g.latitude_deg)
    dlon = math.radians(g.longitude_deg - origin.longitude_deg)
    h = math.sin((lat - lat0) / 2) ** 2 + math.cos(lat0) * math.cos(lat) * math.sin(dlon / 2) ** 2
    arc_m = 2 * EARTH_RADIUS_M * math.asin(math.sqrt(h))
    assert math.isclose(arc_m, math.hypot(north, east), abs_tol=1e-6)
