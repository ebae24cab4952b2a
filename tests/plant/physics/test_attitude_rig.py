"""SIM_ATT_RIG: seed 000's attitude rig (Fig 14) pins the vehicle, leaves its attitude dynamics alone, and its
fan turns it (plant_sitl/physics/attitude_rig.py, physics/csrc/rigid_body.c)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavlink_bridge.frames import quat_to_euler
from mavlink_bridge.link import MemoryLink
from plant_sitl.physics.airframe import load_airframe
from plant_sitl.physics.attitude_rig import AttitudeRig, AttitudeRigParams
from plant_sitl.physics.kernel import EnvironmentInputs, ExternalLoopOutput, InnerLoopCommand, PlantState, Quadrotor
from plant_sitl.server.streams import Profile
from plant_sitl.server.vehicle import SitlVehicle, VehicleConfig

AIRFRAME = load_airframe("tcmpc_handmade")
ARMED = InnerLoopCommand(thrust_normalized=0.5, armed=True)


class _OpenLoopMotors:
    """The same motor commands for both vehicles: hover plus a roll, pitch and yaw pattern (open loop)."""

    rate_hz = 250.0

    def reset(self) -> None:
        pass

    def update(self, truth: PlantState, command: InnerLoopCommand, dt_s: float) -> ExternalLoopOutput:
        t = truth.time_s
        h = AIRFRAME.hover_thrust_normalized
        a, b, c = 0.05 * math.sin(3 * t), 0.04 * math.sin(2 * t + 1), 0.08 * math.cos(1.5 * t)
        # + frame, PX4 numbering 0 right, 1 left, 2 front, 3 rear; spins 0, 1 CCW, 2, 3 CW
        return ExternalLoopOutput(motor_commands=(h - a + c, h + a + c, h + b - c, h - b - c))


def _fly(rig: bool, altitude_m: float, seconds: float = 1.5) -> tuple[list[PlantState], Quadrotor]:
    q = Quadrotor(AIRFRAME)
    q.reset((1.0, -2.0, -altitude_m), 0.3, rotor_speeds_rad_s=AIRFRAME.hover_rotor_speed_rad_s)
    q.set_attitude_rig(rig)
    q.set_external_loop(_OpenLoopMotors())
    states = []
    for _ in range(int(seconds / 0.004)):
        q.advance(4, ARMED, EnvironmentInputs(wind_ned_m_s=(2.0, -1.0, 0.0)))
        states.append(q.snapshot())
    return states, q


def test_the_rig_pins_the_position_and_keeps_the_attitude_dynamics_of_free_flight() -> None:
    free, _ = _fly(False, 40.0)
    pinned, plant = _fly(True, 40.0)
    assert plant.attitude_rig
    for s in pinned:
        assert s.position_ned_m == (1.0, -2.0, -40.0)
        assert s.velocity_ned_m_s == (0.0, 0.0, 0.0)
        assert not s.on_ground
    assert math.dist(free[-1].position_ned_m, (1.0, -2.0, -40.0)) > 0.05  # free flight did move
    turned = max(abs(a - b) for a, b in zip(quat_to_euler(pinned[-1].attitude_wxyz), (0.0, 0.0, 0.3), strict=True))
    assert turned > 0.1  # the pattern really rotates the vehicle
    # same torques -> same rotation: only the (40 m: 1e-7) ground-effect gain of free flight differs
    for f, p in zip(free, pinned, strict=True):
        assert np.allclose(f.attitude_wxyz, p.attitude_wxyz, atol=1e-5)
        assert np.allclose(f.body_rates_frd_rad_s, p.body_rates_frd_rad_s, atol=1e-4)
        assert np.allclose(f.rotor_speeds_rad_s, p.rotor_speeds_rad_s, rtol=1e-9)


def test_on_the_rig_the_floor_neither_levels_nor_lifts_the_vehicle() -> None:
    pinned, _ = _fly(True, 0.0, 0.6)
    assert all(s.position_ned_m[2] == 0.0 and not s.on_ground for s in pinned)
    assert abs(quat_to_euler(pinned[-1].attitude_wxyz)[0]) > 0.01  # the ground plane would keep it level
    # the IMU reads the pivot's support: specific force -g along body z when level
    q = Quadrotor(AIRFRAME)
    q.reset((0.0, 0.0, -1.0), 0.0)
    q.set_attitude_rig(True)
    q.advance(10, InnerLoopCommand())
    assert q.snapshot().specific_force_frd_m_s2 == pytest.approx((0.0, 0.0, -AIRFRAME.gravity_m_s2), abs=1e-9)


def _rig(**values: float) -> AttitudeRig:
    params = AttitudeRigParams(**{"enabled": True, **values})  # type: ignore[arg-type]
    return AttitudeRig(params, AIRFRAME, seed=7)


def test_the_fan_blows_only_in_its_window_and_its_drag_acts_above_the_pivot() -> None:
    rig = _rig(fan_x_m_s=1.3, fan_y_m_s=2.8, fan_z_m_s=0.2, fan_on_s=9.5, fan_off_s=18.0, cp_height_m=0.05)
    level = (1.0, 0.0, 0.0, 0.0)
    assert rig.torque_frd_n_m(9.0, level, (0.0, 0.0, 0.0)) == (0.0, 0.0, 0.0)
    kx, ky, _ = AIRFRAME.drag.linear_n_s_m
    # air moving +y (to the right) pushes the rotor plane right: positive roll; +x (aft to fore) pitches down
    assert rig.torque_frd_n_m(10.0, level, (0.0, 0.0, 0.0)) == pytest.approx((0.05 * ky * 2.8, -0.05 * kx * 1.3, 0))
    assert rig.torque_frd_n_m(18.0, level, (0.0, 0.0, 0.0)) == (0.0, 0.0, 0.0)
    # NED wind is rotated into the body: yawed 90 deg right, a north wind blows along body -y
    yawed = (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4))
    assert rig.torque_frd_n_m(20.0, yawed, (2.0, 0.0, 0.0)) == pytest.approx((-0.05 * ky * 2.0, 0.0, 0.0), abs=1e-12)


def test_the_fan_fluctuation_is_the_same_draw_for_a_seed_and_has_the_asked_intensity() -> None:
    times = np.arange(0.0, 200.0, 0.004)
    r1, r2 = _rig(fan_y_m_s=2.0, fan_on_s=0.0, fan_intensity=0.2), _rig(fan_y_m_s=2.0, fan_on_s=0.0, fan_intensity=0.2)
    v1 = np.array([r1.fan_body_m_s(t)[1] for t in times])
    v2 = np.array([r2.fan_body_m_s(t)[1] for t in times])
    assert np.array_equal(v1, v2)
    assert v1.mean() == pytest.approx(2.0, abs=0.1)
    assert v1.std() == pytest.approx(0.4, rel=0.25)


def test_sim_att_rig_through_the_vehicle_parameters() -> None:
    link, _peer = MemoryLink.pair((1, 1), (1, 191))
    params = {"SIM_ATT_RIG": 1, "SIM_FAN_Y": 2.8, "SIM_FAN_T0": 0.0, "SIM_NOISE_EN": 0}
    v = SitlVehicle(VehicleConfig(airframe="tcmpc_handmade", params=params), [(link, Profile.ONBOARD)])
    assert v.plant.attitude_rig
    v.advance_to(0.2)
    s = v.plant.snapshot()
    assert s.position_ned_m == (0.0, 0.0, 0.0)
    # the fan rolls the disarmed vehicle on its pivot: 0.05 m x 0.7 N / Ixx = 14 rad/s^2 (less the rotational drag)
    assert 0.15 < quat_to_euler(s.attitude_wxyz)[0] < 0.29
    v.params.set("SIM_ATT_RIG", 0)
    assert not v.plant.attitude_rig


def test_a_wind_change_in_free_flight_keeps_the_vehicle_moving() -> None:
    # An environment parameter change rebuilds the rig (set_attitude_rig(False) on a free vehicle): the vehicle
    # must keep its motion through it, as through a wind event in flight (seed 003's wind at 60 s).
    link, _peer = MemoryLink.pair((1, 1), (1, 191))
    v = SitlVehicle(VehicleConfig(airframe="tcmpc_handmade", params={"SIM_NOISE_EN": 0}), [(link, Profile.ONBOARD)])
    v.plant.reset((0.0, 0.0, -5.0), velocity_ned_m_s=(3.0, -2.0, 0.5))  # moving, clear of the floor
    before = v.plant.snapshot().velocity_ned_m_s
    v.params.set("SIM_WIND_N", 1.0)  # an environment change: the vehicle rebuilds its environment and its rig
    v.advance_to(v.time_s + 0.004)
    after = v.plant.snapshot().velocity_ned_m_s
    assert after[0] == pytest.approx(before[0], abs=0.05) and after[1] == pytest.approx(before[1], abs=0.05)
    v.plant.set_attitude_rig(True)  # pinning does stop it
    assert v.plant.snapshot().velocity_ned_m_s == (0.0, 0.0, 0.0)
