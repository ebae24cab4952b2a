from __future__ import annotations

import dataclasses
import math

import pytest

from plant_sitl.physics.airframe import Airframe, load_airframe
from plant_sitl.physics.kernel import EnvironmentInputs, InnerLoopCommand, Quadrotor, SetpointKind

SHIPPED = ("asctec_pelican", "parrot_minidrone", "px4_sih_quad", "tcmpc_handmade", "tube_mpc_sim")
G = 9.80665


def _quat_rpy(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)  # fmt: skip


def _roll(q: tuple[float, ...]) -> float:
    w, x, y, z = q
    return math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))


def _yaw(q: tuple[float, ...]) -> float:
    w, x, y, z = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def _tilt_deg(q: tuple[float, ...]) -> float:
    _, x, y, _ = q
    return math.degrees(math.acos(max(-1.0, min(1.0, 1 - 2 * (x * x + y * y)))))


def _hovering(a: Airframe, divider: int = 1) -> tuple[Quadrotor, InnerLoopCommand]:
    quad = Quadrotor(a, inner_loop_divider=divider)
    quad.reset((0.0, 0.0, -50.0), 0.3, rotor_speeds_rad_s=a.hover_rotor_speed_rad_s)
    cmd = InnerLoopCommand(attitude_wxyz=_quat_rpy(0, 0, 0.3), thrust_normalized=a.hover_thrust_normalized, armed=True)
    return quad, cmd


@pytest.mark.parametrize("name", SHIPPED)
def test_level_hover_at_hover_thrust_is_an_equilibrium(name: str) -> None:
    a = load_airframe(name)
    quad, cmd = _hovering(a)
    quad.advance(2000, cmd)
    s = quad.snapshot()
    drift = math.dist(s.position_ned_m, (0.0, 0.0, -50.0))
    assert drift < 1e-3, f"{name}: drift {drift:.2e} m over 2 s"
    assert _tilt_deg(s.attitude_wxyz) < 1e-6
    assert s.motor_commands == pytest.approx((a.hover_thrust_normalized,) * 4, abs=1e-9)
    assert s.time_s == pytest.approx(2.0)


def test_disarmed_motors_are_zero_and_rotors_spin_down_with_the_motor_time_constant() -> None:
    a = load_airframe("px4_sih_quad")
    quad = Quadrotor(a)
    quad.reset((0.0, 0.0, -100.0), rotor_speeds_rad_s=400.0)
    quad.advance(100, InnerLoopCommand(thrust_normalized=0.8, armed=False))
    s = quad.snapshot()
    assert s.motor_commands == (0.0, 0.0, 0.0, 0.0)
    expected = 400.0 * math.exp(-0.1 / a.rotor.motor_time_constant_s)  # exact discretisation of seed 004 eq 7
    assert s.rotor_speeds_rad_s == pytest.approx((expected,) * 4, rel=1e-12)


def test_static_thrust_is_linear_in_the_command() -> None:
    a = dataclasses.replace(load_airframe("px4_sih_quad"), drag=dataclasses.replace(
        load_airframe("px4_sih_quad").drag, linear_n_s_m=(0.0, 0.0, 0.0)))  # fmt: skip
    for u in (0.2, 0.5, 0.9):
        quad = Quadrotor(a)
        quad.reset((0.0, 0.0, -100.0), rotor_speeds_rad_s=a.rotor.max_rotor_speed_rad_s * math.sqrt(u))
        quad.advance(1, InnerLoopCommand(kind=SetpointKind.BODY_RATES, thrust_normalized=u, armed=True))
        s = quad.snapshot()
        thrust = -s.specific_force_frd_m_s2[2] * a.mass_kg
        assert thrust == pytest.approx(u * a.max_collective_thrust_n, rel=1e-6)


def test_roll_step_response_is_px4_like() -> None:
    a = load_airframe("px4_sih_quad")
    quad, _ = _hovering(a)
    quad.reset((0.0, 0.0, -50.0), 0.0, rotor_speeds_rad_s=a.hover_rotor_speed_rad_s)
    target = math.radians(10.0)
    cmd = InnerLoopCommand(
        attitude_wxyz=_quat_rpy(target, 0, 0), thrust_normalized=a.hover_thrust_normalized, armed=True
    )
    t, roll = [], []
    for _ in range(1500):
        quad.advance(1, cmd)
        s = quad.snapshot()
        t.append(s.time_s)
        roll.append(_roll(s.attitude_wxyz))
    t10 = next(ti for ti, r in zip(t, roll, strict=True) if r >= 0.1 * target)
    t90 = next(ti for ti, r in zip(t, roll, strict=True) if r >= 0.9 * target)
    overshoot = max(roll) / target - 1.0
    print(f"\npx4_sih_quad 10 deg roll step: rise 10-90 % {t90 - t10:.3f} s, t90 {t90:.3f} s, "
          f"overshoot {100 * max(overshoot, 0.0):.1f} %")  # fmt: skip
    assert t90 < 0.5
    assert overshoot < 0.3
    assert abs(roll[-1] - target) < 0.02 * target


def test_body_rate_mode_tracks_a_yaw_rate() -> None:
    a = load_airframe("px4_sih_quad")
    quad, _ = _hovering(a)
    cmd = InnerLoopCommand(kind=SetpointKind.BODY_RATES, body_rates_frd_rad_s=(0.0, 0.0, 0.5),
                           thrust_normalized=a.hover_thrust_normalized, armed=True)  # fmt: skip
    quad.advance(4000, cmd)
    assert quad.snapshot().body_rates_frd_rad_s[2] == pytest.approx(0.5, abs=0.02)


def test_yaw_rate_feed_forward_turns_the_vehicle() -> None:
    a = load_airframe("px4_sih_quad")
    quad, cmd = _hovering(a)
    quad.advance(3000, dataclasses.replace(cmd, yaw_rate_ff_rad_s=0.3))
    # the attitude setpoint holds yaw 0.3 rad, the feed-forward pushes away from it: yaw ends ahead of it
    assert _yaw(quad.snapshot().attitude_wxyz) > 0.3 + 0.02


def test_gains_change_at_run_time() -> None:
    a = load_airframe("px4_sih_quad")
    quad, cmd = _hovering(a)
    quad.set_gains(a.inner_loop.with_param("MC_ROLL_P", 0.0))
    quad.advance(500, dataclasses.replace(cmd, attitude_wxyz=_quat_rpy(math.radians(10), 0, 0.3)))
    assert abs(_roll(quad.snapshot().attitude_wxyz)) < math.radians(0.1)
    quad.set_gains(a.inner_loop)
    quad.advance(500, dataclasses.replace(cmd, attitude_wxyz=_quat_rpy(math.radians(10), 0, 0.3)))
    assert _roll(quad.snapshot().attitude_wxyz) > math.radians(8)


def test_motor_failure_makes_the_vehicle_yaw_and_tilt() -> None:
    a = load_airframe("px4_sih_quad")
    quad, cmd = _hovering(a)
    quad.set_motor_effectiveness(0, 0.0)  # front-right, CCW
    quad.advance(1000, cmd)
    s = quad.snapshot()
    assert s.rotor_speeds_rad_s[0] < 1.0  # the failed rotor stops
    # losing a CCW rotor's positive yaw reaction leaves a net negative yaw moment; the lost front-right lift
    # rolls the vehicle right (positive roll) faster than the saturated mixer can hold it
    assert s.body_rates_frd_rad_s[2] < -0.3
    assert _tilt_deg(s.attitude_wxyz) > 20.0
    assert s.position_ned_m[2] > -50.0  # it loses altitude


def test_half_effectiveness_is_compensated_by_the_inner_loop() -> None:
    a = load_airframe("px4_sih_quad")
    quad, cmd = _hovering(a)
    quad.set_motor_effectiveness(2, 0.8)
    quad.advance(3000, cmd)
    s = quad.snapshot()
    assert _tilt_deg(s.attitude_wxyz) < 1.0  # attitude held
    assert s.motor_commands[2] > s.motor_commands[1]  # the weak motor is driven harder
    with pytest.raises(ValueError):
        quad.set_motor_effectiveness(0, 1.5)
    with pytest.raises(IndexError):
        quad.set_motor_effectiveness(4, 0.5)


def test_invalid_setpoints_never_raise_and_are_counted() -> None:
    a = load_airframe("px4_sih_quad")
    quad, cmd = _hovering(a)
    quad.advance(100, dataclasses.replace(cmd, attitude_wxyz=(math.nan, 0.0, 0.0, 0.0), thrust_normalized=math.nan))
    s = quad.snapshot()
    assert all(math.isfinite(v) for v in (*s.position_ned_m, *s.attitude_wxyz, *s.motor_commands))
    assert quad.inner_loop_status().setpoint_faults >= 100
    quad.advance(100, dataclasses.replace(cmd, thrust_normalized=7.0))  # clamped to full thrust
    assert max(quad.snapshot().motor_commands) <= 1.0


def test_full_thrust_with_roll_demand_keeps_motors_in_range_and_reduces_thrust() -> None:
    a = load_airframe("px4_sih_quad")
    quad, _ = _hovering(a)
    cmd = InnerLoopCommand(kind=SetpointKind.BODY_RATES, body_rates_frd_rad_s=(2.0, 0.0, 1.0), thrust_normalized=1.0,
                           armed=True)  # fmt: skip
    quad.advance(1, cmd)
    u = quad.snapshot().motor_commands
    assert all(0.0 <= ui <= 1.0 for ui in u)
    assert u[1] + u[2] > u[0] + u[3]  # left rotors harder: roll right is still produced
    assert sum(u) / 4 < 1.0  # airmode off: thrust gave way, never increased


def test_inner_loop_divider_runs_the_inner_loop_every_n_steps() -> None:
    a = load_airframe("px4_sih_quad")
    quad, cmd = _hovering(a, divider=4)
    step_cmd = dataclasses.replace(cmd, attitude_wxyz=_quat_rpy(math.radians(10), 0, 0.3))
    quad.advance(1, step_cmd)
    first = quad.snapshot().motor_commands
    quad.advance(3, step_cmd)
    assert quad.snapshot().motor_commands == first  # held for 4 physics steps
    quad.advance(1, step_cmd)
    assert quad.snapshot().motor_commands != first


def test_landed_vehicle_rests_on_the_ground_and_takes_off() -> None:
    a = load_airframe("px4_sih_quad")
    quad = Quadrotor(a)
    quad.reset()
    assert quad.on_ground
    quad.advance(1000, InnerLoopCommand(thrust_normalized=0.3, armed=True))
    s = quad.snapshot()
    assert s.on_ground and s.position_ned_m == (0.0, 0.0, 0.0)
    assert s.specific_force_frd_m_s2 == pytest.approx((0.0, 0.0, -G), abs=1e-9)
    assert quad.inner_loop_status().rate_integrator == (0.0, 0.0, 0.0)  # frozen while landed
    quad.advance(1000, InnerLoopCommand(thrust_normalized=0.8, armed=True))
    s = quad.snapshot()
    assert not s.on_ground and s.position_ned_m[2] < -0.5


def test_wind_and_disturbance_inputs_push_the_vehicle() -> None:
    a = load_airframe("px4_sih_quad")
    quad, cmd = _hovering(a)
    quad.advance(1000, cmd, EnvironmentInputs(force_disturbance_ned_n=(0.0, 0.0, -1.0)))
    assert quad.snapshot().velocity_ned_m_s[2] < -0.5  # pushed up by 1 N for 1 s (drag 1 N s/m)
    quad2, cmd2 = _hovering(a)
    quad2.advance(1000, cmd2, EnvironmentInputs(wind_ned_m_s=(5.0, 0.0, 0.0)))
    assert quad2.snapshot().velocity_ned_m_s[0] > 2.0  # blown north


def test_snapshot_is_shared_until_the_state_changes() -> None:
    a = load_airframe("px4_sih_quad")
    quad, cmd = _hovering(a)
    first = quad.snapshot()
    assert quad.snapshot() is first  # no step in between: the one immutable object
    quad.advance(4, cmd)
    moved = quad.snapshot()
    assert moved is not first and moved.time_s == pytest.approx(first.time_s + 0.004)
    quad.set_attitude_rig(True)  # pinning stops the vehicle: a new snapshot shows it
    assert quad.snapshot().velocity_ned_m_s == (0.0, 0.0, 0.0)
    quad.reset((1.0, 2.0, -3.0))
    assert quad.snapshot().position_ned_m == (1.0, 2.0, -3.0) and quad.snapshot().time_s == 0.0
