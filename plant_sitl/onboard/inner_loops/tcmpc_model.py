"""Seed 000's time-varying attitude model and its condensed MPC matrices (TCMPC paper, eq 1, 4-7, 10-13).

State ``x = (phi, p, theta, q, psi, r)`` as eq 5 orders it (angle, rate per channel); the rates are the FRD body
rates, which the paper's eq 1 writes as Euler-angle rates [reading: eq 1 is the small-angle model, where the two
agree]. Inputs ``U = (U2, U3, U4)``: U2, U3 [N] act through the arm (torque ``L U``), U4 [N m] directly
[paper eq 1, 3]; U1 has a zero column in eq 5's ``B*`` [reading: eq 5 prints B* 6 x 4 with U1 in no attitude
row], so the attitude QP leaves it out and the loop applies U1's bounds on its own (see :mod:`.tcmpc_attitude`).

Continuous model, eq 1 with ``a1 = (Iyy - Izz)/Ixx``, ``a2 = Jr/Ixx``, ``a3 = (Izz - Ixx)/Iyy``, ``a4 = Jr/Iyy``,
``a5 = (Ixx - Iyy)/Izz``, ``b1 = L/Ixx``, ``b2 = L/Iyy``, ``b3 = 1/Izz`` [paper]::

    p' = a1 q r + a2 q Omega_r + b1 U2 - (k_p/Ixx) p
    q' = a3 p r - a4 p Omega_r + b2 U3 - (k_q/Iyy) q
    r' = a5 p q               + b3 U4 - (k_r/Izz) r

``Omega_r = w1 + w2 - w3 - w4`` in PX4 + numbering (the CCW rotors 0, 1 minus the CW rotors 2, 3) [reading: the
paper's signed rotor-speed sum, whose sign eq 1 fixes through ``+a2 q Omega_r``]. The rotational drag ``k``
[chosen] is the airframe's (the plant has it, eq 1 does not; zero gives eq 1 exactly). The Jacobian at the
current ``(p, q, r, Omega_r)`` is eq 5's ``A*`` (re-linearised every sample, eq 4: "new state feedback updates
A*"); the sample's own Omega_r is held over the horizon [paper: "Omega_r is a constant disturbance"].

Effort lag [chosen]: the plant's rotors follow their speed setpoint with a first-order lag (the airframe's
``motor_time_constant_s``, 30 ms on ``tcmpc_handmade``), which eq 1 leaves out. At Ts = 0.02 s that lag is 1.5
samples and the TCMPC on eq 5 alone diverges on the plant (measured: a 10 deg roll step ends upside down; with
the lag at 1 ms it flies, t90 0.24 s). With ``motor_time_constant_s`` > 0 the model carries the applied efforts
``(U2, U3, U4)_applied`` as states 7-9, ``U_applied' = (U - U_applied) / tau`` (linearised thrust lag equals the
rotor-speed lag), and the rate rows take ``b U_applied``; they are measured from the rotor speeds like Omega_r.

Discretisation [chosen]: zero-order hold, ``exp([[A, B], [0, 0]] Ts)`` by its 6th-order Taylor series on Ts/4,
squared twice (the lag states make ``|A Ts|`` ~0.7; the error is then ~4e-9 relative, tested against scipy's expm).

Augmented model (eq 6-7) and prediction: the velocity form ``Delta x(k+1) = A_d Delta x(k) + B_d Delta u(k)``,
``x(k+1) = x(k) + Delta x(k+1)`` is eq 6 with every state as an output (the integrator that makes the loop track
with zero steady-state error; the operating point's offset cancels in the differences), predicted for
``i = 1..Np`` with ``Delta u`` zero after ``Nc`` moves::

    x(k+i) = x(k) + (T_{i+1} - I) Delta x(k) + sum_{l < min(i, Nc)} T_{i-l} B_d Delta u(k+l),
    T_n = I + A_d + ... + A_d^{n-1}.

The tracked outputs are the three angles (eq 4's ``C*``). Cost (eq 10-11): ``E = Phi' Phi + diag(lambda)``,
``F = -Phi' (W - Y_free)`` with W the attitude setpoint held over the horizon [reading: eq 11 prints
``E = (H'H + lambda)^-1``; the inverse is read as a typesetting slip, the Hessian of eq 10 has none].

Constraints (eq 9, 12-13) on ``z = Delta U`` (Nc x 3): the move bounds, the effort bounds on
``u(k-1) + cumulative sum``, and the output bounds ``|phi|, |theta| <= pi/4``, ``|p|, |q| <= 0.75``,
``|r| <= 1`` [paper eq 13] at prediction steps ``1..n_output_constrained`` [chosen, default Nc = 3: the first
steps, where the model is freshest; 15 steps triple the rows]. ``|psi| <= pi`` is not applied [reading: yaw wraps
on the plant, the bound is the wrap itself].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

STATE_NAMES = ("phi", "p", "theta", "q", "psi", "r")
ANGLE_ROWS = (0, 2, 4)
"""Rows of x that are the tracked outputs (eq 4's C*)."""
CONSTRAINED_ROWS = (0, 1, 2, 3, 5)
"""Rows of x with an output bound (eq 13; psi wraps)."""


@dataclass(frozen=True, slots=True)
class AttitudeModelParams:
    """Physical parameters of eq 1 (seed 000 Table 1 on its airframe) and the plant's rotational drag."""

    inertia_kg_m2: tuple[float, float, float]
    arm_length_m: float
    rotor_inertia_kg_m2: float
    rotational_drag_n_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    motor_time_constant_s: float = 0.0
    """> 0: the rotors' first-order lag as three more states (see the module docstring) [chosen]; 0: eq 5."""

    @property
    def n_states(self) -> int:
        """6 (eq 5) or 9 (with the effort lag states)."""
        return 9 if self.motor_time_constant_s > 0.0 else 6


def continuous_model(
    prm: AttitudeModelParams, rates_frd_rad_s: tuple[float, float, float], omega_r_rad_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Eq 5's ``A*`` (the Jacobian of eq 1 at the rates and Omega_r) and ``B*`` (U2..U4), 6 or 9 states."""
    ixx, iyy, izz = prm.inertia_kg_m2
    p, q, r = rates_frd_rad_s
    a1, a2 = (iyy - izz) / ixx, prm.rotor_inertia_kg_m2 / ixx
    a3, a4 = (izz - ixx) / iyy, prm.rotor_inertia_kg_m2 / iyy
    a5 = (ixx - iyy) / izz
    kx, ky, kz = prm.rotational_drag_n_m_s
    nx = prm.n_states
    A = np.zeros((nx, nx))
    A[0, 1] = A[2, 3] = A[4, 5] = 1.0
    A[1, 1], A[1, 3], A[1, 5] = -kx / ixx, a1 * r + a2 * omega_r_rad_s, a1 * q
    A[3, 1], A[3, 3], A[3, 5] = a3 * r - a4 * omega_r_rad_s, -ky / iyy, a3 * p
    A[5, 1], A[5, 3], A[5, 5] = a5 * q, a5 * p, -kz / izz
    B = np.zeros((nx, 3))
    gains = (prm.arm_length_m / ixx, prm.arm_length_m / iyy, 1.0 / izz)
    if nx == 6:
        B[1, 0], B[3, 1], B[5, 2] = gains
        return A, B
    inv_tau = 1.0 / prm.motor_time_constant_s
    for i, row in enumerate((1, 3, 5)):
        A[row, 6 + i] = gains[i]
        A[6 + i, 6 + i] = -inv_tau
        B[6 + i, i] = inv_tau
    return A, B


def discretise(A: np.ndarray, B: np.ndarray, ts_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold ``(A_d, B_d)``: ``exp([[A, B], [0, 0]] Ts)`` by scaling and squaring (Taylor 6 on Ts/4)."""
    n, m = B.shape
    h = ts_s / 4.0
    At, Bt = A * h, B * h
    eye = np.eye(n)
    # Horner on the block matrix, top block row only: X <- I + M X / k with X = [[Xa, Xb], [0, I]]
    xa, xb = eye, np.zeros((n, m))
    for k in (6, 5, 4, 3, 2, 1):
        xa, xb = eye + At @ xa / k, (At @ xb + Bt) / k
    for _ in range(2):  # [[Xa, Xb], [0, I]]^2 = [[Xa^2, Xa Xb + Xb], [0, I]]
        xa, xb = xa @ xa, xa @ xb + xb
    return xa, xb


@dataclass(frozen=True, slots=True)
class Horizons:
    """Np, Nc [paper Table 4: 15, 3] and the output-constraint horizon [chosen]."""

    prediction: int = 15
    control: int = 3
    output_constrained: int = 3


class Predictor:
    """The condensed prediction of eq 6-7 for one (A_d, B_d), with index tables built once per horizon."""

    def __init__(self, horizons: Horizons, n_states: int = 6) -> None:
        """Precompute the block-Toeplitz gather for ``horizons`` and a model of ``n_states``."""
        h = horizons
        self.nx = nx = n_states
        if not 1 <= h.control <= h.prediction or not 1 <= h.output_constrained <= h.prediction:
            raise ValueError(f"need 1 <= Nc <= Np and 1 <= output horizon <= Np, got {h}")
        self.h = h
        i = np.arange(1, h.prediction + 1)[:, None]
        l_ = np.arange(h.control)[None, :]
        self._gather = np.where(i - l_ >= 1, i - l_, 0)  # T_{i-l} B_d, index 0 = the zero block
        tracked = [nx * k + r for k in range(h.prediction) for r in ANGLE_ROWS]
        constrained = [nx * k + r for k in range(h.output_constrained) for r in CONSTRAINED_ROWS]
        self.tracked_rows = np.array(tracked)
        self.constrained_rows = np.array(constrained)

    def matrices(self, Ad: np.ndarray, Bd: np.ndarray, x: np.ndarray, dx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``Phi`` (Np*nx x Nc*3) and the free response ``x(k) + (T_{i+1} - I) dx`` (Np*nx) of every state."""
        npred, nx = self.h.prediction, self.nx
        T = np.empty((npred + 1, nx, nx))
        T[0] = np.eye(nx)
        for k in range(npred):
            T[k + 1] = T[0] + Ad @ T[k]
        G = np.zeros((npred + 1, nx, 3))
        G[1:] = T[:npred] @ Bd
        phi = G[self._gather].transpose(0, 2, 1, 3).reshape(npred * nx, self.h.control * 3)
        free = (x + (T[1:] - T[0]) @ dx).reshape(npred * nx)
        return phi, free


__all__ = [
    "ANGLE_ROWS",
    "CONSTRAINED_ROWS",
    "STATE_NAMES",
    "AttitudeModelParams",
    "Horizons",
    "Predictor",
    "continuous_model",
    "discretise",
]
