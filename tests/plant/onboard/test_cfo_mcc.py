from __future__ import annotations

import dataclasses
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plant_sitl.onboard.inner_loops.cfo_mcc import CfoMccGains
from plant_sitl.onboard.inner_loops.px4_cascade import InnerLoopGains
from plant_sitl.physics.airframe import Airframe, load_airframe
from plant_sitl.physics.kernel import (
    EnvironmentInputs,
    InnerLoop,
    InnerLoopCommand,
    Quadrotor,
    SetpointKind,
    mixer_torque_per_unit,
)

SHIPPED = ("asctec_pelican", "parrot_minidrone", "px4_sih_quad", "tcmpc_handmade", "tube_mpc_sim")
LEVEL = (1.0, 0.0, 0.0, 0.0)


def _quat_rpy(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)  # fmt: skip


def _euler(q: tuple[float, ...]) -> tuple[float, float, float]:
    w, x, y, z = q
    return (
        math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)),
        math.asin(max(-1.0, min(1.0, 2 * (w * y - x * z)))),
        math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)),
    )


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _hovering(a: Airframe, loop: InnerLoop, yaw: float = 0.0, divider: int = 1) -> tuple[Quadrotor, InnerLoopCommand]:
    quad = Quadrotor(a, inner_loop_divider=divider)
    quad.set_inner_loop(loop)
    quad.reset((0.0, 0.0, -50.0), yaw, rotor_speeds_rad_s=a.hover_rotor_speed_rad_s)
    cmd = InnerLoopCommand(attitude_wxyz=_quat_rpy(0, 0, yaw), thrust_normalized=a.hover_thrust_normalized, armed=True)
    return quad, cmd


@dataclasses.dataclass(frozen=True)
class StepResponse:
    rise_s: float  # 10-90 %
    t90_s: float
    overshoot: float  # fraction of the step
    final_error: float  # fraction of the step, at the end of the run


def _step(quad: Quadrotor, cmd: InnerLoopCommand, axis: int, step_rad: float, duration_s: float) -> StepResponse:
    """Settle level for 0.5 s (the HOD starts on the old setpoint), then step ``axis`` by ``step_rad``."""
    quad.advance(500, cmd)
    target = [0.0, 0.0, 0.0]
    target[axis] = step_rad
    step_cmd = dataclasses.replace(cmd, attitude_wxyz=_quat_rpy(*target))
    t0 = quad.time_s
    t, x = [], []
    for _ in range(round(duration_s / quad.dt_s)):
        quad.advance(1, step_cmd)
        t.append(quad.time_s - t0)
        x.append(_euler(quad.snapshot().attitude_wxyz)[axis] / step_rad)
    t10 = next((ti for ti, xi in zip(t, x, strict=True) if xi >= 0.1), math.inf)
    t90 = next((ti for ti, xi in zip(t, x, strict=True) if xi >= 0.9), math.inf)
    return StepResponse(t90 - t10, t90, max(max(x) - 1.0, 0.0), x[-1] - 1.0)


def _report(label: str, r: StepResponse) -> None:
    print(f"\n{label}: rise 10-90 % {r.rise_s:.3f} s, t90 {r.t90_s:.3f} s, overshoot {100 * r.overshoot:.1f} %, "
          f"error at end {100 * r.final_error:+.1f} %")  # fmt: skip


# --- parameters -------------------------------------------------------------------------------------------------


def test_gains_have_px4_style_names_and_validate() -> None:
    g = CfoMccGains()
    names = CfoMccGains.px4_names()
    assert all(len(n) <= 16 and n.startswith("CFO_") for n in names)
    assert CfoMccGains.from_dict(g.as_px4_dict(), "test") == g
    assert g.with_param("CFO_YAW_ALPHA_M", 5.0).alpha_m_rad_s == (g.cfo_alpha_m, g.cfo_alpha_m, 5.0)
    assert g.actuator_tau_s(0.05) == 0.05  # -1: the airframe's motor time constant
    assert g.with_param("CFO_ACT_TAU", 0.0).actuator_tau_s(0.05) == 0.0
    with pytest.raises(KeyError):
        g.with_param("MC_ROLL_P", 1.0)
    with pytest.raises(ValueError, match="CFO_ALPHA_E"):
        CfoMccGains(cfo_alpha_e=0.0)
    with pytest.raises(ValueError, match="test: unknown"):
        CfoMccGains.from_dict({"CFO_ALPHA_X": 1.0}, "test")
    with pytest.raises(ValueError, match="must be a number"):
        CfoMccGains.from_dict({"CFO_ALPHA_H": "fast"}, "test")
    quad = Quadrotor(load_airframe("px4_sih_quad"))
    assert quad.inner_loop is InnerLoop.PX4  # PX4 stays the default
    with pytest.raises(ValueError):
        quad.set_cfo_gains(g, (0.025, -1.0, 0.03))


def test_mixer_torque_per_unit_matches_the_rotor_geometry() -> None:
    a = load_airframe("px4_sih_quad")  # SIH: 5 N per rotor on 0.2 m moment arms, 0.1 N m per rotor
    roll, pitch, yaw = mixer_torque_per_unit(a)
    # one unit of roll puts +-sqrt(1/2) on each rotor: 4 rotors x 0.2 m x 5 N x sqrt(1/2) = 2 sqrt 2 N m
    assert roll == pytest.approx(2.0 * math.sqrt(2.0), rel=1e-12) and pitch == roll
    assert yaw == pytest.approx(0.4, rel=1e-12)


# --- closed loop ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", SHIPPED)
def test_level_hover_is_an_equilibrium_with_cfo_mcc(name: str) -> None:
    a = load_airframe(name)
    quad, cmd = _hovering(a, InnerLoop.CFO_MCC, yaw=0.3)
    quad.advance(2000, cmd)
    s = quad.snapshot()
    assert math.dist(s.position_ned_m, (0.0, 0.0, -50.0)) < 1e-3
    assert _euler(s.attitude_wxyz) == pytest.approx((0.0, 0.0, 0.3), abs=1e-9)
    assert s.motor_commands == pytest.approx((a.hover_thrust_normalized,) * 4, abs=1e-9)
    status = quad.cfo_status()
    assert status.valid
    assert status.disturbance_estimate_rad_s2 == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)


def test_roll_step_is_tracked_on_the_sih_quad() -> None:
    a = load_airframe("px4_sih_quad")
    cfo = _step(*_hovering(a, InnerLoop.CFO_MCC), axis=0, step_rad=math.radians(10), duration_s=1.5)
    px4 = _step(*_hovering(a, InnerLoop.PX4), axis=0, step_rad=math.radians(10), duration_s=1.5)
    _report("px4_sih_quad 10 deg roll step, CFO-MCC", cfo)
    _report("px4_sih_quad 10 deg roll step, PX4    ", px4)
    # 2 N m on 0.025 kg m^2 and 50 ms motors: 10 deg cannot be reached in under ~0.15 s
    assert 0.15 < cfo.t90_s < 0.5
    assert cfo.overshoot < 0.15
    assert abs(cfo.final_error) < 0.02


def test_ramped_setpoint_overshoot_is_bounded() -> None:
    # the HOD's derivative estimates peak at the ramp's end and the MCC feeds them forward
    # (see onboard/inner_loops/cfo_mcc.py)
    a = load_airframe("px4_sih_quad")
    for loop in (InnerLoop.CFO_MCC, InnerLoop.PX4):
        quad, cmd = _hovering(a, loop)
        quad.advance(500, cmd)
        target, peak = math.radians(10), 0.0
        for k in range(75):  # a 50 Hz setpoint stream, like the companion's: 0.4 s ramp, then hold
            sp = target * min(1.0, (k + 1) / 20)
            quad.advance(20, dataclasses.replace(cmd, attitude_wxyz=_quat_rpy(sp, 0, 0)))
            peak = max(peak, _euler(quad.snapshot().attitude_wxyz)[0])
        final = _euler(quad.snapshot().attitude_wxyz)[0]
        print(f"\npx4_sih_quad 10 deg in 0.4 s at 50 Hz, {loop.name}: overshoot {100 * (peak / target - 1):.1f} %")
        assert peak < 1.3 * target and final == pytest.approx(target, rel=0.02)


def test_yaw_step_is_tracked_without_the_px4_overshoot() -> None:
    a = load_airframe("px4_sih_quad")
    cfo = _step(*_hovering(a, InnerLoop.CFO_MCC), axis=2, step_rad=math.radians(30), duration_s=2.0)
    px4 = _step(*_hovering(a, InnerLoop.PX4), axis=2, step_rad=math.radians(30), duration_s=2.0)
    _report("px4_sih_quad 30 deg yaw step, CFO-MCC", cfo)
    _report("px4_sih_quad 30 deg yaw step, PX4    ", px4)
    assert cfo.t90_s < 1.2
    assert cfo.overshoot < 0.1 < px4.overshoot
    assert abs(cfo.final_error) < 0.02


def test_tube_mpc_sim_tracks_steps_much_faster_than_the_px4_default_gains() -> None:
    # K4..K6 = 0.602 N m s/rad on J ~ 6e-3 kg m^2: the PX4 default rate loop (no feed-forward) is fighting a
    # 9 ms drag time constant; the CFO estimates the drag as part of f and cancels it.
    a = load_airframe("tube_mpc_sim")
    cfo = _step(*_hovering(a, InnerLoop.CFO_MCC), axis=0, step_rad=math.radians(10), duration_s=3.0)
    px4_tuned = _step(*_hovering(a, InnerLoop.PX4), axis=0, step_rad=math.radians(10), duration_s=3.0)
    quad, cmd = _hovering(a, InnerLoop.PX4)
    quad.set_gains(InnerLoopGains())
    px4_default = _step(quad, cmd, axis=0, step_rad=math.radians(10), duration_s=3.0)
    _report("tube_mpc_sim 10 deg roll step, CFO-MCC                  ", cfo)
    _report("tube_mpc_sim 10 deg roll step, PX4 default gains        ", px4_default)
    _report("tube_mpc_sim 10 deg roll step, PX4 airframe gains (+FF) ", px4_tuned)
    # 1.1 N m of authority (arm 0.5 m) sustains ~1.8 rad/s against K4, so the MCC's double pole at
    # a_m = 14 rad/s sets the pace (t90 of a critically damped pair: 3.89 / a_m = 0.28 s), not the rotors
    assert 0.25 < cfo.t90_s < 0.5 * px4_default.t90_s
    assert cfo.overshoot < 0.3
    assert abs(cfo.final_error) < 0.03
    assert abs(cfo.final_error) < abs(px4_default.final_error)


def _disturbed(
    a: Airframe, loop: InnerLoop, torque_n_m: tuple[float, float, float], duration_s: float = 3.0
) -> tuple[Quadrotor, float, float]:
    """Hover, then a constant body torque: (vehicle, peak attitude error, mean error over the last 1 s) [deg]."""
    quad, cmd = _hovering(a, loop)
    quad.advance(500, cmd)
    env = EnvironmentInputs(torque_disturbance_frd_n_m=torque_n_m)
    n = round(duration_s / quad.dt_s)
    peak, late = 0.0, []
    for k in range(n):
        quad.advance(1, cmd, env)
        err = math.degrees(math.hypot(*_euler(quad.snapshot().attitude_wxyz)))
        peak = max(peak, err)
        if k >= n - 1000:
            late.append(err)
    return quad, peak, sum(late) / len(late)


def test_constant_disturbance_torque_is_rejected_better_than_by_px4() -> None:
    a = load_airframe("px4_sih_quad")
    torque = (0.5, -0.3, 0.05)  # N m; within the rotors' authority at hover
    _, cfo_peak, cfo_late = _disturbed(a, InnerLoop.CFO_MCC, torque)
    _, px4_peak, px4_late = _disturbed(a, InnerLoop.PX4, torque)
    print(f"\npx4_sih_quad {torque} N m step disturbance: peak / mean error over 2-3 s: "
          f"CFO-MCC {cfo_peak:.2f} / {cfo_late:.4f} deg, PX4 {px4_peak:.2f} / {px4_late:.4f} deg")  # fmt: skip
    assert cfo_late < 0.05 < px4_late  # the CFO has cancelled it, PX4's integrator is still winding
    assert cfo_peak < 0.6 * px4_peak


def test_observer_estimate_converges_to_the_disturbance_torque_over_inertia() -> None:
    # the tube quad's yaw (rotor drag torque 0.011 N m against K6 = 0.602 N m s/rad) settles in ~5 s
    for name, torque, t in (("px4_sih_quad", (0.5, -0.3, 0.05), 3.0), ("tube_mpc_sim", (0.03, -0.02, 0.004), 6.0)):
        a = load_airframe(name)
        quad, _, _ = _disturbed(a, InnerLoop.CFO_MCC, torque, t)
        status = quad.cfo_status()
        expected = tuple(t / j for t, j in zip(torque, a.inertia_kg_m2, strict=True))
        assert status.disturbance_estimate_rad_s2 == pytest.approx(expected, rel=0.02), name
        assert status.torque_n_m == pytest.approx(tuple(-t for t in torque), rel=0.02), name  # rotors balance it
        assert status.angle_estimate_rad == pytest.approx(_euler(quad.snapshot().attitude_wxyz), abs=1e-4)


def test_switching_the_inner_loop_in_flight_is_bumpless() -> None:
    a = load_airframe("px4_sih_quad")
    quad, cmd = _hovering(a, InnerLoop.PX4, yaw=0.2)
    env = EnvironmentInputs(torque_disturbance_frd_n_m=(0.3, -0.2, 0.02))
    quad.advance(5000, cmd, env)
    for loop in (InnerLoop.CFO_MCC, InnerLoop.PX4, InnerLoop.CFO_MCC):
        before = quad.snapshot()
        err_before = max(abs(_wrap(e - d)) for e, d in zip(_euler(before.attitude_wxyz), (0, 0, 0.2), strict=True))
        quad.set_inner_loop(loop)
        assert quad.inner_loop is loop
        quad.advance(1, cmd, env)
        jump = max(abs(u1 - u0) for u1, u0 in zip(quad.snapshot().motor_commands, before.motor_commands, strict=True))
        worst = 0.0
        for _ in range(1000):
            quad.advance(1, cmd, env)
            e = _euler(quad.snapshot().attitude_wxyz)
            worst = max(worst, *(abs(_wrap(ei - di)) for ei, di in zip(e, (0, 0, 0.2), strict=True)))
        # observers start on the measured state with f^ = -u_last / J; the PX4 integrator takes over the torque
        assert jump < 0.15, loop
        assert worst <= err_before + math.radians(0.1), loop
    # mid-manoeuvre switch
    quad, cmd = _hovering(a, InnerLoop.PX4)
    step_cmd = dataclasses.replace(cmd, attitude_wxyz=_quat_rpy(math.radians(20), 0, 0))
    quad.advance(150, step_cmd)
    u0 = quad.snapshot().motor_commands
    quad.set_inner_loop(InnerLoop.CFO_MCC)
    quad.advance(1, step_cmd)
    assert max(abs(x - y) for x, y in zip(quad.snapshot().motor_commands, u0, strict=True)) < 0.15
    quad.advance(1500, step_cmd)
    assert _euler(quad.snapshot().attitude_wxyz)[0] == pytest.approx(math.radians(20), abs=math.radians(0.3))


def test_yaw_setpoint_crossing_pi_is_followed_without_a_jump() -> None:
    a = load_airframe("px4_sih_quad")
    quad, cmd = _hovering(a, InnerLoop.CFO_MCC, yaw=3.0)
    rate = 0.5  # rad/s: the setpoint wraps from +pi to -pi after ~0.28 s
    worst_err, worst_tilt = 0.0, 0.0
    for k in range(3000):
        yaw_sp = 3.0 + rate * (k + 1) * quad.dt_s
        quad.advance(1, dataclasses.replace(cmd, attitude_wxyz=_quat_rpy(0, 0, yaw_sp)))
        roll, pitch, yaw = _euler(quad.snapshot().attitude_wxyz)
        worst_tilt = max(worst_tilt, abs(roll), abs(pitch))
        if k > 1500:  # HOD has caught up with the ramp
            worst_err = max(worst_err, abs(_wrap(yaw - yaw_sp)))
    assert worst_err < math.radians(0.1)
    assert worst_tilt < math.radians(0.01)
    assert abs(quad.cfo_status().setpoint_rad[2]) <= math.pi  # HOD re-based
    assert quad.cfo_status().setpoint_rate_rad_s[2] == pytest.approx(rate, abs=1e-3)


def test_disarm_and_reset_clear_the_observers() -> None:
    a = load_airframe("px4_sih_quad")
    quad, cmd = _hovering(a, InnerLoop.CFO_MCC)
    env = EnvironmentInputs(torque_disturbance_frd_n_m=(0.2, 0.0, 0.0))
    quad.advance(1000, cmd, env)
    assert quad.cfo_status().disturbance_estimate_rad_s2[0] > 5.0
    quad.advance(1, dataclasses.replace(cmd, armed=False), env)
    status = quad.cfo_status()
    assert not status.valid and status.disturbance_estimate_rad_s2 == (0.0, 0.0, 0.0)
    assert quad.snapshot().motor_commands == (0.0, 0.0, 0.0, 0.0)
    quad.advance(1, cmd, env)  # re-armed: starts again from the measured state
    assert quad.cfo_status().valid
    quad.advance(500, cmd, env)
    quad.reset((0.0, 0.0, -50.0), rotor_speeds_rad_s=a.hover_rotor_speed_rad_s)
    assert not quad.cfo_status().valid and quad.cfo_status().setpoint_rad == (0.0, 0.0, 0.0)
    assert quad.inner_loop is InnerLoop.CFO_MCC  # the selection survives a reset


def test_observers_are_frozen_on_the_ground_and_the_vehicle_takes_off() -> None:
    a = load_airframe("px4_sih_quad")
    quad = Quadrotor(a)
    quad.set_inner_loop(InnerLoop.CFO_MCC)
    quad.reset()
    tilted = InnerLoopCommand(attitude_wxyz=_quat_rpy(0, math.radians(5), 0), thrust_normalized=0.2, armed=True)
    quad.advance(1000, tilted)
    assert quad.on_ground
    assert quad.cfo_status().disturbance_estimate_rad_s2 == (0.0, 0.0, 0.0)  # no wind-up against the ground
    climb = InnerLoopCommand(attitude_wxyz=LEVEL, thrust_normalized=1.3 * a.hover_thrust_normalized, armed=True)
    worst_tilt = 0.0
    for _ in range(20):
        quad.advance(100, climb)
        roll, pitch, _ = _euler(quad.snapshot().attitude_wxyz)
        worst_tilt = max(worst_tilt, abs(roll), abs(pitch))
    assert quad.snapshot().position_ned_m[2] < -1.0
    assert worst_tilt < math.radians(2.0)


def test_body_rate_setpoints_use_the_px4_rate_loop_with_cfo_mcc_selected() -> None:
    a = load_airframe("px4_sih_quad")
    runs = []
    for loop in (InnerLoop.PX4, InnerLoop.CFO_MCC):
        quad, _ = _hovering(a, loop)
        cmd = InnerLoopCommand(kind=SetpointKind.BODY_RATES, body_rates_frd_rad_s=(0.0, 0.0, 0.5),
                               thrust_normalized=a.hover_thrust_normalized, armed=True)  # fmt: skip
        quad.advance(4000, cmd)
        runs.append(quad.snapshot())
    assert runs[0] == runs[1]  # bit-identical: the CFO-MCC is not involved
    assert runs[1].body_rates_frd_rad_s[2] == pytest.approx(0.5, abs=0.02)


def test_cfo_gains_do_not_touch_the_px4_loop() -> None:
    a = load_airframe("px4_sih_quad")
    snaps = []
    for gains in (CfoMccGains(), CfoMccGains(cfo_alpha_m=1.0, cfo_alpha_e=3.0, cfo_act_tau=0.0)):
        quad, cmd = _hovering(a, InnerLoop.PX4)
        quad.set_cfo_gains(gains)
        quad.advance(1000, dataclasses.replace(cmd, attitude_wxyz=_quat_rpy(0.2, -0.1, 0.5)))
        snaps.append(quad.snapshot())
    assert snaps[0] == snaps[1]


def test_motor_lag_model_is_what_makes_the_sih_quad_fly_well() -> None:
    # seed 003 feeds the CFO the commanded torque; with 50 ms motors f^ then carries the lag and the loop rings
    a = load_airframe("px4_sih_quad")
    quad, cmd = _hovering(a, InnerLoop.CFO_MCC)
    quad.set_cfo_gains(CfoMccGains(cfo_act_tau=0.0))
    paper = _step(quad, cmd, axis=0, step_rad=math.radians(10), duration_s=1.5)
    modelled = _step(*_hovering(a, InnerLoop.CFO_MCC), axis=0, step_rad=math.radians(10), duration_s=1.5)
    _report("px4_sih_quad 10 deg roll step, CFO-MCC with CFO_ACT_TAU = 0 (seed 003 as written)", paper)
    assert paper.overshoot > 2 * modelled.overshoot + 0.1


def test_slower_inner_loop_rates_stay_stable() -> None:
    a = load_airframe("px4_sih_quad")
    for divider in (4, 10):  # 250 Hz, 100 Hz: the CFO bandwidth is capped at 0.25 / dt_inner
        r = _step(*_hovering(a, InnerLoop.CFO_MCC, divider=divider), axis=0, step_rad=math.radians(10),
                  duration_s=1.5)  # fmt: skip
        assert r.t90_s < 0.6 and r.overshoot < 0.2 and abs(r.final_error) < 0.02, divider


def test_model_inertia_error_is_tolerated_when_overestimated() -> None:
    a = load_airframe("px4_sih_quad")
    quad, cmd = _hovering(a, InnerLoop.CFO_MCC)
    quad.set_cfo_gains(CfoMccGains(), tuple(2.0 * j for j in a.inertia_kg_m2))  # type: ignore[arg-type]
    r = _step(quad, cmd, axis=0, step_rad=math.radians(10), duration_s=1.5)
    assert r.overshoot < 0.15 and abs(r.final_error) < 0.02


def test_invalid_setpoints_never_raise_and_are_counted_with_cfo_mcc() -> None:
    a = load_airframe("px4_sih_quad")
    quad, cmd = _hovering(a, InnerLoop.CFO_MCC)
    quad.advance(100, dataclasses.replace(cmd, attitude_wxyz=(math.nan, 0.0, 0.0, 0.0), thrust_normalized=math.nan))
    s = quad.snapshot()
    assert all(math.isfinite(v) for v in (*s.position_ned_m, *s.attitude_wxyz, *s.motor_commands))
    assert quad.inner_loop_status().setpoint_faults >= 100
    status = quad.cfo_status()
    assert all(math.isfinite(v) for v in (*status.setpoint_rad, *status.disturbance_estimate_rad_s2))


@settings(max_examples=40, deadline=None)
@given(
    q=st.tuples(*[st.floats(-1, 1)] * 4).filter(lambda q: sum(c * c for c in q) > 0.1),
    q_sp=st.tuples(*[st.floats(-1, 1)] * 4).filter(lambda q: sum(c * c for c in q) > 0.1),
    rates=st.tuples(*[st.floats(-8.0, 8.0)] * 3),
    thrust=st.floats(0.0, 1.0),
    name=st.sampled_from(("px4_sih_quad", "tube_mpc_sim")),
    divider=st.sampled_from((1, 4)),
    n=st.integers(1, 400),
)
def test_state_stays_finite_from_any_attitude(q, q_sp, rates, thrust, name, divider, n) -> None:  # type: ignore[no-untyped-def]
    a = load_airframe(name)
    quad = Quadrotor(a, inner_loop_divider=divider)
    quad.set_inner_loop(InnerLoop.CFO_MCC)
    quad.reset((0.0, 0.0, -100.0), attitude_wxyz=q, body_rates_frd_rad_s=rates,
               rotor_speeds_rad_s=a.hover_rotor_speed_rad_s)  # fmt: skip
    quad.advance(n, InnerLoopCommand(attitude_wxyz=q_sp, thrust_normalized=thrust, armed=True))
    s, status = quad.snapshot(), quad.cfo_status()
    assert math.sqrt(sum(c * c for c in s.attitude_wxyz)) == pytest.approx(1.0, abs=1e-12)
    assert all(math.isfinite(v) for v in (*s.position_ned_m, *s.body_rates_frd_rad_s, *status.torque_n_m,
                                          *status.disturbance_estimate_rad_s2, *status.setpoint_rad))  # fmt: skip
    assert all(0.0 <= u <= 1.0 for u in s.motor_commands)
