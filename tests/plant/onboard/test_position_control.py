"""PositionController against a point mass with first-order attitude and thrust lag (model written here)."""

from __future__ import annotations

import dataclasses
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mavlink_bridge.frames import euler_to_quat, quat_rotate, yaw_of
from mavlink_bridge.types import PositionTarget
from plant_sitl.onboard.position_control import (
    GRAVITY_M_S2,
    NAN3,
    NavState,
    PositionControlGains,
    PositionController,
    PositionControlOutput,
    TakeoffState,
    TrajectorySetpoint,
)

G = GRAVITY_M_S2
DT = 0.02
NAN = math.nan


class PointMass:
    """Point mass; body z and thrust follow the command with first-order lags; optional SIH linear drag."""

    def __init__(self, pos: tuple[float, float, float] = (0.0, 0.0, -10.0), hover: float = 0.5,
                 tau_att_s: float = 0.1, tau_thrust_s: float = 0.03, drag_1_s: float = 0.0, yaw: float = 0.0) -> None:
        self.p, self.v, self.bz = list(pos), [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]
        self.hover, self.tau_att, self.tau_thr, self.drag = hover, tau_att_s, tau_thrust_s, drag_1_s
        self.thrust, self.yaw, self.t = hover, yaw, 0.0

    def state(self) -> NavState:
        return NavState(self.t, (self.p[0], self.p[1], self.p[2]), (self.v[0], self.v[1], self.v[2]), self.yaw)

    def step(self, out: PositionControlOutput, dt: float = DT) -> None:
        q = out.attitude_setpoint.attitude_wxyz
        assert q is not None
        bzd = quat_rotate(q, (0.0, 0.0, 1.0))
        k = min(dt / self.tau_att, 1.0)
        bz = [self.bz[i] + k * (bzd[i] - self.bz[i]) for i in range(3)]
        n = math.sqrt(sum(c * c for c in bz))
        self.bz = [c / n for c in bz]
        self.thrust += min(dt / self.tau_thr, 1.0) * (out.thrust_normalized - self.thrust)
        self.yaw += k * math.remainder(yaw_of(q) - self.yaw, 2 * math.pi) + out.yaw_rate_ff_rad_s * dt
        acc = [-self.bz[i] * self.thrust / self.hover * G - self.drag * self.v[i] for i in range(3)]
        acc[2] += G
        for i in range(3):
            self.v[i] += acc[i] * dt
            self.p[i] += self.v[i] * dt
        self.t += dt


def fly(pc: PositionController, m: PointMass, sp: TrajectorySetpoint, seconds: float) -> list[tuple[float, ...]]:
    track = []
    for _ in range(round(seconds / DT)):
        m.step(pc.update(sp, m.state(), DT))
        track.append((m.t, *m.p, *m.v))
    return track


def tilt_rad(out: PositionControlOutput) -> float:
    assert out.attitude_setpoint.attitude_wxyz is not None
    bz = quat_rotate(out.attitude_setpoint.attitude_wxyz, (0.0, 0.0, 1.0))
    return math.acos(max(-1.0, min(1.0, bz[2])))


def at_rest(pos: tuple[float, float, float] = (0.0, 0.0, -10.0), yaw: float = 0.0) -> NavState:
    return NavState(0.0, pos, (0.0, 0.0, 0.0), yaw)


def test_hover_output_is_hover_thrust_and_level_attitude_with_setpoint_yaw() -> None:
    pc = PositionController()
    out = pc.update(TrajectorySetpoint((0.0, 0.0, -10.0), yaw_rad=0.3), at_rest(yaw=0.3), DT)
    assert out.thrust_normalized == pytest.approx(0.5, abs=1e-12)
    assert out.attitude_setpoint.attitude_wxyz == pytest.approx(euler_to_quat(0.0, 0.0, 0.3), abs=1e-12)
    assert out.thrust_ned == pytest.approx((0.0, 0.0, -0.5), abs=1e-12)
    assert not out.fault and out.takeoff_state is TakeoffState.FLIGHT


@pytest.mark.parametrize(("drag_1_s", "max_overshoot"), [(1.0, 0.10), (0.0, 0.15)])
def test_position_step_converges_without_large_overshoot(drag_1_s: float, max_overshoot: float) -> None:
    # With SIH_KDV = 1 N/(m/s) on 1 kg the loop is well damped (< 10 %). Drag-free, PX4's default gains give
    # z = 0.63 (7.9 % overshoot without I: 1.2 x'' + 1.8 x' + 1.71 x = 1.71 x_sp) and ~12 % with the integrator.
    pc, m = PositionController(), PointMass(drag_1_s=drag_1_s)
    track = fly(pc, m, TrajectorySetpoint((5.0, 0.0, -13.0), yaw_rad=0.0), 25.0)
    x_max = max(s[1] for s in track)
    z_min = min(s[3] for s in track)
    assert (x_max - 5.0) / 5.0 < max_overshoot
    assert (-13.0 - z_min) / 3.0 < 0.10
    assert math.dist(m.p, (5.0, 0.0, -13.0)) < 0.05
    assert pc.fault_count == 0


def test_velocity_only_setpoint_tracks_and_disables_the_position_loop() -> None:
    # PX4's PI (P 1.8, I 0.4) leaves a slow integrator tail (zero at I/P = 0.22 rad/s): peak < 10 %, 1 % at 15 s.
    pc, m = PositionController(), PointMass()
    sp = TrajectorySetpoint(velocity_ned_m_s=(2.0, -1.0, -0.5))
    track = fly(pc, m, sp, 15.0)
    assert max(s[4] for s in track) < 2.0 * 1.10
    assert m.v == pytest.approx([2.0, -1.0, -0.5], abs=0.02)
    out = pc.update(sp, m.state(), DT)
    assert out.velocity_setpoint_ned_m_s == (2.0, -1.0, -0.5)  # no position term added


def test_velocity_setpoint_is_limited_by_mpc_vel_max() -> None:
    out = PositionController().update(TrajectorySetpoint(velocity_ned_m_s=(30.0, 40.0, -10.0)), at_rest(), DT)
    assert math.hypot(*out.velocity_setpoint_ned_m_s[:2]) == pytest.approx(12.0)  # MPC_XY_VEL_MAX
    assert out.velocity_setpoint_ned_m_s[2] == pytest.approx(-3.0)  # MPC_Z_VEL_MAX_UP


def test_acceleration_only_setpoint_is_flown_directly() -> None:
    sp = TrajectorySetpoint(acceleration_ned_m_s2=(1.5, -0.5, 0.0), yaw_rad=0.0)
    a = PositionController().update(sp, at_rest(), DT)
    b = PositionController().update(sp, NavState(0.0, (50.0, 3.0, -2.0), (4.0, -2.0, 1.0), 0.0), DT)
    assert a.acceleration_setpoint_ned_m_s2 == (1.5, -0.5, 0.0)
    assert a.attitude_setpoint == b.attitude_setpoint  # the state does not matter
    tilt = math.atan(math.hypot(1.5, 0.5) / G)
    assert tilt_rad(a) == pytest.approx(tilt, abs=1e-9)
    assert a.thrust_normalized == pytest.approx(0.5 / math.cos(tilt), abs=1e-9)
    assert a.thrust_ned[0] > 0.0 and a.thrust_ned[1] < 0.0  # tilted towards the demanded acceleration


def test_acceleration_feed_forward_adds_to_the_pid_and_improves_tracking() -> None:
    pc = PositionController()
    sp = TrajectorySetpoint((0.0, 0.0, -10.0), (0.0, 0.0, 0.0), (2.0, 0.0, -1.0), 0.0)
    assert pc.update(sp, at_rest(), DT).acceleration_setpoint_ned_m_s2 == pytest.approx((2.0, 0.0, -1.0))

    def rms_error(with_ff: bool) -> float:
        pc, m, errors = PositionController(), PointMass(pos=(0.0, 0.0, -10.0)), []
        w, amp = 1.5, 2.0
        for k in range(round(10.0 / DT)):
            t = k * DT
            acc = (-amp * w * w * math.sin(w * t), 0.0, 0.0) if with_ff else NAN3
            sp = TrajectorySetpoint((amp * math.sin(w * t), 0.0, -10.0), (amp * w * math.cos(w * t), 0.0, 0.0), acc,
                                    0.0)
            m.step(pc.update(sp, m.state(), DT))
            if t > 3.0:
                errors.append(m.p[0] - amp * math.sin(w * (t + DT)))
        return math.sqrt(sum(e * e for e in errors) / len(errors))

    assert rms_error(True) < 0.5 * rms_error(False)


def test_tilt_limit_is_respected() -> None:
    out = PositionController().update(TrajectorySetpoint(acceleration_ned_m_s2=(30.0, 10.0, 0.0)), at_rest(), DT)
    assert tilt_rad(out) == pytest.approx(math.radians(45.0), abs=1e-9)


@settings(max_examples=200, deadline=None)
@given(st.tuples(*[st.floats(-60.0, 60.0)] * 3))
def test_tilt_and_thrust_stay_within_px4_limits(acc: tuple[float, float, float]) -> None:
    out = PositionController().update(TrajectorySetpoint(acceleration_ned_m_s2=acc), at_rest(), DT)
    assert tilt_rad(out) <= math.radians(45.0) + 1e-9
    assert 0.12 - 1e-9 <= out.thrust_normalized <= 1.0 + 1e-9


def test_thrust_limits_keep_vertical_thrust_first() -> None:
    pc = PositionController()
    up = pc.update(TrajectorySetpoint(acceleration_ned_m_s2=(0.0, 0.0, -40.0)), at_rest(), DT)
    down = pc.update(TrajectorySetpoint(acceleration_ned_m_s2=(0.0, 0.0, 40.0)), at_rest(), DT)
    assert up.thrust_normalized == pytest.approx(1.0) and down.thrust_normalized == pytest.approx(0.12)
    both = pc.update(TrajectorySetpoint(acceleration_ned_m_s2=(20.0, 0.0, -30.0)), at_rest(), DT)
    thr = both.thrust_ned
    assert math.sqrt(sum(c * c for c in thr)) == pytest.approx(1.0)
    assert math.hypot(thr[0], thr[1]) == pytest.approx(0.3)  # MPC_THR_XY_MARG kept for horizontal control
    assert -thr[2] == pytest.approx(math.sqrt(1.0 - 0.3**2))


def test_yaw_setpoint_rate_feed_forward_and_nan_hold() -> None:
    pc = PositionController()
    tilted = pc.update(TrajectorySetpoint(acceleration_ned_m_s2=(3.0, 2.0, 0.0), yaw_rad=2.0), at_rest(), DT)
    assert tilted.attitude_setpoint.attitude_wxyz is not None
    assert yaw_of(tilted.attitude_setpoint.attitude_wxyz) == pytest.approx(2.0, abs=1e-9)
    held = pc.update(TrajectorySetpoint((0.0, 0.0, -10.0), yaw_rate_rad_s=0.4), at_rest(yaw=-1.1), DT)
    assert held.yaw_setpoint_rad == pytest.approx(-1.1) and held.yaw_rate_ff_rad_s == pytest.approx(0.4)
    m = PointMass()
    fly(pc, m, TrajectorySetpoint((0.0, 0.0, -10.0), yaw_rad=-2.5), 3.0)
    assert math.remainder(m.yaw + 2.5, 2 * math.pi) == pytest.approx(0.0, abs=0.01)


def test_nan_state_gives_level_near_hover_thrust_and_a_fault() -> None:
    pc = PositionController()
    out = pc.update(TrajectorySetpoint((1.0, 2.0, -3.0)), NavState(0.0, NAN3, NAN3, NAN), DT)
    assert out.fault and pc.fault_count == 1
    assert tilt_rad(out) == pytest.approx(0.0, abs=1e-12)
    assert out.thrust_normalized == pytest.approx(0.5, rel=0.05)  # PX4 blind descent: 0.3 m/s^2 below hover


def test_invalid_setpoint_uses_last_valid_for_200_ms_then_the_stop_failsafe() -> None:
    pc, m = PositionController(), PointMass()
    m.v = [1.0, 0.0, 0.0]
    valid = TrajectorySetpoint(velocity_ned_m_s=(1.0, 0.0, 0.0))
    pc.update(valid, m.state(), DT)
    empty = TrajectorySetpoint()
    m.t = 0.1
    out = pc.update(empty, m.state(), DT)
    assert out.fault and out.velocity_setpoint_ned_m_s == (1.0, 0.0, 0.0)
    m.t = 0.5
    out = pc.update(empty, m.state(), DT)
    assert out.fault and out.velocity_setpoint_ned_m_s == (0.0, 0.0, 0.0)  # stop and wait
    half_pair = TrajectorySetpoint(position_ned_m=(1.0, NAN, -10.0))  # x and y must come in pairs
    assert pc.update(half_pair, m.state(), DT).fault


finite_or_not = st.floats(allow_nan=True, allow_infinity=True, width=32) | st.sampled_from([NAN, math.inf, 0.0])
vec = st.tuples(finite_or_not, finite_or_not, finite_or_not)


@settings(max_examples=300, deadline=None)
@given(vec, vec, vec, finite_or_not, finite_or_not, vec, vec, finite_or_not, finite_or_not, st.booleans(),
       st.booleans(), st.booleans())
def test_arbitrary_inputs_never_raise(p: tuple, v: tuple, a: tuple, yaw: float, yaw_rate: float, pos: tuple,
                                      vel: tuple, heading: float, dt: float, armed: bool, landed: bool,
                                      contact: bool) -> None:
    pc = PositionController()
    for _ in range(3):
        out = pc.update(TrajectorySetpoint(p, v, a, yaw, yaw_rate), NavState(0.0, pos, vel, heading, landed), dt,
                        armed=armed, ground_contact=contact)
        q = out.attitude_setpoint.attitude_wxyz
        assert q is not None and all(math.isfinite(c) for c in q)
        assert math.sqrt(sum(c * c for c in q)) == pytest.approx(1.0)
        assert 0.0 <= out.thrust_normalized <= 1.0 and math.isfinite(out.yaw_rate_ff_rad_s)


def test_reset_clears_the_integrators() -> None:
    pc, fresh = PositionController(), PositionController()
    moving = NavState(0.0, (0.0, 0.0, -10.0), (-1.0, 0.0, 0.5), 0.0)
    sp = TrajectorySetpoint((0.0, 0.0, -10.0))
    for _ in range(100):
        pc.update(sp, moving, DT)
    assert pc.update(sp, at_rest(), DT).thrust_ned != pytest.approx(fresh.update(sp, at_rest(), DT).thrust_ned)
    pc.reset()
    assert pc.update(sp, at_rest(), DT).thrust_ned == pytest.approx(PositionController().update(sp, at_rest(), DT)
                                                                    .thrust_ned, abs=1e-12)


def test_landed_idles_until_a_takeoff_is_wanted_then_ramps_up() -> None:
    pc = PositionController()
    ground = NavState(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, landed=True)
    hold = TrajectorySetpoint((0.0, 0.0, 0.0))
    for _ in range(round(1.5 / DT)):  # past COM_SPOOLUP_TIME
        out = pc.update(hold, ground, DT)
    assert out.takeoff_state is TakeoffState.READY_FOR_TAKEOFF and out.thrust_normalized <= 1e-3
    climb = TrajectorySetpoint((0.0, 0.0, NAN), (0.0, 0.0, -1.5))
    thrusts = [0.0]
    for _ in range(round(3.0 / DT) + 2):  # still on the ground; landed until thrust passes the maybe-landed level
        still = dataclasses.replace(ground, landed=thrusts[-1] <= 0.12 + 0.1 * (0.5 - 0.12))
        thrusts.append(pc.update(climb, still, DT).thrust_normalized)
    assert thrusts[1] < 0.05 and thrusts[-1] > 0.5  # MPC_TKO_RAMP_T: from zero thrust to climbing
    assert pc.takeoff_state is TakeoffState.FLIGHT
    assert pc.update(climb, ground, DT, armed=False).takeoff_state is TakeoffState.DISARMED


def test_ground_contact_while_flying_cuts_thrust_to_mpc_thr_min() -> None:
    pc = PositionController()
    out = pc.update(TrajectorySetpoint((0.0, 0.0, NAN), (0.0, 0.0, 0.7)), at_rest(), DT, ground_contact=True)
    assert out.thrust_normalized == pytest.approx(0.12) and tilt_rad(out) == pytest.approx(0.0)


def test_hover_thrust_change_keeps_the_thrust_continuous() -> None:
    pc = PositionController()
    sp, state = TrajectorySetpoint((0.0, 0.0, -10.0)), NavState(0.0, (0.0, 0.0, -9.0), (0.0, 0.0, 0.0), 0.0)
    before = pc.update(sp, state, DT).thrust_normalized
    pc.set_hover_thrust(0.6)
    assert pc.update(sp, state, DT).thrust_normalized == pytest.approx(before, abs=0.02)


def test_gains_from_px4_parameters() -> None:
    table = {"MPC_XY_P": 1.2, "MPC_TILTMAX_AIR": 30.0, "MPC_ACC_DECOUPLE": 0, "MPC_THR_HOVER": 0.4}

    def get(name: str) -> float:
        return table[name]  # KeyError for the rest: PX4 defaults

    gains = PositionControlGains.from_params(get)
    assert gains.pos_p_xy == 1.2 and gains.tilt_max_air_rad == pytest.approx(math.radians(30.0))
    assert gains.acc_decouple is False and gains.hover_thrust == 0.4 and gains.vel_p_xy == 1.8
    assert PositionControlGains.px4_defaults()["MPC_XY_VEL_P_ACC"] == 1.8
    table["MPC_THR_HOVER"] = 0.05
    with pytest.raises(ValueError, match="MPC_THR_HOVER"):
        PositionControlGains.from_params(get)
    with pytest.raises(ValueError, match="MPC_XY_P"):
        dataclasses.replace(PositionControlGains(), pos_p_xy=NAN)


def test_trajectory_setpoint_from_an_offboard_position_target() -> None:
    sp = TrajectorySetpoint.from_position_target(PositionTarget(velocity_ned_m_s=(1.0, 2.0, 3.0), yaw_rad=0.5))
    assert all(math.isnan(c) for c in sp.position_ned_m + sp.acceleration_ned_m_s2)
    assert sp.velocity_ned_m_s == (1.0, 2.0, 3.0) and sp.yaw_rad == 0.5 and math.isnan(sp.yaw_rate_rad_s)
