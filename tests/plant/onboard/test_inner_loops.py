"""Onboard inner loops as plug-ins (SIM_INNER_LOOP registry), the plain PID of seed 000, and "x" / "+" mixing."""

from __future__ import annotations

import dataclasses
import math
import tomllib

import pytest
from conftest import REPO, SimRig

from mavlink_bridge.frames import euler_to_quat, quat_to_euler
from plant_sitl.onboard.allocation import mix_matrix
from plant_sitl.onboard.inner_loops.pid_attitude import PidAttitudeGains, PidAttitudeLoop
from plant_sitl.onboard.inner_loops.registry import INNER_LOOPS, plugin, plugin_of_param
from plant_sitl.parameters.param_defaults import default_table
from plant_sitl.physics.airframe import AirframeError, _parse, load_airframe
from plant_sitl.physics.kernel import (
    ExternalLoopOutput,
    InnerLoop,
    InnerLoopCommand,
    PlantState,
    Quadrotor,
    mixer_torque_per_unit,
)


def _hovering(name: str) -> tuple[Quadrotor, float]:
    a = load_airframe(name)
    quad = Quadrotor(a)
    quad.reset((0.0, 0.0, -10.0), 0.0, rotor_speeds_rad_s=a.hover_rotor_speed_rad_s)
    return quad, a.hover_thrust_normalized


# Registry ----------------------------------------------------------------------------------------


def test_the_registry_is_the_sim_inner_loop_enumeration_and_every_group_is_in_the_table() -> None:
    table = default_table()
    spec = table.spec("SIM_INNER_LOOP")
    assert spec.values == tuple((p.value, p.label) for p in INNER_LOOPS)
    assert len({p.value for p in INNER_LOOPS}) == len(INNER_LOOPS)
    for p in INNER_LOOPS:
        assert plugin(p.value) is p
        assert (p.kernel_law is None) != (p.make is None), p.label  # a kernel law or a Python factory
        for name in p.group.px4_names():
            assert name in table and plugin_of_param(name) is p
    assert plugin(2).group is PidAttitudeGains and plugin(2).language == "Python"
    with pytest.raises(ValueError, match=r"SIM_INNER_LOOP 99 is none of: 0 .*1 .*2 "):
        plugin(99)


def test_pid_gains_are_seed_000_table_3_and_refuse_bad_values() -> None:
    g = PidAttitudeGains()
    assert g.kc == (5.5, 5.5, 3.0) and g.ki == (2.0, 2.0, 0.5) and g.kd == (3.0, 3.0, 2.0)
    assert PidAttitudeGains.from_dict(g.as_px4_dict(), "test") == g
    assert g.with_param("PID_YAW_KD", 1.0).kd == (3.0, 3.0, 1.0)
    with pytest.raises(ValueError, match=r"PID_RATE_HZ = 5\.0 is out of"):
        g.with_param("PID_RATE_HZ", 5.0)
    with pytest.raises(ValueError, match="src: unknown PID attitude parameter 'PID_NOPE'"):
        PidAttitudeGains.from_dict({"PID_NOPE": 1.0}, "src")


# "x" and "+" mixing ------------------------------------------------------------------------------


def test_an_airframe_chooses_its_geometry_and_an_unknown_one_is_refused() -> None:
    assert load_airframe("px4_sih_quad").geometry == "x" and load_airframe("tcmpc_handmade").geometry == "+"
    plus = load_airframe("tcmpc_handmade")
    arm = plus.arm_length_m
    assert plus.rotor_positions_frd_m == ((0.0, arm), (0.0, -arm), (arm, 0.0), (-arm, 0.0))
    # one unit of mixer roll torque is 2 L T_max for both geometries
    assert mixer_torque_per_unit(plus)[0] == pytest.approx(2 * arm * plus.max_rotor_thrust_n, rel=1e-12)
    x = dataclasses.replace(plus, geometry="x")
    assert mixer_torque_per_unit(x)[0] == pytest.approx(2 * arm * x.max_rotor_thrust_n, rel=1e-12)
    assert mix_matrix("+")[2] == (0.0, 1.0, -1.0, -1.0)
    data = tomllib.loads((REPO / "configs" / "airframes" / "tcmpc_handmade.toml").read_text())
    with pytest.raises(AirframeError, match="key 'geometry' must be one of 'x', '\\+', got 'h'"):
        _parse({**data, "geometry": "h"}, "frame.toml")


@pytest.mark.parametrize(
    ("name", "raised", "lowered", "axis"),
    [
        ("tcmpc_handmade", (1,), (0,), 0),  # "+": roll right = left rotor up, right rotor down
        ("tcmpc_handmade", (2,), (3,), 1),  # "+": pitch up = front up, rear down
        ("px4_sih_quad", (1, 2), (0, 3), 0),  # "x": roll right = both left rotors up
        ("px4_sih_quad", (0, 2), (1, 3), 1),  # "x": pitch up = both front rotors up
    ],
)
def test_the_mixer_follows_the_geometry_and_the_frame_turns_the_right_way(
    name: str, raised: tuple[int, ...], lowered: tuple[int, ...], axis: int
) -> None:
    quad, hover = _hovering(name)
    level = InnerLoopCommand(thrust_normalized=hover, armed=True)
    quad.advance(500, level)
    s = quad.snapshot()
    assert s.motor_commands == pytest.approx((hover,) * 4, abs=1e-9)  # it hovers level
    angles = [0.0, 0.0, 0.0]
    angles[axis] = math.radians(10.0)
    quad.advance(10, InnerLoopCommand(attitude_wxyz=euler_to_quat(*angles), thrust_normalized=hover, armed=True))
    u = quad.snapshot().motor_commands
    others = [i for i in range(4) if i not in raised and i not in lowered]
    assert min(u[i] for i in raised) > hover + 0.02 and max(u[i] for i in lowered) < hover - 0.02, u
    assert all(abs(u[i] - hover) < 1e-6 for i in others), u  # "+": the other pair takes no part
    quad.advance(500, InnerLoopCommand(attitude_wxyz=euler_to_quat(*angles), thrust_normalized=hover, armed=True))
    assert quat_to_euler(quad.snapshot().attitude_wxyz)[axis] == pytest.approx(math.radians(10.0), abs=0.01)


# Plug-ins outside the kernel ---------------------------------------------------------------------


@dataclasses.dataclass
class _MotorLoop:
    """A plug-in that commands the motors directly and counts its updates."""

    motors: tuple[float, float, float, float]
    rate_hz: float = 100.0
    updates: int = 0
    resets: int = 0

    def reset(self) -> None:
        self.resets += 1

    def update(self, truth: PlantState, command: InnerLoopCommand, dt_s: float) -> ExternalLoopOutput:
        assert dt_s == pytest.approx(0.01)
        self.updates += 1
        return ExternalLoopOutput(motor_commands=self.motors)


def test_a_python_plug_in_runs_at_its_rate_and_its_motor_commands_reach_the_motors() -> None:
    quad, hover = _hovering("px4_sih_quad")
    loop = _MotorLoop((0.3, 0.4, 1.7, float("nan")))
    quad.set_external_loop(loop)
    cmd = InnerLoopCommand(thrust_normalized=hover, armed=True)
    quad.advance(35, cmd)  # 1 ms steps, 10 ms period: updates at steps 0, 10, 20, 30
    assert loop.updates == 4
    assert quad.snapshot().motor_commands == (0.3, 0.4, 1.0, 0.0)  # clipped; NaN is a fault, motor off
    assert quad.inner_loop_status().setpoint_faults > 0
    quad.advance(4, dataclasses.replace(cmd, armed=False))
    assert loop.resets == 2 and quad.snapshot().motor_commands == (0.0, 0.0, 0.0, 0.0)  # selection + disarm
    quad.set_external_loop(None)
    quad.advance(1000, cmd)
    assert loop.updates == 4 and quad.snapshot().motor_commands == pytest.approx((hover,) * 4, abs=0.02)
    with pytest.raises(ValueError, match="inner-loop rate must be positive"):
        quad.set_external_loop(_MotorLoop((0.0,) * 4, rate_hz=0.0))


@pytest.mark.parametrize(("axis", "step_deg"), [(0, 10.0), (1, -10.0), (2, 15.0)])
def test_the_table_3_pid_holds_attitude_steps_on_the_plus_frame(axis: int, step_deg: float) -> None:
    """Seed 000's PID on seed 000's airframe, kernel flight from hover: steps in roll, pitch, yaw."""
    quad, hover = _hovering("tcmpc_handmade")
    quad.set_external_loop(PidAttitudeLoop(quad.airframe, PidAttitudeGains()))
    sp = [0.0, 0.0, 0.0]
    sp[axis] = math.radians(step_deg)
    tilt = math.cos(sp[0]) * math.cos(sp[1])
    cmd = InnerLoopCommand(attitude_wxyz=euler_to_quat(*sp), thrust_normalized=hover / tilt, armed=True)
    peak, t90, other = 0.0, math.inf, 0.0
    for k in range(1, 1501):  # 6 s in 4 ms chunks
        quad.advance(4, cmd)
        e = quat_to_euler(quad.snapshot().attitude_wxyz)
        ratio = e[axis] / sp[axis]
        peak = max(peak, ratio)
        t90 = min(t90, k * 0.004) if ratio > 0.9 else t90
        other = max(other, *(abs(e[i]) for i in range(3) if i != axis))
    final = quat_to_euler(quad.snapshot().attitude_wxyz)[axis]
    assert t90 < 1.5, f"90 % after {t90:.2f} s"
    assert peak < 1.2, f"overshoot {100 * (peak - 1):.1f} %"
    assert abs(math.degrees(final - sp[axis])) < 1.0
    assert math.degrees(other) < 0.5  # the channels stay decoupled
    assert abs(quad.snapshot().position_ned_m[2] + 10.0) < 2.0


def test_the_vehicle_takes_off_with_the_pid_loop_and_param_set_reaches_it() -> None:
    """A short lockstep SITL flight (in-memory links): SIM_INNER_LOOP 2 on the "+" airframe, then back to PX4."""
    rig = SimRig({"SIM_INNER_LOOP": 2}, airframe="tcmpc_handmade")
    try:
        loop = rig.vehicle.plant.external_loop
        assert isinstance(loop, PidAttitudeLoop)
        rig.takeoff(2.5, timeout_s=30.0)
        roll, pitch, _ = quat_to_euler(rig.truth.attitude_wxyz)
        assert abs(roll) < 0.02 and abs(pitch) < 0.02
        rig.set_param("PID_ROLL_KC", 6.0)
        assert loop.gains.pid_roll_kc == 6.0
        rig.set_param("SIM_INNER_LOOP", 1)
        assert rig.vehicle.plant.external_loop is None and rig.vehicle.plant.inner_loop is InnerLoop.CFO_MCC
        rig.run(2.0)
        assert abs(rig.altitude_m - 2.5) < 0.3
    finally:
        rig.close()
