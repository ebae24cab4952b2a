"""The ball-catching scenario file (``configs/scenarios/lbmpc_ball_catching.toml``), validated.

Sections: ``[scenario]`` (controller, throws, seed, airframe, loop rate, hover altitude, throw
timing; ``seed`` is the tuning seed, ``test_first_seed`` / ``test_seeds`` / ``test_throws`` the held-out
throws the catch rate is measured on), ``[ball]`` (the plant's SIM_BALL_* values: noise, drag, Magnus,
reach), ``[feed]`` (latency and dropouts of the motion-capture feed), ``[observer]``,
``[intercept]``, ``[reference]``, ``[controller_config]`` (overrides of the controller's own
config file), ``[estimator_config]`` (options of the scenario's estimator) and ``[controllers]``.

``[controllers.<label>]`` says how one controller flies the scenario: ``controller`` (registry
name, default the label), and what differs from the shared values — ``rate_hz``, ``estimator``, a
partial ``reference`` table and its own ``controller_config`` / ``estimator_config``. The
scenario's ``controller`` may name such a label; :meth:`BallCatchScenario.flown_by` resolves a
label (or a bare registry name, which flies the controller's own config) into the scenario that
is flown. Top-level ``[controller_config]`` / ``[estimator_config]`` belong to a default
controller without an entry (the older single-controller form). Reference limits may be ``inf``:
the reference is then the predicted catch point itself, as in seed 002 §VI-D.

Unknown sections or keys and values of the wrong type raise :class:`ScenarioError` naming the
file and the key.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mavlink_bridge.resources import read_toml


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
class FeedSettings:
    """How the motion-capture feed reaches the catcher (issue 13: latency and dropouts).

    Applied on reception by :class:`~companion.experiments.lbmpc_002.ball_catch.BallCatcher`, so the lockstep
    synchronisation with the plant stays exact: a sample stamped t (its capture time) becomes visible at
    t + ``latency_s``, and each sample is lost with probability ``dropout`` (occlusion), drawn from
    (seed, throw, sample index) so a run is reproducible.
    """

    latency_s: float = 0.0
    dropout: float = 0.0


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
    """Limits of the reference that moves to the catch point (``inf``: it jumps there)."""

    max_speed_m_s: float = 3.0
    max_accel_m_s2: float = 2.5


@dataclass(frozen=True, slots=True)
class ControllerEntry:
    """``[controllers.<label>]``: one controller's way of flying the scenario (None: the shared value)."""

    controller: str
    description: str = ""
    rate_hz: float | None = None
    estimator: str | None = None
    reference: Mapping[str, float] = field(default_factory=dict)
    controller_config: Mapping[str, Any] = field(default_factory=dict)
    estimator_config: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class BallCatchScenario:
    """A validated ball-catching scenario.

    ``controller`` is a registry name or a label of ``controllers``; ``label`` is empty until
    :meth:`flown_by` resolved it (then ``controller`` is the registry name and ``controllers`` is empty).
    """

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
    test_first_seed: int = 101
    test_seeds: int = 20
    test_throws: int = 10
    ball: BallSettings = BallSettings()
    feed: FeedSettings = FeedSettings()
    observer: ObserverSettings = ObserverSettings()
    intercept: InterceptSettings = InterceptSettings()
    reference: ReferenceSettings = ReferenceSettings()
    controller_config: Mapping[str, Any] = field(default_factory=dict)
    estimator_config: Mapping[str, Any] = field(default_factory=dict)
    controllers: Mapping[str, ControllerEntry] = field(default_factory=dict)
    label: str = ""
    source: str = "<scenario>"

    def estimator_table(self) -> dict[str, Any]:
        """``{"estimator": name, **estimator_config}`` for :func:`companion.estimators.make_estimator`."""
        return {**self.estimator_config, "estimator": self.estimator}

    def flown_by(self, controller: str | None = None) -> BallCatchScenario:
        """The scenario as flown by ``controller`` (a label of ``controllers`` or a registry name).

        ``None`` is the scenario's own controller. A label applies its entry over the shared values;
        the default controller without an entry keeps the top-level overrides; any other registry
        name flies its own config file (no overrides: they were written for another controller).
        A resolved scenario is returned as is for ``None`` or its own label.
        """
        if self.label and controller in (None, self.label):
            return self  # already resolved
        name = controller if controller is not None else self.controller
        entry = self.controllers.get(name)
        if entry is None:
            own = name == self.controller and not self.label  # top-level overrides: the unresolved default only
            return dataclasses.replace(
                self,
                controller=name,
                label=name,
                controller_config=self.controller_config if own else {},
                estimator_config=self.estimator_config if own else {},
                controllers={},
            )
        return dataclasses.replace(
            self,
            controller=entry.controller,
            label=name,
            rate_hz=entry.rate_hz if entry.rate_hz is not None else self.rate_hz,
            estimator=entry.estimator if entry.estimator is not None else self.estimator,
            reference=dataclasses.replace(self.reference, **entry.reference),
            controller_config=dict(entry.controller_config),
            estimator_config=dict(entry.estimator_config),
            controllers={},
        )


_SECTIONS: dict[str, type] = {
    "ball": BallSettings,
    "feed": FeedSettings,
    "observer": ObserverSettings,
    "intercept": InterceptSettings,
    "reference": ReferenceSettings,
}
_TABLES = ("controller_config", "estimator_config")
_TOP = {"scenario", "controllers", *_TABLES, *_SECTIONS}
_SCENARIO_SKIP = frozenset({*_SECTIONS, *_TABLES, "controllers", "label", "source"})
_ENTRY_KEYS = {"controller": "str", "description": "str", "rate_hz": "float", "estimator": "str"}


def _value(source: str, key: str, kind: Any, value: Any, allow_inf: bool = False) -> Any:
    if kind in ("int", int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"{source}: {key} must be an integer, got {value!r}")
        return value
    if kind in ("float", float):
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        if not ok or not (math.isfinite(value) or (allow_inf and value == math.inf)):
            what = "a number (inf allowed)" if allow_inf else "a finite number"
            raise ScenarioError(f"{source}: {key} must be {what}, got {value!r}")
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
    inf_ok = cls is ReferenceSettings
    return {k: _value(source, f"{where}.{k}", fields[k], v, inf_ok) for k, v in data.items() if k in fields}


def _plain_table(source: str, where: str, data: Any) -> dict[str, Any]:
    if not isinstance(data, Mapping):
        raise ScenarioError(f"{source}: [{where}] must be a table")
    return dict(data)


def _entry(source: str, label: str, data: Any) -> ControllerEntry:
    where = f"controllers.{label}"
    if not isinstance(data, Mapping):
        raise ScenarioError(f"{source}: [{where}] must be a table")
    allowed = {*_ENTRY_KEYS, "reference", *_TABLES}
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ScenarioError(f"{source}: unknown key {where}.{unknown[0]} (allowed: {', '.join(sorted(allowed))})")
    plain = {k: _value(source, f"{where}.{k}", kind, data[k]) for k, kind in _ENTRY_KEYS.items() if k in data}
    plain.setdefault("controller", label)
    reference = _table(source, f"{where}.reference", ReferenceSettings, data.get("reference", {}))
    tables: dict[str, Any] = {name: _plain_table(source, f"{where}.{name}", data.get(name, {})) for name in _TABLES}
    entry = ControllerEntry(**plain, reference=reference, **tables)
    if entry.rate_hz is not None and not entry.rate_hz > 0:
        raise ScenarioError(f"{source}: {where}.rate_hz is out of range")
    for key, value in reference.items():
        if not value > 0:
            raise ScenarioError(f"{source}: {where}.reference.{key} is out of range")
    return entry


def parse_scenario(data: Mapping[str, Any], source: str = "<scenario>") -> BallCatchScenario:
    """Validate a scenario table (as read from TOML)."""
    unknown = sorted(set(data) - _TOP)
    if unknown:
        raise ScenarioError(f"{source}: unknown section [{unknown[0]}] (allowed: {', '.join(sorted(_TOP))})")
    top = _table(source, "scenario", BallCatchScenario, data.get("scenario", {}), _SCENARIO_SKIP)
    parts = {name: cls(**_table(source, name, cls, data.get(name, {}))) for name, cls in _SECTIONS.items()}
    tables: dict[str, Any] = {name: _plain_table(source, name, data.get(name, {})) for name in _TABLES}
    raw = _plain_table(source, "controllers", data.get("controllers", {}))
    controllers = {label: _entry(source, label, entry) for label, entry in raw.items()}
    scenario = BallCatchScenario(**top, **parts, **tables, controllers=controllers, source=source)
    checks = (
        ("scenario.throws", scenario.throws >= 1),
        ("scenario.rate_hz", scenario.rate_hz > 0),
        ("scenario.hover_altitude_m", scenario.hover_altitude_m > 0),
        ("scenario.first_throw_s", scenario.first_throw_s >= 0),
        ("scenario.throw_period_s", scenario.throw_period_s >= 2.0),
        ("ball.noise_m", scenario.ball.noise_m >= 0),
        ("feed.latency_s", 0 <= scenario.feed.latency_s <= 0.5),
        ("feed.dropout", 0 <= scenario.feed.dropout < 1),
        ("scenario.test_seeds", scenario.test_seeds >= 1 and scenario.test_throws >= 1),
        ("scenario.test_first_seed (the test seeds must not include the tuning seed scenario.seed)",
         not scenario.test_first_seed <= scenario.seed < scenario.test_first_seed + scenario.test_seeds),
        ("observer.min_measurements", scenario.observer.min_measurements >= 3),
        ("intercept.smoothing", 0 < scenario.intercept.smoothing <= 1),
        ("reference.max_speed_m_s", scenario.reference.max_speed_m_s > 0),
        ("reference.max_accel_m_s2", scenario.reference.max_accel_m_s2 > 0),
    )
    for key, ok in checks:
        if not ok:
            raise ScenarioError(f"{source}: {key} is out of range")
    if scenario.controller in controllers and any(tables.values()):
        raise ScenarioError(
            f"{source}: [controller_config] / [estimator_config] and [controllers.{scenario.controller}] both "
            "configure the default controller: move them into the entry"
        )
    return scenario


def load_scenario(path: str | Path) -> BallCatchScenario:
    """Read and validate a scenario file."""
    return parse_scenario(read_toml(path, ScenarioError, "scenario"), str(Path(path)))


__all__ = [
    "BallCatchScenario",
    "BallSettings",
    "ControllerEntry",
    "FeedSettings",
    "InterceptSettings",
    "ObserverSettings",
    "ReferenceSettings",
    "ScenarioError",
    "load_scenario",
    "parse_scenario",
]
