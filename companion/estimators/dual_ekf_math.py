"""The oracle of seed 002 §IV-1 and the set-up math of its modified EKF (observer gain, oracle bound D).

Oracle (seed 002): O_m(x, u) = F(β) x + H(β) u + z(β), β ∈ R¹², F, H, z linear in β, with box bounds
β_min ≤ β ≤ β_max; the learned model is x⁺ = (A + F) x + (B + H) u + k + z (eq. 4). The seed names
only β₇ ("the learned change in the input mapping for the thrust input, with the nominal value being
the (10, 3) entry of B") and says the parameters are "adjustments to certain entries of the nominal
dynamics matrices". Here each β_i is a dimensionless relative adjustment of one physical part of the
nominal model (1-based, as in the seed; β₇ = (B + H)₁₀,₃ / B₁₀,₃ − 1, the ratio of its Fig. 2):

==  ========================  ====================================================================
1   n_tilt_gain               pitch → north coupling (g): A[0:2, 2:4] and B[0:2, 0] scaled
2   n_attitude_stiffness      (A − I)[2:4, 2], the angle column of the pitch dynamics
3   n_command_gain            B[2:4, 0], commanded pitch → pitch (n0)
4   e_tilt_gain               as 1 for roll → east
5   e_attitude_stiffness      as 2 for roll
6   e_command_gain            as 3 for roll
7   thrust_gain               B[8:10, 2] (K_T: the ground effect of seed 002 §VI-A)
8   n_accel_offset            z[0:2] = g [Δt²/2, Δt] (a constant north acceleration, per g)
9   e_accel_offset            the same east
10  d_accel_offset            the same down
11  n_attitude_damping        (A − I)[2:4, 3], the rate column of the pitch dynamics
12  e_attitude_damping        the same for roll
==  ========================  ====================================================================

Every template lies inside one axis block (N, E or D), so the learned model stays decoupled like the
nominal one — which the LBMPC QP exploits (:mod:`companion.controllers.lbmpc.lbmpc_qp`).

K̂ (seed 002: "chosen such that A + F − K̂C is exponentially stable for all possible β") is the
steady-state predictor Kalman gain of the nominal model, and the claim is *checked*: one Lyapunov
matrix P with P − (A + F(β) − K̂C)ᵀ P (A + F(β) − K̂C) ≻ 0 at every vertex of the β box proves it for
the whole box (the inequality is convex in the closed-loop matrix, which is affine in β);
:func:`robust_observer_check` takes P from the nominal closed loop's modal basis.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.sparse
import scipy.sparse.csgraph

from companion.physics import GRAVITY_M_S2

PARAMETER_NAMES = (
    "n_tilt_gain",
    "n_attitude_stiffness",
    "n_command_gain",
    "e_tilt_gain",
    "e_attitude_stiffness",
    "e_command_gain",
    "thrust_gain",
    "n_accel_offset",
    "e_accel_offset",
    "d_accel_offset",
    "n_attitude_damping",
    "e_attitude_damping",
)
THRUST_GAIN_INDEX = 6
"""β₇ (0-based 6): the thrust input mapping."""
PARAMETER_AXIS = (0, 0, 0, 1, 1, 1, 2, 0, 1, 2, 0, 1)


class ObserverDesignError(ValueError):
    """K̂ cannot be shown to stabilise A + F − K̂C over the whole β box."""


@dataclass(frozen=True, eq=False)
class OracleParametrization:
    """F, H, z as linear maps of β: F = Σ β_i F_i, H = Σ β_i H_i, z = Σ β_i z_i.

    Attributes:
        names: One name per parameter.
        F_templates: (p, nx, nx).
        H_templates: (p, nx, nu).
        z_templates: (p, nx).
        stacked: (p, nx·(nx + nu + 1)): row i = [F_i | H_i | z_i] row-major, so that
            β @ stacked is [F | H | z] in one product.
        jacobian_map: (p·nx, nx + nu + 1): (jacobian_map @ [x; u; 1]).reshape(p, nx) is Mᵀ.
    """

    names: tuple[str, ...]
    F_templates: np.ndarray
    H_templates: np.ndarray
    z_templates: np.ndarray
    stacked: np.ndarray
    jacobian_map: np.ndarray

    @property
    def p(self) -> int:
        """Number of parameters."""
        return int(self.F_templates.shape[0])

    def matrices(self, beta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(F, H, z) at β (new arrays)."""
        nx, nu = self.H_templates.shape[1:]
        flat = np.asarray(beta, dtype=float) @ self.stacked
        full = flat.reshape(nx, nx + nu + 1)
        return full[:, :nx].copy(), full[:, nx : nx + nu].copy(), full[:, nx + nu].copy()

    def jacobian(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """M = ∂/∂β (F x + H u + z), (nx, p) (independent of β: the oracle is linear in it)."""
        w = np.concatenate([x, u, [1.0]])
        m: np.ndarray = (self.jacobian_map @ w).reshape(self.p, -1).T
        return m


def seed_parametrization(A: np.ndarray, B: np.ndarray, dt_s: float) -> OracleParametrization:
    """The 12 templates of the module docstring for the nominal (A, B) at ``dt_s``."""
    nx, nu = B.shape
    p = len(PARAMETER_NAMES)
    F = np.zeros((p, nx, nx))
    H = np.zeros((p, nx, nu))
    z = np.zeros((p, nx))
    eye = np.eye(nx)
    accel = GRAVITY_M_S2 * np.array([dt_s * dt_s / 2.0, dt_s])
    for axis, base in enumerate((0, 4)):
        tilt, stiff, gain = 3 * axis, 3 * axis + 1, 3 * axis + 2
        F[tilt, base : base + 2, base + 2 : base + 4] = A[base : base + 2, base + 2 : base + 4]
        H[tilt, base : base + 2, axis] = B[base : base + 2, axis]
        F[stiff, base + 2 : base + 4, base + 2] = (A - eye)[base + 2 : base + 4, base + 2]
        H[gain, base + 2 : base + 4, axis] = B[base + 2 : base + 4, axis]
        z[7 + axis, base : base + 2] = accel
        F[10 + axis, base + 2 : base + 4, base + 3] = (A - eye)[base + 2 : base + 4, base + 3]
    H[THRUST_GAIN_INDEX, 8:10, 2] = B[8:10, 2]
    z[9, 8:10] = accel
    stacked = np.concatenate([F, H, z[:, :, None]], axis=2).reshape(p, -1)
    jac = np.concatenate([F, H, z[:, :, None]], axis=2).reshape(p * nx, nx + nu + 1)
    return OracleParametrization(PARAMETER_NAMES, F, H, z, np.ascontiguousarray(stacked), np.ascontiguousarray(jac))


def oracle_bound(
    oracle: OracleParametrization,
    beta_lo: np.ndarray,
    beta_hi: np.ndarray,
    x_lo: np.ndarray,
    x_hi: np.ndarray,
    u_lo: np.ndarray,
    u_hi: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """A box D ⊇ {O_m(x, u) : β, x, u in their boxes} (seed 002: "the oracle is also bounded").

    Row r of O_m is Σ_i β_i s_i with s_i = (F_i x + H_i u + z_i)_r; interval arithmetic gives each
    s_i's range over the box, then the product's range with β_i's. Infinite state bounds give infinite
    rows only where a template multiplies that state.
    """
    w_lo = np.concatenate([x_lo, u_lo, [1.0]])
    w_hi = np.concatenate([x_hi, u_hi, [1.0]])
    nx = x_lo.shape[0]
    d_lo, d_hi = np.zeros(nx), np.zeros(nx)
    with np.errstate(invalid="ignore"):
        for i in range(oracle.p):
            T = oracle.jacobian_map[i * nx : (i + 1) * nx]
            a, b = T * w_lo, T * w_hi
            a[T == 0.0] = 0.0  # an unused state may be unbounded
            b[T == 0.0] = 0.0
            s_lo, s_hi = np.minimum(a, b).sum(axis=1), np.maximum(a, b).sum(axis=1)
            corners = np.stack([beta_lo[i] * s_lo, beta_lo[i] * s_hi, beta_hi[i] * s_lo, beta_hi[i] * s_hi])
            corners = np.nan_to_num(corners, nan=0.0, posinf=np.inf, neginf=-np.inf)  # 0 · ∞ with β = 0
            d_lo += corners.min(axis=0)
            d_hi += corners.max(axis=0)
    return d_lo, d_hi


def predictor_gain(A: np.ndarray, C: np.ndarray, W: np.ndarray, Xi: np.ndarray) -> np.ndarray:
    """Steady-state one-step predictor Kalman gain K̂ = A Σ Cᵀ (C Σ Cᵀ + Ξ)⁻¹ for (A, C, W, Ξ)."""
    sigma = scipy.linalg.solve_discrete_are(A.T, C.T, W, Xi)
    gain: np.ndarray = A @ sigma @ C.T @ np.linalg.inv(C @ sigma @ C.T + Xi)
    return gain


def modal_basis(a: np.ndarray) -> np.ndarray:
    """Real T with T⁻¹ a T block-diagonal in normal blocks ([[σ, ω], [−ω, σ]] per complex pair).

    In the norm ‖x‖ = ‖T⁻¹ x‖₂ the matrix contracts by exactly its spectral radius.
    """
    w, v = np.linalg.eig(a)
    cols: list[np.ndarray] = []
    used: set[int] = set()
    for i, lam in enumerate(w):
        if i in used:
            continue
        used.add(i)
        if abs(lam.imag) > 1e-12:
            j = min((k for k in range(len(w)) if k not in used), key=lambda k: abs(w[k] - lam.conjugate()))
            used.add(j)
            cols += [v[:, i].real, v[:, i].imag]
        else:
            cols.append(v[:, i].real)
    return np.column_stack(cols)


def _blocks(pattern: np.ndarray) -> list[np.ndarray]:
    """Index sets of the decoupled diagonal blocks of a square sparsity pattern."""
    n_comp, labels = scipy.sparse.csgraph.connected_components(scipy.sparse.csr_matrix(pattern), directed=False)
    return [np.flatnonzero(labels == c) for c in range(n_comp)]


def robust_observer_check(
    A: np.ndarray,
    C: np.ndarray,
    gain: np.ndarray,
    oracle: OracleParametrization,
    beta_lo: np.ndarray,
    beta_hi: np.ndarray,
) -> float:
    """Largest contraction factor max_v ‖A_v‖_P over the β-box vertices (< 1: stable for every β).

    A_v = A + F(β_v) − K̂C. Per decoupled block of A − K̂C (and the F templates) the Lyapunov matrix
    is P = T⁻ᵀT⁻¹ of the nominal closed loop's modal basis T, and ‖A_v‖_P = σ_max(T⁻¹ A_v T) < 1
    at every vertex certifies P − A(β)ᵀ P A(β) ≻ 0 on the whole box (convex in A(β), affine in β).
    Only parameters with an F template enter, so only their 2^q vertices per block are visited.

    Raises:
        ObserverDesignError: Some vertex is not contracted (names it).
    """
    a0 = A - gain @ C
    templates = oracle.F_templates
    pattern = (np.abs(a0) > 1e-12) | (np.abs(templates).sum(axis=0) > 0.0)
    worst = 0.0
    for idx in _blocks(pattern | pattern.T):
        sub = np.ix_(idx, idx)
        T = modal_basis(a0[sub])
        T_inv = np.linalg.inv(T)
        active = [i for i in range(oracle.p) if np.any(templates[i][sub])]
        for corner in itertools.product((0, 1), repeat=len(active)):
            beta = np.zeros(oracle.p)
            for i, c in zip(active, corner, strict=True):
                beta[i] = beta_hi[i] if c else beta_lo[i]
            av = a0[sub] + np.tensordot(beta, templates, axes=1)[sub]
            factor = float(np.linalg.norm(T_inv @ av @ T, 2))
            if not factor < 1.0:
                named = {oracle.names[i]: float(beta[i]) for i in active}
                raise ObserverDesignError(
                    f"A + F(β) − K̂C is not shown stable at the β-box vertex {named} (contraction {factor:.4f} in "
                    "the nominal modal norm): narrow ekf.beta_bound for these parameters or change the observer "
                    "noise levels"
                )
            worst = max(worst, factor)
    return worst


__all__ = [
    "PARAMETER_AXIS",
    "PARAMETER_NAMES",
    "THRUST_GAIN_INDEX",
    "ObserverDesignError",
    "OracleParametrization",
    "modal_basis",
    "oracle_bound",
    "predictor_gain",
    "robust_observer_check",
    "seed_parametrization",
]
