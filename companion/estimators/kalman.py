"""Per-axis Kalman filter on [p, v, d] for a disturbance estimate (offset-free MPC).

Each NED axis follows ṗ = v, v̇ = u − k v + d, ḋ = noise, with u the acceleration the
controller applied and d the unknown disturbance acceleration (wind force / mass, model
error), discretised exactly at the measurement interval; position and velocity are measured.
This is the disturbance-augmented observer of offset-free MPC (Pannocchia & Rawlings, AIChE J.
2003; Maeder, Borrelli & Morari, Automatica 2009): with d fed to the MPC as an offset the
closed loop has no steady-state error for a constant disturbance.

``disturbance_model = "ramp"`` adds the disturbance's rate to the state, [p, v, d, ḋ] with
d̈ = noise (the internal-model principle: a disturbance model that integrates twice is tracked
without lag when it ramps). A constant-disturbance filter trails a ramp ḋ by ḋ / (its d gain):
measured on seed 003's σ = 0.5 sin(0.1 t) N (ḋ ≤ 0.16 m/s³ on 0.318 kg), that lag left a 1.2–1.7 cm
position bias in every controller while the sine crosses zero.

Two implementations of the same filter (config ``implementation``):

* ``"batched"`` (default): the three axes share F, B, Q, H and R, so predict and update run
  once on stacked (3, 3) states and (3, 3, 3) covariances — about ten numpy calls per tick
  instead of filterpy's ~60, which made the estimator the largest cost of a companion tick
  (measured: 3 filterpy predict+update pairs ≈ 150 µs of a 340 µs tick). The equations are
  filterpy's, Joseph-form covariance update included, and the two agree to 1e-12
  (tests/companion/estimators/test_estimators.py).
* ``"filterpy"``: three filterpy ``KalmanFilter`` objects, the reference (this is the only
  module importing filterpy).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from filterpy.kalman import KalmanFilter

from companion.config_schema import shipped_config
from companion.estimators.base import EstimatorConfigError, EstimatorOutput
from mavlink_bridge.types import ZERO3, Vec3, VehicleState

_LOG = logging.getLogger(__name__)

IMPLEMENTATIONS = ("batched", "filterpy")
DISTURBANCE_MODELS = ("constant", "ramp")


@dataclass(frozen=True, slots=True)
class KalmanConfig:
    """Noise levels (1σ) and model of the disturbance filter (config keys)."""

    position_noise_m: float
    velocity_noise_m_s: float
    accel_noise_m_s2: float
    disturbance_rate_m_s3: float
    disturbance_model: str
    disturbance_accel_rate_m_s4: float
    drag_per_s: float
    max_disturbance_m_s2: float
    max_dt_s: float
    smooth_state: bool
    implementation: str

    def __post_init__(self) -> None:
        if self.implementation not in IMPLEMENTATIONS:
            raise EstimatorConfigError(
                f"kalman.implementation must be one of {IMPLEMENTATIONS}, got {self.implementation!r}"
            )
        if self.disturbance_model not in DISTURBANCE_MODELS:
            raise EstimatorConfigError(
                f"kalman.disturbance_model must be one of {DISTURBANCE_MODELS}, got {self.disturbance_model!r}"
            )
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("smooth_state", "implementation", "disturbance_model"):
                continue
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise EstimatorConfigError(f"kalman.{f.name} must be a finite number, got {value!r}")
            if f.name != "drag_per_s" and value <= 0.0:
                raise EstimatorConfigError(f"kalman.{f.name} must be > 0, got {value!r}")
        if self.drag_per_s < 0.0:
            raise EstimatorConfigError(f"kalman.drag_per_s must be >= 0, got {self.drag_per_s}")


class _BatchedFilters:
    """filterpy's predict/update equations on the three axes at once (rows = N, E, D)."""

    def __init__(self, x0: np.ndarray, p0: np.ndarray, r: np.ndarray) -> None:
        n = x0.shape[1]
        self.x = x0.copy()  # (3 axes, n states)
        self.P = np.broadcast_to(p0, (3, n, n)).copy()
        self._R = r
        self._I = np.eye(n)
        self._pad = np.zeros((3, n, n - 2))

    def predict(self, u: np.ndarray, b: np.ndarray, f: np.ndarray, q: np.ndarray) -> None:
        self.x = self.x @ f.T + u[:, None] * b
        self.P = f @ self.P @ f.T + q

    def update(self, z: np.ndarray) -> None:
        P = self.P
        s = P[:, :2, :2] + self._R
        det = s[:, 0, 0] * s[:, 1, 1] - s[:, 0, 1] * s[:, 1, 0]
        s_inv = np.empty_like(s)
        s_inv[:, 0, 0] = s[:, 1, 1]
        s_inv[:, 1, 1] = s[:, 0, 0]
        s_inv[:, 0, 1] = -s[:, 0, 1]
        s_inv[:, 1, 0] = -s[:, 1, 0]
        s_inv /= det[:, None, None]
        k = P[:, :, :2] @ s_inv  # (3, n, 2)
        y = z - self.x[:, :2]
        self.x = self.x + np.einsum("aij,aj->ai", k, y)
        i_kh = self._I - np.concatenate((k, self._pad), axis=2)
        # Joseph form, as filterpy: P = (I - KH) P (I - KH)^T + K R K^T
        self.P = i_kh @ P @ i_kh.transpose(0, 2, 1) + k @ self._R @ k.transpose(0, 2, 1)


class _FilterpyFilters:
    """Three filterpy ``KalmanFilter`` objects (the reference implementation)."""

    def __init__(self, x0: np.ndarray, p0: np.ndarray, r: np.ndarray, h: np.ndarray) -> None:
        self._filters = []
        n = x0.shape[1]
        for axis in range(3):
            kf = KalmanFilter(dim_x=n, dim_z=2, dim_u=1)
            kf.x = x0[axis].reshape(n, 1).copy()
            kf.P = p0.copy()
            kf.H = h
            kf.R = r
            self._filters.append(kf)

    @property
    def x(self) -> np.ndarray:
        return np.array([kf.x[:, 0] for kf in self._filters])

    def clamp_disturbance(self, dmax: float) -> None:
        for kf in self._filters:
            kf.x[2, 0] = min(max(kf.x[2, 0], -dmax), dmax)

    def predict(self, u: np.ndarray, b: np.ndarray, f: np.ndarray, q: np.ndarray) -> None:
        for axis, kf in enumerate(self._filters):
            kf.predict(u=np.array([[u[axis]]]), B=b.reshape(-1, 1), F=f, Q=q)

    def update(self, z: np.ndarray) -> None:
        for axis, kf in enumerate(self._filters):
            kf.update(z[axis].reshape(2, 1))


class KalmanDisturbanceEstimator:
    """The per-axis [p, v, d] filter on N, E, D; see the module docstring."""

    def __init__(self, config: KalmanConfig | None = None) -> None:
        self.config = config if config is not None else self.default_config()
        c = self.config
        self._R = np.diag([c.position_noise_m**2, c.velocity_noise_m_s**2])
        self._n = 4 if c.disturbance_model == "ramp" else 3
        self._H = np.eye(2, self._n)
        self._cached_dt = math.nan
        self._F = np.eye(self._n)
        self._B = np.zeros(self._n)
        self._Q = np.zeros((self._n, self._n))
        self.failures = 0
        self.reset()

    @classmethod
    def from_config(cls, config: Mapping[str, Any]) -> KalmanDisturbanceEstimator:
        """Build from a config table over ``configs/estimators/kalman.toml``; a bad key is an error naming it."""
        return cls(cls.default_config(**config))

    @staticmethod
    def default_config(**overrides: Any) -> KalmanConfig:
        """``configs/estimators/kalman.toml`` with ``overrides``."""
        return shipped_config(KalmanConfig, "estimators", "kalman", error=EstimatorConfigError, **overrides)

    def reset(self) -> None:
        """Forget the estimate; the next measurement re-initialises the filters."""
        self._filters: _BatchedFilters | _FilterpyFilters | None = None
        self._t_prev = math.nan
        self._last: EstimatorOutput | None = None

    @property
    def disturbance_accel_ned_m_s2(self) -> Vec3:
        """The current disturbance estimate."""
        return self._last.disturbance_accel_ned_m_s2 if self._last is not None else ZERO3

    def _matrices(self, dt: float) -> None:
        if abs(dt - self._cached_dt) < 1e-9:
            return
        c = self.config
        k = c.drag_per_s
        # exact discretisation of ṗ = v, v̇ = −k v + (u + d): e^{−k dt} terms, k → 0 limit
        if k * dt > 1e-6:
            decay = math.exp(-k * dt)
            b_v = (1.0 - decay) / k
            b_p = (dt - b_v) / k
        else:
            decay, b_v, b_p = 1.0, dt, 0.5 * dt * dt
        if self._n == 3:
            self._F = np.array([[1.0, b_v, b_p], [0.0, decay, b_v], [0.0, 0.0, 1.0]])
            self._B = np.array([b_p, b_v, 0.0])
            walk = [0.0, 0.0, (c.disturbance_rate_m_s3**2) * dt]
        else:
            # d(s) = d0 + ḋ s: the ramp reaches v through ∫ e^{−k(dt−s)} s ds = b_p, p through (dt²/2 − b_p)/k
            c_v, c_p = (b_p, (0.5 * dt * dt - b_p) / k) if k * dt > 1e-6 else (0.5 * dt * dt, dt**3 / 6.0)
            self._F = np.array(
                [[1.0, b_v, b_p, c_p], [0.0, decay, b_v, c_v], [0.0, 0.0, 1.0, dt], [0.0, 0.0, 0.0, 1.0]]
            )
            self._B = np.array([b_p, b_v, 0.0, 0.0])
            walk = [0.0, 0.0, (c.disturbance_rate_m_s3**2) * dt, (c.disturbance_accel_rate_m_s4**2) * dt]
        g = self._B
        self._Q = np.outer(g, g) * (c.accel_noise_m_s2**2) + np.diag(walk)
        self._cached_dt = dt

    def _start(self, measured: VehicleState) -> None:
        c = self.config
        p, v = measured.position_ned_m, measured.velocity_ned_m_s
        x0 = np.zeros((3, self._n))
        x0[:, 0], x0[:, 1] = p, v
        prior = [c.position_noise_m**2, c.velocity_noise_m_s**2, c.max_disturbance_m_s2**2]
        # ḋ starts at 0 with the spread of a disturbance that crosses its bound in ~1 s
        p0 = np.diag([*prior, c.max_disturbance_m_s2**2] if self._n == 4 else prior)
        if c.implementation == "filterpy":
            self._filters = _FilterpyFilters(x0, p0, self._R, self._H)
        else:
            self._filters = _BatchedFilters(x0, p0, self._R)

    def update(self, t_s: float, measured: VehicleState, applied_accel_ned_m_s2: Vec3 | None) -> EstimatorOutput:
        """Predict with the applied acceleration over the elapsed time, then fuse p and v."""
        try:
            return self._update(t_s, measured, applied_accel_ned_m_s2)
        except Exception:
            self.failures += 1
            _LOG.warning("disturbance filter failed at t=%.3f s; restarting it", t_s, exc_info=True)
            self.reset()
            return EstimatorOutput(measured)

    def _update(self, t_s: float, measured: VehicleState, applied: Vec3 | None) -> EstimatorOutput:
        p, v = measured.position_ned_m, measured.velocity_ned_m_s
        if not math.isfinite(t_s + sum(p) + sum(v)):
            self.failures += 1
            return self._last if self._last is not None else EstimatorOutput(measured)
        dt = t_s - self._t_prev
        filters = self._filters
        if filters is None or not (0.0 < dt <= self.config.max_dt_s):
            if filters is not None and dt == 0.0 and self._last is not None:
                return self._last
            self._start(measured)
            self._t_prev = t_s
            self._last = EstimatorOutput(measured)
            return self._last
        u = (0.0, 0.0, 0.0) if applied is None or not math.isfinite(sum(applied)) else applied
        self._matrices(dt)
        filters.predict(np.array(u, dtype=float), self._B, self._F, self._Q)
        filters.update(np.array([[p[0], v[0]], [p[1], v[1]], [p[2], v[2]]]))
        dmax = self.config.max_disturbance_m_s2
        if isinstance(filters, _BatchedFilters):
            np.clip(filters.x[:, 2], -dmax, dmax, out=filters.x[:, 2])
        else:
            filters.clamp_disturbance(dmax)
        x = filters.x.tolist()
        if not math.isfinite(sum(x[0]) + sum(x[1]) + sum(x[2])):
            raise FloatingPointError("non-finite filter state")
        self._t_prev = t_s
        state = measured
        if self.config.smooth_state:
            state = VehicleState(
                measured.time_s,
                (x[0][0], x[1][0], x[2][0]),
                (x[0][1], x[1][1], x[2][1]),
                measured.attitude_wxyz,
                measured.body_rates_frd_rad_s,
            )
        self._last = EstimatorOutput(state, (x[0][2], x[1][2], x[2][2]))
        return self._last


__all__ = ["KalmanConfig", "KalmanDisturbanceEstimator"]
