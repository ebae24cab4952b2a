"""Two-stage Kalman filter (TSKF) for actuator loss of effectiveness, the FDD of seed 004's Concordia group.

The chapter leaves FDD to its references (§5: "Amoozgar et al., 2011" and Ma & Zhang 2010); the one run on the
Qball-X4 there is the two-stage Kalman filter of Amoozgar, Chamseddine & Zhang: the actuator fault is a bias
vector γ on the inputs, u_i → (1 + γ_i) u_i (γ_i = α_i − 1 ≤ 0, the eq. 65 loss), estimated next to the state.
This module implements the *optimal* TSKF of Hsieh & Chen (1999, IEEE TAC 44(1), "Optimal solution of the
two-stage Kalman estimator"), the decoupled form of Friedland's bias filter that Keller & Darouach (1997) extended
to a random-walk bias. For the linear time-varying system

    x_{k+1} = A_k x_k + B_k u_k + E_k γ_k + w^x_k,   γ_{k+1} = γ_k + w^γ_k,   y_k = C x_k + v_k

it runs a bias-free filter on x̄ and a bias filter on γ̂, coupled by V (x̂ = x̄ + V γ̂). Per step (k → k+1):

    W_k = A V_{k|k} + E_k                      P^γ_{k+1|k} = P^γ_{k|k} + Q^γ
    V_{k+1|k} = W_k P^γ_{k|k} (P^γ_{k+1|k})⁻¹
    x̄_{k+1|k} = A x̄_{k|k} + B u_k + (W_k − V_{k+1|k}) γ̂_{k|k}
    P̄_{k+1|k} = A P̄_{k|k} Aᵀ + Q^x + W_k P^γ_{k|k} W_kᵀ − V_{k+1|k} P^γ_{k+1|k} V_{k+1|k}ᵀ
    K̄ = P̄ Cᵀ (C P̄ Cᵀ + R)⁻¹ ;  x̄_{k+1|k+1} = x̄_{k+1|k} + K̄ (y − C x̄_{k+1|k}) ;  P̄_{k+1|k+1} = (I − K̄ C) P̄
    S = C V_{k+1|k} ;  K^γ = P^γ Sᵀ (S P^γ Sᵀ + C P̄_{k+1|k} Cᵀ + R)⁻¹
    γ̂_{k+1|k+1} = γ̂_{k|k} + K^γ (y − C x̄_{k+1|k} − S γ̂_{k|k}) ;  P^γ_{k+1|k+1} = (I − K^γ S) P^γ_{k+1|k}
    V_{k+1|k+1} = V_{k+1|k} − K̄ S

which equals the augmented-state Kalman filter on [x; γ] (tests/companion/ftc/test_fdd.py checks that on random
systems) at the cost of two small filters instead of one large one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


class TskfError(ValueError):
    """A TSKF was given matrices of inconsistent or non-finite shape/values."""


@dataclass
class TskfState:
    """x̄, P̄, γ̂, P^γ, V of the filter (the compensated estimate is :meth:`x_hat`)."""

    x_bar: np.ndarray
    p_bar: np.ndarray
    gamma: np.ndarray
    p_gamma: np.ndarray
    v: np.ndarray

    def x_hat(self) -> np.ndarray:
        """Compensated state estimate x̄ + V γ̂."""
        return np.asarray(self.x_bar + self.v @ self.gamma)

    def p_x(self) -> np.ndarray:
        """Covariance of the compensated state: P̄ + V P^γ Vᵀ."""
        return np.asarray(self.p_bar + self.v @ self.p_gamma @ self.v.T)


def _check(name: str, m: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    a = np.asarray(m, dtype=float)
    if a.shape != shape:
        raise TskfError(f"TSKF {name} must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise TskfError(f"TSKF {name} holds non-finite values")
    return a


class TwoStageKalmanFilter:
    """Optimal TSKF of Hsieh & Chen (1999) with fixed C, Q^x, Q^γ, R; A_k, B_k, E_k given per step."""

    def __init__(self, c: np.ndarray, q_x: np.ndarray, q_gamma: np.ndarray, r: np.ndarray) -> None:
        c = np.asarray(c, dtype=float)
        if c.ndim != 2:
            raise TskfError(f"TSKF C must be a matrix, got shape {c.shape}")
        self.ny, self.nx = c.shape
        self.c = c
        self.q_x = _check("Q^x", q_x, (self.nx, self.nx))
        self.r = _check("R", r, (self.ny, self.ny))
        q_gamma = np.asarray(q_gamma, dtype=float)
        self.ng = q_gamma.shape[0]
        self.q_gamma = _check("Q^gamma", q_gamma, (self.ng, self.ng))

    def initial(self, x0: np.ndarray, p0: np.ndarray, gamma0: np.ndarray, p_gamma0: np.ndarray) -> TskfState:
        """State with x̂ = x0, γ̂ = γ0, uncorrelated (V = 0)."""
        return TskfState(
            x_bar=_check("x0", x0, (self.nx,)).copy(),
            p_bar=_check("P0", p0, (self.nx, self.nx)).copy(),
            gamma=_check("gamma0", gamma0, (self.ng,)).copy(),
            p_gamma=_check("P^gamma_0", p_gamma0, (self.ng, self.ng)).copy(),
            v=np.zeros((self.nx, self.ng)),
        )

    def step(
        self, s: TskfState, a: np.ndarray, bu: np.ndarray, e: np.ndarray, y: np.ndarray
    ) -> tuple[TskfState, np.ndarray]:
        """One predict + update with A_k = ``a``, the known input term B_k u_k = ``bu``, E_k = ``e``, y_{k+1} = ``y``.

        Returns the new state and the innovation y − C x̂_{k+1|k} (the residual the detector may watch).
        """
        c, r = self.c, self.r
        w = a @ s.v + e
        p_g_pred = s.p_gamma + self.q_gamma
        v_pred = w @ s.p_gamma @ np.linalg.inv(p_g_pred)
        x_pred = a @ s.x_bar + bu + (w - v_pred) @ s.gamma
        p_pred = a @ s.p_bar @ a.T + self.q_x + w @ s.p_gamma @ w.T - v_pred @ p_g_pred @ v_pred.T
        p_pred = 0.5 * (p_pred + p_pred.T)
        innov_bar = y - c @ x_pred
        s_mat = c @ v_pred
        cpc = c @ p_pred @ c.T + r
        k_bar = np.linalg.solve(cpc, c @ p_pred).T
        x_upd = x_pred + k_bar @ innov_bar
        p_upd = (np.eye(self.nx) - k_bar @ c) @ p_pred
        resid = innov_bar - s_mat @ s.gamma
        k_g = np.linalg.solve(s_mat @ p_g_pred @ s_mat.T + cpc, s_mat @ p_g_pred).T
        g_upd = s.gamma + k_g @ resid
        pg_upd = (np.eye(self.ng) - k_g @ s_mat) @ p_g_pred
        v_upd = v_pred - k_bar @ s_mat
        new = TskfState(x_upd, 0.5 * (p_upd + p_upd.T), g_upd, 0.5 * (pg_upd + pg_upd.T), v_upd)
        return new, resid


__all__ = ["TskfError", "TskfState", "TwoStageKalmanFilter"]
