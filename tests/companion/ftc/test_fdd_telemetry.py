"""The FDD on MAVLink telemetry (companion/ftc/fdd_telemetry.py) in the in-memory lockstep rig: the Qball-X4 SITL
vehicle streams LOCAL_POSITION_NED, ATTITUDE_QUATERNION and SERVO_OUTPUT_RAW at 50 Hz on its GCS link; a loss of
effectiveness set by parameter mid-flight is detected, isolated to the right rotor and identified, and the gain set
the FDD reports reaches the onboard GS-PID loop (SIM_INNER_LOOP 5) by PARAM_SET FTC_GS_ALPHA."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SimRig
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.ftc.fdd_telemetry import CHAPTER_FROM_PX4, TelemetryFdd, pwm_from_servo
from companion.ftc.qball_model import load_qball_airframe
from mavlink_bridge.telemetry import Telemetry


def _fly(rig: SimRig, fdd: TelemetryFdd, telemetry: Telemetry, seconds: float) -> None:
    def feed() -> bool:
        for msg in rig.drain_gcs():
            telemetry.handle(msg, rig.now)
            fdd.handle(msg, telemetry.state)
        return False

    rig.run(seconds, until=feed)


@pytest.mark.parametrize(
    ("param", "alpha", "faulty", "gain_set"),
    [("SIM_MOT0_EFF", 0.7, (CHAPTER_FROM_PX4.index(0),), 1.0), ("SIM_THR_EFF", 0.82, (0, 1, 2, 3), 0.8)],
)
def test_a_loss_is_found_from_telemetry_and_the_gain_set_reaches_the_vehicle(
    param: str, alpha: float, faulty: tuple[int, ...], gain_set: float
) -> None:
    rig = SimRig({"SIM_INNER_LOOP": 5}, airframe="qball_x4")
    try:
        rig.takeoff(2.0, timeout_s=30.0)
        telemetry, fdd = Telemetry(), TelemetryFdd(load_qball_airframe())
        _fly(rig, fdd, telemetry, 4.0)
        assert fdd.updates > 150 and fdd.report.detected_s is None  # no false alarm in 4 s of hover
        onset = rig.now
        rig.set_param(param, alpha)  # PX4 motor 0 is the chapter's rotor 4 (right); SIM_THR_EFF: all motors
        _fly(rig, fdd, telemetry, 3.0)
        rep = fdd.report
        assert rep.detected_s is not None and 0.0 < rep.detected_s - onset < 0.5, rep
        assert rep.isolated == faulty
        truth = np.array([alpha if i in faulty else 1.0 for i in range(4)])
        assert rep.alpha_at_identification is not None
        assert np.max(np.abs(rep.alpha_at_identification - truth)) < 0.05, rep.alpha_at_identification
        print(
            f"\nFDD from telemetry: detected {rep.detected_s - onset:.3f} s after onset, isolated {rep.isolated}, "
            f"alpha {rep.alpha_at_identification}, {fdd.updates} updates, {fdd.skipped} skipped"
        )
        alpha_c = fdd.gain_set()
        assert alpha_c == gain_set
        rig.set_param("FTC_GS_ALPHA", alpha_c)  # what the companion sends when its FDD reports
        assert rig.vehicle.plant.external_loop.gains.ftc_gs_alpha == pytest.approx(alpha_c)  # type: ignore[union-attr]
        _fly(rig, fdd, telemetry, 2.0)
        assert abs(rig.altitude_m - 2.0) < 0.3  # the onboard position controller and the new set hold it
    finally:
        rig.close()


PARAMS = load_qball_airframe()


@settings(max_examples=60, deadline=None)
@given(st.tuples(*[st.floats(-0.5, 1.5, allow_nan=False)] * 4))
def test_servo_output_raw_round_trips_the_mixer_outputs_in_the_chapters_rotor_order(u: tuple[float, ...]) -> None:
    from plant_sitl.server.telemetry_messages import VehicleSnapshot, build

    params = PARAMS
    snap = VehicleSnapshot(time_s=1.234, armed=True, motor_commands=(u[0], u[1], u[2], u[3]))
    msg = build("SERVO_OUTPUT_RAW", snap)
    pwm = pwm_from_servo(msg, params)
    assert pwm is not None and int(msg.time_usec) == 1_234_000
    clipped = np.clip(np.asarray(u), 0.0, 1.0)
    for chapter, px4 in enumerate(CHAPTER_FROM_PX4):
        assert pwm[chapter] * params.motor_gain_n / params.max_thrust_n == pytest.approx(clipped[px4], abs=6e-4)
