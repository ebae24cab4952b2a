"""INJECT_FAILURE GPS off as PX4 SITL handles it, driven by MAVSDK's Failure plugin (its failure_injection.py).

SYS_FAILURE_EN = 1, take off, ``failure.inject(SENSOR_GPS, OFF, 0)``: ACCEPTED (the example no longer stops at
UNSUPPORTED), GPS_RAW_INT loses its fix, MAVSDK's health shows no global position, and after EKF2_NOAID_TOUT the
position is invalid and the failsafe descends (AUTO/LAND) to the ground and disarms. Unit tests cover the other
answers (restore, unsupported types, disabled injection).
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
    assert _inject(rig, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_STUCK) == M.MAV_RESULT_UNSUPPORTED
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
