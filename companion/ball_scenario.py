"""The ball-catching scenario file (``configs/scenarios/lbmpc_ball_catching.toml``), validated.

Sections: ``[scenario]`` (controller, throws, seed, airframe, loop rate, hover altitude, throw
timing), ``[ball]`` (the plant's SIM_BALL_* values: noise, drag, Magnus, reach), ``[observer]``,
``[intercept]``, ``[reference]``, ``[controller_config]`` (overrides of the controller's own
config file) and ``[estimator_config]`` (options of the scenario's estimator). Unknown sections
or keys and values of the wrong type raise :class:`ScenarioError` naming the file and the key.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


class ScenarioError(ValueError):
    """A scenario file is invalid; the message names the file and the key."""


@dataclass(frozen=True, slots=True)
class BallSettings:
    """What the plant simulates (SIM_BALL_NOISE, _CD, _CL, _REACH)."""

    noise_m: float = 0.001
    drag_coefficient: float = 0.5
    max_lift_coefficient: float = 0.0
    reach_m: float = 0.5


@dataclass(frozen=True, slots=True)
class ObserverSettings:
    """The companion's ball observer (its drag coefficient is a model assumption, not the plant's)."""

    drag_coefficient: float = 0.5
    accel_std_m_s2: float = 0.5
    min_measurements: int = 20


@dataclass(frozen=True, slots=True)
class InterceptSettings:
    """Smoothing of the crossing prediction."""

    smoothing: float = 0.5


@dataclass(frozen=True, slots=True)
class ReferenceSettings:
    """Limits of the reference that moves to the catch point."""

    max_speed_m_s: float = 3.0
    max_accel_m_s2: float = 2.5


@dataclass(frozen=True, slots=True)
class BallCatchScenario:
    """A validated ball-catching scenario."""

    name: str = "ball_catching"
    controller: str = "mpc"
    throws: int = 50
    seed: int = 2012
    airframe: str = "asctec_pelican"
    rate_hz: float = 50.0
    hover_altitude_m: float = 0.5
    first_throw_s: float = 3.0
    throw_period_s: float = 4.0
    estimator: str = "kalman"
    ball: BallSettings = BallSettings()
    observer: ObserverSettings = ObserverSettings()
    intercept: InterceptSettings = InterceptSettings()
    reference: ReferenceSettings = ReferenceSettings()
    controller_config: Mapping[str, Any] = field(default_factory=dict)
    estimator_config: Mapping[str, Any] = field(default_factory=dict)
    source: str = "<scenario>"

    def estimator_table(self) -> dict[str, Any]:
        """``{"estimator": name, **estimator_config}`` for :func:`companion.estimators.make_estimator`."""
        return {**self.estimator_config, "estimator": self.estimator}


_SECTIONS: dict[str, type] = {
    "ball": BallSettings,
    "observer": ObserverSettings,
    "intercept": InterceptSettings,
    "reference": ReferenceSettings,
}
_TABLES = ("controller_config", "estimator_config")
_TOP = {"scenario", *_TABLES, *_SECTIONS}
_SCENARIO_SKIP = frozenset({"ball", "observer", "intercept", "reference", *_TABLES, "source"})


def _value(source: str, key: str, kind: Any, value: Any) -> Any:
    if kind in ("int", int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"{source}: {key} must be an integer, got {value!r}")
        return value
    if kind in ("float", float):
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise ScenarioError(f"{source}: {key} must be a finite number, got {value!r}")
        return float(value)
    if not isinstance(value, str) or not value:
        raise ScenarioError(f"{source}: {key} must be a non-empty string, got {value!r}")
    return value


def _table(source: str, where: str, cls: type, data: Any, skip: frozenset[str] = frozenset()) -> dict[str, Any]:
    if not isinstance(data, Mapping):
        raise ScenarioError(f"{source}: [{where}] must be a table")
    fields = {f.name: f.type for f in dataclasses.fields(cls) if f.name not in skip}
    unknown = sorted(set(data) - set(fields) - ({"description"} if where == "scenario" else set()))
    if unknown:
        raise ScenarioError(f"{source}: unknown key {where}.{unknown[0]} (allowed: {', '.join(sorted(fields))})")
    return {k: _value(source, f"{where}.{k}", fields[k], v) for k, v in data.items() if k in fields}


def parse_scenario(data: Mapping[str, Any], source: str = "<scenario>") -> BallCatchScenario:
    """Validate a scenario table (as read from TOML)."""
    unknown = sorted(set(data) - _TOP)
    if unknown:
        raise ScenarioError(f"{source}: unknown section [{unknown[0]}] (allowed: {', '.join(sorted(_TOP))})")
    top = _table(source, "scenario", BallCatchScenario, data.get("scenario", {}), _SCENARIO_SKIP)
    parts = {name: cls(**_table(source, name, cls, data.get(name, {}))) for name, cls in _SECTIONS.items()}
    tables: dict[str, Any] = {}
    for name in _TABLES:
        table = data.get(name, {})
        if not isinstance(table, Mapping):
            raise ScenarioError(f"{source}: [{name}] must be a table")
        tables[name] = dict(table)
    scenario = BallCatchScenario(**top, **parts, **tables, source=source)
    checks = (
        ("scenario.throws", scenario.throws >= 1),
        ("scenario.rate_hz", scenario.rate_hz > 0),
        ("scenario.hover_altitude_m", scenario.hover_altitude_m > 0),
        ("scenario.first_throw_s", scenario.first_throw_s >= 0),
        ("scenario.throw_period_s", scenario.throw_period_s >= 2.0),
        ("ball.noise_m", scenario.ball.noise_m >= 0),
        ("observer.min_measurements", scenario.observer.min_measurements >= 3),
        ("intercept.smoothing", 0 < scenario.intercept.smoothing <= 1),
        ("reference.max_speed_m_s", scenario.reference.max_speed_m_s > 0),
        ("reference.max_accel_m_s2", scenario.reference.max_accel_m_s2 > 0),
    )
    for key, ok in checks:
        if not ok:
            raise ScenarioError(f"{source}: {key} is out of range")
    return scenario


def load_scenario(path: str | Path) -> BallCatchScenario:
    """Read and validate a scenario file."""
    p = Path(path)
    try:
        with open(p, "rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError as exc:
        raise ScenarioError(f"{p}: scenario file not found") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{p}: not valid TOML: {exc}") from exc
    return parse_scenario(data, str(p))


__all__ = [
    "BallCatchScenario",
    "BallSettings",
    "InterceptSettings",
    "ObserverSettings",
    "ReferenceSettings",
    "ScenarioError",
    "load_scenario",
    "parse_scenario",
]
