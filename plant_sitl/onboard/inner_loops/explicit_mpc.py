"""Seed 000's MPC baselines EMPC (its ref [16]) and AEMPC (its ref [17]) as one onboard loop (SIM_INNER_LOOP 8).

The TCMPC paper compares its controller with two MPCs of the literature and gives only Table 4's horizons and
weights and one sentence each; how each is read here:

* **EMPC** (``BMPC_MODE = 0``): "uses the simple linear dynamic model of the quadrotor ... to generate the
  prediction points without using an online optimization algorithm" (section IV.A). [reading] A receding-horizon
  MPC on a fixed linear model (eq 5 at hover: zero rates, Omega_r = 0), unconstrained, so its move is the
  closed form ``Delta u = -K X`` with K computed once from the model (the explicit law; no QP at run time).
  Np = 80, Nc = 5, Ts = 0.05 s [paper Table 4]; move weights [chosen] the TCMPC's lambda_roll 0.2,
  lambda_pitch 0.7, lambda_yaw 1.5 (Table 4 prints none for EMPC; the same weights keep the comparison to the
  model and the horizons).
* **AEMPC** (``BMPC_MODE = 1``): "adopted an augmented model to remove the tracking error caused by external
  disturbances ... the control input sequence was estimated with Laguerre functions" (section I). [reading] the
  augmented error model ``X = (Delta x, e = y - r)`` (Wang 2009, ch. 3), each input's move sequence
  ``Delta u_j(k + i) = L_j(i)' eta_j`` on N = Nc = 3 discrete Laguerre functions with pole alpha_j,
  ``J = sum_{m=1}^{Np} |e(k+m)|^2 + lambda_s |eta|^2``, unconstrained (the paper: the AEMPC's "unconstrained
  rate of control signals" makes its peaks) so again a fixed gain. Np = 15, Nc = 3, Ts = 0.02 s, lambda_s = 1.5
  [paper Table 4]; Table 4's "alpha_{s,e} = 0.3, alpha_{s,n} = 0.5" [reading] the Laguerre poles of the roll and
  pitch channels (0.3) and of the yaw channel (0.5).

Both share the TCMPC's plant knowledge [chosen, fairness rule 1 of companion.experiments]: the same measured
state (ZYX angles, FRD rates, applied efforts from the rotor speeds) and the same model with the rotors' lag
states (:mod:`.tcmpc_model`; on eq 5 alone the TCMPC loses the plant). They differ from the TCMPC in what the
paper says distinguishes them: a fixed (not re-linearised) model and no constraints; U1 is the setpoint's thrust
as it comes (no rate limit). The mixer's motor limits are the only bound (what the plant enforces).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mavlink_bridge.frames import quat_to_euler
from plant_sitl.onboard.inner_loops.plugin import InnerLoopPlugin
from plant_sitl.onboard.inner_loops.tcmpc_model import ANGLE_ROWS, AttitudeModelParams, continuous_model, discretise
from plant_sitl.parameters.group import ParamGroup, check_finite, check_ranges, choice, real
from plant_sitl.physics.airframe import ROTOR_SPIN, Airframe
from plant_sitl.physics.kernel import Quadrotor, mixer_torque_per_unit
from plant_sitl.physics.kernel_types import ExternalLoopOutput, InnerLoopCommand, PlantState

EMPC, AEMPC = 0, 1
HORIZONS = {EMPC: (80, 5, 0.05), AEMPC: (15, 3, 0.02)}
"""(Np, Nc, Ts) per mode [paper Table 4]."""


@dataclass(frozen=True, slots=True)
class ExplicitMpcParams(ParamGroup):
    """Which baseline flies and its weights (see the module docstring for each mark)."""

    group_name = "EMPC / AEMPC attitude"

    mode: int = choice("BMPC_MODE", 0, {0: "EMPC (ref 16)", 1: "AEMPC (ref 17)"}, "Seed 000 MPC baseline")
    empc_w_roll: float = real("EMPC_W_ROLL", 0.2, 1e-4, 100, "", "EMPC: Delta U2 weight (chosen: TCMPC's)")
    empc_w_pitch: float = real("EMPC_W_PITCH", 0.7, 1e-4, 100, "", "EMPC: Delta U3 weight (chosen: TCMPC's)")
    empc_w_yaw: float = real("EMPC_W_YAW", 1.5, 1e-4, 100, "", "EMPC: Delta U4 weight (chosen: TCMPC's)")
    aempc_alpha_rp: float = real("AEMPC_ALPHA_RP", 0.3, 0, 0.99, "", "AEMPC: Laguerre pole, roll/pitch (T4)")
    aempc_alpha_y: float = real("AEMPC_ALPHA_Y", 0.5, 0, 0.99, "", "AEMPC: Laguerre pole, yaw (Table 4)")
    aempc_lambda: float = real("AEMPC_LAMBDA", 1.5, 1e-4, 100, "", "AEMPC: weight lambda_s on eta (Table 4)")

    def __post_init__(self) -> None:
        check_finite(self)
        check_ranges(self)


def laguerre_basis(alpha: float, n_terms: int, n_steps: int) -> np.ndarray:
    """Discrete Laguerre functions ``L(i)`` (rows i = 0..n_steps-1), ``L(i+1) = A_l L(i)`` (Wang 2009, eq 3.8)."""
    beta = 1.0 - alpha * alpha
    a_l = np.diag(np.full(n_terms, alpha))
    for i in range(n_terms):
        for j in range(i):
            a_l[i, j] = (-alpha) ** (i - j - 1) * beta
    out = np.empty((n_steps, n_terms))
    out[0] = math.sqrt(beta) * (-alpha) ** np.arange(n_terms)
    for i in range(1, n_steps):
        out[i] = a_l @ out[i - 1]
    return out


def move_parameterisation(mode: int, p: ExplicitMpcParams, n_pred: int, n_ctrl: int) -> tuple[np.ndarray, np.ndarray]:
    """``S`` (Np x 3 x n_theta) with ``Delta u(k+i) = S[i] theta``, and the weight R on theta."""
    if mode == EMPC:
        s = np.zeros((n_pred, 3, 3 * n_ctrl))
        for i in range(n_ctrl):
            s[i, :, 3 * i : 3 * i + 3] = np.eye(3)
        return s, np.diag(np.tile([p.empc_w_roll, p.empc_w_pitch, p.empc_w_yaw], n_ctrl))
    s = np.zeros((n_pred, 3, 3 * n_ctrl))
    for j, alpha in enumerate((p.aempc_alpha_rp, p.aempc_alpha_rp, p.aempc_alpha_y)):
        s[:, j, j * n_ctrl : (j + 1) * n_ctrl] = laguerre_basis(alpha, n_ctrl, n_pred)
    return s, p.aempc_lambda * np.eye(3 * n_ctrl)


def explicit_gain(ad: np.ndarray, bd: np.ndarray, s: np.ndarray, r: np.ndarray) -> np.ndarray:
    """K (3 x (nx + 3)) of the unconstrained receding-horizon move ``Delta u(k) = -K [Delta x(k); e(k)]``.

    Augmented error model ``X(k+1) = [[A, 0], [C A, I]] X(k) + [B; C B] Delta u(k)``, ``e = [0 I] X``; the cost
    ``sum_{m=1}^{Np} |e(k+m)|^2 + theta' R theta`` is minimised by ``theta = -(Phi'Phi + R)^-1 Phi' Gamma X``.
    """
    nx = ad.shape[0]
    c = np.zeros((3, nx))
    c[[0, 1, 2], list(ANGLE_ROWS)] = 1.0
    aa = np.block([[ad, np.zeros((nx, 3))], [c @ ad, np.eye(3)]])
    ba = np.vstack((bd, c @ bd))
    n_pred, n_theta = s.shape[0], s.shape[2]
    phi = np.empty((3 * n_pred, n_theta))
    gamma = np.empty((3 * n_pred, nx + 3))
    g = np.zeros((nx + 3, n_theta))
    power = np.eye(nx + 3)
    for m in range(n_pred):
        g = aa @ g + ba @ s[m]
        power = aa @ power
        phi[3 * m : 3 * m + 3] = g[nx:]
        gamma[3 * m : 3 * m + 3] = power[nx:]
    theta_gain = np.linalg.solve(phi.T @ phi + r, phi.T @ gamma)
    return np.asarray(s[0] @ theta_gain)


def _wrap_pi(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class ExplicitMpcLoop:
    """EMPC or AEMPC (an :class:`~plant_sitl.physics.kernel_types.ExternalInnerLoop` of the kernel)."""

    def __init__(self, airframe: Airframe, params: ExplicitMpcParams) -> None:
        """The gains for ``airframe`` (its Table 1 values and rotor lag are the model's, its mixer scales u)."""
        self.model = AttitudeModelParams(
            airframe.inertia_kg_m2, airframe.arm_length_m, airframe.rotor.rotor_inertia_kg_m2,
            airframe.drag.rotational_n_m_s_rad, airframe.rotor.motor_time_constant_s,
        )  # fmt: skip
        rotor, arm = airframe.rotor, airframe.arm_length_m
        b, d = rotor.thrust_coefficient_n_s2, rotor.torque_coefficient_n_m_s2
        pos = airframe.rotor_positions_frd_m
        self._effort_of_w2 = np.array(
            [[-y * b / arm for _, y in pos], [x * b / arm for x, _ in pos], [s * d for s in ROTOR_SPIN]]
        )
        tpu = mixer_torque_per_unit(airframe)
        self._to_mixer = np.array([arm / tpu[0], arm / tpu[1], 1.0 / tpu[2]])
        self._max_collective_n = airframe.max_collective_thrust_n
        self.params = params
        self.reset()

    @property
    def params(self) -> ExplicitMpcParams:
        """The BMPC_* / EMPC_* / AEMPC_* parameters."""
        return self._params

    @params.setter
    def params(self, p: ExplicitMpcParams) -> None:
        self._params = p
        n_pred, n_ctrl, self.ts_s = HORIZONS[p.mode]
        a, b = continuous_model(self.model, (0.0, 0.0, 0.0), 0.0)
        ad, bd = discretise(a, b, self.ts_s)
        s, r = move_parameterisation(p.mode, p, n_pred, n_ctrl)
        self.gain = explicit_gain(ad, bd, s, r)

    @property
    def rate_hz(self) -> float:
        """1 / Ts: 20 Hz (EMPC) or 50 Hz (AEMPC) [paper Table 4]."""
        return 1.0 / self.ts_s

    def reset(self) -> None:
        """Forget u(k-1) and x(k-1)."""
        self.u_prev = np.zeros(3)
        self._x_prev: np.ndarray | None = None

    def measure(self, truth: PlantState) -> np.ndarray:
        """``x``: ZYX angles, FRD rates and the applied (U2, U3, U4) from the rotor speeds (as the TCMPC's)."""
        e = quat_to_euler(truth.attitude_wxyz)
        w = truth.body_rates_frd_rad_s
        effort = self._effort_of_w2 @ np.square(truth.rotor_speeds_rad_s)
        return np.array([e[0], w[0], e[1], w[1], e[2], w[2], effort[0], effort[1], effort[2]])

    def step(self, x: np.ndarray, target: np.ndarray, on_ground: bool = False) -> np.ndarray:
        """One sample: ``u(k) = u(k-1) - K [x(k) - x(k-1); y(k) - r]`` (roll and yaw errors wrapped)."""
        if on_ground:
            self.u_prev = np.zeros(3)
        dx = np.zeros(x.shape[0]) if self._x_prev is None else x - self._x_prev
        dx[4] = _wrap_pi(float(dx[4]))
        err = [_wrap_pi(float(x[0] - target[0])), float(x[2] - target[1]), _wrap_pi(float(x[4] - target[2]))]
        du = -(self.gain @ np.concatenate((dx, err)))
        self.u_prev = self.u_prev + du
        self._x_prev = x
        return self.u_prev

    def update(self, truth: PlantState, command: InnerLoopCommand, dt_s: float) -> ExternalLoopOutput:
        """One sample; a non-finite or zero setpoint quaternion holds the current attitude."""
        x = self.measure(truth)
        q_sp = command.attitude_wxyz
        ok = all(math.isfinite(c) for c in q_sp) and any(q_sp)
        target = np.array(quat_to_euler(q_sp)) if ok else x[[0, 2, 4]]
        u = self.step(x, target, truth.on_ground)
        torque = u * self._to_mixer
        thrust = command.thrust_normalized if math.isfinite(command.thrust_normalized) else 0.0
        return ExternalLoopOutput(
            torque_normalized=(float(torque[0]), float(torque[1]), float(torque[2])),
            thrust_normalized=min(max(thrust, 0.0), 1.0),
        )


def _configure(plant: Quadrotor, params: ExplicitMpcParams) -> None:
    """PARAM_SET of a BMPC_* / EMPC_* / AEMPC_* parameter: new gains (a new mode restarts the loop at its rate)."""
    loop = plant.external_loop
    if isinstance(loop, ExplicitMpcLoop):
        rate_changed = loop.params.mode != params.mode
        loop.params = params
        if rate_changed:
            plant.set_external_loop(loop)


PLUGIN = InnerLoopPlugin(
    value=8,
    label="EMPC / AEMPC attitude (seed 000 baselines)",
    group=ExplicitMpcParams,
    language="Python",
    rate="Ts = 0.05 s (EMPC) or 0.02 s (AEMPC), seed 000 Table 4",
    input="attitude setpoint + collective thrust (ZYX Euler channels)",
    output="torques + collective through the airframe's mixer",
    configure=_configure,
    make=lambda plant, params: ExplicitMpcLoop(plant.airframe, params),
)
"""SIM_INNER_LOOP 8."""

__all__ = [
    "AEMPC", "EMPC", "PLUGIN", "ExplicitMpcLoop", "ExplicitMpcParams", "explicit_gain", "laguerre_basis",
    "move_parameterisation",
]  # fmt: skip
