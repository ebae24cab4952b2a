"""INJECT_FAILURE of the sensors as PX4 SITL handles it, driven by MAVSDK's Failure plugin (its failure_injection.py)
and by raw commands on the in-memory rig.

SYS_FAILURE_EN = 1, take off, ``failure.inject(SENSOR_GPS, OFF, 0)``: ACCEPTED (the example no longer stops at
UNSUPPORTED), GPS_RAW_INT loses its fix, MAVSDK's health shows no global position, and after EKF2_NOAID_TOUT the
position is invalid and the failsafe descends (AUTO/LAND) to the ground and disarms. The rig tests cover the
other units and types (PX4 FailureInjection: gyro/accel/mag/baro off and stuck, GPS off/stuck/wrong), what the
vehicle then reports (HIGHRES_IMU, GPS_RAW_INT, SYS_STATUS) and how its checks and failsafes react.
"""

from __future__ import annotations

import time

from conftest import SimRig, start_sitl
from px4_clients import RawGcs
from test_mavsdk_acceptance import SPEED, MavsdkPilot, mavsdk_port, sim, wait_for

from mavlink_bridge import commands
from mavlink_bridge.mavlink import mavlink2
from mavlink_bridge.types import FlightMode
from plant_sitl.onboard.sensor_failures import EKF2_NOAID_TOUT_S

M = mavlink2


def _inject(rig: SimRig, unit: int, failure_type: int, instance: int = 0) -> int:
    return rig.command(commands.make_command(M.MAV_CMD_INJECT_FAILURE, [unit, failure_type, instance])).result


def test_gps_failure_answers(make_rig) -> None:  # type: ignore[no-untyped-def]
    rig = make_rig({"SYS_FAILURE_EN": 0})
    assert _inject(rig, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_OFF) == M.MAV_RESULT_DENIED  # disabled
    rig = make_rig({"SYS_FAILURE_EN": 1})
    assert _inject(rig, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_GARBAGE) == M.MAV_RESULT_UNSUPPORTED
    assert _inject(rig, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_OFF, 3) == M.MAV_RESULT_DENIED  # no such receiver
    assert _inject(rig, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_OFF) == M.MAV_RESULT_ACCEPTED
    rig.run(EKF2_NOAID_TOUT_S + 1.0)
    status = rig.api_messages("SYS_STATUS")[-1]
    assert not status.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_GPS
    assert rig.api_messages("GPS_RAW_INT")[-1].fix_type == M.GPS_FIX_TYPE_NO_FIX
    assert _inject(rig, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_OK) == M.MAV_RESULT_ACCEPTED
    since = rig.now
    rig.run(1.0)
    assert rig.api_messages("GPS_RAW_INT", since)[-1].fix_type == M.GPS_FIX_TYPE_3D_FIX
    assert rig.api_messages("SYS_STATUS", since)[-1].onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_GPS
    assert rig.mode() == FlightMode.HOLD  # on the ground, disarmed: no failsafe


UNITS = (M.FAILURE_UNIT_SENSOR_GYRO, M.FAILURE_UNIT_SENSOR_ACCEL, M.FAILURE_UNIT_SENSOR_MAG,
         M.FAILURE_UNIT_SENSOR_BARO, M.FAILURE_UNIT_SENSOR_GPS)


def test_each_unit_answers_the_types_px4_sitl_simulates(make_rig) -> None:  # type: ignore[no-untyped-def]
    rig = make_rig({"SYS_FAILURE_EN": 1})
    for unit in UNITS:
        for kind in (M.FAILURE_TYPE_OFF, M.FAILURE_TYPE_STUCK, M.FAILURE_TYPE_OK):
            assert _inject(rig, unit, kind) == M.MAV_RESULT_ACCEPTED, (unit, kind)
        for kind in (M.FAILURE_TYPE_GARBAGE, M.FAILURE_TYPE_SLOW, M.FAILURE_TYPE_DELAYED,
                     M.FAILURE_TYPE_INTERMITTENT):
            assert _inject(rig, unit, kind) == M.MAV_RESULT_UNSUPPORTED, (unit, kind)
        expected_wrong = M.MAV_RESULT_ACCEPTED if unit == M.FAILURE_UNIT_SENSOR_GPS else M.MAV_RESULT_UNSUPPORTED
        assert _inject(rig, unit, M.FAILURE_TYPE_WRONG) == expected_wrong
        assert _inject(rig, unit, M.FAILURE_TYPE_OK) == M.MAV_RESULT_ACCEPTED
    for absent in (M.FAILURE_UNIT_SENSOR_AIRSPEED, M.FAILURE_UNIT_SENSOR_OPTICAL_FLOW, M.FAILURE_UNIT_SENSOR_VIO,
                   M.FAILURE_UNIT_SENSOR_DISTANCE_SENSOR):
        assert _inject(rig, absent, M.FAILURE_TYPE_OFF) == M.MAV_RESULT_UNSUPPORTED


def _health(rig: SimRig, since: float) -> int:
    return int(rig.api_messages("SYS_STATUS", since)[-1].onboard_control_sensors_health)


def test_baro_off_on_the_ground_clears_its_fields_and_health_and_blocks_arming(make_rig) -> None:  # type: ignore[no-untyped-def]
    rig = make_rig({"SYS_FAILURE_EN": 1})
    rig.run(0.5)
    assert rig.api_messages("HIGHRES_IMU")[-1].fields_updated == 0x1BFF  # every sensor but the absent airspeed (bit 10)
    assert _inject(rig, M.FAILURE_UNIT_SENSOR_BARO, M.FAILURE_TYPE_OFF) == M.MAV_RESULT_ACCEPTED
    since = rig.now
    rig.run(1.5)
    imu = rig.api_messages("HIGHRES_IMU", since)[-1]
    assert imu.fields_updated & 0x200 == 0 and imu.fields_updated & 0x1FF == 0x1FF  # pressure gone, IMU and mag not
    assert not _health(rig, since) & M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    assert _health(rig, since) & M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    ack = rig.command(commands.arm())
    assert not ack.accepted and "baro" in (ack.text or " ".join(rig.statustexts())).lower()
    assert _inject(rig, M.FAILURE_UNIT_SENSOR_BARO, M.FAILURE_TYPE_OK) == M.MAV_RESULT_ACCEPTED
    rig.run(0.5)
    assert rig.command(commands.arm()).accepted


def test_stuck_baro_in_flight_freezes_pressure_goes_stale_and_flies_on(make_rig) -> None:  # type: ignore[no-untyped-def]
    rig = make_rig({"SYS_FAILURE_EN": 1})
    rig.takeoff(3.0)
    assert _inject(rig, M.FAILURE_UNIT_SENSOR_BARO, M.FAILURE_TYPE_STUCK) == M.MAV_RESULT_ACCEPTED
    since = rig.now
    frozen = rig.api_messages("HIGHRES_IMU", since - 0.1)[-1].abs_pressure
    rig.run(1.0)
    assert _health(rig, since) & M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE  # not stale yet: 100 samples at 50 Hz
    rig.run(1.5)
    late = rig.now
    rig.run(0.5)
    assert not _health(rig, late) & M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    pressures = {round(m.abs_pressure, 4) for m in rig.api_messages("HIGHRES_IMU", since + 0.1)}
    assert pressures == {round(frozen, 4)}
    assert any("height from GPS" in t for t in rig.statustexts()) and rig.mode() == FlightMode.HOLD
    assert abs(rig.altitude_m - 3.0) < 0.3


def test_gyro_off_in_the_air_terminates_and_on_the_ground_blocks_arming(make_rig) -> None:  # type: ignore[no-untyped-def]
    rig = make_rig({"SYS_FAILURE_EN": 1})
    assert _inject(rig, M.FAILURE_UNIT_SENSOR_GYRO, M.FAILURE_TYPE_OFF) == M.MAV_RESULT_ACCEPTED
    rig.run(0.2)
    assert not rig.command(commands.arm()).accepted
    assert _inject(rig, M.FAILURE_UNIT_SENSOR_GYRO, M.FAILURE_TYPE_OK) == M.MAV_RESULT_ACCEPTED
    rig.run(0.2)
    rig.takeoff(4.0)
    assert _inject(rig, M.FAILURE_UNIT_SENSOR_GYRO, M.FAILURE_TYPE_OFF) == M.MAV_RESULT_ACCEPTED
    since = rig.now
    rig.run(0.5)
    beat = [m for m in rig.api_messages("HEARTBEAT", since) if m.get_srcComponent() == 1][-1]
    assert beat.system_status == M.MAV_STATE_FLIGHT_TERMINATION
    assert any("attitude estimate invalid" in t for t in rig.statustexts())
    assert rig.api_messages("HIGHRES_IMU", since)[-1].fields_updated & 0x038 == 0


def test_wrong_gps_reports_the_offset_fix_and_loses_the_position(make_rig) -> None:  # type: ignore[no-untyped-def]
    rig = make_rig({"SYS_FAILURE_EN": 1})
    rig.takeoff(3.0)
    good = rig.api_messages("GPS_RAW_INT")[-1]
    assert _inject(rig, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_WRONG) == M.MAV_RESULT_ACCEPTED
    since = rig.now
    rig.run(1.0)
    bad = rig.api_messages("GPS_RAW_INT", since)[-1]
    assert abs((bad.lat - good.lat) / 1e7 - 1.0) < 1e-4 and abs((bad.lon - good.lon) / 1e7 - 1.0) < 1e-4
    assert abs((bad.alt - good.alt) / 1000.0 - 100.0) < 1.0 and bad.fix_type == M.GPS_FIX_TYPE_3D_FIX
    assert rig.mode() == FlightMode.HOLD  # dead reckoning for EKF2_NOAID_TOUT
    rig.run(EKF2_NOAID_TOUT_S)
    assert rig.mode() == FlightMode.LAND and any("no position estimate" in t for t in rig.statustexts())


def test_stuck_gps_while_hovering_still_agrees_and_keeps_the_position(make_rig) -> None:  # type: ignore[no-untyped-def]
    rig = make_rig({"SYS_FAILURE_EN": 1})
    rig.takeoff(3.0)
    assert _inject(rig, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_STUCK) == M.MAV_RESULT_ACCEPTED
    since = rig.now
    rig.run(EKF2_NOAID_TOUT_S + 1.0)
    fixes = {(m.lat, m.lon, m.alt) for m in rig.api_messages("GPS_RAW_INT", since + 0.2)}
    assert len(fixes) == 1  # frozen
    assert rig.mode() == FlightMode.HOLD and _health(rig, since) & M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL


def test_a_changed_parameter_is_sent_again_on_every_link(rig: SimRig) -> None:
    # PX4 send_untransmitted: after a change each MAVLink instance sends the parameter; MAVSDK's param subscriptions
    # (the Failure plugin's SYS_FAILURE_EN) only see such unsolicited PARAM_VALUEs.
    since = rig.now
    assert rig.set_param("SYS_FAILURE_EN", 1) == 1
    rig.run(0.1)
    on_gcs = [m for m in rig.drain_gcs() if m.get_type() == "PARAM_VALUE" and m.param_id == "SYS_FAILURE_EN"]
    on_api = [m for m in rig.api_messages("PARAM_VALUE", since) if m.param_id == "SYS_FAILURE_EN"]
    assert len(on_gcs) == 1 and len(on_api) == 2  # the echo and the broadcast


def test_mavsdk_failure_injection_example_gps_off_descends_and_disarms() -> None:
    from mavsdk.plugins.failure import Failure, FailureType, FailureUnit

    port = mavsdk_port()
    with start_sitl("--speed-factor", str(SPEED), "--seed", "23", api_remote_port=port) as sitl:
        gcs = RawGcs(sitl)
        pilot = MavsdkPilot(port)
        failure: Failure | None = None
        try:
            pilot.wait_healthy()
            pilot.take_off(4.0)
            pilot.param.set_param_int("SYS_FAILURE_EN", 1)
            failure = Failure(pilot.system)  # reads SYS_FAILURE_EN when enabled (MSDK failure_impl.cpp)
            t0 = time.monotonic()
            failure.inject(FailureUnit.SENSOR_GPS, FailureType.OFF, 0)  # raises FailureError unless ACCEPTED
            assert time.monotonic() - t0 < 1.5  # answered, no client-side hang
            wait_for(lambda: not pilot.telemetry.health().is_global_position_ok, 3.0, "no global position")
            gcs.wait(lambda: any(m.fix_type == M.GPS_FIX_TYPE_NO_FIX for m in gcs.of_type("GPS_RAW_INT", t0)), 2.0,
                     "GPS_RAW_INT without a fix")
            wait_for(lambda: pilot.mode() == "LAND", sim(EKF2_NOAID_TOUT_S + 2.0), "the position-loss descent")
            lost = time.monotonic() - t0
            assert lost * SPEED > EKF2_NOAID_TOUT_S - 0.5, lost  # after EKF2 dead-reckoned for EKF2_NOAID_TOUT
            assert any("no position estimate" in t for t in gcs.texts())
            wait_for(lambda: not pilot.telemetry.armed(), sim(30.0), "landed and disarmed")
            assert -pilot.ned().position.down_m < 0.3
        finally:
            if failure is not None:
                failure.destroy()
            pilot.close()
            gcs.close()
