"""Seed 000's scenarios (``configs/scenarios/tcmpc_*.toml``): the shared scenario plus a ``[tcmpc]`` table.

::

    [tcmpc]
    experiment = "rig"              # "simulation" (section IV.A, free flight) or "rig" (IV.B, SIM_ATT_RIG = 1)
    rms_window_s = [0.0, 25.0]      # segment time over which eq 15's RMS is taken
    wind_window_s = [9.5, 18.0]     # where the wind blows (segment time; for the "during wind" rows), optional
    pulse = { channel = "yaw", amplitude_deg = 15.0, start_s = 9.5, duration_s = 7.0 }   # optional: over/undershoot
    altitude_trigger_m = 0.7        # optional: trigger_params are set when the vehicle first passes this height
    trigger_params = { SIM_WIND_N = 1.3 }
    figure = "Figs 15-18"           # the paper's figures this reproduces
    paper_ranking = ["tcmpc", "pid"]   # the paper's claim: its first controller below each other one ...
    paper_metrics = ["attitude_rms_deg"]  # ... on these metrics (from its text / Figs 22-23)

Every mistake raises :class:`~companion.experiments.validate.ScenarioError` naming the file and the key.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from companion.experiments.scenario_config import Scenario, parse_scenario, read_scenario_toml
from companion.experiments.validate import ScenarioError, as_number, as_string, check_keys

EXPERIMENTS = ("simulation", "rig")
CHANNELS = ("roll", "pitch", "yaw")
_KEYS = {
    "experiment", "rms_window_s", "wind_window_s", "pulse", "altitude_trigger_m", "trigger_params", "figure",
    "paper_ranking", "paper_metrics",
}  # fmt: skip
SCENARIOS = ("tcmpc_sim_calm", "tcmpc_sim_wind", "tcmpc_rig_pulse", "tcmpc_rig_wind", "tcmpc_rig_sine")
"""The bench's scenarios, in its order."""


@dataclass(frozen=True, slots=True)
class Pulse:
    """A commanded pulse on one channel (overshoot and undershoot are measured on it)."""

    channel: int
    amplitude_deg: float
    start_s: float
    duration_s: float


@dataclass(frozen=True, slots=True)
class TcmpcScenario:
    """A validated seed 000 scenario."""

    scenario: Scenario
    experiment: str
    rms_window_s: tuple[float, float]
    wind_window_s: tuple[float, float] | None = None
    pulse: Pulse | None = None
    altitude_trigger_m: float | None = None
    trigger_params: Mapping[str, float] = field(default_factory=dict)
    figure: str = ""
    paper_ranking: tuple[str, ...] = ()
    paper_metrics: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        """The scenario's name."""
        return self.scenario.name


def _window(source: str, key: str, value: Any) -> tuple[float, float]:
    if not isinstance(value, list) or len(value) != 2:
        raise ScenarioError(f"{source}: tcmpc.{key} must be [start_s, end_s], got {value!r}")
    a, b = as_number(source, f"tcmpc.{key}", value[0]), as_number(source, f"tcmpc.{key}", value[1])
    if not b > a:
        raise ScenarioError(f"{source}: tcmpc.{key} end must be after its start, got {value!r}")
    return a, b


def parse_tcmpc_scenario(data: Mapping[str, Any], source: str = "<scenario>") -> TcmpcScenario:
    """Validate a scenario with a ``[tcmpc]`` table."""
    table = data.get("tcmpc")
    if not isinstance(table, Mapping):
        raise ScenarioError(f"{source}: a seed 000 scenario needs a [tcmpc] table")
    check_keys(source, "tcmpc", table, _KEYS)
    scenario = parse_scenario({k: v for k, v in data.items() if k != "tcmpc"}, source)
    experiment = table.get("experiment")
    if experiment not in EXPERIMENTS:
        raise ScenarioError(f"{source}: tcmpc.experiment must be one of {EXPERIMENTS}, got {experiment!r}")
    pulse = None
    if "pulse" in table:
        p = table["pulse"]
        check_keys(source, "tcmpc.pulse", p, {"channel", "amplitude_deg", "start_s", "duration_s"})
        if p.get("channel") not in CHANNELS:
            raise ScenarioError(f"{source}: tcmpc.pulse.channel must be one of {CHANNELS}, got {p.get('channel')!r}")
        pulse = Pulse(
            CHANNELS.index(p["channel"]),
            as_number(source, "tcmpc.pulse.amplitude_deg", p.get("amplitude_deg")),
            as_number(source, "tcmpc.pulse.start_s", p.get("start_s")),
            as_number(source, "tcmpc.pulse.duration_s", p.get("duration_s"), positive=True),
        )
    trigger = table.get("altitude_trigger_m")
    params = table.get("trigger_params", {})
    if not isinstance(params, Mapping) or (params and trigger is None):
        raise ScenarioError(f"{source}: tcmpc.trigger_params must be a table and needs tcmpc.altitude_trigger_m")
    metrics = table.get("paper_metrics", [])
    if not isinstance(metrics, list) or not all(isinstance(m, str) for m in metrics):
        raise ScenarioError(f"{source}: tcmpc.paper_metrics must be a list of metric names, got {metrics!r}")
    ranking = table.get("paper_ranking", [])
    labels = {c.label for c in scenario.controllers}
    if not isinstance(ranking, list) or not set(ranking) <= labels:
        raise ScenarioError(f"{source}: tcmpc.paper_ranking must list labels of scenario.controllers, got {ranking!r}")
    return TcmpcScenario(
        scenario=scenario,
        experiment=experiment,
        rms_window_s=_window(source, "rms_window_s", table.get("rms_window_s")),
        wind_window_s=_window(source, "wind_window_s", table["wind_window_s"]) if "wind_window_s" in table else None,
        pulse=pulse,
        altitude_trigger_m=None if trigger is None else as_number(source, "tcmpc.altitude_trigger_m", trigger),
        trigger_params={k: as_number(source, f"tcmpc.trigger_params.{k}", v) for k, v in params.items()},
        figure=as_string(source, "tcmpc.figure", table.get("figure", ""), empty=True),
        paper_ranking=tuple(ranking),
        paper_metrics=tuple(metrics),
    )


def load_tcmpc_scenario(name_or_path: str | Path) -> TcmpcScenario:
    """Read and validate ``configs/scenarios/<name>.toml`` (or a path)."""
    return parse_tcmpc_scenario(*read_scenario_toml(name_or_path, known_glob="tcmpc_*.toml"))


__all__ = ["CHANNELS", "EXPERIMENTS", "SCENARIOS", "Pulse", "TcmpcScenario", "load_tcmpc_scenario"]
