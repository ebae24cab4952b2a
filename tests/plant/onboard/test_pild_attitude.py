"""Seed 001's PI^λ-D attitude loops as SIM_INNER_LOOP 4 (Table 2 gains, 200 Hz, torques through the mixer)."""

from __future__ import annotations

import math

import pytest

from mavlink_bridge.fractional import PiLambdaD
from mavlink_bridge.frames import euler_to_quat, quat_to_euler
from plant_sitl.onboard.inner_loops.pild_attitude import PildAttitudeGains, PildAttitudeLoop
from plant_sitl.onboard.inner_loops.registry import plugin, plugin_of_param
from plant_sitl.parameters.param_defaults import default_table
from plant_sitl.physics.airframe import load_airframe
from plant_sitl.physics.kernel import InnerLoopCommand, PlantState, Quadrotor, mixer_torque_per_unit


def test_value_4_is_the_pild_loop_with_table_2_defaults_in_the_parameter_table() -> None:
    p = plugin(4)
    assert p.group is PildAttitudeGains and p.language == "Python"
    g = PildAttitudeGains()
    assert [(c.kp, c.ki, c.lam, c.t_df) for c in (g.channel(0), g.channel(1), g.channel(2))] == [
        (0.026, 0.001, 0.129, 0.001),
        (0.039, 0.001, 0.121, 0.002),
        (0.028, 0.001, 0.121, 0.003),
    ]
    assert g.pild_rate_hz == 200.0
    table = default_table()
    assert all(name in table and plugin_of_param(name) is p for name in g.px4_names())
    with pytest.raises(ValueError, match=r"PILD_RATE_HZ = 5\.0 is out of"):
        g.with_param("PILD_RATE_HZ", 5.0)


def test_the_output_is_the_shared_law_in_mixer_units_with_the_derivative_on_the_angle() -> None:
    a = load_airframe("parrot_minidrone")
    loop = PildAttitudeLoop(a, PildAttitudeGains())
    law = PiLambdaD(PildAttitudeGains().channel(1), dt=0.005)
    tpu = mixer_torque_per_unit(a)[1]
    target = euler_to_quat(0.0, 0.2, 0.0)
    for k in range(20):
        pitch = 0.01 * k
        truth = PlantState(
            0.005 * k, (0, 0, -1), (0, 0, 0), euler_to_quat(0.0, pitch, 0.0), (0, 0, 0), (0,) * 4, (0,) * 4,
            (0, 0, -9.8), False,
        )  # fmt: skip
        out = loop.update(truth, InnerLoopCommand(attitude_wxyz=target, thrust_normalized=0.5, armed=True), 0.005)
        expected = law.step(0.2 - pitch, pitch, 0.005) / tpu
        assert out.torque_normalized[1] == pytest.approx(expected, rel=1e-9, abs=1e-12)
        assert out.thrust_normalized == 0.5


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_a_10_deg_step_from_hover_is_tracked_on_the_parrot_minidrone(axis: int) -> None:
    a = load_airframe("parrot_minidrone")
    quad = Quadrotor(a)
    quad.reset((0.0, 0.0, -10.0), 0.0, rotor_speeds_rad_s=a.hover_rotor_speed_rad_s)
    quad.set_external_loop(PildAttitudeLoop(a, PildAttitudeGains()))
    angles = [0.0, 0.0, 0.0]
    angles[axis] = math.radians(10.0)
    cmd = InnerLoopCommand(
        attitude_wxyz=euler_to_quat(*angles), thrust_normalized=a.hover_thrust_normalized, armed=True
    )
    quad.advance(6000, cmd)  # 6 s at the kernel's 1 kHz: roll rings (zeta ~0.1 with the 25 ms motors) but settles
    assert quat_to_euler(quad.snapshot().attitude_wxyz)[axis] == pytest.approx(math.radians(10.0), abs=0.004)
