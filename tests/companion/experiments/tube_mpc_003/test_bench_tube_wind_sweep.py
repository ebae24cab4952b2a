"""Seed 003's wind sweep (companion/experiments/tube_mpc_003/bench_tube_wind_sweep.py): the [wind_sweep] table, the
fan-like ramp it turns into mission events, force -> wind speed through the airframe's K1, and the table."""

from __future__ import annotations

from typing import Any

import pytest

from companion.experiments.scenario_config import ScenarioError
from companion.experiments.tube_mpc_003.bench_tube_wind_sweep import (
    at_force,
    format_markdown,
    load_sweep,
    parse_sweep,
    summarise,
)

GOOD: dict[str, Any] = {"forces_n": [0.3, 2.0], "onset_s": 5.0, "ramp_s": 2.0, "ramp_steps": 4, "off_s": 15.0}


def test_the_shipped_sweep_ramps_each_force_like_a_fan_through_k1() -> None:
    scenario, sweep, _, _ = load_sweep("tube_mpc_paper_wind")
    assert sweep.forces_n == (0.3, 0.6, 1.0, 1.5, 2.0) and sweep.axis == "N"
    assert [c.label for c in scenario.controllers] == ["tube_mpc", "mpc", "lqr", "lqr_ff", "pid", "px4"]
    flown, speed = at_force("tube_mpc_paper_wind", 1.5)
    assert speed == pytest.approx(1.5 / 0.602)  # [paper] K1 = 0.602 N s/m: a hovering vehicle feels 1.5 N
    events = [(e.time_s, e.param, e.value) for e in flown.mission.events]
    assert len(events) == sweep.ramp_steps + 1 and all(p == "SIM_WIND_N" for _, p, _ in events)
    values = [v for _, _, v in events]
    assert values[:-1] == sorted(values[:-1]) and values[-2] == pytest.approx(speed) and values[-1] == 0.0
    assert events[0][0] == sweep.onset_s and events[-2][0] == pytest.approx(sweep.onset_s + sweep.ramp_s * 0.95)
    assert events[-1][0] == sweep.off_s and flown.mission.wind_window is not None


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"forces_n": []}, r"wind_sweep.forces_n must be a non-empty list"),
        ({"forces_n": [0.5, -1.0]}, r"wind_sweep.forces_n must be > 0"),
        ({"axis": "D"}, r"wind_sweep.axis must be 'N' or 'E'"),
        ({"off_s": 6.0}, r"off_s after onset_s \+ ramp_s"),
        ({"ramp_steps": 0}, r"wind_sweep.ramp_steps must be an integer >= 1"),
        ({"gust": 1.0}, r"unknown key wind_sweep.gust"),
    ],
)
def test_bad_sweep_tables_are_named(change: dict[str, Any], match: str) -> None:
    with pytest.raises(ScenarioError, match=match):
        parse_sweep("bad.toml", {**GOOD, **change})


def test_the_table_has_a_ci_per_controller_and_force_and_a_paired_test_per_force() -> None:
    scenario, _, _, _ = load_sweep("tube_mpc_paper_wind")
    sweep = parse_sweep("x", GOOD)
    flown = [
        (label, seed, force, {"max_wind_error_m": force * (0.1 if label == "tube_mpc" else 0.2) + 0.001 * seed,
                              "rmse_m": 0.01})
        for force in sweep.forces_n for seed in (1, 2, 3) for label in ("tube_mpc", "mpc")
    ]  # fmt: skip
    summary = summarise(scenario, sweep, {0.3: 0.5, 2.0: 3.3}, flown)
    first = summary["forces"][0]
    assert first["results"]["tube_mpc"]["ci"]["max_wind_error_m"]["mean"] == pytest.approx(0.032)
    assert [c["verdict"] for f in summary["forces"] for c in f["comparisons"]] == ["tube_mpc < mpc"] * 2
    md = format_markdown(summary)
    assert "| tube_mpc | 0.032 ± 0.002 | 0.202 ± 0.002 | 0.066 |" in md
    assert "- 2 N, paired test: tube_mpc vs mpc: tube_mpc < mpc" in md and "[chosen]" in md
