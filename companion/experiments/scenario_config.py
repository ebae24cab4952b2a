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

    [scenario.vehicle_params]            # plant start-up parameters of every run (plant-sitl --param)
    SIM_INNER_LOOP = 1

    [scenario.controller.tube_mpc]
    controller = "tube_mpc"              # registry name (default: the label)
    config = "tube_mpc_paper"            # configs/controllers/<config>.toml (default: the controller)
    overrides = { weights = { position = [8.0, 8.0, 10.0] } }
    vehicle_params = { SIM_INNER_LOOP = 0 }   # merged over scenario.vehicle_params for this controller

    [scenario.paper]                     # published numbers, printed next to ours
    source = "seed 003, section 4.2 table"
    [scenario.paper.simulation.tube_mpc] # one table per controller; keys as in PAPER_METRICS
    rmse_m = 0.072
    [scenario.paper.flight.px4]          # a second table (another experiment of the paper), marked as such
    rmse_m = 0.693

    [scenario.goals]                     # what the bench checks and reports as met / not met
    controller = "tube_mpc"
    rmse_m = 0.05
    ordering = ["tube_mpc", "mpc"]       # strictly increasing RMSE

Every mistake raises :class:`ScenarioError` (a :class:`~companion.runtime.mission_config.MissionError`)
naming the file and the key.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from companion.controller_configs import configs_dir
from companion.estimators import ESTIMATORS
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
    "estimator", "vehicle_params", "controller", "paper", "goals",
}  # fmt: skip
_CONTROLLER_KEYS = {"controller", "config", "overrides", "vehicle_params"}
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


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Read and validate a scenario by name or path; errors name the file (and the key)."""
    return parse_scenario(*read_scenario_toml(name_or_path))


def parse_scenario(data: Mapping[str, Any], source: str = "<scenario>") -> Scenario:
    """Validate a scenario table (as read from TOML)."""
    if not isinstance(data, Mapping) or not isinstance(data.get("scenario"), Mapping):
        raise ScenarioError(f"{source}: a scenario needs a [scenario] table")
    s = data["scenario"]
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
    paper, paper_source = _paper(source, s.get("paper", {}), set(labels))
    estimator = s.get("estimator", {"estimator": "kalman"})
    if isinstance(estimator, str):
        estimator = {"estimator": estimator}
    if not isinstance(estimator, Mapping) or estimator.get("estimator") not in ESTIMATORS:
        raise ScenarioError(
            f"{source}: scenario.estimator must be a name or a table with estimator = one of {sorted(ESTIMATORS)}"
        )
    return Scenario(
        name=name,
        mission=mission,
        airframe=as_string(source, "scenario.airframe", s.get("airframe", "px4_sih_quad")),
        controllers=controllers,
        seeds=as_int(source, "scenario.seeds", s.get("seeds", 1), minimum=1),
        first_seed=as_int(source, "scenario.first_seed", s.get("first_seed", 1), minimum=0),
        rmse_window=_window(source, "scenario.rmse_window_s", s.get("rmse_window_s")),
        turn_window=_window(source, "scenario.turn_window_s", s.get("turn_window_s")),
        estimator=dict(estimator),
        vehicle_params=_params(source, "scenario.vehicle_params", s.get("vehicle_params", {})),
        paper=paper,
        paper_source=paper_source,
        goals=_goals(source, s.get("goals", {}), set(labels)),
        description=as_string(source, "scenario.description", s.get("description", ""), empty=True),
        source=source,
    )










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
    return ScenarioController(label, name, path, dict(overrides), params)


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
    "load_scenario",
    "parse_scenario",
    "scenario_path",
]
