"""Seed 004's onboard attitude laws, SIM_INNER_LOOP 5 (GS-PID), 6 (integral SMC), 7 (backstepping):
plant_sitl/onboard/inner_loops/ftc_attitude.py on the Qball-X4 in the in-memory lockstep rig."""

from __future__ import annotations

import math

import pytest
from conftest import SimRig

from mavlink_bridge.frames import quat_to_euler
from plant_sitl.onboard.inner_loops.ftc_attitude import BacksteppingGains, FtcAttitudeLoop, GsPidGains, IsmcGains
from plant_sitl.onboard.inner_loops.registry import plugin
from plant_sitl.physics.airframe import load_airframe
from plant_sitl.physics.kernel_types import InnerLoopCommand, PlantState

QBALL = load_airframe("qball_x4")


def _state(roll_rad: float) -> PlantState:
    h = roll_rad / 2.0
    return PlantState(0.0, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0), (math.cos(h), math.sin(h), 0.0, 0.0), (0.0, 0.0, 0.0),
                      (0.0,) * 4, (0.5,) * 4, (0.0, 0.0, -9.81), False)  # fmt: skip


def test_the_three_laws_are_registered_and_the_gs_pid_gain_set_scales_its_torque() -> None:
    assert [plugin(v).label.split(" ")[0] for v in (5, 6, 7)] == ["GS-PID", "Integral", "Backstepping"]
    cmd = InnerLoopCommand(thrust_normalized=0.5, armed=True)
    torques = {}
    for alpha in (1.0, 0.8):
        loop = FtcAttitudeLoop(QBALL, GsPidGains(ftc_gs_alpha=alpha))
        torques[alpha] = loop.update(_state(0.1), cmd, 0.005).torque_normalized[0]
    assert torques[1.0] < 0.0  # rolled right: torque to the left
    assert torques[0.8] == pytest.approx(torques[1.0] / 0.8)
    for gains in (IsmcGains(), BacksteppingGains()):
        out = FtcAttitudeLoop(QBALL, gains).update(_state(0.1), cmd, 0.005)
        assert out.torque_normalized[0] < 0.0 and out.thrust_normalized == 0.5
    with pytest.raises(ValueError, match="FTC_GS_ALPHA"):
        GsPidGains(ftc_gs_alpha=0.0)


@pytest.mark.parametrize("value", [5, 6, 7])
def test_the_qball_hovers_with_the_law_and_rides_out_a_20_percent_loss_of_a_rotor(value: int) -> None:
    rig = SimRig({"SIM_INNER_LOOP": value, "SIM_NOISE_EN": 0}, airframe="qball_x4")
    try:
        loop = rig.vehicle.plant.external_loop
        assert isinstance(loop, FtcAttitudeLoop) and loop.law == value and loop.rate_hz == 200.0
        rig.takeoff(2.0, timeout_s=30.0)
        roll, pitch, _ = quat_to_euler(rig.truth.attitude_wxyz)
        assert abs(roll) < 0.03 and abs(pitch) < 0.03 and abs(rig.altitude_m - 2.0) < 0.15
        rig.set_param("SIM_MOT0_EFF", 0.8)
        worst = [0.0]

        def track() -> bool:
            r, p, _ = quat_to_euler(rig.truth.attitude_wxyz)
            worst[0] = max(worst[0], abs(r), abs(p))
            return False

        rig.run(4.0, until=track)
        assert worst[0] < 0.3  # the tilt the lost torque causes stays bounded ...
        assert abs(rig.altitude_m - 2.0) < 0.3  # ... and the vehicle holds its altitude
        if value == 5:
            rig.set_param("FTC_GS_ALPHA", 0.8)  # what the companion's FDD sends when it reports
            assert loop.gains.ftc_gs_alpha == pytest.approx(0.8)
    finally:
        rig.close()
