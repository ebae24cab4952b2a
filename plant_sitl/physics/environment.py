"""Deterministic environment of the SITL plant: wind, disturbances, sensor noise and battery.

* :class:`WindModel` (:mod:`plant_sitl.physics.wind`): constant NED wind + ``1 - cos`` gusts + Dryden turbulence
  (MIL-F-8785C low-altitude scales and intensities; shaping filters discretised exactly at the update period, seeded).
* :class:`DisturbanceModel`: the bounded random force/torque of seed 003 section 4.1, per axis
  ``a sin(w t + phi) + N(0, sigma^2)`` clipped to a bound (``sigma_1 = 0.5 sin(0.1 t) + N(0, 0.1)``).
  Forces are NED (seed 003's ``D`` enters ``m dV/dt`` in the inertial frame), torques FRD.
* :class:`SensorNoise`: Gaussian noise on what the vehicle *reports*, never on the truth.
* :class:`Battery` (:mod:`plant_sitl.physics.battery`): LiPo voltage from consumed charge; current from rotor
  aerodynamic power ``sum k_m w^3``.

Everything random draws from its own stream of ``numpy.random.SeedSequence(seed)``, so one seed gives the
same sequence whatever else is sampled. Time-driven models advance on a fixed grid ``k * update_period_s``
and hold their value in between, so the result depends only on ``t_s`` (queried non-decreasing).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from plant_sitl.parameters.config_tables import checked_table, number_at
from plant_sitl.physics.airframe import Airframe
from plant_sitl.physics.battery import Battery, BatteryStatus
from plant_sitl.physics.kernel import CALM, EnvironmentInputs, PlantState
from plant_sitl.physics.wind import Gust, TurbulenceConfig, WindConfig, WindModel, WindSample, dryden_scales

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class AxisDisturbance:
    """One axis of seed 003's bounded disturbance: ``amplitude sin(w t + phase) + N(0, noise_std^2)``, clipped."""

    amplitude: float = 0.0
    angular_frequency_rad_s: float = 0.0
    phase_rad: float = 0.0
    noise_std: float = 0.0
    bound: float = math.inf

    @classmethod
    def from_dict(cls, d: Any, source: str) -> AxisDisturbance:
        """Parse one axis; unknown keys raise ValueError naming source and key."""
        d = checked_table(d, {f for f in cls.__dataclass_fields__}, source)
        return cls(
            number_at(d, "amplitude", 0.0, source),
            number_at(d, "angular_frequency_rad_s", 0.0, source),
            number_at(d, "phase_rad", 0.0, source),
            number_at(d, "noise_std", 0.0, source, 0.0),
            number_at(d, "bound", math.inf, source, 0.0),
        )


_AXES = ("x", "y", "z")
_NO_AXES = (AxisDisturbance(), AxisDisturbance(), AxisDisturbance())


def _axes(d: Any, source: str) -> tuple[AxisDisturbance, AxisDisturbance, AxisDisturbance]:
    d = checked_table(d, set(_AXES), source)
    x, y, z = (AxisDisturbance.from_dict(d.get(a, {}), f"{source}.{a}") for a in _AXES)
    return (x, y, z)


@dataclass(frozen=True, slots=True)
class DisturbanceConfig:
    """Force (NED, N) and torque (FRD, N m) disturbance per axis; the noise is redrawn every update period."""

    force_ned_n: tuple[AxisDisturbance, AxisDisturbance, AxisDisturbance] = _NO_AXES
    torque_frd_n_m: tuple[AxisDisturbance, AxisDisturbance, AxisDisturbance] = _NO_AXES
    update_period_s: float = 0.01

    @classmethod
    def from_dict(cls, d: Any, source: str) -> DisturbanceConfig:
        """Parse ``[disturbance]`` with ``force_ned_n.{x,y,z}`` / ``torque_frd_n_m.{x,y,z}`` sub-tables."""
        d = checked_table(d, {"force_ned_n", "torque_frd_n_m", "update_period_s"}, source)
        return cls(
            _axes(d.get("force_ned_n", {}), f"{source} force_ned_n"),
            _axes(d.get("torque_frd_n_m", {}), f"{source} torque_frd_n_m"),
            number_at(d, "update_period_s", 0.01, source, 1e-6),
        )


@dataclass(frozen=True, slots=True)
class DisturbanceSample:
    """Disturbance at one instant."""

    force_ned_n: Vec3
    torque_frd_n_m: Vec3


class DisturbanceModel:
    """Bounded random disturbances of seed 003, deterministic for a seed."""

    def __init__(self, config: DisturbanceConfig, rng: np.random.Generator) -> None:
        self.config = config
        self._axes = config.force_ned_n + config.torque_frd_n_m
        self._rng = rng
        self._k = -1
        self._noise = [0.0] * 6

    def sample(self, t_s: float) -> DisturbanceSample:
        """Disturbance at ``t_s`` (query with non-decreasing times); never exceeds each axis' bound."""
        target = math.floor(t_s / self.config.update_period_s + 1e-9)
        while self._k < target:
            draws = self._rng.standard_normal(6)
            self._noise = [a.noise_std * float(n) for a, n in zip(self._axes, draws, strict=True)]
            self._k += 1
        v = [
            min(max(a.amplitude * math.sin(a.angular_frequency_rad_s * t_s + a.phase_rad) + n, -a.bound), a.bound)
            for a, n in zip(self._axes, self._noise, strict=True)
        ]
        return DisturbanceSample((v[0], v[1], v[2]), (v[3], v[4], v[5]))


@dataclass(frozen=True, slots=True)
class SensorNoiseConfig:
    """Standard deviations of the reported state (0 = exact)."""

    position_m: float = 0.0
    velocity_m_s: float = 0.0
    attitude_rad: float = 0.0
    gyro_rad_s: float = 0.0
    accel_m_s2: float = 0.0

    @classmethod
    def from_dict(cls, d: Any, source: str) -> SensorNoiseConfig:
        """Parse ``[sensor_noise]``; unknown keys raise ValueError naming source and key."""
        d = checked_table(d, {f for f in cls.__dataclass_fields__}, source)
        return cls(**{k: number_at(d, k, 0.0, source, 0.0) for k in cls.__dataclass_fields__})


class SensorNoise:
    """Adds Gaussian noise to a :class:`PlantState` for reporting (the truth is untouched)."""

    _BLOCK = 256
    """Samples drawn per generator call: ``standard_normal(15 * k)`` is the same stream as k calls of 15."""

    def __init__(self, config: SensorNoiseConfig, rng: np.random.Generator) -> None:
        self.config = config
        self._rng = rng
        self._silent = all(getattr(config, k) == 0.0 for k in config.__dataclass_fields__)
        self._buffer: list[float] = []
        self._next = 0

    def _draws(self) -> int:
        """Index of this sample's 15 standard normals in the buffer (refilled ``_BLOCK`` samples at a time)."""
        i = self._next
        if i + 15 > len(self._buffer):
            self._buffer = self._rng.standard_normal(15 * self._BLOCK).tolist()  # Python floats
            i = 0
        self._next = i + 15
        return i

    def apply(self, state: PlantState) -> PlantState:
        """A noisy copy of ``state``: position, velocity, attitude (small random rotation), gyro, accel."""
        if self._silent:
            return state
        c = self.config
        i, n = self._draws(), self._buffer
        p, v = state.position_ned_m, state.velocity_ned_m_s
        g, f = state.body_rates_frd_rad_s, state.specific_force_frd_m_s2
        sp, sv, sg, sf = c.position_m, c.velocity_m_s, c.gyro_rad_s, c.accel_m_s2
        half = 0.5 * c.attitude_rad
        rx, ry, rz = half * n[i + 6], half * n[i + 7], half * n[i + 8]
        w, x, y, z = state.attitude_wxyz
        q = (
            w - x * rx - y * ry - z * rz,
            x + w * rx + y * rz - z * ry,
            y + w * ry - x * rz + z * rx,
            z + w * rz + x * ry - y * rx,
        )
        norm = math.sqrt(sum(e * e for e in q))
        return PlantState(
            state.time_s,
            (p[0] + sp * n[i], p[1] + sp * n[i + 1], p[2] + sp * n[i + 2]),
            (v[0] + sv * n[i + 3], v[1] + sv * n[i + 4], v[2] + sv * n[i + 5]),
            (q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm),
            (g[0] + sg * n[i + 9], g[1] + sg * n[i + 10], g[2] + sg * n[i + 11]),
            state.rotor_speeds_rad_s,
            state.motor_commands,
            (f[0] + sf * n[i + 12], f[1] + sf * n[i + 13], f[2] + sf * n[i + 14]),
            state.on_ground,
        )


@dataclass(frozen=True, slots=True)
class EnvironmentConfig:
    """A scenario's environment (``[environment]`` of a scenario TOML)."""

    wind: WindConfig = field(default_factory=WindConfig)
    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    sensor_noise: SensorNoiseConfig = field(default_factory=SensorNoiseConfig)
    seed: int = 0

    @classmethod
    def from_dict(cls, d: Any, source: str) -> EnvironmentConfig:
        """Parse ``{wind, disturbance, sensor_noise, seed}``; unknown keys raise ValueError naming source and key."""
        d = checked_table(d, {"wind", "disturbance", "sensor_noise", "seed"}, source)
        seed = d.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ValueError(f"{source}: key 'seed' must be a non-negative integer, got {seed!r}")
        return cls(
            WindConfig.from_dict(d.get("wind", {}), f"{source} wind"),
            DisturbanceConfig.from_dict(d.get("disturbance", {}), f"{source} disturbance"),
            SensorNoiseConfig.from_dict(d.get("sensor_noise", {}), f"{source} sensor_noise"),
            seed,
        )


class Environment:
    """Wind, disturbances, sensor noise and battery for one run, each on its own seeded random stream."""

    def __init__(self, config: EnvironmentConfig, airframe: Airframe, seed: int | None = None) -> None:
        streams = np.random.SeedSequence(config.seed if seed is None else seed).spawn(3)
        rng_wind, rng_dist, rng_sensor = (np.random.default_rng(s) for s in streams)
        self.config = config
        self.wind = WindModel(config.wind, rng_wind)
        self.disturbance = DisturbanceModel(config.disturbance, rng_dist)
        self.sensor_noise = SensorNoise(config.sensor_noise, rng_sensor)
        self.battery = Battery.for_airframe(airframe)
        self._calm = config.wind == WindConfig() and config.disturbance == DisturbanceConfig()

    def inputs(self, t_s: float) -> EnvironmentInputs:
        """Kernel inputs (wind + disturbances) to hold from ``t_s`` over the next steps."""
        if self._calm:
            return CALM
        d = self.disturbance.sample(t_s)
        return EnvironmentInputs(self.wind.sample(t_s).total_ned_m_s, d.force_ned_n, d.torque_frd_n_m)


__all__ = [
    "AxisDisturbance",
    "Battery",
    "BatteryStatus",
    "DisturbanceConfig",
    "DisturbanceModel",
    "DisturbanceSample",
    "Environment",
    "EnvironmentConfig",
    "Gust",
    "SensorNoise",
    "SensorNoiseConfig",
    "TurbulenceConfig",
    "WindConfig",
    "WindModel",
    "WindSample",
    "dryden_scales",
]
