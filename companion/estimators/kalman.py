"""Per-axis Kalman filter on [p, v, d] for a disturbance estimate (offset-free MPC).

Each NED axis follows ṗ = v, v̇ = u − k v + d, ḋ = noise, with u the acceleration the
controller applied and d the unknown disturbance acceleration (wind force / mass, model
error), discretised exactly at the measurement interval; position and velocity are measured.
This is the disturbance-augmented observer of offset-free MPC (Pannocchia & Rawlings, AIChE J.
2003; Maeder, Borrelli & Morari, Automatica 2009): with d fed to the MPC as an offset the
closed loop has no steady-state error for a constant disturbance. The filter itself is
filterpy's ``KalmanFilter`` (the only module importing filterpy).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from filterpy.kalman import KalmanFilter

from companion.estimators import EstimatorConfigError, EstimatorOutput
from mavlink_bridge.types import ZERO3, Vec3, VehicleState

_LOG = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class KalmanConfig:
    """Noise levels (1σ) and model of the disturbance filter (config keys)."""

    position_noise_m: float = 0.02
    velocity_noise_m_s: float = 0.05
    accel_noise_m_s2: float = 0.5
    disturbance_rate_m_s3: float = 0.5
    drag_per_s: float = 0.0
    max_disturbance_m_s2: float = 5.0
    max_dt_s: float = 0.5
    smooth_state: bool = False

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name != "smooth_state" and not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise EstimatorConfigError(f"kalman.{f.name} must be a finite number, got {value!r}")
            if f.name != "smooth_state" and f.name != "drag_per_s" and value <= 0.0:
                raise EstimatorConfigError(f"kalman.{f.name} must be > 0, got {value!r}")
        if self.drag_per_s < 0.0:
            raise EstimatorConfigError(f"kalman.drag_per_s must be >= 0, got {self.drag_per_s}")


class KalmanDisturbanceEstimator:
    """Three filterpy filters (N, E, D) on [p, v, d]; see the module docstring."""

    def __init__(self, config: KalmanConfig | None = None) -> None:
        self.config = config if config is not None else KalmanConfig()
        c = self.config
        self._R = np.diag([c.position_noise_m**2, c.velocity_noise_m_s**2])
        self._H = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
        self._cached_dt = math.nan
        self._F = np.eye(3)
        self._B = np.zeros((3, 1))
        self._Q = np.zeros((3, 3))
        self.failures = 0
        self.reset()

    @classmethod
    def from_config(cls, config: Mapping[str, Any]) -> KalmanDisturbanceEstimator:
        """Build from a config table; unknown keys are errors naming the key."""
        allowed = {f.name for f in fields(KalmanConfig)}
        for key in config:
            if key not in allowed:
                raise EstimatorConfigError(f"kalman: unknown key {key!r}; expected one of {sorted(allowed)}")
        return cls(KalmanConfig(**dict(config)))

    def reset(self) -> None:
        """Forget the estimate; the next measurement re-initialises the filters."""
        self._filters: list[KalmanFilter] | None = None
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
        self._F = np.array([[1.0, b_v, b_p], [0.0, decay, b_v], [0.0, 0.0, 1.0]])
        self._B = np.array([[b_p], [b_v], [0.0]])
        g = self._B[:, 0]
        self._Q = np.outer(g, g) * (c.accel_noise_m_s2**2) + np.diag([0.0, 0.0, (c.disturbance_rate_m_s3**2) * dt])
        self._cached_dt = dt

    def _start(self, measured: VehicleState) -> None:
        filters = []
        c = self.config
        for axis in range(3):
            kf = KalmanFilter(dim_x=3, dim_z=2, dim_u=1)
            kf.x = np.array([[measured.position_ned_m[axis]], [measured.velocity_ned_m_s[axis]], [0.0]])
            kf.P = np.diag([c.position_noise_m**2, c.velocity_noise_m_s**2, c.max_disturbance_m_s2**2])
            kf.H = self._H
            kf.R = self._R
            filters.append(kf)
        self._filters = filters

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
        if self._filters is None or not (0.0 < dt <= self.config.max_dt_s):
            if self._filters is not None and dt == 0.0 and self._last is not None:
                return self._last
            self._start(measured)
            self._t_prev = t_s
            self._last = EstimatorOutput(measured)
            return self._last
        u = (0.0, 0.0, 0.0) if applied is None or not math.isfinite(sum(applied)) else applied
        self._matrices(dt)
        dmax = self.config.max_disturbance_m_s2
        d = [0.0, 0.0, 0.0]
        pos = [0.0, 0.0, 0.0]
        vel = [0.0, 0.0, 0.0]
        assert self._filters is not None
        for axis, kf in enumerate(self._filters):
            kf.predict(u=np.array([[u[axis]]]), B=self._B, F=self._F, Q=self._Q)
            kf.update(np.array([[p[axis]], [v[axis]]]))
            kf.x[2, 0] = min(max(kf.x[2, 0], -dmax), dmax)
            pos[axis], vel[axis], d[axis] = (float(kf.x[0, 0]), float(kf.x[1, 0]), float(kf.x[2, 0]))
        self._t_prev = t_s
        state = measured
        if self.config.smooth_state:
            state = VehicleState(
                measured.time_s,
                (pos[0], pos[1], pos[2]),
                (vel[0], vel[1], vel[2]),
                measured.attitude_wxyz,
                measured.body_rates_frd_rad_s,
            )
        self._last = EstimatorOutput(state, (d[0], d[1], d[2]))
        return self._last


__all__ = ["KalmanConfig", "KalmanDisturbanceEstimator"]
