"""Benchmark scenarios (``configs/scenarios/*.toml``): one mission flown by several controllers.

A scenario reproduces a paper's comparison: the mission tables (``[mission]``, ``[[segment]]``,
``[[event]]``, ``[metrics]``, parsed by :func:`companion.runtime.mission_config.parse_mission`), plus a
``[scenario]`` table that says on which vehicle, with which controllers and against which
published numbers::

    [scenario]
    name = "tube_mpc_paper"
    airframe = "tube_mpc_sim"            # plant-sitl --airframe
    controllers = ["tube_mpc", "mpc"]    # column order; each has a [scenario.controller.<label>]
    seeds = 3                            # default number of disturbance seeds ...
    first_seed = 1                       # ... SIM_SEED = first_seed, first_seed + 1, ...
    rmse_window_s = [0.0, 60.0]          # tracking RMSE window (s after tracking starts)
    turn_window_s = [10.0, 50.0]         # where reference turning points are checked for overshoot
    estimator = { estimator = "kalman", drag_per_s = 1.9 }   # every run's estimator
    telemetry_rates_hz = { LOCAL_POSITION_NED = 120.0 }     # optional: stream rates the companion requests

    [scenario.vehicle_params]            # plant start-up parameters of every run (plant-sitl --param)
    SIM_INNER_LOOP = 1

    [scenario.controller.tube_mpc]
    controller = "tube_mpc"              # registry name (default: the label)
    config = "tube_mpc_paper"            # configs/controllers/<config>.toml (default: the controller)
    overrides = { weights = { position = [8.0, 8.0, 10.0] } }
    vehicle_params = { SIM_INNER_LOOP = 0 }   # merged over scenario.vehicle_params for this controller
    estimator = { estimator = "kalman", drag_per_s = 0.0 }   # this controller's own (default: scenario.estimator)

    [scenario.paper]                     # published numbers, printed next to ours
    source = "seed 003, section 4.2 table"
    [scenario.paper.simulation.tube_mpc] # one table per controller; keys as in PAPER_METRICS
    rmse_m = 0.072
    [scenario.paper.flight.px4]          # a second table (another experiment of the paper), marked as such
    rmse_m = 0.693

    step_scenario = "tube_mpc_paper_step"   # optional: the scenario whose step gives this table's overshoot, settling

    [scenario.goals]                     # what the bench checks and reports as met / not met
    controller = "tube_mpc"
    rmse_m = 0.05
    ordering = ["tube_mpc", "mpc"]       # strictly increasing RMSE

A scenario may start from another: ``base = "tube_mpc_paper"`` in ``[scenario]`` takes every ``[scenario]`` key this
file does not set from that file (key by key, not merged deeper: a table set here replaces the base's whole table);
the mission tables are always the file's own.

Every mistake raises :class:`ScenarioError` (a :class:`~companion.runtime.mission_config.MissionError`)
naming the file and the key.

Rule 1 of :mod:`companion.experiments` (a baseline's estimator matches its own model, or it has none):
:func:`estimator_model_mismatches` names every controller whose Kalman estimator models another drag than the
controller's own prediction model (a controller without a ``[model]`` table, such as the PID, models none); a
bench calls it before anything flies. ``estimator = "passthrough"`` is "no estimator" (zero disturbance).
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from companion.controller_configs import configs_dir
from companion.estimators import ESTIMATORS
from companion.experiments.tuning_config import (
    TuningSpec,
    gain_overrides,
    gains_note,
    hand_values,
    parse_tuning,
    read_record,
    row_limits,
    tuned_values,
)
from companion.experiments.validate import ScenarioError, as_int, as_number, as_string, check_keys
from companion.runtime.mission_config import Mission, MissionError, StepWindow, parse_mission

PAPER_METRICS = ("rmse_m", "overshoot_percent", "settling_time_s", "max_wind_error_m", "turn_overshoot_percent")
"""Keys a ``[scenario.paper.*.<controller>]`` table may hold (the bench's metric names)."""

GOAL_KEYS = (
    "rmse_m", "max_wind_error_m", "turn_overshoot_percent", "overshoot_percent", "settling_time_s",
    "state_violations", "input_violations", "state_violations_before_wind", "input_violations_before_wind",
)  # fmt: skip
"""Upper bounds a ``[scenario.goals]`` table may set for its controller."""

_SCENARIO_KEYS = {
    "name", "description", "airframe", "controllers", "seeds", "first_seed", "rmse_window_s", "turn_window_s",
    "estimator", "vehicle_params", "controller", "paper", "goals", "base", "step_scenario", "telemetry_rates_hz",
    "tuning",
}  # fmt: skip
_MAX_BASE_DEPTH = 4
_CONTROLLER_KEYS = {"controller", "config", "overrides", "vehicle_params", "estimator"}
_PAPER_KEYS = {"source", "simulation", "flight"}
_PAPER_TABLES = ("simulation", "flight")


@dataclass(frozen=True, slots=True)
class ScenarioController:
    """One compared controller: what to build and how the vehicle is set up for it."""

    label: str
    controller: str
    config_path: Path
    overrides: Mapping[str, Any] = field(default_factory=dict)
    vehicle_params: Mapping[str, float | int] = field(default_factory=dict)
    estimator: Mapping[str, Any] | None = None
    """This controller's estimator table (None: the scenario's)."""


@dataclass(frozen=True, slots=True)
class PaperNumbers:
    """A paper's published numbers for one controller, each with the experiment it comes from."""

    values: Mapping[str, float]
    experiment: Mapping[str, str]


@dataclass(frozen=True, slots=True)
class Goals:
    """Bounds for one controller plus an RMSE ordering of the controllers."""

    controller: str | None = None
    bounds: Mapping[str, float] = field(default_factory=dict)
    ordering: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class Scenario:
    """A validated scenario."""

    name: str
    mission: Mission
    airframe: str
    controllers: tuple[ScenarioController, ...]
    seeds: int = 1
    first_seed: int = 1
    rmse_window: StepWindow | None = None
    turn_window: StepWindow | None = None
    estimator: Mapping[str, Any] = field(default_factory=lambda: {"estimator": "kalman"})
    vehicle_params: Mapping[str, float | int] = field(default_factory=dict)
    paper: Mapping[str, PaperNumbers] = field(default_factory=dict)
    paper_source: str = ""
    goals: Goals = field(default_factory=Goals)
    description: str = ""
    source: str = "<scenario>"
    step_scenario: str | None = None
    """The scenario (name or path) whose step windows give this table's overshoot and settling (None: none)."""
    telemetry_rates_hz: Mapping[str, float] = field(default_factory=dict)
    """MAVLink message -> the rate (Hz) the companion requests, over the flight's defaults (SET_MESSAGE_INTERVAL)."""
    tuning: TuningSpec | None = None
    """``[scenario.tuning]`` (rule 2, :mod:`~companion.experiments.tuning_config`; None: no gain is tuned)."""
    gains: Mapping[str, str] = field(default_factory=dict)
    """Per controller label, where its gains came from (tuned, hand-set, config)."""

    def controller(self, label: str) -> ScenarioController:
        """The controller entry with this label (KeyError if there is none)."""
        for c in self.controllers:
            if c.label == label:
                return c
        raise KeyError(f"unknown controller label {label!r}; the scenario has {[c.label for c in self.controllers]}")

    def seed_values(self, count: int | None = None) -> list[int]:
        """SIM_SEED of each run: ``first_seed + i`` for ``count`` (default :attr:`seeds`) runs."""
        n = self.seeds if count is None else count
        if n < 1:
            raise ScenarioError(f"{self.name}: the number of seeds must be >= 1, got {n}")
        return [self.first_seed + i for i in range(n)]

    def estimator_for(self, label: str) -> dict[str, Any]:
        """The estimator table one controller flies with: its own, else the scenario's."""
        own = self.controller(label).estimator
        return dict(self.estimator if own is None else own)

    def vehicle_params_for(self, label: str, seed: int) -> dict[str, float | int]:
        """Plant start-up parameters of one run: scenario's, then the controller's, then SIM_SEED."""
        return {**self.vehicle_params, **self.controller(label).vehicle_params, "SIM_SEED": seed}


def scenario_path(name_or_path: str | Path) -> Path:
    """``configs/scenarios/<name>.toml`` for a bare name, else the path itself."""
    p = Path(name_or_path)
    return p if p.suffix == ".toml" else configs_dir() / "scenarios" / f"{p}.toml"


def read_scenario_toml(name_or_path: str | Path, *, known_glob: str = "*.toml") -> tuple[dict[str, Any], str]:
    """The TOML table of a scenario file and its path; a missing file lists the known ones."""
    path = scenario_path(name_or_path)
    try:
        with open(path, "rb") as f:
            return tomllib.load(f), str(path)
    except FileNotFoundError as exc:
        known = sorted(p.stem for p in (configs_dir() / "scenarios").glob(known_glob))
        raise ScenarioError(f"{path}: scenario file not found (known: {', '.join(known)})") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from exc


def load_scenario(name_or_path: str | Path, *, tuned: bool = True) -> Scenario:
    """Read and validate a scenario by name or path; errors name the file (and the key)."""
    return parse_scenario(*read_scenario_toml(name_or_path), tuned=tuned)


def parse_scenario(data: Mapping[str, Any], source: str = "<scenario>", *, tuned: bool = True) -> Scenario:
    """Validate a scenario table (as read from TOML).

    With ``tuned`` the tuning record's gains (``[scenario.tuning]``, if its record exists) go over the controllers'
    overrides; ``tuned=False`` gives the hand-set gains (the tuner's candidate 0).
    """
    if not isinstance(data, Mapping) or not isinstance(data.get("scenario"), Mapping):
        raise ScenarioError(f"{source}: a scenario needs a [scenario] table")
    s = _with_base(source, data["scenario"])
    check_keys(source, "scenario", s, _SCENARIO_KEYS)
    try:
        mission = parse_mission({k: v for k, v in data.items() if k != "scenario"}, source)
    except ScenarioError:
        raise
    except MissionError as exc:
        raise ScenarioError(str(exc)) from exc
    name = as_string(source, "scenario.name", s.get("name", Path(source).stem))
    labels = s.get("controllers")
    if not isinstance(labels, list) or not labels or not all(isinstance(x, str) and x for x in labels):
        raise ScenarioError(f"{source}: scenario.controllers must be a non-empty list of controller labels")
    if len(set(labels)) != len(labels):
        raise ScenarioError(f"{source}: scenario.controllers lists a controller twice: {labels}")
    tables = s.get("controller", {})
    check_keys(source, "scenario.controller", tables, set(labels))
    controllers = tuple(_controller(source, label, tables.get(label, {})) for label in labels)
    tuning = None if "tuning" not in s else parse_tuning(source, s["tuning"], labels)
    controllers, gains = _tuned(source, tuning, controllers, tuned)
    paper, paper_source = _paper(source, s.get("paper", {}), set(labels))
    estimator = _estimator(source, "scenario.estimator", s.get("estimator", {"estimator": "kalman"}))
    return Scenario(
        name=name,
        mission=mission,
        airframe=as_string(source, "scenario.airframe", s.get("airframe", "px4_sih_quad")),
        controllers=controllers,
        seeds=as_int(source, "scenario.seeds", s.get("seeds", 1), minimum=1),
        first_seed=as_int(source, "scenario.first_seed", s.get("first_seed", 1), minimum=0),
        rmse_window=_window(source, "scenario.rmse_window_s", s.get("rmse_window_s")),
        turn_window=_window(source, "scenario.turn_window_s", s.get("turn_window_s")),
        estimator=estimator,
        vehicle_params=_params(source, "scenario.vehicle_params", s.get("vehicle_params", {})),
        paper=paper,
        paper_source=paper_source,
        goals=_goals(source, s.get("goals", {}), set(labels)),
        description=as_string(source, "scenario.description", s.get("description", ""), empty=True),
        source=source,
        step_scenario=_optional_string(source, "scenario.step_scenario", s.get("step_scenario")),
        telemetry_rates_hz=_rates(source, s.get("telemetry_rates_hz", {})),
        tuning=tuning,
        gains=gains,
    )


def _tuned(
    source: str, tuning: TuningSpec | None, controllers: tuple[ScenarioController, ...], tuned: bool
) -> tuple[tuple[ScenarioController, ...], dict[str, str]]:
    """The controllers with the record's tuned gains (if ``tuned`` and a record exists) and each one's gains note."""
    limits = {c.label: row_limits(c.config_path, c.overrides) for c in controllers
              if tuning is not None and c.label in tuning.gains}  # fmt: skip
    record = read_record(tuning, source, limits) if tuning is not None and tuned else None
    out = []
    for c in controllers:
        specs = tuning.gains.get(c.label) if tuning is not None else None
        if specs:
            hand_values(c.config_path, c.overrides, specs, f"{source}: scenario.tuning.controller.{c.label}")
            if record is not None:
                values = tuned_values(record, c.label, specs)
                c = replace(c, overrides=gain_overrides(c.config_path, c.overrides, specs, values))
        out.append(c)
    notes = {c.label: gains_note(tuning, record if tuned else None, c.label) for c in controllers}
    if not tuned and tuning is not None:
        notes.update({label: "hand-set (the tuner's candidate 0)" for label in tuning.gains})
    return tuple(out), notes


def _rates(source: str, table: Any) -> dict[str, float]:
    if not isinstance(table, Mapping):
        raise ScenarioError(f"{source}: scenario.telemetry_rates_hz must be a table of MESSAGE_NAME = Hz")
    out = {}
    for name, value in table.items():
        if not (isinstance(name, str) and name.isupper()):
            raise ScenarioError(f"{source}: scenario.telemetry_rates_hz.{name} is not a MAVLink message name")
        out[name] = as_number(source, f"scenario.telemetry_rates_hz.{name}", value, positive=True)
    return out


def _optional_string(source: str, key: str, value: Any) -> str | None:
    return None if value is None else as_string(source, key, value)


def _with_base(source: str, table: Mapping[str, Any], depth: int = 0) -> Mapping[str, Any]:
    """``table`` over its ``base`` scenario's ``[scenario]`` keys (module docstring); a base of a base too."""
    check_keys(source, "scenario", table, _SCENARIO_KEYS)
    if "base" not in table:
        return table
    if depth >= _MAX_BASE_DEPTH:
        raise ScenarioError(f"{source}: scenario.base nests more than {_MAX_BASE_DEPTH} deep (a cycle?)")
    name = as_string(source, "scenario.base", table["base"])
    data, base_source = read_scenario_toml(name)
    base = data.get("scenario")
    if not isinstance(base, Mapping):
        raise ScenarioError(f"{source}: scenario.base {name!r}: {base_source} has no [scenario] table")
    merged = dict(_with_base(base_source, base, depth + 1))
    merged.pop("step_scenario", None)  # a base's companion scenario is the base's, not this one's
    merged.update({k: v for k, v in table.items() if k != "base"})
    return merged


def _estimator(source: str, where: str, value: Any) -> dict[str, Any]:
    """An estimator name or a table whose ``estimator`` key names one of :data:`~companion.estimators.ESTIMATORS`."""
    table = {"estimator": value} if isinstance(value, str) else value
    if not isinstance(table, Mapping) or table.get("estimator") not in ESTIMATORS:
        raise ScenarioError(f"{source}: {where} must be a name or a table with estimator = one of {sorted(ESTIMATORS)}")
    return dict(table)


def _window(source: str, key: str, value: Any) -> StepWindow | None:
    if value is None:
        return None
    if not isinstance(value, list) or len(value) != 2:
        raise ScenarioError(f"{source}: {key} must be [start_s, end_s], got {value!r}")
    a, b = as_number(source, key, value[0]), as_number(source, key, value[1])
    if b <= a:
        raise ScenarioError(f"{source}: {key} end must be after start, got {value!r}")
    return StepWindow(a, b)


def _params(source: str, where: str, table: Any) -> dict[str, float | int]:
    """NAME = value; integers stay integers (INT32 parameters refuse "1.0")."""
    if not isinstance(table, Mapping):
        raise ScenarioError(f"{source}: {where} must be a table of NAME = value")
    out: dict[str, float | int] = {}
    for name, value in table.items():
        if not 0 < len(name) <= 16:
            raise ScenarioError(f"{source}: {where}.{name} is not a PX4 parameter name (1-16 characters)")
        number = as_number(source, f"{where}.{name}", value)
        out[name] = value if isinstance(value, int) else number
    return out


def _controller(source: str, label: str, table: Any) -> ScenarioController:
    where = f"scenario.controller.{label}"
    check_keys(source, where, table, _CONTROLLER_KEYS)
    from companion.controllers import CONTROLLERS  # the registry imports every controller: only here

    name = as_string(source, f"{where}.controller", table.get("controller", label))
    if name not in CONTROLLERS:
        raise ScenarioError(f"{source}: {where}.controller: unknown controller {name!r}; known: {sorted(CONTROLLERS)}")
    config = as_string(source, f"{where}.config", table.get("config", name))
    path = Path(config) if config.endswith(".toml") else configs_dir() / "controllers" / f"{config}.toml"
    if not path.is_file():
        raise ScenarioError(f"{source}: {where}.config: no controller config {path}")
    overrides = table.get("overrides", {})
    if not isinstance(overrides, Mapping):
        raise ScenarioError(f"{source}: {where}.overrides must be a table (keys of {path.name})")
    params = _params(source, f"{where}.vehicle_params", table.get("vehicle_params", {}))
    own = table.get("estimator")
    estimator = None if own is None else _estimator(source, f"{where}.estimator", own)
    return ScenarioController(label, name, path, dict(overrides), params, estimator)


def estimator_model_mismatches(scenario: Scenario) -> list[str]:
    """Rule 1: one line per controller whose Kalman estimator's drag is not its own model's (empty: all fair).

    The controller's model drag is ``model.drag_per_s`` of its config with the scenario's overrides, 0 for a
    controller without a ``[model]`` table (PID, PX4 position setpoints: they model no drag); the estimator's is
    its table's ``drag_per_s`` or ``configs/estimators/kalman.toml``'s. A ``passthrough`` estimator (none) always
    matches.
    """
    from companion.controller_configs import controller_config
    from companion.estimators.kalman import KalmanDisturbanceEstimator

    default_drag = KalmanDisturbanceEstimator.default_config().drag_per_s
    out = []
    for c in scenario.controllers:
        est = scenario.estimator_for(c.label)
        if est.get("estimator") != "kalman":
            continue
        model = controller_config(str(c.config_path), c.overrides).get("model", {})
        model_drag = float(model.get("drag_per_s", 0.0)) if isinstance(model, Mapping) else 0.0
        est_drag = float(est.get("drag_per_s", default_drag))
        if abs(model_drag - est_drag) > 1e-9:
            out.append(
                f"{scenario.source}: controller {c.label!r} models drag {model_drag:g} 1/s but its Kalman estimator "
                f"{est_drag:g} 1/s (give it scenario.controller.{c.label}.estimator with drag_per_s = {model_drag:g})"
            )
    return out


def _paper(source: str, table: Any, labels: set[str]) -> tuple[dict[str, PaperNumbers], str]:
    """Per controller, each metric from the first experiment table that gives it (simulation first)."""
    check_keys(source, "scenario.paper", table, _PAPER_KEYS)
    values: dict[str, dict[str, float]] = {}
    origin: dict[str, dict[str, str]] = {}
    for experiment in _PAPER_TABLES:
        rows = table.get(experiment, {})
        check_keys(source, f"scenario.paper.{experiment}", rows, labels)
        for label, row in rows.items():
            where = f"scenario.paper.{experiment}.{label}"
            check_keys(source, where, row, set(PAPER_METRICS))
            for key, value in row.items():
                number = as_number(source, f"{where}.{key}", value)
                if key not in values.setdefault(label, {}):
                    values[label][key] = number
                    origin.setdefault(label, {})[key] = experiment
    papers = {label: PaperNumbers(values[label], origin[label]) for label in values if values[label]}
    return papers, as_string(source, "scenario.paper.source", table.get("source", ""), empty=True)


def _goals(source: str, table: Any, labels: set[str]) -> Goals:
    check_keys(source, "scenario.goals", table, {"controller", "ordering", *GOAL_KEYS})
    controller = table.get("controller")
    if controller is not None and controller not in labels:
        raise ScenarioError(f"{source}: scenario.goals.controller {controller!r} is not in scenario.controllers")
    bounds = {k: as_number(source, f"scenario.goals.{k}", table[k]) for k in GOAL_KEYS if k in table}
    if bounds and controller is None:
        raise ScenarioError(f"{source}: scenario.goals needs a controller for its bounds")
    ordering = table.get("ordering", [])
    if not isinstance(ordering, list) or not all(isinstance(x, str) and x in labels for x in ordering):
        raise ScenarioError(f"{source}: scenario.goals.ordering must list controllers of scenario.controllers")
    return Goals(controller, bounds, tuple(ordering))


__all__ = [
    "GOAL_KEYS",
    "PAPER_METRICS",
    "Goals",
    "PaperNumbers",
    "Scenario",
    "ScenarioController",
    "ScenarioError",
    "estimator_model_mismatches",
    "load_scenario",
    "parse_scenario",
    "scenario_path",
]
