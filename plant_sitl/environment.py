"""Deterministic environment of the SITL plant: wind, disturbances, sensor noise and battery.

* :class:`WindModel`: constant NED wind + ``1 - cos`` gusts + Dryden turbulence (MIL-F-8785C low-altitude
  scales and intensities; shaping filters discretised exactly at the update period, seeded).
* :class:`DisturbanceModel`: the bounded random force/torque of seed 003 section 4.1, per axis
  ``a sin(w t + phi) + N(0, sigma^2)`` clipped to a bound (``sigma_1 = 0.5 sin(0.1 t) + N(0, 0.1)``).
  Forces are NED (seed 003's ``D`` enters ``m dV/dt`` in the inertial frame), torques FRD.
* :class:`SensorNoise`: Gaussian noise on what the vehicle *reports*, never on the truth.
* :class:`Battery`: LiPo voltage from consumed charge; current from rotor aerodynamic power ``sum k_m w^3``.

Everything random draws from its own stream of ``numpy.random.SeedSequence(seed)``, so one seed gives the
same sequence whatever else is sampled. Time-driven models advance on a fixed grid ``k * update_period_s``
and hold their value in between, so the result depends only on ``t_s`` (queried non-decreasing).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg

from plant_sitl.airframe import Airframe, BatteryParams
from plant_sitl.kernel import CALM, EnvironmentInputs, PlantState

Vec3 = tuple[float, float, float]
_ZERO3: Vec3 = (0.0, 0.0, 0.0)
_FT = 0.3048


def _keys(d: Any, allowed: set[str], source: str) -> dict[str, Any]:
    if not isinstance(d, dict):
        raise ValueError(f"{source}: expected a table, got {d!r}")
    for key in d:
        if key not in allowed:
            raise ValueError(f"{source}: unknown key {key!r}")
    return d


def _num(d: dict[str, Any], key: str, default: float, source: str, minimum: float = -math.inf) -> float:
    v = d.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int | float) or math.isnan(v) or v < minimum:
        raise ValueError(f"{source}: key {key!r} must be a number >= {minimum}, got {v!r}")
    return float(v)


def _vec3(d: dict[str, Any], key: str, source: str) -> Vec3:
    v = d.get(key, list(_ZERO3))
    if (
        not isinstance(v, list | tuple)
        or len(v) != 3
        or any(isinstance(x, bool) or not isinstance(x, int | float) for x in v)
    ):
        raise ValueError(f"{source}: key {key!r} must be 3 numbers, got {v!r}")
    return (float(v[0]), float(v[1]), float(v[2]))


@dataclass(frozen=True, slots=True)
class Gust:
    """A ``1 - cos`` gust: 0 at ``start_s``, ``peak_ned_m_s`` at mid-duration, 0 at the end."""

    start_s: float
    duration_s: float
    peak_ned_m_s: Vec3

    @classmethod
    def from_dict(cls, d: Any, source: str) -> Gust:
        """Parse ``{start_s, duration_s, peak_ned_m_s}``; unknown keys raise ValueError naming source and key."""
        d = _keys(d, {"start_s", "duration_s", "peak_ned_m_s"}, source)
        return cls(
            _num(d, "start_s", 0.0, source), _num(d, "duration_s", 1.0, source, 1e-6), _vec3(d, "peak_ned_m_s", source)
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
        d = _keys(d, {f for f in cls.__dataclass_fields__}, source)
        return cls(
            _num(d, "wind_speed_at_6m_m_s", 0.0, source, 0.0),
            _num(d, "altitude_m", 10.0, source, 0.0),
            _num(d, "airspeed_m_s", 0.0, source, 0.0),
            _num(d, "update_period_s", 0.01, source, 1e-6),
        )


@dataclass(frozen=True, slots=True)
class WindConfig:
    """Mean wind + gusts + turbulence."""

    mean_ned_m_s: Vec3 = _ZERO3
    gusts: tuple[Gust, ...] = ()
    turbulence: TurbulenceConfig = field(default_factory=TurbulenceConfig)

    @classmethod
    def from_dict(cls, d: Any, source: str) -> WindConfig:
        """Parse a ``[wind]`` table; unknown keys raise ValueError naming source and key."""
        d = _keys(d, {"mean_ned_m_s", "gusts", "turbulence"}, source)
        gusts = d.get("gusts", [])
        if not isinstance(gusts, list):
            raise ValueError(f"{source}: key 'gusts' must be an array of tables")
        return cls(
            _vec3(d, "mean_ned_m_s", source),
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
        self._value: Vec3 = _ZERO3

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
        turb = self._dryden.at(t_s) if self._dryden is not None else _ZERO3
        mean = self.config.mean_ned_m_s
        total = (mean[0] + gust[0] + turb[0], mean[1] + gust[1] + turb[1], mean[2] + gust[2] + turb[2])
        return WindSample(mean, (gust[0], gust[1], gust[2]), turb, total)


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
        d = _keys(d, {f for f in cls.__dataclass_fields__}, source)
        return cls(
            _num(d, "amplitude", 0.0, source),
            _num(d, "angular_frequency_rad_s", 0.0, source),
            _num(d, "phase_rad", 0.0, source),
            _num(d, "noise_std", 0.0, source, 0.0),
            _num(d, "bound", math.inf, source, 0.0),
        )


_AXES = ("x", "y", "z")
_NO_AXES = (AxisDisturbance(), AxisDisturbance(), AxisDisturbance())


def _axes(d: Any, source: str) -> tuple[AxisDisturbance, AxisDisturbance, AxisDisturbance]:
    d = _keys(d, set(_AXES), source)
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
        d = _keys(d, {"force_ned_n", "torque_frd_n_m", "update_period_s"}, source)
        return cls(
            _axes(d.get("force_ned_n", {}), f"{source} force_ned_n"),
            _axes(d.get("torque_frd_n_m", {}), f"{source} torque_frd_n_m"),
            _num(d, "update_period_s", 0.01, source, 1e-6),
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
        d = _keys(d, {f for f in cls.__dataclass_fields__}, source)
        return cls(**{k: _num(d, k, 0.0, source, 0.0) for k in cls.__dataclass_fields__})


class SensorNoise:
    """Adds Gaussian noise to a :class:`PlantState` for reporting (the truth is untouched)."""

    def __init__(self, config: SensorNoiseConfig, rng: np.random.Generator) -> None:
        self.config = config
        self._rng = rng
        self._silent = all(getattr(config, k) == 0.0 for k in config.__dataclass_fields__)

    def apply(self, state: PlantState) -> PlantState:
        """A noisy copy of ``state``: position, velocity, attitude (small random rotation), gyro, accel."""
        if self._silent:
            return state
        c = self.config
        n = self._rng.standard_normal(15)

        def add(v: tuple[float, ...], sigma: float, i: int) -> Vec3:
            return (v[0] + sigma * float(n[i]), v[1] + sigma * float(n[i + 1]), v[2] + sigma * float(n[i + 2]))

        rx, ry, rz = (0.5 * c.attitude_rad * float(x) for x in n[6:9])
        w, x, y, z = state.attitude_wxyz
        q = (
            w - x * rx - y * ry - z * rz,
            x + w * rx + y * rz - z * ry,
            y + w * ry - x * rz + z * rx,
            z + w * rz + x * ry - y * rx,
        )
        norm = math.sqrt(sum(v * v for v in q))
        return PlantState(
            time_s=state.time_s,
            position_ned_m=add(state.position_ned_m, c.position_m, 0),
            velocity_ned_m_s=add(state.velocity_ned_m_s, c.velocity_m_s, 3),
            attitude_wxyz=(q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm),
            body_rates_frd_rad_s=add(state.body_rates_frd_rad_s, c.gyro_rad_s, 9),
            rotor_speeds_rad_s=state.rotor_speeds_rad_s,
            motor_commands=state.motor_commands,
            specific_force_frd_m_s2=add(state.specific_force_frd_m_s2, c.accel_m_s2, 12),
            on_ground=state.on_ground,
        )


@dataclass(frozen=True, slots=True)
class BatteryStatus:
    """What BATTERY_STATUS / SYS_STATUS report."""

    voltage_v: float
    current_a: float
    remaining_fraction: float
    consumed_mah: float


class Battery:
    """LiPo: open-circuit voltage linear in charge, sag ``I R``; current from rotor power ``sum k_m w^3 / eta``."""

    def __init__(self, params: BatteryParams, torque_coefficient_n_m_s2: float) -> None:
        self.params = params
        self._k_m = torque_coefficient_n_m_s2
        self._consumed_mah = 0.0
        self.status = self._status(0.0)

    @classmethod
    def for_airframe(cls, airframe: Airframe) -> Battery:
        """The airframe's battery, fed by its rotors."""
        return cls(airframe.battery, airframe.rotor.torque_coefficient_n_m_s2)

    def _status(self, current_a: float) -> BatteryStatus:
        p = self.params
        soc = max(0.0, 1.0 - self._consumed_mah / p.capacity_mah)
        ocv = p.cells * (p.empty_cell_voltage_v + (p.full_cell_voltage_v - p.empty_cell_voltage_v) * soc)
        return BatteryStatus(max(0.0, ocv - p.internal_resistance_ohm * current_a), current_a, soc, self._consumed_mah)

    def update(self, dt_s: float, rotor_speeds_rad_s: tuple[float, ...]) -> BatteryStatus:
        """Draw current for ``dt_s`` at the given rotor speeds; returns the new status."""
        p = self.params
        power_w = sum(self._k_m * abs(w) ** 3 for w in rotor_speeds_rad_s) / p.propulsion_efficiency
        ocv = self._status(0.0).voltage_v
        r = p.internal_resistance_ohm
        disc = ocv * ocv - 4.0 * r * power_w
        i_prop = power_w / ocv if r <= 0.0 else (ocv - math.sqrt(disc)) / (2 * r) if disc > 0 else ocv / (2 * r)
        current = i_prop + p.avionics_current_a
        self._consumed_mah += current * dt_s / 3.6
        self.status = self._status(current)
        return self.status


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
        d = _keys(d, {"wind", "disturbance", "sensor_noise", "seed"}, source)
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
