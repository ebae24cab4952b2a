from __future__ import annotations

import dataclasses
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plant_sitl.physics.airframe import Airframe, load_airframe
from plant_sitl.physics.kernel import EnvironmentInputs, InnerLoopCommand, Quadrotor, SetpointKind

G = 9.80665
DISARMED = InnerLoopCommand(armed=False)


def _no_drag(name: str = "px4_sih_quad") -> Airframe:
    a = load_airframe(name)
    drag = dataclasses.replace(a.drag, linear_n_s_m=(0.0, 0.0, 0.0), rotational_n_m_s_rad=(0.0, 0.0, 0.0))
    return dataclasses.replace(a, drag=drag)


def _rotate(q: tuple[float, ...], v: tuple[float, ...]) -> tuple[float, float, float]:
    w, x, y, z = q
    return (
        (1 - 2 * (y * y + z * z)) * v[0] + 2 * (x * y - w * z) * v[1] + 2 * (x * z + w * y) * v[2],
        2 * (x * y + w * z) * v[0] + (1 - 2 * (x * x + z * z)) * v[1] + 2 * (y * z - w * x) * v[2],
        2 * (x * z - w * y) * v[0] + 2 * (y * z + w * x) * v[1] + (1 - 2 * (x * x + y * y)) * v[2],
    )


def test_free_fall_accelerates_at_g_then_the_ground_stops_it() -> None:
    quad = Quadrotor(_no_drag())
    quad.reset((0.0, 0.0, -20.0))
    quad.advance(1000, DISARMED)
    s = quad.snapshot()
    assert s.velocity_ned_m_s[2] == pytest.approx(G * 1.0, rel=1e-6)
    assert s.position_ned_m[2] == pytest.approx(-20.0 + 0.5 * G, rel=1e-6)
    assert s.specific_force_frd_m_s2 == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)  # the IMU reads 0 g
    quad.advance(2000, DISARMED)  # reaches the ground after ~2.02 s
    s = quad.snapshot()
    assert s.on_ground
    assert s.position_ned_m[2] == 0.0 and s.velocity_ned_m_s == (0.0, 0.0, 0.0)
    assert s.specific_force_frd_m_s2 == pytest.approx((0.0, 0.0, -G), abs=1e-9)


@settings(max_examples=40, deadline=None)
@given(
    q=st.tuples(*[st.floats(-1, 1)] * 4).filter(lambda q: sum(c * c for c in q) > 0.1),
    rates=st.tuples(*[st.floats(-8.0, 8.0)] * 3),
    rate_sp=st.tuples(*[st.floats(-5.0, 5.0)] * 3),
    thrust=st.floats(0.0, 1.0),
    kind=st.sampled_from(SetpointKind),
    n=st.integers(1, 400),
)
def test_quaternion_stays_unit_and_state_finite(q, rates, rate_sp, thrust, kind, n) -> None:  # type: ignore[no-untyped-def]
    quad = Quadrotor(load_airframe("px4_sih_quad"))
    quad.reset((0.0, 0.0, -100.0), body_rates_frd_rad_s=rates, rotor_speeds_rad_s=420.0)
    cmd = InnerLoopCommand(kind=kind, attitude_wxyz=q, body_rates_frd_rad_s=rate_sp, thrust_normalized=thrust,
                           armed=True)  # fmt: skip
    quad.advance(n, cmd)
    s = quad.snapshot()
    assert math.sqrt(sum(c * c for c in s.attitude_wxyz)) == pytest.approx(1.0, abs=1e-12)
    assert all(math.isfinite(v) for v in (*s.position_ned_m, *s.velocity_ned_m_s, *s.body_rates_frd_rad_s))
    assert all(0.0 <= u <= 1.0 for u in s.motor_commands)


def test_torque_free_body_conserves_rotational_energy_and_angular_momentum() -> None:
    a = _no_drag()
    quad = Quadrotor(a)
    w0 = (3.0, 0.4, 1.5)  # near the intermediate axis mixes all three axes
    quad.reset((0.0, 0.0, -1000.0), body_rates_frd_rad_s=w0)
    inertia = a.inertia_kg_m2

    def invariants() -> tuple[float, tuple[float, float, float]]:
        s = quad.snapshot()
        w = s.body_rates_frd_rad_s
        energy = 0.5 * sum(i * wi * wi for i, wi in zip(inertia, w, strict=True))
        momentum = _rotate(s.attitude_wxyz, tuple(i * wi for i, wi in zip(inertia, w, strict=True)))
        return energy, momentum

    e0, l0 = invariants()
    quad.advance(5000, DISARMED)  # 5 s, rotors at rest: no torque at all
    e1, l1 = invariants()
    # RK4 local error O(dt^5): at |w| dt ~ 3e-3 rad/step the drift over 5000 steps is far below 1e-8
    assert e1 == pytest.approx(e0, rel=1e-8)
    assert math.dist(l0, l1) < 1e-8 * math.hypot(*l0)
    assert quad.snapshot().body_rates_frd_rad_s != pytest.approx(w0, abs=1e-3)  # it really tumbled


def test_ballistic_flight_conserves_kinetic_plus_potential_energy() -> None:
    a = _no_drag()
    quad = Quadrotor(a)
    quad.reset((0.0, 0.0, -10.0), velocity_ned_m_s=(3.0, -2.0, -12.0))

    def energy() -> float:
        s = quad.snapshot()
        return 0.5 * a.mass_kg * sum(v * v for v in s.velocity_ned_m_s) - a.mass_kg * G * s.position_ned_m[2]

    e0 = energy()
    for _ in range(20):
        quad.advance(100, DISARMED)
        assert energy() == pytest.approx(e0, rel=1e-12)
    s = quad.snapshot()
    assert s.velocity_ned_m_s[:2] == pytest.approx((3.0, -2.0), abs=1e-12)


def test_drag_acts_on_air_relative_velocity() -> None:
    a = load_airframe("px4_sih_quad")  # linear drag 1 N s/m
    wind = EnvironmentInputs(wind_ned_m_s=(4.0, -1.0, 0.0))
    quad = Quadrotor(a)
    quad.reset((0.0, 0.0, -100.0), velocity_ned_m_s=(4.0, -1.0, 0.0))
    quad.advance(1, DISARMED, wind)
    s = quad.snapshot()
    assert s.specific_force_frd_m_s2[:2] == pytest.approx((0.0, 0.0), abs=1e-9)  # moving with the air: no drag
    assert s.velocity_ned_m_s[:2] == pytest.approx((4.0, -1.0), abs=1e-12)
    quad.reset((0.0, 0.0, -100.0), velocity_ned_m_s=(4.0, -1.0, 0.0))
    quad.advance(1, DISARMED)  # still air: drag -k v / m
    assert quad.snapshot().specific_force_frd_m_s2[:2] == pytest.approx((-4.0, 1.0), rel=2e-3)


def test_ground_effect_raises_thrust_as_cheeseman_bennett() -> None:
    a = _no_drag("asctec_pelican")
    for clearance in (0.03, 0.1, 0.3, 1.0):
        quad = Quadrotor(a)
        w = a.hover_rotor_speed_rad_s
        quad.reset((0.0, 0.0, -clearance), rotor_speeds_rad_s=w)
        quad.advance(1, InnerLoopCommand(kind=SetpointKind.BODY_RATES, thrust_normalized=a.hover_thrust_normalized,
                                         armed=True))  # fmt: skip
        thrust = -quad.snapshot().specific_force_frd_m_s2[2] * a.mass_kg
        gain = a.ground_effect_gain(clearance + a.ground_effect.rotor_plane_height_m)
        assert thrust == pytest.approx(a.mass_kg * G * gain, rel=1e-6)
    assert a.ground_effect_gain(0.03 + a.ground_effect.rotor_plane_height_m) == pytest.approx(1.06, abs=1e-9)


def test_rotor_gyroscopic_torque_couples_roll_rate_into_pitch() -> None:
    a = _no_drag()
    a = dataclasses.replace(a, rotor=dataclasses.replace(a.rotor, motor_time_constant_s=1e9))  # rotors hold speed
    quad = Quadrotor(a)
    # only the CW pair (2, 3) spins: thrust and roll/pitch moments cancel, Omega_r = +1000 rad/s (momentum +z FRD)
    p, speed = 0.5, 500.0
    quad.reset((0.0, 0.0, -100.0), body_rates_frd_rad_s=(p, 0.0, 0.0), rotor_speeds_rad_s=(0.0, 0.0, speed, speed))
    quad.advance(1, DISARMED)
    q_dot = quad.snapshot().body_rates_frd_rad_s[1] / quad.dt_s
    h = a.rotor.rotor_inertia_kg_m2 * 2 * speed
    # -w x (h e_z) = (0, p h, 0) while r ~ 0 (the pair's yaw torque spins r up by only ~5e-3 rad/s in 1 ms)
    assert q_dot == pytest.approx(p * h / a.inertia_kg_m2[1], rel=1e-2)


@settings(max_examples=25, deadline=None)
@given(
    altitude=st.floats(0.0, 2.0),
    velocity=st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-2, 8)),
    attitude=st.tuples(*[st.floats(-1, 1)] * 4).filter(lambda q: sum(c * c for c in q) > 0.1),
    thrust=st.floats(0.0, 0.6),
)
def test_the_vehicle_never_falls_through_the_ground(altitude, velocity, attitude, thrust) -> None:  # type: ignore[no-untyped-def]
    a = load_airframe("px4_sih_quad")
    quad = Quadrotor(a)
    quad.reset((0.0, 0.0, -altitude), velocity_ned_m_s=velocity, rotor_speeds_rad_s=300.0)
    cmd = InnerLoopCommand(attitude_wxyz=attitude, thrust_normalized=thrust, armed=True)
    for _ in range(40):
        quad.advance(25, cmd)
        assert quad.snapshot().position_ned_m[2] <= 0.0
    s = quad.snapshot()
    if s.on_ground:  # resting: level, keeps its yaw, not sinking
        assert s.velocity_ned_m_s[2] == 0.0 and s.body_rates_frd_rad_s[:2] == (0.0, 0.0)
        assert s.attitude_wxyz[1:3] == (0.0, 0.0)
