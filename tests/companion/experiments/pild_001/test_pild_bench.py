"""Seed 001's bench: scenario files, per-axis metrics, the paired-test table, and one short lockstep flight."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from companion.experiments.pild_001 import bench, flight
from companion.experiments.pild_001.flight import FlightData, fly_run
from companion.experiments.pild_001.metrics import PAPER_DT_S, step_metrics, tracking_metrics
from companion.experiments.pild_001.report import format_markdown, summarise_scenario
from companion.experiments.pild_001.scenario import load_pild_scenario, parse_pild_scenario
from companion.experiments.scenario_config import ScenarioError, scenario_path


def _run(label: str, seed: int, t: np.ndarray, x: np.ndarray, ref_x: np.ndarray) -> FlightData:
    n = t.size
    p = np.column_stack([x, np.zeros(n), -np.ones(n)])
    r = np.column_stack([ref_x, np.zeros(n), -np.ones(n)])
    e3 = np.zeros((n, 3))
    u = np.column_stack([np.linspace(0.0, 1.0, n), np.zeros(n), np.zeros(n)])
    return FlightData(label, seed, t, p, r, e3, e3, np.full(n, 0.5), u, "ok", None, 1.0)


def test_the_four_scenarios_load_and_a_bad_pild_table_names_the_key() -> None:
    for name in bench.SCENARIOS:
        s = load_pild_scenario(name)
        assert s.labels == ("pild", "pid", "pd") and s.scenario.airframe == "parrot_minidrone"
        assert s.scenario.vehicle_params["SIM_INNER_LOOP"] == 4 and s.scenario.seeds >= 10
    steps = load_pild_scenario("pild_steps")
    assert [st.axis for st in steps.steps] == ["x", "y", "z", "psi"]
    assert steps.paper["overshoot_percent"]["pild"] == (4.72, 4.72, 5.40, 5.22)
    data = tomllib.loads(scenario_path("pild_steps").read_text())
    data["pild"]["kind"] = "sprint"
    with pytest.raises(ScenarioError, match=r"pild\.kind must be one of steps, tracking"):
        parse_pild_scenario(data, "x.toml")
    data["pild"] = {"kind": "steps", "steps": [["w", 1.0, 1.0]]}
    with pytest.raises(ScenarioError, match=r"pild.steps\[0\] must be \[axis, time_s, size\]"):
        parse_pild_scenario(data, "x.toml")


def test_step_and_tracking_metrics_on_a_known_response() -> None:
    t = np.arange(0.0, 10.0, 0.02)
    ref = np.where(t >= 1.0, 1.0, 0.0)
    x = np.where(t >= 1.0, 1.0 - np.exp(-(t - 1.0)) * np.cos(3.0 * (t - 1.0)), 0.0)
    run = _run("pild", 1, t, x, ref)
    s = load_pild_scenario("pild_steps")
    m = step_metrics(run, s.steps[:1], 0.02)["x"]
    k = np.nonzero(t >= 1.0)[0]
    assert m["overshoot_percent"] == pytest.approx((x[k].max() - 1.0) * 100.0)
    outside = np.nonzero(np.abs(x[k] - 1.0) > 0.02)[0]
    assert m["settling_time_s"] == pytest.approx(t[k][outside[-1] + 1] - 1.0)
    tm = tracking_metrics(run, (0.0, 10.0))["x"]
    e = ref - x
    assert tm["itae"] == pytest.approx(np.sum(t * np.abs(e)) * 0.02)
    assert tm["ise_eq31"] == pytest.approx(np.sum(e**2) * 0.02 / PAPER_DT_S)
    assert tm["control_measure"] == pytest.approx(1.0)  # the law output ramps 0 -> 1 once
    failed = flight.failed("pd", 1, "no vehicle", 0.0)
    assert math.isnan(tracking_metrics(failed, None)["x"]["itae"])


def test_orderings_come_from_the_paired_test_and_the_table_shows_the_paper() -> None:
    s = load_pild_scenario("pild_square")
    t = np.arange(0.0, 30.0, 0.02)
    ref = np.where(t >= 5.0, 1.0, 0.0)
    runs = []
    for seed in range(10):
        lag = {"pild": 0.3, "pid": 0.6, "pd": 0.3 + (0.04 if seed % 2 else -0.04)}
        for label in s.labels:
            x = np.where(t >= 5.0 + lag[label], 1.0, 0.0)
            run = _run(label, seed, t, x, ref)
            runs.append((run, bench.measure(s, run)))
    sc = summarise_scenario(s, runs, bench.TRACKING_KEYS)
    verdicts = {(o["metric"], o["axis"], o["b"]): o["verdict"] for o in sc["orderings"]}
    assert verdicts[("itae", "x", "pid")] == "PI^l-D < PID"
    assert verdicts[("itae", "x", "pd")] == "tie"
    row = next(r for r in sc["rows"] if r["metric"] == "itae_eq31" and r["axis"] == "x" and r["controller"] == "pild")
    assert row["paper"] == 2.3e3 and row["n"] == 10
    md = format_markdown({"bench": "pild_paper", "seed_values": list(range(10)), "executor": "test",
                          "wall_time_s": 1.0, "scenarios": {s.name: sc}})  # fmt: skip
    assert "| itae_eq31 | x |" in md and "[2300]" in md and "PI^l-D < PID (p=" in md


def test_a_short_lockstep_flight_of_the_steps_scenario(tmp_path: Path) -> None:
    data = tomllib.loads(scenario_path("pild_steps").read_text())
    data["segment"][0]["duration_s"] = 4.0
    data["segment"][0]["trajectory"] = {"name": "setpoint_steps", "points_ned_m": [[0, 0, -1], [0.5, 0, -1]],
                                        "times_s": [0.0, 1.0], "end_s": 4.0}  # fmt: skip
    data["pild"]["steps"] = [["x", 1.0, 0.5]]
    s = parse_pild_scenario(data, str(tmp_path / "pild_short.toml"))
    run = fly_run(s, "pild", 101)
    assert run.ok, run.error
    assert run.time_s[-1] == pytest.approx(4.0, abs=0.1)
    x_end = run.position_ned_m[run.time_s > 3.5, 0]
    assert np.all(np.abs(x_end - 0.5) < 0.1)  # the x step of 0.5 m was flown over MAVLink
    assert np.isfinite(run.law_output[5:]).all()
    m = bench.measure(s, run)["x"]
    assert 0.0 <= m["overshoot_percent"] < 60.0 and m["settling_time_s"] < 3.0
