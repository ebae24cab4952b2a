"""Return mode altitude as PX4's ``rtl.cpp``: RTL_RETURN_ALT, the RTL_CONE_ANG cone, RTL_DESCEND_ALT.

Unit tests of :func:`rtl_return_altitude_m`, a closed-loop navigator check near home (the cone), and MAVSDK
(``set_return_to_launch_altitude`` + ``return_to_launch``) flying ``plant-sitl``: it returns at the set altitude,
not at the 30 m default, descends to RTL_DESCEND_ALT, waits RTL_LAND_DELAY, lands and disarms.
"""

from __future__ import annotations

import dataclasses
import math
import time

import pytest
from conftest import start_sitl
from px4_clients import RawGcs
from test_mavsdk_acceptance import SPEED, MavsdkPilot, mavsdk_port, sim, wait_for
from test_navigator import Vehicle, alt

from mavlink_bridge.geo import ned_to_geo
from mavlink_bridge.types import GeoPoint
from plant_sitl.onboard.navigator import NavigatorParams, ReturnToLaunch
from plant_sitl.onboard.rtl_altitude import rtl_return_altitude_m

HOME = GeoPoint(47.397742, 8.545594, 488.0)


@pytest.mark.parametrize(
    ("distance_m", "current_m", "cone_deg", "expected_m"),
    [
        (50.0, 3.0, 45.0, 30.0),  # outside RTL_MIN_DIST: RTL_RETURN_ALT
        (6.0, 3.0, 45.0, 6.0),  # inside: on the 45 deg cone, d / tan(45)
        (3.0, 1.0, 45.0, 4.0),  # the cone would give 3 m: at least 2 * NAV_ACC_RAD
        (1.0, 0.5, 45.0, 2.0),  # over the destination: 2 * d
        (1.0, 5.0, 45.0, 5.0),  # never descend to return
        (6.0, 3.0, 0.0, 30.0),  # no cone: always RTL_RETURN_ALT
        (6.0, 40.0, 0.0, 40.0),  # ... or the current height when above it
        (8.0, 1.0, 80.0, 4.0),  # a steep cone: 8 / tan(80) = 1.4 -> 2 * NAV_ACC_RAD
    ],
)
def test_return_altitude_follows_px4_cone(distance_m: float, current_m: float, cone_deg: float,
                                          expected_m: float) -> None:
    got = rtl_return_altitude_m(distance_m, current_m, 30.0, cone_deg, 10.0, 2.0)
    assert got == pytest.approx(expected_m)


def test_return_close_to_home_climbs_only_to_the_cone() -> None:
    veh = Vehicle.airborne((6.0, 0.0, -2.0))
    veh.fly(ReturnToLaunch(NavigatorParams(), home_ned_m=(0.0, 0.0, 0.0)), 12.0)
    assert 5.4 < max(alt(s) for s in veh.log) < 6.6  # 6 m on the 45 deg cone, not RTL_RETURN_ALT 30 m
    no_cone = dataclasses.replace(NavigatorParams(), rtl_cone_half_angle_deg=0.0)
    veh = Vehicle.airborne((6.0, 0.0, -2.0))
    veh.fly(ReturnToLaunch(no_cone), 12.0)
    assert max(alt(s) for s in veh.log) > 20.0


def test_mavsdk_return_to_launch_uses_rtl_return_and_descend_altitudes() -> None:
    port = mavsdk_port()
    with start_sitl("--speed-factor", str(SPEED), "--seed", "17", "--param", "RTL_LAND_DELAY=3",
                    api_remote_port=port) as sitl:
        gcs = RawGcs(sitl)
        pilot = MavsdkPilot(port)
        try:
            pilot.wait_healthy()
            pilot.action.set_return_to_launch_altitude(8.0)  # PARAM_SET RTL_RETURN_ALT
            assert pilot.action.get_return_to_launch_altitude() == pytest.approx(8.0)
            pilot.param.set_param_float("RTL_DESCEND_ALT", 4.0)
            pilot.take_off(3.0)
            target = ned_to_geo((25.0, 0.0, 0.0), HOME)
            pilot.action.goto_location(target.latitude_deg, target.longitude_deg, HOME.altitude_amsl_m + 3.0, 0.0)
            wait_for(lambda: pilot.ned().position.north_m > 24.0 and abs(pilot.ned().velocity.north_m_s) < 0.3,
                     sim(20.0), "25 m north")
            rtl_from = time.monotonic()
            pilot.action.return_to_launch()
            wait_for(lambda: not pilot.telemetry.armed(), sim(60.0), "landed and disarmed after Return")

            track = [(m.relative_alt / 1000.0, m) for m in gcs.of_type("GLOBAL_POSITION_INT", rtl_from)]
            assert 7.5 < max(a for a, _ in track) < 8.6  # RTL_RETURN_ALT 8 m, not the 30 m default
            loiter_ms = [m.time_boot_ms for a, m in track if _from_home_m(m) < 1.0 and abs(a - 4.0) < 0.4]
            assert loiter_ms and (max(loiter_ms) - min(loiter_ms)) / 1000.0 > 2.5  # RTL_DESCEND_ALT for 3 s
            assert -pilot.ned().position.down_m < 0.3
        finally:
            pilot.close()
            gcs.close()


def _from_home_m(m: object) -> float:
    lat, lon = m.lat / 1e7, m.lon / 1e7  # type: ignore[attr-defined]
    dn = math.radians(lat - HOME.latitude_deg) * 6371000.0
    de = math.radians(lon - HOME.longitude_deg) * 6371000.0 * math.cos(math.radians(HOME.latitude_deg))
    return math.hypot(dn, de)
