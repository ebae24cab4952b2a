"""The seed 001 bench's scenario files (``configs/scenarios/pild_*.toml``): a scenario plus a ``[pild]`` table.

Everything but ``[pild]`` is a :mod:`companion.experiments.scenario_config` scenario (``[scenario]``, the mission
tables). ``[pild]`` holds what that format has no keys for: which of the paper's experiments the file is, the
step list of Table 3, the windows, and the paper's per-axis numbers (x, y, z, ψ) per controller::

    [pild]
    kind = "steps"                  # "steps" (Table 3) | "tracking" (Tables 4-5, helix, circle with gust)
    steps = [["x", 1.0, 1.0], ...]  # steps: [axis, time s, size] (axis x | y | z | psi)
    settling_band = 0.02
    metrics_window_s = [0.0, 30.0]  # tracking: where ITAE / ISE / control measures are integrated
    [pild.paper]
    source = "seed 001 Table 3"
    overshoot_percent = { pild = [x, y, z, psi], ... }    # any of PAPER_KEYS

Mistakes raise :class:`~companion.experiments.scenario_config.ScenarioError` naming the file and the key.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from companion.experiments.scenario_config import Scenario, parse_scenario, read_scenario_toml
from companion.experiments.validate import ScenarioError, as_number, as_string, check_keys

KINDS = ("steps", "tracking")
AXES = ("x", "y", "z", "psi")
PAPER_KEYS = ("overshoot_percent", "settling_time_s", "itae", "ise", "control_measure")
_KEYS = {"kind", "steps", "settling_band", "metrics_window_s", "paper"}


@dataclass(frozen=True, slots=True)
class Step:
    """One step of Table 3: the axis, when (s after tracking starts) and how large (m or rad)."""

    axis: str
    time_s: float
    size: float


@dataclass(frozen=True, slots=True)
class PildScenario:
    """A validated seed 001 bench scenario."""

    kind: str
    scenario: Scenario
    steps: tuple[Step, ...] = ()
    settling_band: float = 0.02
    metrics_window_s: tuple[float, float] | None = None
    paper: Mapping[str, Mapping[str, tuple[float, ...]]] = field(default_factory=dict)  # key -> label -> per axis
    paper_source: str = ""

    @property
    def name(self) -> str:
        """The scenario's name."""
        return self.scenario.name

    @property
    def labels(self) -> tuple[str, ...]:
        """The compared controllers' labels, in column order."""
        return tuple(c.label for c in self.scenario.controllers)


def load_pild_scenario(name_or_path: str | Path) -> PildScenario:
    """Read and validate ``configs/scenarios/<name>.toml`` (or a path)."""
    return parse_pild_scenario(*read_scenario_toml(name_or_path, known_glob="pild_*.toml"))


def parse_pild_scenario(data: Mapping[str, Any], source: str = "<scenario>") -> PildScenario:
    """Validate a scenario table with a ``[pild]`` table."""
    table = data.get("pild")
    if not isinstance(table, Mapping):
        raise ScenarioError(f"{source}: a seed 001 bench scenario needs a [pild] table")
    check_keys(source, "pild", table, _KEYS)
    kind = table.get("kind")
    if kind not in KINDS:
        raise ScenarioError(f"{source}: pild.kind must be one of {', '.join(KINDS)}, got {kind!r}")
    scenario = parse_scenario({k: v for k, v in data.items() if k != "pild"}, source)
    labels = {c.label for c in scenario.controllers}
    steps = tuple(_step(source, i, s) for i, s in enumerate(table.get("steps", [])))
    if kind == "steps" and not steps:
        raise ScenarioError(f"{source}: pild.steps must list at least one [axis, time_s, size] for kind 'steps'")
    band = as_number(source, "pild.settling_band", table.get("settling_band", 0.02), positive=True)
    window = table.get("metrics_window_s")
    if window is not None:
        if not (isinstance(window, list) and len(window) == 2):
            raise ScenarioError(f"{source}: pild.metrics_window_s must be [start_s, end_s], got {window!r}")
        a, b = (as_number(source, "pild.metrics_window_s", v) for v in window)
        if not b > a:
            raise ScenarioError(f"{source}: pild.metrics_window_s end must be after start, got {window!r}")
        window = (a, b)
    paper, paper_source = _paper(source, table.get("paper", {}), labels)
    return PildScenario(kind, scenario, steps, band, window, paper, paper_source)


def _step(source: str, i: int, value: Any) -> Step:
    where = f"pild.steps[{i}]"
    if not (isinstance(value, list) and len(value) == 3 and value[0] in AXES):
        raise ScenarioError(f"{source}: {where} must be [axis, time_s, size] with axis one of {AXES}, got {value!r}")
    return Step(value[0], as_number(source, where, value[1]), as_number(source, where, value[2]))


def _paper(source: str, table: Any, labels: set[str]) -> tuple[dict[str, dict[str, tuple[float, ...]]], str]:
    check_keys(source, "pild.paper", table, {"source", *PAPER_KEYS})
    out: dict[str, dict[str, tuple[float, ...]]] = {}
    for key in PAPER_KEYS:
        rows = table.get(key, {})
        check_keys(source, f"pild.paper.{key}", rows, labels)
        for label, values in rows.items():
            where = f"pild.paper.{key}.{label}"
            if not (isinstance(values, list) and len(values) == len(AXES)):
                raise ScenarioError(f"{source}: {where} must list one number per axis {AXES}, got {values!r}")
            out.setdefault(key, {})[label] = tuple(as_number(source, where, v) for v in values)
    return out, as_string(source, "pild.paper.source", table.get("source", ""), empty=True)


__all__ = ["AXES", "KINDS", "PAPER_KEYS", "PildScenario", "Step", "load_pild_scenario", "parse_pild_scenario"]
