"""The ball observer of seed 002 §III-B and §VI-D: a Luenberger observer with a quadratic-drag prediction.

State per NED axis: position and velocity. Prediction step (seed 002, the discrete update
``x_b⁺ = F_b(x_b)``)::

    v⁺ = v + Δt (g e_D − k_D |v| v),    p⁺ = p + Δt v + ½ Δt² g e_D,    k_D = ρ C_D A / (2 m)

("we neglect the small contribution of the drag force to the position update"); correction step
linear, ``x̂ = x̄ + L (y − C x̄)`` with one fixed gain ``L = [l_p, l_v]`` per axis. The paper does not
give L; here it is the steady-state Kalman gain of the per-axis double integrator for the stated
measurement noise and a white acceleration uncertainty (which covers the Magnus force the model
neglects) — a fixed gain, so the estimator is a Luenberger observer (error dynamics
``(I − L C) A_b`` are stable; test_ball_observer checks the eigenvalues).

As in the paper: the velocity estimate is initialised by a finite difference of the first two
measurements ("to speed up the observer's convergence"), and the estimate is *ready* for
prediction once ``min_measurements`` (20) have been processed. Measurement times come from the
feed's time stamps; a gap longer than one period is predicted in steps of at most one period.
In flight, :meth:`BallObserver.update` never raises: stale or non-finite samples are counted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from companion.config_schema import shipped_config
from companion.estimators.base import EstimatorConfigError
from mavlink_bridge.types import Vec3

GRAVITY_M_S2 = 9.80665
AIR_DENSITY_KG_M3 = 1.204


@dataclass(frozen=True, slots=True)
class BallModel:
    """The observer's ball: gravity and quadratic drag (no Magnus, no buoyancy, as in seed 002)."""

    mass_kg: float
    diameter_m: float
    drag_coefficient: float
    air_density_kg_m3: float
    gravity_m_s2: float

    @staticmethod
    def shipped(**overrides: Any) -> BallModel:
        """``configs/estimators/ball_observer.toml``'s ``[model]`` with ``overrides``."""
        error = EstimatorConfigError
        return shipped_config(BallModel, "estimators", "ball_observer", "model", error=error, **overrides)

    @property
    def drag_per_m(self) -> float:
        """k_D = ρ C_D A / (2 m) (1/m)."""
        area = math.pi * self.diameter_m**2 / 4.0
        return self.air_density_kg_m3 * self.drag_coefficient * area / (2.0 * self.mass_kg)


def predict_step(p: Vec3, v: Vec3, dt_s: float, g: float, k_drag: float) -> tuple[Vec3, Vec3]:
    """The paper's discrete ball update F_b over dt_s (plain floats: it runs ~10⁵ times a second)."""
    vn, ve, vd = v
    c = dt_s * k_drag * math.sqrt(vn * vn + ve * ve + vd * vd)
    p_new = (p[0] + dt_s * vn, p[1] + dt_s * ve, p[2] + dt_s * vd + 0.5 * dt_s * dt_s * g)
    return p_new, (vn - c * vn, ve - c * ve, vd - c * vd + dt_s * g)


@dataclass(frozen=True, slots=True)
class ObserverConfig:
    """Observer tuning.

    Attributes:
        model: The ball model used for prediction.
        noise_std_m: Measurement noise per axis (the feed's, ~1 mm for Vicon).
        accel_std_m_s2: Unmodelled acceleration (Magnus, drag error) the gain allows for.
        nominal_dt_s: The feed's sample period (120 Hz).
        min_measurements: Measurements before the estimate is used for prediction (paper: 20).
        max_gap_s: A larger gap between samples starts a new track.
    """

    model: BallModel
    noise_std_m: float
    accel_std_m_s2: float
    nominal_dt_s: float
    min_measurements: int
    max_gap_s: float

    @staticmethod
    def shipped(**overrides: Any) -> ObserverConfig:
        """``configs/estimators/ball_observer.toml`` (the one source of the defaults) with ``overrides``."""
        return shipped_config(ObserverConfig, "estimators", "ball_observer", error=EstimatorConfigError, **overrides)

    def gain(self) -> tuple[float, float]:
        """The fixed correction gain (l_p, l_v): steady-state Kalman gain of one axis."""
        dt = self.nominal_dt_s
        a = np.array([[1.0, dt], [0.0, 1.0]])
        c = np.array([[1.0, 0.0]])
        gamma = np.array([[0.5 * dt * dt], [dt]])
        q = gamma @ gamma.T * self.accel_std_m_s2**2
        r = np.array([[self.noise_std_m**2]])
        p = scipy.linalg.solve_discrete_are(a.T, c.T, q, r)  # a-priori covariance
        k = p @ c.T @ np.linalg.inv(c @ p @ c.T + r)
        return float(k[0, 0]), float(k[1, 0])


@dataclass(frozen=True, slots=True)
class BallEstimate:
    """The observer's state at the time of its latest measurement."""

    time_s: float
    position_ned_m: Vec3
    velocity_ned_m_s: Vec3
    measurements: int
    ready: bool


@dataclass(slots=True)
class ObserverCounters:
    """Samples the observer refused."""

    stale: int = 0
    non_finite: int = 0
    tracks: int = 0


class BallObserver:
    """Luenberger observer of the ball's position and velocity from position measurements."""

    def __init__(self, config: ObserverConfig | None = None) -> None:
        self.config = config or ObserverConfig.shipped()
        self._l_p, self._l_v = self.config.gain()
        self._g = self.config.model.gravity_m_s2
        self._k = self.config.model.drag_per_m
        self.counters = ObserverCounters()
        self.reset()

    def reset(self) -> None:
        """Forget the track (the next measurement starts a new one)."""
        self._p: Vec3 = (0.0, 0.0, 0.0)
        self._v: Vec3 = (0.0, 0.0, 0.0)
        self._t = -math.inf
        self._n = 0
        self._estimate: BallEstimate | None = None

    @property
    def estimate(self) -> BallEstimate | None:
        """The latest estimate (None before two measurements)."""
        return self._estimate

    @property
    def ready(self) -> bool:
        """True once ``min_measurements`` have been processed."""
        return self._estimate is not None and self._estimate.ready

    def update(self, time_s: float, position_ned_m: Vec3) -> BallEstimate | None:
        """Process one measurement; returns the estimate (None while initialising). Never raises."""
        try:
            y = (float(position_ned_m[0]), float(position_ned_m[1]), float(position_ned_m[2]))
            t = float(time_s)
        except (TypeError, ValueError, IndexError):
            self.counters.non_finite += 1
            return self._estimate
        if not (math.isfinite(t) and all(math.isfinite(x) for x in y)):
            self.counters.non_finite += 1
            return self._estimate
        if t <= self._t:
            self.counters.stale += 1
            return self._estimate
        if self._n and t - self._t > self.config.max_gap_s:
            self.reset()
        if self._n == 0:
            self.counters.tracks += 1
            self._p, self._t, self._n = y, t, 1
            return None
        dt = t - self._t
        if self._n == 1:
            # finite-difference velocity from two successive measurements (seed 002 §VI-D)
            self._v = ((y[0] - self._p[0]) / dt, (y[1] - self._p[1]) / dt, (y[2] - self._p[2]) / dt)
            self._p = y
        else:
            p, v = self._p, self._v
            steps = max(1, math.ceil(dt / self.config.nominal_dt_s - 1e-9))
            h = dt / steps
            for _ in range(steps):
                p, v = predict_step(p, v, h, self._g, self._k)
            lp, lv = self._l_p, self._l_v
            e = (y[0] - p[0], y[1] - p[1], y[2] - p[2])
            self._p = (p[0] + lp * e[0], p[1] + lp * e[1], p[2] + lp * e[2])
            self._v = (v[0] + lv * e[0], v[1] + lv * e[1], v[2] + lv * e[2])
        self._t = t
        self._n += 1
        self._estimate = BallEstimate(t, self._p, self._v, self._n, self._n >= self.config.min_measurements)
        return self._estimate


__all__ = [
    "BallEstimate",
    "BallModel",
    "BallObserver",
    "ObserverConfig",
    "ObserverCounters",
    "predict_step",
]
