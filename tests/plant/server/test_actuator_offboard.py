"""SET_ACTUATOR_CONTROL_TARGET in OFFBOARD, as PX4 <= v1.13 took it (plant_sitl/server/actuator_offboard.py).

Standard pymavlink messages into the vehicle in simulated time (the SimRig): the target is proof of life, flies
only in OFFBOARD and armed, group 0 goes through the airframe mixer (roll, pitch, yaw, throttle) or, with
SIM_ACT_MIX = 1 (a pass-through mixer), straight to the motors; a bad target is refused, announced and never flown.
"""

from __future__ import annotations

from typing import Any

import pytest
from conftest import SimRig

from mavlink_bridge import commands
from mavlink_bridge.actuator_codec import encode_actuator_target
from mavlink_bridge.mavlink import mavlink2 as M
from mavlink_bridge.types import FlightMode, PositionTarget
from plant_sitl.physics.airframe import load_airframe

U_HOVER = load_airframe("qball_x4").hover_thrust_normalized


def actuator(controls: list[float], group: int = 0) -> Any:
    """A setpoint source for the rig: the same pymavlink SET_ACTUATOR_CONTROL_TARGET every tick."""

    def send(rig: SimRig) -> None:
        rig.api_link.send(M.MAVLink_set_actuator_control_target_message(int(rig.now * 1e6), group, 1, 1, controls))

    return send


def _qball(make_rig, **params: float) -> SimRig:  # type: ignore[no-untyped-def]
    rig: SimRig = make_rig({"SIM_NOISE_EN": 0, **params}, airframe="qball_x4")
    return rig


def test_pass_through_targets_drive_the_motors_and_lift_off_in_offboard(make_rig) -> None:  # type: ignore[no-untyped-def]
    rig = _qball(make_rig, SIM_ACT_MIX=1)
    climb = [U_HOVER * 1.1, U_HOVER * 1.1, U_HOVER * 1.1, U_HOVER * 1.1, 0, 0, 0, 0]
    source = actuator(climb)
    rig.start_offboard(source)  # the target alone is proof of life
    assert rig.command(commands.arm(), source).accepted
    rig.run(2.0, source)
    assert rig.truth.motor_commands == pytest.approx(tuple(climb[:4]), abs=1e-6)  # float32 on the wire
    assert rig.altitude_m > 0.5 and rig.mode() == FlightMode.OFFBOARD
    # PX4's SERVO_OUTPUT_RAW_0 (10 Hz on the onboard link) reports them in PWM us: 1000 + 1000 u
    (servo, *_) = reversed(rig.api_messages("SERVO_OUTPUT_RAW", rig.now - 0.2))
    raw = [servo.servo1_raw, servo.servo2_raw, servo.servo3_raw, servo.servo4_raw]
    assert raw == [round(1000 + 1000 * climb[0])] * 4
    # one motor stronger: the vehicle rotates about the axis the PX4 "+" numbering says (motor 0 right -> roll left)
    lopsided = actuator([U_HOVER * 1.15, U_HOVER, U_HOVER, U_HOVER, 0, 0, 0, 0])
    rig.run(0.3, lopsided)
    assert rig.truth.motor_commands[0] == pytest.approx(U_HOVER * 1.15)
    assert rig.truth.body_rates_frd_rad_s[0] < -0.2


def test_group_0_goes_through_the_mixer_as_roll_pitch_yaw_throttle(make_rig) -> None:  # type: ignore[no-untyped-def]
    rig = _qball(make_rig)
    source = actuator([0.0, 0.0, 0.0, U_HOVER * 1.1, 0, 0, 0, 0])
    rig.start_offboard(source)
    assert rig.command(commands.arm(), source).accepted
    rig.run(1.5, source)
    assert rig.truth.motor_commands == pytest.approx((U_HOVER * 1.1,) * 4, abs=1e-6)
    rig.run(0.3, actuator([0.05, 0.0, 0.0, U_HOVER, 0, 0, 0, 0]))
    assert rig.truth.body_rates_frd_rad_s[0] > 0.2  # positive roll torque rolls right


def test_targets_outside_offboard_are_ignored_and_a_position_setpoint_takes_over(make_rig) -> None:  # type: ignore[no-untyped-def]
    rig = _qball(make_rig, SIM_ACT_MIX=1)
    rig.takeoff(2.0)
    cut = actuator([0.0, 0.0, 0.0, 0.0, 0, 0, 0, 0])
    rig.run(1.0, cut)  # in Hold: not flown
    assert rig.mode() == FlightMode.HOLD and abs(rig.altitude_m - 2.0) < 0.1
    assert rig.vehicle.actuator_offboard.accepted >= 40
    hold = PositionTarget(position_ned_m=(0.0, 0.0, -2.0), yaw_rad=0.0)
    rig.start_offboard(cut, warmup_s=0.0)
    rig.run(0.1, hold)  # the position setpoint is the last offboard message: PX4 flies it, not the motors at 0
    rig.run(2.0, hold)
    assert abs(rig.altitude_m - 2.0) < 0.15 and rig.vehicle.actuator_offboard.target is None


@pytest.mark.parametrize(
    ("controls", "group", "text"),
    [([float("nan")] + [0.0] * 7, 0, "not in [-1, 1]"), ([1.5] + [0.0] * 7, 0, "not in [-1, 1]"),
     ([0.1] * 8, 2, "actuator group 2")],
)  # fmt: skip
def test_bad_targets_are_refused_announced_and_no_proof_of_life(make_rig, controls, group, text) -> None:  # type: ignore[no-untyped-def]
    rig = _qball(make_rig, SIM_ACT_MIX=1)
    start = rig.now
    rig.run(0.5, actuator(controls, group))
    assert rig.vehicle.actuator_offboard.rejected >= 20 and rig.vehicle.actuator_offboard.target is None
    assert any(text in t for t in rig.statustexts(start))
    assert rig.set_mode(FlightMode.OFFBOARD).result == M.MAV_RESULT_TEMPORARILY_REJECTED


def test_the_codec_refuses_what_the_vehicle_would() -> None:
    msg = encode_actuator_target([0.1, 0.2, 0.3, 0.4], 7, 1, 1)
    assert list(msg.controls) == pytest.approx([0.1, 0.2, 0.3, 0.4, 0, 0, 0, 0]) and msg.group_mlx == 0
    for bad in ([float("inf")], [1.01], [0.0] * 9):
        with pytest.raises(ValueError, match="actuator control"):
            encode_actuator_target(bad, 0, 1, 1)
    with pytest.raises(ValueError, match="group"):
        encode_actuator_target([0.0], 0, 1, 1, group=4)
