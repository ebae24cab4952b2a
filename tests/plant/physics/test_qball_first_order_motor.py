"""The Qball-X4 airframe in the plant: seed 004 eq 7's first-order thrust motor, "+" geometry, 200 Hz inner loop.

The kernel's MOTOR_THRUST_LAG model discretises ``T = K w_b / (s + w_b) u`` exactly for a zero-order-held command,
so a step of the PWM input gives ``T(t) = K u (1 - exp(-w_b t))`` at every physics step, to rounding.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plant_sitl.physics.airframe import ROTOR_SPIN, AirframeError, airframes_dir, load_airframe
from plant_sitl.physics.kernel import (
    PROPELLER_DAMAGE_TORQUE_EXPONENT,
    ExternalLoopOutput,
    InnerLoopCommand,
    PlantState,
    Quadrotor,
    SetpointKind,
)

QBALL = load_airframe("qball_x4")
MOTOR = QBALL.motor_first_order
ARMED = InnerLoopCommand(kind=SetpointKind.ATTITUDE, armed=True)


class _FixedMotors:
    """A plug-in loop that holds the motor commands ``u`` (the test's PWM step)."""

    rate_hz = 200.0

    def __init__(self, u: tuple[float, float, float, float]) -> None:
        self.u = u

    def reset(self) -> None:
        pass

    def update(self, truth: PlantState, command: InnerLoopCommand, dt_s: float) -> ExternalLoopOutput:
        return ExternalLoopOutput(motor_commands=self.u)


def _thrusts_n(quad: Quadrotor) -> list[float]:
    k_f = quad.airframe.rotor.thrust_coefficient_n_s2
    return [k_f * w * w for w in quad.snapshot().rotor_speeds_rad_s]


def _stepped(u: float) -> tuple[Quadrotor, _FixedMotors]:
    quad = Quadrotor(QBALL)
    quad.reset((0.0, 0.0, -10.0), 0.0)
    loop = _FixedMotors((u,) * 4)
    quad.set_external_loop(loop)
    return quad, loop


def test_qball_file_loads_as_a_plus_quad_with_first_order_thrust_motors() -> None:
    assert MOTOR is not None
    assert (QBALL.geometry, QBALL.motor_model, QBALL.control_rate_hz) == ("+", "thrust", 200.0)
    assert (MOTOR.gain_n, MOTOR.bandwidth_rad_s, MOTOR.max_thrust_n) == (120.0, 15.0, 8.0)
    assert QBALL.max_rotor_thrust_n == pytest.approx(8.0, rel=1e-12)  # static thrust T_max u, u = PWM / u_max
    assert QBALL.max_rotor_torque_n_m == pytest.approx(0.016 * 8.0, rel=1e-12)  # tau_i = K_psi T_i
    assert QBALL.rotor.motor_time_constant_s == pytest.approx(1.0 / 15.0)
    assert QBALL.hover_thrust_normalized == pytest.approx(1.4 * 9.80665 / 32.0)
    assert Quadrotor(QBALL).inner_loop_divider == 5  # 200 Hz at the 1 ms physics step
    for name in ("px4_sih_quad", "asctec_pelican"):  # the other airframes keep their model and 1 kHz loop
        other = load_airframe(name)
        assert (other.motor_model, other.control_rate_hz, Quadrotor(other).inner_loop_divider) == (
            "rotor_speed", None, 1)


def test_a_control_rate_the_physics_step_cannot_make_is_a_named_error() -> None:
    with pytest.raises(ValueError, match="control_rate_hz"):
        Quadrotor(QBALL, dt_s=0.003)  # 333 Hz / 200 Hz is not whole


def test_rotor_and_motor_first_order_tables_together_are_refused(tmp_path) -> None:
    sih_rotor = (airframes_dir() / "px4_sih_quad.toml").read_text().split("[rotor]")[1].split("[drag]")[0]
    bad = tmp_path / "both.toml"
    bad.write_text((airframes_dir() / "qball_x4.toml").read_text() + "\n[rotor]" + sih_rotor)
    with pytest.raises(AirframeError, match="not both"):
        load_airframe(bad)
    no_motor = tmp_path / "propeller_only.toml"
    no_motor.write_text((airframes_dir() / "qball_x4.toml").read_text().replace("[motor_first_order]", "[rotor]"))
    with pytest.raises(AirframeError, match="motor_first_order"):
        load_airframe(no_motor)


@pytest.mark.parametrize("pwm_fraction", [0.3, 0.7, 1.0])
def test_thrust_step_response_is_k_omega_over_s_plus_omega(pwm_fraction: float) -> None:
    assert MOTOR is not None
    pwm = pwm_fraction * MOTOR.max_pwm  # the chapter's PWM input u_i
    quad, _ = _stepped(pwm / MOTOR.max_pwm)
    for k in range(1, 301):  # 0.3 s = 4.5 time constants, every physics step
        quad.advance(1, ARMED)
        t = k * quad.dt_s
        expected = MOTOR.gain_n * pwm * (1.0 - math.exp(-MOTOR.bandwidth_rad_s * t))
        assert _thrusts_n(quad) == pytest.approx([expected] * 4, rel=1e-9, abs=1e-12), t


def test_thrust_follows_a_second_step_from_where_it_is() -> None:
    assert MOTOR is not None
    quad, loop = _stepped(0.8)
    quad.advance(1000, ARMED)  # 1 s: T ~ 0.8 T_max
    t1 = _thrusts_n(quad)[0]
    loop.u = (0.4,) * 4
    quad.set_external_loop(loop)  # the new command from the next step on
    quad.advance(100, ARMED)
    t2 = 0.4 * MOTOR.max_thrust_n
    expected = t2 + (t1 - t2) * math.exp(-MOTOR.bandwidth_rad_s * 0.1)
    assert _thrusts_n(quad)[0] == pytest.approx(expected, rel=1e-9)


@settings(max_examples=25, deadline=None)
@given(
    motor=st.integers(0, 3),
    alpha=st.floats(0.0, 1.0),
    u=st.floats(0.05, 1.0),
    airframe=st.sampled_from(["qball_x4", "px4_sih_quad"]),
)
def test_steady_thrust_with_effectiveness_alpha_is_alpha_times_the_healthy_thrust(
    motor: int, alpha: float, u: float, airframe: str
) -> None:
    # seed 004 eq 65, u_i -> alpha_i u_i: with thrust linear in u (THR_MDL_FAC = 0, eq 9) T_i -> alpha_i T_i.
    a = load_airframe(airframe)
    quad = Quadrotor(a)
    quad.reset((0.0, 0.0, -10.0), 0.0)
    quad.set_motor_effectiveness(motor, alpha)
    quad.set_external_loop(_FixedMotors((u,) * 4))
    quad.advance(3000, ARMED)  # 3 s: >= 45 motor time constants, exp(-45) ~ 3e-20
    thrusts = _thrusts_n(quad)
    healthy = a.max_rotor_thrust_n * u
    assert thrusts[motor] == pytest.approx(alpha * healthy, rel=1e-9, abs=1e-12)
    assert all(t == pytest.approx(healthy, rel=1e-9) for i, t in enumerate(thrusts) if i != motor)


@settings(max_examples=25, deadline=None)
@given(
    motor=st.integers(0, 3),
    damage=st.floats(0.0, 1.0),
    u=st.floats(0.05, 1.0),
    airframe=st.sampled_from(["qball_x4", "px4_sih_quad"]),
)
def test_a_damaged_propeller_keeps_its_speed_and_scales_thrust_by_1_minus_d_and_torque_by_its_power(
    motor: int, damage: float, u: float, airframe: str
) -> None:
    # Propeller damage d: the rotor still reaches its commanded speed; k_f -> (1 - d) k_f, k_m -> (1 - d)^1.25 k_m.
    # One 1 ms step from rest with the rotors at their steady speed: the specific force is -sum T / m and the body
    # rates are M / I dt (drag and gyroscopic terms start at zero; tolerance covers their growth over the step).
    a = load_airframe(airframe)
    quad = Quadrotor(a)
    w_ss = a.rotor.max_rotor_speed_rad_s * math.sqrt(u)
    quad.reset((0.0, 0.0, -10.0), 0.0, rotor_speeds_rad_s=w_ss)
    quad.set_external_loop(_FixedMotors((u,) * 4))
    quad.set_propeller_damage(motor, damage)
    assert quad.propeller_damage[motor] == pytest.approx(damage)
    quad.advance(1, ARMED)
    s = quad.snapshot()
    assert s.rotor_speeds_rad_s == pytest.approx((w_ss,) * 4, rel=1e-12)  # the motor is not what was damaged
    t_healthy, q_healthy = a.rotor.thrust_coefficient_n_s2 * w_ss**2, a.rotor.torque_coefficient_n_m_s2 * w_ss**2
    thrust = [t_healthy * ((1.0 - damage) if i == motor else 1.0) for i in range(4)]
    torque_scale = (1.0 - damage) ** PROPELLER_DAMAGE_TORQUE_EXPONENT
    moment = (
        sum(-xy[1] * t for xy, t in zip(a.rotor_positions_frd_m, thrust, strict=True)),
        sum(xy[0] * t for xy, t in zip(a.rotor_positions_frd_m, thrust, strict=True)),
        ROTOR_SPIN[motor] * q_healthy * (torque_scale - 1.0),
    )
    drag_n = a.drag.linear_n_s_m[2] * a.gravity_m_s2 * quad.dt_s  # air drag after falling for one step, at most
    assert -s.specific_force_frd_m_s2[2] * a.mass_kg == pytest.approx(sum(thrust), rel=1e-3, abs=drag_n)
    expected_rates = [m / j * quad.dt_s for m, j in zip(moment, a.inertia_kg_m2, strict=True)]
    assert s.body_rates_frd_rad_s == pytest.approx(expected_rates, rel=1e-2, abs=1e-7)
    with pytest.raises(ValueError, match="propeller damage"):
        quad.set_propeller_damage(motor, 1.5)
    with pytest.raises(IndexError):
        quad.set_propeller_damage(4, 0.1)
