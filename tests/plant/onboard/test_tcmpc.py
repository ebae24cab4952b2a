"""Seed 000's onboard attitude TCMPC (SIM_INNER_LOOP 3): its model against the plant, and flights.

* The re-linearised model (eq 4-5) against central finite differences of the plant kernel's own attitude
  dynamics (one 0.1 ms RK4 step of the C physics from a state with rates and unequal rotor speeds).
* The ZOH discretisation against scipy's matrix exponential.
* Kernel flights from hover: roll / pitch / yaw steps, zero U and Delta U violations in the applied efforts.
* A short lockstep SITL flight (in-memory MAVLink): takeoff with the onboard position controller feeding the
  TCMPC, then offboard SET_ATTITUDE_TARGET steps.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.linalg
from conftest import SimRig
from hypothesis import given, settings
from hypothesis import strategies as st

from mavlink_bridge.frames import euler_to_quat, quat_to_euler
from mavlink_bridge.types import AttitudeSetpoint
from plant_sitl.onboard.inner_loops.registry import plugin
from plant_sitl.onboard.inner_loops.tcmpc_attitude import TcmpcAttitudeLoop, TcmpcAttitudeParams
from plant_sitl.onboard.inner_loops.tcmpc_model import AttitudeModelParams, continuous_model, discretise
from plant_sitl.physics.airframe import load_airframe
from plant_sitl.physics.kernel import ExternalLoopOutput, InnerLoopCommand, PlantState, Quadrotor

AIRFRAME = load_airframe("tcmpc_handmade")


@dataclasses.dataclass
class _HoldRotors:
    """Motor commands that keep the rotors at their speeds (w_sp = w_max sqrt(u) = w)."""

    motors: tuple[float, float, float, float]
    rate_hz: float = 10000.0

    def reset(self) -> None:
        pass

    def update(self, truth: PlantState, command: InnerLoopCommand, dt_s: float) -> ExternalLoopOutput:
        return ExternalLoopOutput(motor_commands=self.motors)


def _plant_derivative(rates: np.ndarray, rotor: np.ndarray) -> np.ndarray:
    """(phi', p', theta', q', psi', r') of the plant kernel at level attitude, by one 0.1 ms step."""
    dt = 1e-4
    quad = Quadrotor(AIRFRAME, dt_s=dt)
    wmax = AIRFRAME.rotor.max_rotor_speed_rad_s
    quad.set_external_loop(_HoldRotors(tuple(float((w / wmax) ** 2) for w in rotor)))  # type: ignore[arg-type]
    quad.reset((0.0, 0.0, -20.0), 0.0, body_rates_frd_rad_s=tuple(rates), rotor_speeds_rad_s=tuple(rotor))
    quad.advance(1, InnerLoopCommand(armed=True))
    s = quad.snapshot()
    e = quat_to_euler(s.attitude_wxyz)
    w = np.array(s.body_rates_frd_rad_s)
    return np.array([e[0], w[0] - rates[0], e[1], w[1] - rates[1], e[2], w[2] - rates[2]]) / dt


@pytest.mark.parametrize(
    ("rates", "rotor"),
    [((0.4, -0.3, 0.6), (900.0, 1000.0, 950.0, 870.0)), ((-0.2, 0.5, -0.7), (1100.0, 980.0, 700.0, 800.0))],
)
def test_the_relinearised_model_is_the_plants_jacobian(rates: tuple[float, ...], rotor: tuple[float, ...]) -> None:
    a = AIRFRAME
    prm = AttitudeModelParams(a.inertia_kg_m2, a.arm_length_m, a.rotor.rotor_inertia_kg_m2, a.drag.rotational_n_m_s_rad)
    omega_r = rotor[0] + rotor[1] - rotor[2] - rotor[3]  # CCW 0, 1 minus CW 2, 3
    A, B = continuous_model(prm, rates, omega_r)  # type: ignore[arg-type]
    r0, w0 = np.array(rates), np.array(rotor)
    eps = 1e-3
    for col, idx in ((1, 0), (3, 1), (5, 2)):  # d/dp, d/dq, d/dr
        d = np.zeros(3)
        d[idx] = eps
        fd = (_plant_derivative(r0 + d, w0) - _plant_derivative(r0 - d, w0)) / (2 * eps)
        assert fd == pytest.approx(A[:, col], abs=2e-3 * (1 + np.abs(A[:, col]).max())), (col, fd, A[:, col])
    # the angle rows at level attitude: phi' = p, theta' = q, psi' = r
    f0 = _plant_derivative(r0, w0)
    assert f0[[0, 2, 4]] == pytest.approx(r0, abs=2e-3)  # forward step: off by dt/2 times the angular accel
    # effort columns: U2 = (T_left - T_right), U3 = (T_front - T_rear), U4 = drag torque, by rotor speeds
    b, d_, arm = a.rotor.thrust_coefficient_n_s2, a.rotor.torque_coefficient_n_m_s2, a.arm_length_m
    for col, dw2 in (
        (0, np.array([-1.0, 1.0, 0.0, 0.0]) / (2 * b)),  # right down, left up: dU2 = 1 N
        (1, np.array([0.0, 0.0, 1.0, -1.0]) / (2 * b)),  # front up, rear down: dU3 = 1 N
        (2, np.array([1.0, 1.0, -1.0, -1.0]) / (4 * d_)),  # CCW up, CW down: dU4 = 1 N m
    ):
        h = 1e-2
        up = np.sqrt(w0**2 + h * dw2)
        dn = np.sqrt(w0**2 - h * dw2)
        fd = (_plant_derivative(r0, up) - _plant_derivative(r0, dn)) / (2 * h)
        fd_rates = fd[[1, 3, 5]]
        # speeds move Omega_r too: remove the gyroscopic term (a2 q dOmega); the cross-channel residue is the
        # rate change within the 0.1 ms step times the coupling (up to ~5e-5 of the column)
        dom = (up[0] + up[1] - up[2] - up[3]) - (dn[0] + dn[1] - dn[2] - dn[3])
        jr = a.rotor.rotor_inertia_kg_m2
        fd_rates -= np.array([jr / a.inertia_kg_m2[0] * r0[1], -jr / a.inertia_kg_m2[1] * r0[0], 0.0]) * dom / (2 * h)
        assert fd_rates == pytest.approx(B[[1, 3, 5], col], rel=2e-3, abs=1e-4 * B[:, col].max()), fd_rates
    assert B[1, 0] == pytest.approx(arm / a.inertia_kg_m2[0])


def test_the_effort_lag_states_are_the_plants_rotor_lag_and_are_measured_from_the_rotors() -> None:
    """States 7-9 (``U_applied' = (U - U_applied) / tau``) against the kernel's rotor lag, through measure()."""
    a = AIRFRAME
    b, d_, wmax, tau = (
        a.rotor.thrust_coefficient_n_s2, a.rotor.torque_coefficient_n_m_s2, a.rotor.max_rotor_speed_rad_s,
        a.rotor.motor_time_constant_s,
    )  # fmt: skip
    loop = TcmpcAttitudeLoop(a, TcmpcAttitudeParams())
    w_h = a.hover_rotor_speed_rad_s
    for du, dw2 in (
        (np.array([0.05, 0.0, 0.0]), np.array([-1.0, 1.0, 0.0, 0.0]) * 0.05 / (2 * b)),  # U2 + 0.05 N
        (np.array([0.0, -0.05, 0.0]), np.array([0.0, 0.0, -1.0, 1.0]) * 0.05 / (2 * b)),  # U3 - 0.05 N
        (np.array([0.0, 0.0, 0.01]), np.array([1.0, 1.0, -1.0, -1.0]) * 0.01 / (4 * d_)),  # U4 + 0.01 N m
    ):
        dt = 1e-4
        quad = Quadrotor(a, dt_s=dt)
        w_sp2 = w_h**2 + dw2
        quad.set_external_loop(_HoldRotors(tuple(float(w2 / wmax**2) for w2 in w_sp2)))  # type: ignore[arg-type]
        quad.reset((0.0, 0.0, -20.0), 0.0, rotor_speeds_rad_s=w_h)
        before = loop.measure(quad.snapshot())[0][6:]
        assert before == pytest.approx(np.zeros(3), abs=1e-9)
        quad.advance(1, InnerLoopCommand(armed=True))
        rate = (loop.measure(quad.snapshot())[0][6:] - before) / dt
        assert rate == pytest.approx(du / tau, rel=2e-2, abs=1e-3)  # w^2 lags nonlinearly: 2nd-order residue


def test_the_discretisation_is_the_zero_order_hold() -> None:
    a = AIRFRAME
    prm = AttitudeModelParams(
        a.inertia_kg_m2, a.arm_length_m, a.rotor.rotor_inertia_kg_m2, a.drag.rotational_n_m_s_rad, 0.03
    )
    A, B = continuous_model(prm, (0.5, -0.4, 0.9), 250.0)
    Ad, Bd = discretise(A, B, 0.02)
    big = np.zeros((12, 12))
    big[:9, :9], big[:9, 9:] = A, B
    ref = scipy.linalg.expm(big * 0.02)
    assert Ad == pytest.approx(ref[:9, :9], rel=1e-7, abs=1e-9) and Bd == pytest.approx(ref[:9, 9:], rel=1e-7, abs=1e-9)


def _efforts(loop: TcmpcAttitudeLoop) -> list[np.ndarray]:
    """Record the (U1..U4) the loop applies, from its outputs back to newtons."""
    seen: list[np.ndarray] = []
    inner = loop.update

    def update(truth: PlantState, command: InnerLoopCommand, dt_s: float) -> ExternalLoopOutput:
        out = inner(truth, command, dt_s)
        u = np.array(out.torque_normalized) / loop._to_mixer
        seen.append(np.concatenate(([out.thrust_normalized * AIRFRAME.max_collective_thrust_n], u)))
        return out

    loop.update = update  # type: ignore[method-assign]
    return seen


def _violations(efforts: list[np.ndarray], p: TcmpcAttitudeParams) -> int:
    u = np.array(efforts)
    hi = np.array([p.tcmpc_u1_max, p.tcmpc_u2_max, p.tcmpc_u2_max, p.tcmpc_u4_max]) + 1e-9
    lo = np.array([0.0, -p.tcmpc_u2_max, -p.tcmpc_u2_max, -p.tcmpc_u4_max]) - 1e-9
    du_max = np.array([p.tcmpc_du1_max, p.tcmpc_du2_max, p.tcmpc_du2_max, p.tcmpc_du4_max]) + 1e-9
    du = np.abs(np.diff(u, axis=0))
    return int(np.sum(u > hi) + np.sum(u < lo) + np.sum(du > du_max))


@pytest.mark.parametrize(
    ("axis", "step_deg", "tolerance"), [(0, 10.0, 0.0), (1, -10.0, 0.0), (2, 15.0, 0.0), (0, 10.0, 1e-12)]
)
def test_the_tcmpc_flies_attitude_steps_within_its_constraints(axis: int, step_deg: float, tolerance: float) -> None:
    """10 fixed Hildreth sweeps (Table 4), and the tolerance mode (up to 200 sweeps)."""
    quad = Quadrotor(AIRFRAME)
    quad.reset((0.0, 0.0, -10.0), 0.0, rotor_speeds_rad_s=AIRFRAME.hover_rotor_speed_rad_s)
    params = TcmpcAttitudeParams(tcmpc_qp_tol=tolerance, tcmpc_qp_iter=200.0 if tolerance else 10.0)
    loop = TcmpcAttitudeLoop(AIRFRAME, params)
    quad.set_external_loop(loop)
    efforts = _efforts(loop)
    hover = AIRFRAME.hover_thrust_normalized
    quad.advance(2000, InnerLoopCommand(thrust_normalized=hover, armed=True))  # U1 ramps up at 0.5 N / sample
    sp = [0.0, 0.0, 0.0]
    sp[axis] = math.radians(step_deg)
    tilt = math.cos(sp[0]) * math.cos(sp[1])
    cmd = InnerLoopCommand(attitude_wxyz=euler_to_quat(*sp), thrust_normalized=hover / tilt, armed=True)
    peak, t90, max_rate = 0.0, math.inf, 0.0
    for k in range(1, 151):  # 3 s in 20 ms samples
        quad.advance(20, cmd)
        s = quad.snapshot()
        ratio = quat_to_euler(s.attitude_wxyz)[axis] / sp[axis]
        peak, max_rate = max(peak, ratio), max(max_rate, abs(s.body_rates_frd_rad_s[axis]))
        t90 = min(t90, k * 0.02) if ratio > 0.9 else t90
    final = quat_to_euler(quad.snapshot().attitude_wxyz)[axis]
    assert t90 < 0.6, f"90 % after {t90:.2f} s"
    assert peak < 1.1, f"overshoot {100 * (peak - 1):.1f} %"
    assert abs(math.degrees(final - sp[axis])) < 0.2
    assert max_rate < (1.0 if axis == 2 else 0.75) * 1.05  # eq 13's rate bounds, as QP constraints
    assert len(efforts) > 200 and _violations(efforts, params) == 0
    if tolerance:  # solved to convergence the QP's own move keeps U and Delta U: the safety clip never acts
        assert loop.clipped_moves == 0


def test_the_vehicle_takes_off_and_flies_attitude_steps_with_the_tcmpc_over_mavlink() -> None:
    """Lockstep SITL (in-memory links): SIM_INNER_LOOP 3 on the "+" airframe, takeoff, offboard attitude steps."""
    rig = SimRig({"SIM_INNER_LOOP": 3}, airframe="tcmpc_handmade")
    try:
        loop = rig.vehicle.plant.external_loop
        assert isinstance(loop, TcmpcAttitudeLoop) and plugin(3).group is TcmpcAttitudeParams
        efforts = _efforts(loop)
        rig.takeoff(2.0, timeout_s=30.0)
        roll, pitch, _ = quat_to_euler(rig.truth.attitude_wxyz)
        assert abs(roll) < 0.02 and abs(pitch) < 0.02
        rig.set_param("TCMPC_W_YAW", 1.4)
        assert loop.params.tcmpc_w_yaw == pytest.approx(1.4)
        hover = AIRFRAME.hover_thrust_normalized
        rig.start_offboard(AttitudeSetpoint(euler_to_quat(0.0, 0.0, 0.0), hover), warmup_s=0.3)
        errors = []
        for sp in ((math.radians(8), 0.0, 0.0), (0.0, math.radians(-8), 0.0), (0.0, 0.0, math.radians(15))):
            tilt = math.cos(sp[0]) * math.cos(sp[1])
            rig.run(1.0, AttitudeSetpoint(euler_to_quat(*sp), hover / tilt))
            e = quat_to_euler(rig.truth.attitude_wxyz)
            errors.append(max(abs(math.degrees(e[i] - sp[i])) for i in range(3)))
            rig.run(0.6, AttitudeSetpoint(euler_to_quat(0.0, 0.0, sp[2]), hover))
        assert max(errors) < 1.0, errors
        assert _violations(efforts, loop.params) == 0 and len(efforts) > 300
        assert rig.altitude_m > 0.5
    finally:
        rig.close()


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 40))
def test_the_c_sample_is_the_numpy_reference(seed: int, sweeps: int) -> None:
    """tcmpc.c (the flight path) against tcmpc_model + HildrethSolver at random states, same sweep count."""
    rng = np.random.default_rng(seed)
    params = TcmpcAttitudeParams(tcmpc_qp_iter=float(sweeps))
    loops = [TcmpcAttitudeLoop(AIRFRAME, params, use_c=c) for c in (True, False)]
    x = np.concatenate((rng.uniform(-0.5, 0.5, 6), rng.uniform(-0.3, 0.3, 3)))
    x_prev, u_prev = x - rng.uniform(-0.02, 0.02, 9), rng.uniform(-0.5, 0.5, 3)
    target, omega_r = rng.uniform(-0.6, 0.6, 3), rng.uniform(-300, 300)
    for loop in loops:
        loop._x_prev, loop.u_prev = x_prev.copy(), u_prev.copy()
    u_c, u_np = (loop.step(x, omega_r, target) for loop in loops)
    assert u_c == pytest.approx(u_np, abs=1e-10)
    assert loops[0].last_iterations == loops[1].last_iterations


def test_on_eq_5_alone_the_tcmpc_loses_the_plant_which_is_why_the_lag_states_are_there() -> None:
    """The [chosen] effort-lag states (tcmpc_model): without them a 10 deg roll step from hover flips over."""
    peaks = []
    for lag in (True, False):
        quad = Quadrotor(AIRFRAME)
        quad.reset((0.0, 0.0, -10.0), 0.0, rotor_speeds_rad_s=AIRFRAME.hover_rotor_speed_rad_s)
        quad.set_external_loop(TcmpcAttitudeLoop(AIRFRAME, TcmpcAttitudeParams(), model_motor_lag=lag))
        hover = AIRFRAME.hover_thrust_normalized
        quad.advance(2000, InnerLoopCommand(thrust_normalized=hover, armed=True))
        sp = math.radians(10.0)
        cmd = InnerLoopCommand(
            attitude_wxyz=euler_to_quat(sp, 0.0, 0.0), thrust_normalized=hover / math.cos(sp), armed=True
        )
        peak = 0.0
        for _ in range(150):
            quad.advance(20, cmd)
            peak = max(peak, abs(quat_to_euler(quad.snapshot().attitude_wxyz)[0]))
        peaks.append(math.degrees(peak))
    assert peaks[0] < 11.0 and peaks[1] > 90.0, peaks
