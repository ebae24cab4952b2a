"""Deterministic wind of the SITL plant: constant NED wind + ``1 - cos`` gusts + Dryden turbulence.

Dryden turbulence uses the MIL-F-8785C low-altitude length scales and intensities (:func:`dryden_scales`); its
shaping filters are discretised exactly at the update period and driven by the caller's seeded generator. The
turbulence advances on a fixed grid ``k * update_period_s`` and holds its value in between, so a sample depends
only on ``t_s`` (queried non-decreasing). SciPy is imported when a turbulence filter is built, not with this
module: a vehicle without turbulence (most runs) never pays its ~0.1 s import (issue 15).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mavlink_bridge.types import Vec3
from plant_sitl.parameters.config_tables import ZERO3, checked_table, number_at, vec3_at

_FT = 0.3048


@dataclass(frozen=True, slots=True)
class Gust:
    """A ``1 - cos`` gust: 0 at ``start_s``, ``peak_ned_m_s`` at mid-duration, 0 at the end."""

    start_s: float
    duration_s: float
    peak_ned_m_s: Vec3

    @classmethod
    def from_dict(cls, d: Any, source: str) -> Gust:
        """Parse ``{start_s, duration_s, peak_ned_m_s}``; unknown keys raise ValueError naming source and key."""
        d = checked_table(d, {"start_s", "duration_s", "peak_ned_m_s"}, source)
        return cls(
            number_at(d, "start_s", 0.0, source),
            number_at(d, "duration_s", 1.0, source, 1e-6),
            vec3_at(d, "peak_ned_m_s", source),
        )


@dataclass(frozen=True, slots=True)
class TurbulenceConfig:
    """Dryden turbulence; ``wind_speed_at_6m_m_s`` (W20) sets the intensity, 0 disables it."""

    wind_speed_at_6m_m_s: float = 0.0
    altitude_m: float = 10.0
    airspeed_m_s: float = 0.0  # 0: the mean wind speed, at least 1 m/s (frozen turbulence carried by the wind)
    update_period_s: float = 0.01

    @classmethod
    def from_dict(cls, d: Any, source: str) -> TurbulenceConfig:
        """Parse a turbulence table; unknown keys raise ValueError naming source and key."""
        d = checked_table(d, {f for f in cls.__dataclass_fields__}, source)
        return cls(
            number_at(d, "wind_speed_at_6m_m_s", 0.0, source, 0.0),
            number_at(d, "altitude_m", 10.0, source, 0.0),
            number_at(d, "airspeed_m_s", 0.0, source, 0.0),
            number_at(d, "update_period_s", 0.01, source, 1e-6),
        )


@dataclass(frozen=True, slots=True)
class WindConfig:
    """Mean wind + gusts + turbulence."""

    mean_ned_m_s: Vec3 = ZERO3
    gusts: tuple[Gust, ...] = ()
    turbulence: TurbulenceConfig = field(default_factory=TurbulenceConfig)

    @classmethod
    def from_dict(cls, d: Any, source: str) -> WindConfig:
        """Parse a ``[wind]`` table; unknown keys raise ValueError naming source and key."""
        d = checked_table(d, {"mean_ned_m_s", "gusts", "turbulence"}, source)
        gusts = d.get("gusts", [])
        if not isinstance(gusts, list):
            raise ValueError(f"{source}: key 'gusts' must be an array of tables")
        return cls(
            vec3_at(d, "mean_ned_m_s", source),
            tuple(Gust.from_dict(g, f"{source} gusts[{i}]") for i, g in enumerate(gusts)),
            TurbulenceConfig.from_dict(d.get("turbulence", {}), f"{source} turbulence"),
        )


@dataclass(frozen=True, slots=True)
class WindSample:
    """Wind at one instant, by component (NED, m/s)."""

    mean_ned_m_s: Vec3
    gust_ned_m_s: Vec3
    turbulence_ned_m_s: Vec3
    total_ned_m_s: Vec3


class _ShapingFilter:
    """Exact discretisation of y = H(s) w for continuous white noise of intensity pi (one-sided PSD 1)."""

    def __init__(self, a: np.ndarray, b: np.ndarray, c: np.ndarray, dt: float, rng: np.random.Generator) -> None:
        import scipy.linalg  # first use only (module docstring)

        n = a.shape[0]
        bqb = math.pi * (b @ b.T)
        m = scipy.linalg.expm(np.block([[-a, bqb], [np.zeros((n, n)), a.T]]) * dt)
        self._phi = m[n:, n:].T
        qd = self._phi @ m[:n, n:]
        qd = 0.5 * (qd + qd.T)
        self._chol = np.linalg.cholesky(qd + 1e-15 * np.eye(n))
        self._c = c
        self._rng = rng
        p = scipy.linalg.solve_discrete_lyapunov(self._phi, qd)
        self._x = np.linalg.cholesky(0.5 * (p + p.T) + 1e-15 * np.eye(n)) @ rng.standard_normal(n)

    def step(self) -> float:
        self._x = self._phi @ self._x + self._chol @ self._rng.standard_normal(self._x.shape[0])
        return float(self._c @ self._x)


def dryden_scales(altitude_m: float, wind_speed_at_6m_m_s: float) -> tuple[Vec3, Vec3]:
    """MIL-F-8785C low-altitude turbulence: ((L_u, L_v, L_w) in m, (sigma_u, sigma_v, sigma_w) in m/s)."""
    h = min(max(altitude_m / _FT, 10.0), 1000.0)
    base = 0.177 + 0.000823 * h
    l_uv = h / base**1.2 * _FT
    sigma_w = 0.1 * wind_speed_at_6m_m_s
    sigma_uv = sigma_w / base**0.4
    return (l_uv, l_uv, h * _FT), (sigma_uv, sigma_uv, sigma_w)


class _Dryden:
    def __init__(self, cfg: TurbulenceConfig, mean_ned: Vec3, rng: np.random.Generator) -> None:
        speed = cfg.airspeed_m_s if cfg.airspeed_m_s > 0 else max(math.hypot(*mean_ned), 1.0)
        (lu, lv, lw), (su, sv, sw) = dryden_scales(cfg.altitude_m, cfg.wind_speed_at_6m_m_s)
        dt = cfg.update_period_s
        tu = lu / speed
        self._filters = [
            _ShapingFilter(
                np.array([[-1.0 / tu]]),
                np.array([[1.0]]),
                np.array([su * math.sqrt(2 * lu / (math.pi * speed)) / tu]),
                dt,
                rng,
            )
        ]
        for length, sigma in ((lv, sv), (lw, sw)):
            t = length / speed
            k = sigma * math.sqrt(length / (math.pi * speed)) / t**2
            a = np.array([[0.0, 1.0], [-1.0 / t**2, -2.0 / t]])
            self._filters.append(
                _ShapingFilter(a, np.array([[0.0], [1.0]]), np.array([k, k * math.sqrt(3) * t]), dt, rng)
            )
        heading = math.atan2(mean_ned[1], mean_ned[0]) if math.hypot(mean_ned[0], mean_ned[1]) > 0 else 0.0
        self._c, self._s = math.cos(heading), math.sin(heading)
        self._period = dt
        self._k = -1
        self._value: Vec3 = ZERO3

    def at(self, t_s: float) -> Vec3:
        target = math.floor(t_s / self._period + 1e-9)
        while self._k < target:
            u, v, w = (f.step() for f in self._filters)
            self._value = (self._c * u - self._s * v, self._s * u + self._c * v, -w)
            self._k += 1
        return self._value


class WindModel:
    """Constant wind + ``1 - cos`` gusts + Dryden turbulence, deterministic for a seed."""

    def __init__(self, config: WindConfig, rng: np.random.Generator) -> None:
        self.config = config
        turb = config.turbulence
        self._dryden = _Dryden(turb, config.mean_ned_m_s, rng) if turb.wind_speed_at_6m_m_s > 0 else None

    def sample(self, t_s: float) -> WindSample:
        """Wind at time ``t_s`` (query with non-decreasing times)."""
        gust = [0.0, 0.0, 0.0]
        for g in self.config.gusts:
            if g.start_s <= t_s <= g.start_s + g.duration_s:
                shape = 0.5 * (1.0 - math.cos(2.0 * math.pi * (t_s - g.start_s) / g.duration_s))
                for i in range(3):
                    gust[i] += shape * g.peak_ned_m_s[i]
        turb = self._dryden.at(t_s) if self._dryden is not None else ZERO3
        mean = self.config.mean_ned_m_s
        total = (mean[0] + gust[0] + turb[0], mean[1] + gust[1] + turb[1], mean[2] + gust[2] + turb[2])
        return WindSample(mean, (gust[0], gust[1], gust[2]), turb, total)


__all__ = ["Gust", "TurbulenceConfig", "WindConfig", "WindModel", "WindSample", "dryden_scales"]
