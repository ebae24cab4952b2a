"""Seed 000's bench (companion/experiments/tcmpc_000): scenarios load, metrics count what they say, one short
rig flight over MAVLink in lockstep measures the TCMPC's efforts from the vehicle log."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from companion.experiments.scenario_config import scenario_path
from companion.experiments.tcmpc_000.tcmpc_flight import RunData, fly_run
from companion.experiments.tcmpc_000.tcmpc_metrics import pulse_metrics, run_metrics
from companion.experiments.tcmpc_000.tcmpc_report import summarise
from companion.experiments.tcmpc_000.tcmpc_scenario import (
    SCENARIOS,
    Pulse,
    load_tcmpc_scenario,
    parse_tcmpc_scenario,
)
from companion.experiments.validate import ScenarioError


def test_every_scenario_loads_and_flies_the_same_limits_for_every_controller() -> None:
    for name in SCENARIOS:
        ts = load_tcmpc_scenario(name)
        loops = {c.label: c.vehicle_params["SIM_INNER_LOOP"] for c in ts.scenario.controllers}
        assert loops["tcmpc"] == 3 and loops.get("pid", 2) == 2
        # only the attitude loop and its options differ between controllers
        assert all(set(c.vehicle_params) <= {"SIM_INNER_LOOP", "TCMPC_CONSTR", "BMPC_MODE"}
                   for c in ts.scenario.controllers)  # fmt: skip
        assert (ts.experiment == "rig") == (ts.scenario.vehicle_params.get("SIM_ATT_RIG") == 1)


def test_a_bad_tcmpc_table_names_the_key() -> None:
    with open(scenario_path("tcmpc_rig_pulse"), "rb") as f:
        data = tomllib.load(f)
    data["tcmpc"]["pulse"]["channel"] = "heave"
    with pytest.raises(ScenarioError, match=r"tcmpc\.pulse\.channel"):
        parse_tcmpc_scenario(data, "x.toml")


def _synthetic(label: str, u4_step: float) -> RunData:
    t = np.arange(0.0, 25.0, 0.004)
    sp = np.zeros((t.size, 3))
    sp[(t >= 9.5) & (t < 16.5), 2] = math.radians(15.0)
    angle = sp.copy()
    angle[(t >= 10.0) & (t < 10.5), 2] = math.radians(16.5)  # 10 % overshoot
    angle[(t >= 17.0) & (t < 17.5), 2] = -math.radians(0.75)  # 5 % undershoot
    effort = np.zeros((t.size, 4))
    effort[:, 0] = 6.4
    effort[t >= 9.5, 3] = u4_step  # one step of U4 at 9.5 s
    return RunData(label, 1, t, angle, sp, np.zeros((t.size, 3)), np.zeros((t.size, 3)), effort,
                   np.zeros((t.size, 3)), "ok")  # fmt: skip


def test_metrics_measure_the_pulse_and_count_delta_u_violations_on_the_20_ms_grid() -> None:
    ts = load_tcmpc_scenario("tcmpc_rig_pulse")
    ok, bad = run_metrics(ts, _synthetic("tcmpc", 0.1)), run_metrics(ts, _synthetic("pid", 0.3))
    assert ok["overshoot_percent"] == pytest.approx(10.0) and ok["undershoot_percent"] == pytest.approx(5.0)
    assert ok["du_violations"] == 0 and ok["u_violations"] == 0 and ok["max_abs_du4"] == pytest.approx(0.1)
    assert bad["du_violations"] == 1 and bad["max_abs_du4"] == pytest.approx(0.3)
    assert all(math.isnan(v) for v in pulse_metrics(np.array([0.0]), np.array([0.0]), Pulse(2, 15.0, 9.5, 7.0)))
    summary = summarise(ts, {"tcmpc": [ok] * 3, "mpc_unconstrained": [bad] * 3, "pid": [bad] * 3})
    assert summary["metrics"]["pid"]["violations_total"]["du_violations"] == 3


def test_a_short_rig_flight_over_mavlink_pins_the_vehicle_and_keeps_the_tcmpc_within_eq_12() -> None:
    with open(scenario_path("tcmpc_rig_pulse"), "rb") as f:
        data = tomllib.load(f)
    data["segment"][0]["duration_s"] = 3.0
    data["tcmpc"]["pulse"] = {"channel": "yaw", "amplitude_deg": 15.0, "start_s": 0.5, "duration_s": 2.0}
    data["tcmpc"]["rms_window_s"] = [0.0, 3.0]
    # the controller config's pulse starts at 9.5 s: fly it from 0.5 s for 2 s instead
    data["scenario"]["controller"]["tcmpc"]["overrides"]["yaw"].update(start_s=0.5, duration_s=2.0)
    ts = parse_tcmpc_scenario(data, "short.toml")
    run = fly_run(ts, "tcmpc", 1)
    assert run.result == "ok", run.error
    assert run.time_s[-1] == pytest.approx(3.0, abs=0.01) and np.all(run.position_ned_m == run.position_ned_m[0])
    m = run_metrics(ts, run)
    assert m["du_violations"] == 0 and m["u_violations"] == 0
    assert m["max_abs_du4"] == pytest.approx(0.1, rel=1e-6)  # the 15 deg pulse runs into eq 12's |dU4| <= 0.1 N m
    assert math.degrees(run.euler_rad[-150:-125, 2].mean()) == pytest.approx(15.0, abs=1.0)  # tracks the pulse
