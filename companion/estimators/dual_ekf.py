"""Seed 002's modified EKF: the state x̂ and the oracle parameters β̂ estimated jointly (§IV-1).

Per tick, with the innovation ζ = y − C x̂, L := P₂ᵀ Cᵀ Ξ⁻¹ and M := ∂/∂β (F x̂ + H u + z):

    x̂⁺ = F_O(x̂, u) + K̂ ζ                       F_O(x, u) = (A + F) x + (B + H) u + k + z   (eq. 4)
    P₂⁺ = (A + F) P₂ + M P₃ − K̂ Ξ Lᵀ
    P₃⁺ = P₃ − L Ξ Lᵀ − δ P₃ P₃ᵀ + Υ
    β̂⁺ = bound(β̂ + L ζ)                         bound() clips each β_i to [β_min,i, β_max,i]

exactly as the seed writes them (its ref. [21]: convergence for models jointly nonlinear in state and
parameters but linear in each). P₂ ∈ R^{10×12} is the state/parameter cross-covariance, P₃ ∈ R^{12×12}
the parameter covariance, Ξ ∈ R^{5×5} the measurement-noise covariance, Υ ∈ R^{12×12} the parameter
random-walk covariance (β⁺ = β + μ) and δ > 0 the seed's numerical tuning term. It is a one-step
*predictor*: x̂ after :meth:`DualEkf.update` with (y_m, u_m) is the estimate for step m + 1, the x̂_m
the LBMPC QP starts from (eq. 6). The oracle and K̂ are in :mod:`dual_ekf_math`.

Implementation: numpy on preallocated buffers, ~30 small products a tick. K̂ Ξ Lᵀ and L Ξ Lᵀ are
evaluated as K̂ (C P₂) and L (C P₂) (equal: Ξ Lᵀ = C P₂), C P₂ as a row selection, and P₃ is
re-symmetrised (it is symmetric in exact arithmetic). filterpy is not used: its filters carry one
covariance of one state vector, not the seed's P₂/P₃ recursion with a fixed K̂ and clipped parameters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from companion.config_schema import shipped_config
from companion.estimators.base import EstimatorConfigError
from companion.estimators.dual_ekf_math import (
    PARAMETER_NAMES,
    THRUST_GAIN_INDEX,
    OracleParametrization,
    predictor_gain,
    robust_observer_check,
)

P = len(PARAMETER_NAMES)


@dataclass(frozen=True, slots=True)
class DualEkfConfig:
    """Config table ``[ekf]`` of the LBMPC controller (1σ noise levels; values in ``configs/controllers/lbmpc.toml``).

    Attributes:
        measurement_noise_position_m: Ξ entries of x_N, x_E, x_D.
        measurement_noise_angle_rad: Ξ entries of θ, φ.
        observer_noise_*: Process noise per step used only to design K̂ (steady-state Kalman gain).
        beta_bound: |β_i| ≤ bound (dimensionless relative adjustments, see dual_ekf_math).
        initial_std: √diag P₃ at start.
        upsilon_std: √diag Υ per step (before ``upsilon_scale``).
        upsilon_scale: Multiplies Υ (seed 002 §VI-C "grossly increasing" it for mis-learning).
        delta: δ of the P₃ update.
        learning: False freezes β̂ = 0 (the nominal model: linear MPC with the same estimator).
    """

    measurement_noise_position_m: float
    measurement_noise_angle_rad: float
    observer_noise_position_m: float
    observer_noise_velocity_m_s: float
    observer_noise_angle_rad: float
    observer_noise_rate_rad_s: float
    beta_bound: tuple[float, ...]
    initial_std: tuple[float, ...]
    upsilon_std: tuple[float, ...]
    upsilon_scale: float
    delta: float
    learning: bool
    beta_drift_per_step: tuple[float, ...] = (0.0,) * len(PARAMETER_NAMES)

    def __post_init__(self) -> None:
        for name in (
            "measurement_noise_position_m",
            "measurement_noise_angle_rad",
            "observer_noise_position_m",
            "observer_noise_velocity_m_s",
            "observer_noise_angle_rad",
            "observer_noise_rate_rad_s",
            "delta",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise EstimatorConfigError(f"ekf.{name} must be > 0, got {value!r}")
        if not (math.isfinite(self.upsilon_scale) and self.upsilon_scale >= 0.0):
            raise EstimatorConfigError(f"ekf.upsilon_scale must be >= 0, got {self.upsilon_scale!r}")
        for name in ("beta_bound", "initial_std", "upsilon_std"):
            values = getattr(self, name)
            if len(values) != P or any(not (math.isfinite(v) and v >= 0.0) for v in values):
                raise EstimatorConfigError(f"ekf.{name} needs {P} finite values >= 0 ({', '.join(PARAMETER_NAMES)})")
        drift = self.beta_drift_per_step
        if len(drift) != P or any(not math.isfinite(v) for v in drift):
            names = ", ".join(PARAMETER_NAMES)
            raise EstimatorConfigError(f"ekf.beta_drift_per_step needs {P} finite values ({names})")

    def measurement_covariance(self) -> np.ndarray:
        """Ξ (5, 5), outputs [x_N, θ, x_E, φ, x_D]."""
        p, a = self.measurement_noise_position_m**2, self.measurement_noise_angle_rad**2
        return np.diag([p, a, p, a, p])

    def observer_process_covariance(self) -> np.ndarray:
        """W (10, 10) for the K̂ design."""
        p, v = self.observer_noise_position_m**2, self.observer_noise_velocity_m_s**2
        a, r = self.observer_noise_angle_rad**2, self.observer_noise_rate_rad_s**2
        return np.diag([p, v, a, r, p, v, a, r, p, v])


class DualEkf:
    """The modified EKF on a nominal model (A, B, k, C) and an oracle parametrization.

    Args:
        A, B, k, C: Nominal model (seed 002 eqs. 1–3).
        oracle: F, H, z as linear maps of β.
        config: Noise levels, bounds and tuning.

    Raises:
        ObserverDesignError: K̂ is not shown to stabilise A + F − K̂C over the β box.
    """

    @staticmethod
    def default_config(**overrides: Any) -> DualEkfConfig:
        """The ``[ekf]`` table of ``configs/controllers/lbmpc.toml`` with ``overrides``."""
        return shipped_config(DualEkfConfig, "controllers", "lbmpc", "ekf", error=EstimatorConfigError, **overrides)

    def __init__(
        self,
        A: np.ndarray,
        B: np.ndarray,
        k: np.ndarray,
        C: np.ndarray,
        oracle: OracleParametrization,
        config: DualEkfConfig | None = None,
    ) -> None:
        cfg = config if config is not None else self.default_config()
        self.config = cfg
        self.A, self.B, self.k, self.C = (np.array(m, dtype=float) for m in (A, B, k, C))
        nx, nu = self.B.shape
        ny = self.C.shape[0]
        self.nx, self.nu, self.ny, self.p = nx, nu, ny, oracle.p
        self.oracle = oracle
        rows = np.flatnonzero(np.abs(self.C).sum(axis=1) > 0)
        cols = np.argmax(np.abs(self.C), axis=1)
        self._selection = bool(np.array_equal(self.C, np.eye(nx)[cols]) and len(rows) == ny)
        self._out = cols.astype(np.intp)
        self.Xi = cfg.measurement_covariance()
        self.Xi_inv = np.linalg.inv(self.Xi)
        self.gain = predictor_gain(self.A, self.C, cfg.observer_process_covariance(), self.Xi)
        """K̂ (nx, ny)."""
        bound = np.array(cfg.beta_bound, dtype=float)
        self.beta_min, self.beta_max = -bound, bound.copy()
        self.observer_contraction = robust_observer_check(
            self.A, self.C, self.gain, oracle, self.beta_min, self.beta_max
        )
        self.Upsilon = np.diag(np.square(cfg.upsilon_std)) * cfg.upsilon_scale
        self.delta = float(cfg.delta)
        self.learning = bool(cfg.learning)
        self.beta_drift = np.array(cfg.beta_drift_per_step, dtype=float)
        """E[μ] per step (fault injection, :class:`DualEkfConfig`); all zero in the seed's filter."""
        self._drifting = bool(np.any(self.beta_drift != 0.0))
        self._P3_0 = np.diag(np.square(cfg.initial_std))
        # buffers
        self._x = np.zeros(nx)
        self._x_next = np.zeros(nx)
        self._beta = np.zeros(self.p)
        self._P2, self._P2n = np.zeros((nx, self.p)), np.zeros((nx, self.p))
        self._P3, self._P3n = self._P3_0.copy(), np.zeros((self.p, self.p))
        self._cp2 = np.zeros((ny, self.p))
        self._L = np.zeros((self.p, ny))
        self._zeta = np.zeros(ny)
        self._w = np.zeros(nx + nu + 1)
        self._w[-1] = 1.0
        self._m_flat = np.zeros(self.p * nx)
        self._M = self._m_flat.reshape(self.p, nx).T
        self._tmp_p2 = np.zeros((nx, self.p))
        self._tmp_p3 = np.zeros((self.p, self.p))
        self._tmp_p3b = np.zeros((self.p, self.p))
        self._tmp_x = np.zeros(nx)
        self._tmp_b = np.zeros(self.p)
        self._fhz = np.zeros(nx * (nx + nu + 1))
        full = self._fhz.reshape(nx, nx + nu + 1)
        self._F, self._H, self._z = full[:, :nx], full[:, nx : nx + nu], full[:, nx + nu]
        self.A_learned = self.A.copy()
        """A + F(β̂) (a live buffer)."""
        self.B_learned = self.B.copy()
        """B + H(β̂) (a live buffer)."""
        self.k_learned = self.k.copy()
        """k + z(β̂) (a live buffer)."""
        self.updates = 0
        self.covariance_restarts = 0
        self.guard_covariance = True
        """Restart the covariances when P₃ gets a negative variance (False: the bare equations)."""
        self.initialized = False

    # State ------------------------------------------------------------------------------------
    def reset(self, x0: np.ndarray, beta0: np.ndarray | None = None) -> None:
        """Start from state ``x0`` (and β̂ = ``beta0`` or 0), P₂ = 0, P₃ = diag(initial_std²)."""
        self._x[:] = x0
        self._beta[:] = 0.0 if beta0 is None or not self.learning else np.clip(beta0, self.beta_min, self.beta_max)
        self._P2[:] = 0.0
        self._P3[:] = self._P3_0
        self._refresh_model()
        self.initialized = True

    @property
    def x_hat(self) -> np.ndarray:
        """x̂ (a live buffer)."""
        return self._x

    @property
    def beta(self) -> np.ndarray:
        """β̂ (a live buffer)."""
        return self._beta

    @property
    def P2(self) -> np.ndarray:
        """Cross-covariance P₂ (nx, p)."""
        return self._P2

    @property
    def P3(self) -> np.ndarray:
        """Parameter covariance P₃ (p, p)."""
        return self._P3

    @property
    def thrust_gain_ratio(self) -> float:
        """(B + H)₁₀,₃ / B₁₀,₃ = 1 + β̂₇ (seed 002 Fig. 2)."""
        return 1.0 + float(self._beta[THRUST_GAIN_INDEX])

    def _refresh_model(self) -> None:
        np.dot(self._beta, self.oracle.stacked, out=self._fhz)
        np.add(self.A, self._F, out=self.A_learned)
        np.add(self.B, self._H, out=self.B_learned)
        np.add(self.k, self._z, out=self.k_learned)

    # Updates ----------------------------------------------------------------------------------
    def update(self, y: np.ndarray, u: np.ndarray) -> bool:
        """One step of the four equations with measurement y (ny,) and applied input u (nu,).

        Returns False (and leaves the estimate unchanged) if the result is not finite.
        """
        nx, nu = self.nx, self.nu
        x, P2, P3 = self._x, self._P2, self._P3
        cp2, L, zeta = self._cp2, self._L, self._zeta
        if self._selection:
            np.take(x, self._out, out=zeta)
            np.subtract(y, zeta, out=zeta)
            np.take(P2, self._out, axis=0, out=cp2)
        else:
            np.subtract(y, self.C @ x, out=zeta)
            np.dot(self.C, P2, out=cp2)
        np.dot(cp2.T, self.Xi_inv, out=L)  # L = P₂ᵀ Cᵀ Ξ⁻¹
        w = self._w
        w[:nx] = x
        w[nx : nx + nu] = u
        np.dot(self.oracle.jacobian_map, w, out=self._m_flat)  # M = ∂(F x̂ + H u + z)/∂β
        # x̂⁺ = (A + F) x̂ + (B + H) u + k + z + K̂ ζ
        xn = self._x_next
        np.dot(self.A_learned, x, out=xn)
        np.add(xn, np.dot(self.B_learned, u, out=self._tmp_x), out=xn)
        np.add(xn, self.k_learned, out=xn)
        np.add(xn, np.dot(self.gain, zeta, out=self._tmp_x), out=xn)
        # P₂⁺ = (A + F) P₂ + M P₃ − K̂ Ξ Lᵀ
        p2n = self._P2n
        np.dot(self.A_learned, P2, out=p2n)
        np.add(p2n, np.dot(self._M, P3, out=self._tmp_p2), out=p2n)
        np.subtract(p2n, np.dot(self.gain, cp2, out=self._tmp_p2), out=p2n)
        # P₃⁺ = P₃ − L Ξ Lᵀ − δ P₃ P₃ᵀ + Υ
        p3n = self._P3n
        np.subtract(P3, np.dot(L, cp2, out=self._tmp_p3), out=p3n)
        np.dot(P3, P3.T, out=self._tmp_p3b)
        self._tmp_p3b *= self.delta
        np.subtract(p3n, self._tmp_p3b, out=p3n)
        np.add(p3n, self.Upsilon, out=p3n)
        np.add(p3n, p3n.T, out=self._tmp_p3)
        np.multiply(self._tmp_p3, 0.5, out=p3n)
        # β̂⁺ = bound(β̂ + L ζ)
        beta_next = self._tmp_b
        if self.learning:
            np.dot(L, zeta, out=beta_next)
            np.add(beta_next, self._beta, out=beta_next)
            if self._drifting:
                np.add(beta_next, self.beta_drift, out=beta_next)
            np.clip(beta_next, self.beta_min, self.beta_max, out=beta_next)
        else:
            beta_next[:] = 0.0
        if not (math.isfinite(float(xn.sum())) and math.isfinite(float(p3n.sum())) and math.isfinite(p2n.sum())):
            return False
        x[:] = xn
        self._beta[:] = beta_next
        self._P2, self._P2n = p2n, P2
        self._P3, self._P3n = p3n, P3
        self._refresh_model()
        self.updates += 1
        if self.guard_covariance and float(np.diagonal(p3n).min()) < 0.0:
            self.restart_covariance()
        return True

    def restart_covariance(self) -> None:
        """P₂ = 0, P₃ = its initial value; x̂ and β̂ stay (counted in :attr:`covariance_restarts`).

        Not one of the seed's equations: a negative variance on P₃'s diagonal means the recursion
        has left its basin (L Ξ Lᵀ + δ P₃ P₃ᵀ outgrew P₃), after which it diverges to −∞; the
        controller also calls it after a non-finite update.
        """
        self._P2[:] = 0.0
        self._P3[:] = self._P3_0
        self.covariance_restarts += 1

    def predict(self, u: np.ndarray) -> bool:
        """A step without a measurement (a missed tick): ζ and L are zero in the four equations."""
        nx, nu = self.nx, self.nu
        x, P2, P3 = self._x, self._P2, self._P3
        w = self._w
        w[:nx] = x
        w[nx : nx + nu] = u
        np.dot(self.oracle.jacobian_map, w, out=self._m_flat)
        xn = self._x_next
        np.dot(self.A_learned, x, out=xn)
        np.add(xn, np.dot(self.B_learned, u, out=self._tmp_x), out=xn)
        np.add(xn, self.k_learned, out=xn)
        p2n = self._P2n
        np.dot(self.A_learned, P2, out=p2n)
        np.add(p2n, np.dot(self._M, P3, out=self._tmp_p2), out=p2n)
        p3n = self._P3n
        np.dot(P3, P3.T, out=p3n)
        p3n *= -self.delta
        np.add(p3n, P3, out=p3n)
        np.add(p3n, self.Upsilon, out=p3n)
        if not (math.isfinite(float(xn.sum())) and math.isfinite(float(p2n.sum())) and math.isfinite(p3n.sum())):
            return False
        x[:] = xn
        self._P2, self._P2n = p2n, P2
        self._P3, self._P3n = p3n, P3
        return True


__all__ = ["DualEkf", "DualEkfConfig"]
