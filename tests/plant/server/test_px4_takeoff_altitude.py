"""Takeoff altitude as PX4's navigator resolves it (``takeoff.cpp``), driven as MAVProxy / a GCS would.

The unit tests check :func:`resolve_takeoff_altitude`; the process tests fly ``plant-sitl`` over UDP with raw
COMMAND_LONGs from a GCS client (pymavlink through mavlink_bridge): MAVProxy's ``takeoff 5`` (NAV_TAKEOFF
param7 = 5 m AMSL, far below home) climbs to MIS_TAKEOFF_ALT with "Using minimum takeoff altitude", and a later
plain switch to TAKEOFF mode climbs to MIS_TAKEOFF_ALT again, not to the previous command's altitude.
"""

from __future__ import annotations

import math

import pytest
from conftest import start_sitl
from px4_clients import RawGcs

from mavlink_bridge.mavlink import mavlink2
from plant_sitl.onboard.takeoff_altitude import resolve_takeoff_altitude

M = mavlink2
HOME_AMSL = 488.0
SPEED = 2.0
HOLD_MODE, TAKEOFF_MODE = 0x03040000, 0x02040000
NAN = math.nan


# Unit --------------------------------------------------------------------------------------------
def test_a_low_request_is_raised_to_the_minimum_with_a_critical_text() -> None:
    r = resolve_takeoff_altitude(5.0, HOME_AMSL, 0.0, 2.5)  # MAVProxy "takeoff 5"
    assert r.altitude_m == pytest.approx(2.5)
    assert r.texts == ((M.MAV_SEVERITY_CRITICAL, "Using minimum takeoff altitude: 2.50 m"),)


def test_no_request_uses_current_plus_mis_takeoff_alt_with_an_info_text() -> None:
    r = resolve_takeoff_altitude(NAN, HOME_AMSL, 1.0, 2.5)
    assert r.altitude_m == pytest.approx(3.5) and r.texts[0][0] == M.MAV_SEVERITY_INFO


def test_a_request_above_the_minimum_is_flown_silently_and_one_within_10_cm_is_raised_silently() -> None:
    high = resolve_takeoff_altitude(HOME_AMSL + 6.0, HOME_AMSL, 0.0, 2.5)
    assert high.altitude_m == pytest.approx(6.0) and high.texts == ()
    near = resolve_takeoff_altitude(HOME_AMSL + 2.45, HOME_AMSL, 0.0, 2.5)
    assert near.altitude_m == pytest.approx(2.5) and near.texts == ()


def test_never_below_the_current_altitude() -> None:
    r = resolve_takeoff_altitude(HOME_AMSL + 1.0, HOME_AMSL, 4.0, -1.0)  # a negative minimum clearance
    assert r.altitude_m == pytest.approx(4.0) and r.texts[-1][1] == "Already higher than takeoff altitude"


# Process, over UDP ---------------------------------------------------------------------------------
def _relative_alt_m(gcs: RawGcs, since: float = 0.0) -> list[float]:
    return [m.relative_alt / 1000.0 for m in gcs.of_type("GLOBAL_POSITION_INT", since)]


def _mode(gcs: RawGcs) -> int | None:
    beats = [m for m in gcs.of_type("HEARTBEAT") if m.get_srcSystem() == 1 and m.get_srcComponent() == 1]
    return int(beats[-1].custom_mode) if beats else None


def _armed(gcs: RawGcs) -> bool:
    beats = [m for m in gcs.of_type("HEARTBEAT") if m.get_srcSystem() == 1 and m.get_srcComponent() == 1]
    return bool(beats and beats[-1].base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)


def _arm(gcs: RawGcs) -> None:
    gcs.wait(lambda: _mode(gcs) is not None, 5.0, "the vehicle's HEARTBEAT")
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == M.MAV_RESULT_ACCEPTED


def _climbed_and_holding(gcs: RawGcs, altitude_m: float, since: float) -> bool:
    alts = _relative_alt_m(gcs, since)
    return bool(alts) and abs(alts[-1] - altitude_m) < 0.3 and _mode(gcs) == HOLD_MODE


def test_mavproxy_takeoff_5_amsl_climbs_to_mis_takeoff_alt_and_stays_up() -> None:
    with start_sitl("--speed-factor", str(SPEED), "--seed", "15") as sitl:
        gcs = RawGcs(sitl)
        try:
            _arm(gcs)
            t0 = gcs.messages[-1][0]
            # MAVProxy: command_long(MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt) with alt AMSL.
            assert gcs.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5.0) == M.MAV_RESULT_ACCEPTED
            gcs.wait(lambda: _climbed_and_holding(gcs, 2.5, t0), 15.0 / SPEED + 5.0, "Hold at 2.5 m")
            assert "Using minimum takeoff altitude: 2.50 m" in gcs.texts()
            hold_from = gcs.messages[-1][0]
            gcs.wait(lambda: len(gcs.of_type("HEARTBEAT", hold_from)) >= 6, 10.0, "6 s of Hold")
            assert _armed(gcs) and min(_relative_alt_m(gcs, hold_from)) > 2.0  # no auto-disarm on the ground
            assert max(_relative_alt_m(gcs, t0)) < 3.0
        finally:
            gcs.close()


def test_a_later_switch_to_takeoff_mode_uses_mis_takeoff_alt_not_the_old_altitude() -> None:
    with start_sitl("--speed-factor", str(SPEED), "--seed", "16") as sitl:
        gcs = RawGcs(sitl)
        try:
            _arm(gcs)
            t0 = gcs.messages[-1][0]
            assert gcs.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, NAN, NAN, HOME_AMSL + 6.0) == M.MAV_RESULT_ACCEPTED
            gcs.wait(lambda: _climbed_and_holding(gcs, 6.0, t0), 20.0 / SPEED + 5.0, "Hold at 6 m")
            assert gcs.command(M.MAV_CMD_NAV_LAND, 0, 0, 0, NAN, NAN, NAN, NAN) == M.MAV_RESULT_ACCEPTED
            gcs.wait(lambda: not _armed(gcs), 30.0 / SPEED + 5.0, "landed and auto-disarmed")
            _arm(gcs)
            t1 = gcs.messages[-1][0]
            base = float(M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_SAFETY_ARMED)
            assert gcs.command(M.MAV_CMD_DO_SET_MODE, base, 4, 2) == M.MAV_RESULT_ACCEPTED  # AUTO / TAKEOFF
            gcs.wait(lambda: _mode(gcs) == TAKEOFF_MODE or _climbed_and_holding(gcs, 2.5, t1), 3.0, "Takeoff mode")
            gcs.wait(lambda: _climbed_and_holding(gcs, 2.5, t1), 15.0 / SPEED + 5.0, "Hold at MIS_TAKEOFF_ALT 2.5 m")
            assert max(_relative_alt_m(gcs, t1)) < 3.2
        finally:
            gcs.close()
