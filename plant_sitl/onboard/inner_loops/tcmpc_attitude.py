"""Seed 000's attitude TCMPC as an onboard inner loop (SIM_INNER_LOOP 3), solved by Hildreth's method.

Every ``Ts = 0.02 s`` [paper Table 4] the loop (the paper's Fig 3 block diagram):

1. measures ``x = (phi, p, theta, q, psi, r)`` (ZYX angles of the attitude, FRD body rates) and
   ``Omega_r`` from the rotor speeds [chosen: the plant's rotor speeds, what ESC RPM telemetry gives];
2. re-linearises and discretises eq 1 around them (eq 4-5, :mod:`.tcmpc_model`);
3. builds the Delta-u augmented prediction (eq 6-7, Np = 15, Nc = 3 [paper]) and the QP of eq 10-11 with the
   weights lambda_roll 0.2, lambda_pitch 0.7, lambda_yaw 1.5 [paper Table 4] on the moves of U2, U3, U4
   [reading: Table 4's "weight of the roll channel signal" weighs that channel's Delta u in E];
4. solves it with Hildreth's method (:mod:`.hildreth`, TCMPC_QP_ITER = 10 sweeps [paper Table 4], or to
   TCMPC_QP_TOL when it is > 0), warm-started from the previous sample's dual [chosen];
5. applies the first move ``u(k) = u(k-1) + Delta u(k)``.

Constraints (eq 12-13) [paper]: ``0 <= U1 <= 12 N``, ``|U2|, |U3| <= 5 N``, ``|U4| <= 0.5 N m``;
``|Delta U1..3| <= 0.5 N``, ``|Delta U4| <= 0.1 N m`` per sample; ``|phi|, |theta| <= pi/4``, ``|p|, |q| <=
0.75 rad/s``, ``|r| <= 1 rad/s``. After a fixed number of sweeps Hildreth's answer can break a bound by the
residual of the unfinished dual, so the applied move is clipped to the U and Delta U box
``max(-dU_max, U_min - u(k-1)) <= Delta u <= min(dU_max, U_max - u(k-1))`` [chosen]: U and Delta U are then never
violated, and :attr:`TcmpcAttitudeLoop.clipped_moves` counts the samples where the clip acted (the QP's own
violation, reported, not hidden). Output bounds stay QP constraints only (a gust can push a rate past 0.75 rad/s
and no move can undo that within one sample).

Implementation [chosen, measured]: steps 2-4 run in C (``onboard/csrc/tcmpc.c`` via :mod:`.tcmpc_c`), the
numpy reference (:meth:`TcmpcAttitudeLoop.qp` + :class:`~.hildreth.HildrethSolver`, ``use_c=False``) gives the same
move to 1e-10 (tests/plant/onboard/test_tcmpc.py) at ~5x the time. ``companion bench tcmpc_step``: whole sample
p50 ~25-35 us, p99 of the per-sample fastest of 15 replays ~56 us on this 2-CPU machine (the paper: 45 us per
control signal on an ARM A53, Table 4).

``TCMPC_CONSTR = 0`` flies the paper's "normal MPC without constraints" (Figs 15-16) [reading: the same
re-linearised model, horizons and weights, every bound of eq 12-13 dropped, U1 the setpoint's thrust unlimited]:
the QP's bounds go to 1e9, so Hildreth returns the unconstrained optimum ``-E^-1 F`` and the clip never acts.

U1 (the collective) is not in the attitude QP [reading, see :mod:`.tcmpc_model`]: the setpoint's thrust
(SET_ATTITUDE_TARGET, like the PX4 loop) is the U1 target, clipped to [0, 12 N] and rate-limited to 0.5 N per
sample, which is U1's separable QP exactly. Output: normalized mixer torques ``(L U2, L U3, U4) /
torque_per_unit`` and ``U1 / (4 b w_max^2)``. The airframe's mixer clips motor commands to [0, 1]: on
``tcmpc_handmade`` that is |U2|, |U3| <= 3 N and |U4| <= 0.345 N m, below the paper's 5 N / 0.5 N m (see the
airframe file). On the ground ``u(k-1)`` of U2..U4 is held at 0 (like PX4's frozen integrator) [chosen].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mavlink_bridge.frames import quat_to_euler
from plant_sitl.onboard.inner_loops.hildreth import HildrethSolver
from plant_sitl.onboard.inner_loops.plugin import InnerLoopPlugin
from plant_sitl.onboard.inner_loops.tcmpc_c import TcmpcSampleC
from plant_sitl.onboard.inner_loops.tcmpc_model import (
    AttitudeModelParams,
    Horizons,
    Predictor,
    continuous_model,
    discretise,
)
from plant_sitl.parameters.group import ParamGroup, check_finite, check_ranges, choice, real
from plant_sitl.physics.airframe import ROTOR_SPIN, Airframe
from plant_sitl.physics.kernel import Quadrotor, mixer_torque_per_unit
from plant_sitl.physics.kernel_types import ExternalLoopOutput, InnerLoopCommand, PlantState

TS_S = 0.02
"""Attitude sampling time [paper Table 4]."""


@dataclass(frozen=True, slots=True)
class TcmpcAttitudeParams(ParamGroup):
    """Seed 000 Table 4 weights, eq 12-13 bounds and Hildreth's n = 10 (all [paper]); TCMPC_QP_TOL = 0 [chosen].

    TCMPC_QP_TOL > 0 switches Hildreth to the tolerance mode with TCMPC_QP_ITER as the cap. The horizons
    (Np 15, Nc 3 [paper], output constraints over 3 steps [chosen]) and Ts (0.02 s [paper]) are fixed.
    """

    group_name = "TCMPC attitude"

    tcmpc_w_roll: float = real("TCMPC_W_ROLL", 0.2, 1e-4, 100, "", "TCMPC: lambda_roll on Delta U2 (seed 000 T4)")
    tcmpc_w_pitch: float = real("TCMPC_W_PITCH", 0.7, 1e-4, 100, "", "TCMPC: lambda_pitch on Delta U3 (T4)")
    tcmpc_w_yaw: float = real("TCMPC_W_YAW", 1.5, 1e-4, 100, "", "TCMPC: lambda_yaw on Delta U4 (Table 4)")
    tcmpc_qp_iter: float = real("TCMPC_QP_ITER", 10, 1, 500, "", "TCMPC: Hildreth sweeps (fixed) or cap (Table 4)")
    tcmpc_qp_tol: float = real("TCMPC_QP_TOL", 0.0, 0, 1, "", "TCMPC: Hildreth tolerance, 0 = fixed sweeps")
    tcmpc_u1_max: float = real("TCMPC_U1_MAX", 12.0, 0.1, 100, "N", "TCMPC: collective bound U1 (eq 12)")
    tcmpc_u2_max: float = real("TCMPC_U23_MAX", 5.0, 0.01, 100, "N", "TCMPC: |U2|, |U3| bound (eq 12)")
    tcmpc_u4_max: float = real("TCMPC_U4_MAX", 0.5, 0.001, 10, "N m", "TCMPC: |U4| bound (eq 12)")
    tcmpc_du1_max: float = real("TCMPC_DU1_MAX", 0.5, 0.001, 100, "N", "TCMPC: |Delta U1| per sample (eq 12)")
    tcmpc_du2_max: float = real("TCMPC_DU23_MAX", 0.5, 0.001, 100, "N", "TCMPC: |Delta U2|, |Delta U3| (eq 12)")
    tcmpc_du4_max: float = real("TCMPC_DU4_MAX", 0.1, 1e-4, 10, "N m", "TCMPC: |Delta U4| per sample (eq 12)")
    tcmpc_ang_max: float = real("TCMPC_ANG_MAX", 45.0, 1, 90, "deg", "TCMPC: |roll|, |pitch| (eq 13)", math.pi / 180)
    tcmpc_rate_max: float = real("TCMPC_RATE_MAX", 0.75, 0.01, 20, "rad/s", "TCMPC: |p|, |q| bound (eq 13)")
    tcmpc_yrate_max: float = real("TCMPC_YRATE_MAX", 1.0, 0.01, 20, "rad/s", "TCMPC: |r| bound (eq 13)")
    tcmpc_constrained: bool = choice(
        "TCMPC_CONSTR", 1, {0: "Unconstrained MPC (seed 000 Figs 15-16)", 1: "Constrained (TCMPC)"},
        "TCMPC: eq 12-13 constraints on, or the paper's unconstrained MPC baseline", as_bool=True,
    )

    def __post_init__(self) -> None:
        check_finite(self)
        check_ranges(self)


def _wrap_pi(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class TcmpcAttitudeLoop:
    """The loop (an :class:`~plant_sitl.physics.kernel_types.ExternalInnerLoop` of the kernel)."""

    def __init__(
        self,
        airframe: Airframe,
        params: TcmpcAttitudeParams,
        horizons: Horizons | None = None,
        *,
        model_motor_lag: bool = True,
        use_c: bool = True,
    ) -> None:
        """A loop for ``airframe`` (its Table 1 values are the model's, its mixer scales the output).

        ``model_motor_lag`` False flies eq 5 exactly (no effort-lag states, see :mod:`.tcmpc_model`).
        ``use_c``: one sample in C (``onboard/csrc/tcmpc.c``, the flight path); False: the numpy reference
        :meth:`qp` + :class:`~.hildreth.HildrethSolver` (the same answer, ~4x slower, bench tcmpc_step).
        """
        self.model = AttitudeModelParams(
            airframe.inertia_kg_m2,
            airframe.arm_length_m,
            airframe.rotor.rotor_inertia_kg_m2,
            airframe.drag.rotational_n_m_s_rad,
            airframe.rotor.motor_time_constant_s if model_motor_lag else 0.0,
        )
        pos = airframe.rotor_positions_frd_m
        rotor, arm = airframe.rotor, airframe.arm_length_m
        b, d = rotor.thrust_coefficient_n_s2, rotor.torque_coefficient_n_m_s2
        # applied (U2, U3, U4) from the rotor speeds squared: torque / L about x and y, drag torque about z
        self._effort_of_w2 = np.array(
            [[-y * b / arm for _, y in pos], [x * b / arm for x, _ in pos], [s * d for s in ROTOR_SPIN]]
        )
        tpu = mixer_torque_per_unit(airframe)
        self._to_mixer = np.array([airframe.arm_length_m / tpu[0], airframe.arm_length_m / tpu[1], 1.0 / tpu[2]])
        self._max_collective_n = airframe.max_collective_thrust_n
        self._predictor = Predictor(horizons or Horizons(), self.model.n_states)
        nc = self._predictor.h.control
        self._cum = np.kron(np.tril(np.ones((nc, nc))), np.eye(3))
        self.solver = HildrethSolver(warm_start=True)
        self.use_c = use_c
        self._c = TcmpcSampleC(self.model, self._predictor.h, TS_S)
        self.params = params
        self.clipped_moves = 0
        """Samples whose QP move broke a U / Delta U bound and was clipped (see the module docstring)."""
        self.samples = 0
        self.last_iterations = 0
        self.reset()

    @property
    def params(self) -> TcmpcAttitudeParams:
        """The TCMPC_* parameters."""
        return self._params

    @params.setter
    def params(self, p: TcmpcAttitudeParams) -> None:
        self._params = p
        nc = self._predictor.h.control
        self.solver.iterations = max(1, round(p.tcmpc_qp_iter))
        self.solver.tolerance = p.tcmpc_qp_tol
        # TCMPC_CONSTR 0: the same model and QP with every bound at 1e9, so none is ever active (Hildreth returns
        # the unconstrained optimum at 0 sweeps) and the box clip never acts: the paper's "normal MPC" [reading]
        big = 1.0 if p.tcmpc_constrained else 1e9
        self._u_max = big * np.array([p.tcmpc_u2_max, p.tcmpc_u2_max, p.tcmpc_u4_max])
        self._du_max = big * np.tile([p.tcmpc_du2_max, p.tcmpc_du2_max, p.tcmpc_du4_max], nc)
        self._r_bar = np.diag(np.tile([p.tcmpc_w_roll, p.tcmpc_w_pitch, p.tcmpc_w_yaw], nc))
        ny = self._predictor.h.output_constrained
        y_max = [p.tcmpc_ang_max, p.tcmpc_rate_max, p.tcmpc_ang_max, p.tcmpc_rate_max, p.tcmpc_yrate_max]
        y_max = [big * v for v in y_max]
        self._y_max = np.tile(y_max, ny)
        self._c.set_weights_and_bounds(self._r_bar.diagonal()[:3], self._u_max, self._du_max[:3], np.array(y_max))

    @property
    def rate_hz(self) -> float:
        """1 / Ts = 50 Hz [paper]."""
        return 1.0 / TS_S

    def reset(self) -> None:
        """Forget u(k-1), x(k-1) and the warm start."""
        self.u_prev = np.zeros(3)
        self.u1_prev_n = 0.0
        self._x_prev: np.ndarray | None = None
        self.solver.reset()
        self._c.reset()

    def measure(self, truth: PlantState) -> tuple[np.ndarray, float]:
        """``x`` and Omega_r (PX4 + numbering: CCW rotors 0, 1 minus CW rotors 2, 3, see :mod:`.tcmpc_model`)."""
        e = quat_to_euler(truth.attitude_wxyz)
        w = truth.body_rates_frd_rad_s
        rotor = truth.rotor_speeds_rad_s
        omega_r = sum(s * v for s, v in zip(ROTOR_SPIN, rotor, strict=True))
        if self.model.n_states == 6:
            return np.array([e[0], w[0], e[1], w[1], e[2], w[2]]), omega_r
        effort = self._effort_of_w2 @ np.square(rotor)
        return np.array([e[0], w[0], e[1], w[1], e[2], w[2], effort[0], effort[1], effort[2]]), omega_r

    def qp(self, x: np.ndarray, omega_r: float, target: np.ndarray) -> tuple[np.ndarray, ...]:
        """Eq 4-13 at one sample: ``(E, F, M, gamma)`` of ``min 1/2 z'Ez + z'F s.t. M z <= gamma``, z = Delta U.

        ``target`` is (roll, pitch, yaw) [rad]; yaw is taken the short way round from the measured yaw.
        """
        A, B = continuous_model(self.model, (x[1], x[3], x[5]), omega_r)
        Ad, Bd = discretise(A, B, TS_S)
        dx = np.zeros(x.shape[0]) if self._x_prev is None else x - self._x_prev
        dx[4] = _wrap_pi(dx[4])
        pr = self._predictor
        phi, free = pr.matrices(Ad, Bd, x, dx)
        phi_y = phi[pr.tracked_rows]
        ref = np.array([target[0], target[1], x[4] + _wrap_pi(target[2] - x[4])])
        err = np.tile(ref, pr.h.prediction) - free[pr.tracked_rows]
        E = phi_y.T @ phi_y + self._r_bar
        F = -(phi_y.T @ err)
        phi_c = phi[pr.constrained_rows]
        y_free = free[pr.constrained_rows]
        u_hi = np.tile(self._u_max - self.u_prev, pr.h.control)
        u_lo = np.tile(-self._u_max - self.u_prev, pr.h.control)
        # two-sided rows -g_minus <= [I; C; Phi_c] z <= g_plus, interleaved +row, -row (Hildreth's sweep order)
        unique = np.vstack((np.eye(self._cum.shape[0]), self._cum, phi_c))
        g_plus = np.concatenate((self._du_max, u_hi, self._y_max - y_free))
        g_minus = np.concatenate((self._du_max, -u_lo, self._y_max + y_free))
        M = np.empty((2 * unique.shape[0], unique.shape[1]))
        M[0::2], M[1::2] = unique, -unique
        gamma = np.empty(2 * unique.shape[0])
        gamma[0::2], gamma[1::2] = g_plus, g_minus
        return E, F, M, gamma

    def step(self, x: np.ndarray, omega_r: float, target: np.ndarray, on_ground: bool = False) -> np.ndarray:
        """One TCMPC sample: the new ``u(k) = (U2, U3, U4)``; ``x`` becomes ``x(k-1)``."""
        if on_ground:
            self.u_prev = np.zeros(3)
        if self.use_c:
            c = self._c
            c.x[:] = x
            if self._x_prev is None:
                c.dx.fill(0.0)
            else:
                np.subtract(x, self._x_prev, out=c.dx)
                c.dx[4] = _wrap_pi(float(c.dx[4]))
            yaw = float(x[4])
            c.ref[0], c.ref[1], c.ref[2] = target[0], target[1], yaw + _wrap_pi(float(target[2]) - yaw)
            c.u_prev[:] = self.u_prev
            iterations = c.run(omega_r, self.solver.iterations, self.solver.tolerance)
            z, ok = c.z, iterations >= 0
        else:
            E, F, M, gamma = self.qp(x, omega_r, target)
            self.solver.set_inequalities(E, F, M, gamma)
            res = self.solver.solve()
            z, iterations, ok = res.x, res.iterations, res.status_ok
        self.samples += 1
        self.last_iterations = iterations
        # the applied move, clipped to the U / Delta U box (3 scalars: plain floats beat numpy calls here)
        u_prev = self.u_prev.tolist()
        new_u = [0.0, 0.0, 0.0]
        clipped = False
        for i in range(3):
            d = float(z[i]) if ok and math.isfinite(z[i]) else 0.0
            du_max, u_max = float(self._du_max[i]), float(self._u_max[i])
            lo, hi = max(-du_max, -u_max - u_prev[i]), min(du_max, u_max - u_prev[i])
            c_ = min(max(d, lo), hi)
            clipped = clipped or abs(c_ - d) > 1e-12
            new_u[i] = u_prev[i] + c_
        self.clipped_moves += int(clipped)
        self.u_prev = np.array(new_u)
        self._x_prev = x
        return self.u_prev

    def collective(self, thrust_normalized: float) -> float:
        """U1 [N]: the setpoint's thrust clipped to [0, U1_max] and moved at most DU1_MAX per sample."""
        p = self.params
        target = thrust_normalized * self._max_collective_n if math.isfinite(thrust_normalized) else self.u1_prev_n
        if not p.tcmpc_constrained:  # the unconstrained MPC flies the setpoint's collective as it comes
            self.u1_prev_n = min(max(target, 0.0), self._max_collective_n)
            return self.u1_prev_n
        target = min(max(target, 0.0), p.tcmpc_u1_max)
        step = min(max(target - self.u1_prev_n, -p.tcmpc_du1_max), p.tcmpc_du1_max)
        self.u1_prev_n = min(max(self.u1_prev_n + step, 0.0), p.tcmpc_u1_max)
        return self.u1_prev_n

    def update(self, truth: PlantState, command: InnerLoopCommand, dt_s: float) -> ExternalLoopOutput:
        """One sample; a non-finite or zero setpoint quaternion holds the current attitude."""
        x, omega_r = self.measure(truth)
        q_sp = command.attitude_wxyz
        ok = all(math.isfinite(c) for c in q_sp) and any(q_sp)
        target = np.array(quat_to_euler(q_sp)) if ok else x[[0, 2, 4]]
        u = self.step(x, omega_r, target, truth.on_ground)
        torque = u * self._to_mixer
        u1 = self.collective(command.thrust_normalized)
        return ExternalLoopOutput(
            torque_normalized=(float(torque[0]), float(torque[1]), float(torque[2])),
            thrust_normalized=u1 / self._max_collective_n,
        )


def _configure(plant: Quadrotor, params: TcmpcAttitudeParams) -> None:
    """PARAM_SET of a TCMPC_* parameter: the flying loop takes it from its next sample."""
    loop = plant.external_loop
    if isinstance(loop, TcmpcAttitudeLoop):
        loop.params = params


PLUGIN = InnerLoopPlugin(
    value=3,
    label="TCMPC attitude (seed 000)",
    group=TcmpcAttitudeParams,
    language="Python",
    rate="Ts = 0.02 s (50 Hz, seed 000 Table 4), output held in between",
    input="attitude setpoint + collective thrust (ZYX Euler channels)",
    output="torques + collective through the airframe's mixer",
    configure=_configure,
    make=lambda plant, params: TcmpcAttitudeLoop(plant.airframe, params),
)
"""SIM_INNER_LOOP 3."""

__all__ = ["PLUGIN", "TS_S", "TcmpcAttitudeLoop", "TcmpcAttitudeParams"]
