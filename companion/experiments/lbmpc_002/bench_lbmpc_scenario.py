"""The LBMPC bench's scenario files (``configs/scenarios/lbmpc_*.toml``): a scenario plus an ``[lbmpc]`` table.

Everything but ``[lbmpc]`` is a :mod:`companion.experiments.scenario_config` scenario (``[scenario]`` with the compared
controllers, the mission tables) and is parsed by :func:`~companion.experiments.scenario_config.parse_scenario`. The
``[lbmpc]`` table holds what that format has no keys for — which of seed 002's experiments (§VI-A–C) the
file is, how it is measured, the paper's figures and the goals::

    [lbmpc]
    kind = "ground_effect"          # "ground_effect" (Fig. 2) | "step_response" (Fig. 3) | "mislearning" (Fig. 4)
    rate_hz = 40.0                  # loop rate of every controller (seed 002: 40 Hz) ...
    rates = { mpc = 50.0 }          # ... except these labels (a controller's own dt)
    low_segment = 1                 # kind-specific settings, see SETTINGS
    [lbmpc.paper]                   # the paper's figures (numbers), printed beside ours
    source = "seed 002 §VI-A, Fig. 2"
    ground_effect_gain = 1.06
    [lbmpc.goals]                   # what the bench checks (numbers; meaning per kind, see GOALS)
    learn_time_s = 1.0

Mistakes raise :class:`~companion.experiments.scenario_config.ScenarioError` naming the file and the key.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from companion.experiments.scenario_config import Scenario, parse_scenario, read_scenario_toml
from companion.experiments.validate import ScenarioError, as_number, check_keys

KINDS = ("ground_effect", "step_response", "mislearning")

SETTINGS: dict[str, dict[str, Any]] = {
    "ground_effect": {
        "learner": "lbmpc",  # the label whose thrust_gain_ratio is measured
        "baseline": "linear_mpc",  # the nominal-model MPC that should not hold the low hover
        "low_segment": 1,  # the segment that commands the 3 cm clearance
        "climb_segment": 2,  # the segment that commands the climb back out of ground effect
        "band": 0.01,  # "learned" = ratio within 1 % of the plant's true gain ...
        "dwell_s": 0.5,  # ... and staying there this long
        "arrival_m": 0.02,  # arrived = within this of the commanded altitude
        "hold_window_s": 2.0,  # the hold altitude is the mean over the segment's last seconds
    },
    "step_response": {
        "pairs": [["lbmpc", "linear_mpc"]],  # (LBMPC, linear MPC) labels compared step by step
        "first_step_segment": 1,  # segments from here on are one step each
        "compare_step": 7,  # the step (1-based) compared with the paper's 62 %
        "settle_band_m": 0.05,
    },
    "mislearning": {
        "learner": "lbmpc_mislearning",
        "learning_segment": 1,  # learning (with the inflated Υ) is on from this segment
        "low_segment": 6,  # the low hover near the floor
        "floor_m": 0.1,  # the controller's X floor (constraints.min_altitude_m)
    },
}
"""Per kind, the allowed ``[lbmpc]`` settings and their defaults."""

GOALS: dict[str, tuple[str, ...]] = {
    "ground_effect": ("learn_time_s", "learn_time_from_onset_s", "revert_time_s", "hold_tolerance_m"),
    "step_response": ("overshoot_reduction_percent",),
    "mislearning": ("min_altitude_m", "infeasible_solves"),
}
"""Per kind, the goal keys ``[lbmpc.goals]`` may set."""

_LBMPC_KEYS = {"kind", "rate_hz", "rates", "paper", "goals"}


@dataclass(frozen=True, slots=True)
class LbmpcScenario:
    """A validated LBMPC bench scenario."""

    kind: str
    scenario: Scenario
    rate_hz: float = 40.0
    rates: Mapping[str, float] = field(default_factory=dict)
    settings: Mapping[str, Any] = field(default_factory=dict)
    paper: Mapping[str, float] = field(default_factory=dict)
    paper_source: str = ""
    goals: Mapping[str, float] = field(default_factory=dict)
    source: str = "<scenario>"

    @property
    def name(self) -> str:
        """The scenario's name."""
        return self.scenario.name

    @property
    def labels(self) -> tuple[str, ...]:
        """The compared controllers' labels, in column order."""
        return tuple(c.label for c in self.scenario.controllers)

    def rate_for(self, label: str) -> float:
        """Loop rate (Hz) of one controller label."""
        return float(self.rates.get(label, self.rate_hz))


def load_lbmpc_scenario(name_or_path: str | Path) -> LbmpcScenario:
    """Read and validate ``configs/scenarios/<name>.toml`` (or a path)."""
    return parse_lbmpc_scenario(*read_scenario_toml(name_or_path, known_glob="lbmpc_*.toml"))


def parse_lbmpc_scenario(data: Mapping[str, Any], source: str = "<scenario>") -> LbmpcScenario:
    """Validate a scenario table with an ``[lbmpc]`` table (as read from TOML)."""
    table = data.get("lbmpc")
    if not isinstance(table, Mapping):
        raise ScenarioError(f"{source}: an LBMPC bench scenario needs an [lbmpc] table")
    check_keys(source, "lbmpc", table, _LBMPC_KEYS | set().union(*(set(s) for s in SETTINGS.values())))
    kind = table.get("kind")
    if kind not in KINDS:
        raise ScenarioError(f"{source}: lbmpc.kind must be one of {', '.join(KINDS)}, got {kind!r}")
    allowed = SETTINGS[kind]
    extra = sorted(set(table) - _LBMPC_KEYS - set(allowed))
    if extra:
        allowed_keys = ", ".join(sorted(allowed))
        raise ScenarioError(f"{source}: lbmpc.{extra[0]} is not a {kind} setting (allowed: {allowed_keys})")
    scenario = parse_scenario({k: v for k, v in data.items() if k != "lbmpc"}, source)
    labels = {c.label for c in scenario.controllers}
    settings: dict[str, Any] = {}
    for key, default in allowed.items():
        value = table.get(key, default)
        if isinstance(default, list):
            ok = (
                isinstance(value, list)
                and value
                and all(isinstance(p, list) and len(p) == 2 and all(x in labels for x in p) for p in value)
            )
            if not ok:
                raise ScenarioError(
                    f"{source}: lbmpc.{key} must be a list of [learner, baseline] labels of "
                    f"scenario.controllers, got {value!r}"
                )
            value = [list(p) for p in value]
        elif isinstance(default, str):
            if value not in labels:
                raise ScenarioError(f"{source}: lbmpc.{key} = {value!r} is not in scenario.controllers")
        elif isinstance(default, int):
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ScenarioError(f"{source}: lbmpc.{key} must be an integer >= 0, got {value!r}")
            if key.endswith("_segment") and value >= len(scenario.mission.segments):
                raise ScenarioError(
                    f"{source}: lbmpc.{key} = {value} but the mission has {len(scenario.mission.segments)} segments"
                )
        else:
            value = as_number(source, f"lbmpc.{key}", value, positive=True)
        settings[key] = value
    rates = table.get("rates", {})
    check_keys(source, "lbmpc.rates", rates, labels)
    paper = table.get("paper", {})
    if not isinstance(paper, Mapping):
        raise ScenarioError(f"{source}: lbmpc.paper must be a table")
    paper_source = paper.get("source", "")
    if not isinstance(paper_source, str):
        raise ScenarioError(f"{source}: lbmpc.paper.source must be a string")
    goals = table.get("goals", {})
    check_keys(source, "lbmpc.goals", goals, set(GOALS[kind]))
    return LbmpcScenario(
        kind=kind,
        scenario=scenario,
        rate_hz=as_number(source, "lbmpc.rate_hz", table.get("rate_hz", 40.0), positive=True),
        rates={k: as_number(source, f"lbmpc.rates.{k}", v, positive=True) for k, v in rates.items()},
        settings=settings,
        paper={k: as_number(source, f"lbmpc.paper.{k}", v) for k, v in paper.items() if k != "source"},
        paper_source=paper_source,
        goals={k: as_number(source, f"lbmpc.goals.{k}", v) for k, v in goals.items()},
        source=source,
    )






__all__ = ["GOALS", "KINDS", "SETTINGS", "LbmpcScenario", "load_lbmpc_scenario", "parse_lbmpc_scenario"]
