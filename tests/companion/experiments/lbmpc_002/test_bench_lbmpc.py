"""``companion bench lbmpc``: its scenario files, its metrics, a short lockstep flight over UDP, its report."""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from companion.controller_configs import configs_dir, controller_config
from companion.controllers.base import ControlContext
from companion.controllers.lbmpc.lbmpc import LbmpcController
from companion.experiments.lbmpc_002.bench_lbmpc import SCENARIOS
from companion.experiments.lbmpc_002.bench_lbmpc_flight import LOG_KEYS, LbmpcRun, fly_run, mission_for
from companion.experiments.lbmpc_002.bench_lbmpc_measure import first_settled
from companion.experiments.lbmpc_002.bench_lbmpc_metrics import GroundEffect, analyse, step_metrics
from companion.experiments.lbmpc_002.bench_lbmpc_report import format_table, write_report
from companion.experiments.lbmpc_002.bench_lbmpc_scenario import load_lbmpc_scenario, parse_lbmpc_scenario
from companion.experiments.scenario_config import ScenarioError
from companion.references import Hover
from mavlink_bridge.frames import euler_to_quat
from mavlink_bridge.types import VehicleState


def _read(name: str) -> dict[str, Any]:
    with open(configs_dir() / "scenarios" / f"{name}.toml", "rb") as f:
        return tomllib.load(f)


@pytest.mark.parametrize("short", sorted(SCENARIOS))
def test_scenario_files_load_and_their_controllers_build(short: str) -> None:
    lb = load_lbmpc_scenario(SCENARIOS[short])
    assert lb.kind == short and lb.scenario.airframe == "asctec_pelican"
    assert lb.rate_for(lb.labels[0]) == 40.0  # seed 002's 40 Hz
    assert lb.paper and lb.scenario.seeds >= 20  # issue 13: >= 20 seeds per table
    for label in lb.labels:
        mission, override, overrides = mission_for(lb, label)
        for seg in mission.segments:  # every segment's config is a valid config of its controller
            cfg = controller_config(
                override, {**(seg.controller_config if seg.controller == override else {}), **overrides}
            )
            assert cfg["controller"] in ("lbmpc", "mpc")
        if cfg["controller"] == "lbmpc":  # and it builds (the robust observer check of the dual EKF passes)
            LbmpcController.from_config(cfg)


def test_ground_effect_reference_is_the_papers_rotor_plane_height() -> None:
    lb = load_lbmpc_scenario(SCENARIOS["ground_effect"])
    ge = GroundEffect.from_airframe(lb.scenario.airframe, lb.scenario.vehicle_params)
    z = lb.scenario.mission.segments[lb.settings["low_segment"]].trajectory["origin_ned_m"][2]
    assert ge.rotor_plane_height_m - z == pytest.approx(0.19, abs=1e-9)  # seed 002: 3 cm clearance, 0.19 m
    assert float(ge.gain(z)) == pytest.approx(1.06, abs=5e-4)  # "approximately 6% more thrust"
    assert float(ge.gain(-1.0)) == pytest.approx(1.0, abs=2e-3)  # out of ground effect at 1 m
    assert float(ge.gain(0.5)) == ge.max_gain  # rotor plane below the ground: clamped


def test_segment_configs_and_entry_overrides_merge_key_by_key() -> None:
    lb = load_lbmpc_scenario(SCENARIOS["mislearning"])
    mission, name, overrides = mission_for(lb, "lbmpc")
    assert name == "lbmpc" and overrides == {}
    first, later = mission.segments[0].controller_config["ekf"], mission.segments[1].controller_config["ekf"]
    assert first["learning"] is False and first["upsilon_scale"] == 1.0  # the segment's switch survives the entry's Υ
    assert later["upsilon_scale"] == 1.0 and len(later["upsilon_std"]) == 12
    mis, _, _ = mission_for(lb, "lbmpc_mislearning")
    assert mis.segments[1].controller_config["ekf"]["upsilon_scale"] == 1e4
    ge = load_lbmpc_scenario(SCENARIOS["ground_effect"])
    mission, name, overrides = mission_for(ge, "mpc")  # another controller: the lbmpc segment configs do not apply
    assert name == "mpc" and all(s.controller == "mpc" and not s.controller_config for s in mission.segments)


def test_bad_lbmpc_tables_name_the_key() -> None:
    data = _read("lbmpc_ground_effect")
    with pytest.raises(ScenarioError, match=r"lbmpc\.kind"):
        parse_lbmpc_scenario({**data, "lbmpc": {**data["lbmpc"], "kind": "hover"}}, "x.toml")
    with pytest.raises(ScenarioError, match="compare_step"):
        parse_lbmpc_scenario({**data, "lbmpc": {**data["lbmpc"], "compare_step": 3}}, "x.toml")
    with pytest.raises(ScenarioError, match=r"lbmpc\.learner"):
        parse_lbmpc_scenario({**data, "lbmpc": {**data["lbmpc"], "learner": "nobody"}}, "x.toml")
    with pytest.raises(ScenarioError, match="low_segment"):
        parse_lbmpc_scenario({**data, "lbmpc": {**data["lbmpc"], "low_segment": 9}}, "x.toml")
    with pytest.raises(ScenarioError, match=r"\[lbmpc\]"):
        parse_lbmpc_scenario({k: v for k, v in data.items() if k != "lbmpc"}, "x.toml")


def test_settled_time_needs_the_dwell() -> None:
    t = np.arange(0.0, 3.0, 0.025)
    ok = t >= 1.0
    ok[(t > 1.2) & (t < 1.3)] = False  # a blip out of the band restarts the dwell
    assert first_settled(t, ok, 0.5, 3.0) == pytest.approx(1.3, abs=0.03)
    assert math.isnan(first_settled(t, np.zeros_like(ok), 0.5, 3.0))


def _run(t: np.ndarray, x: np.ndarray, ref: np.ndarray, segment: np.ndarray) -> LbmpcRun:
    n = len(t)
    pos = np.column_stack([x, np.zeros(n), -np.ones(n)])
    refs = np.column_stack([ref, np.zeros(n), -np.ones(n)])
    return LbmpcRun("s", "c", 1, 40.0, t, segment, pos, refs, np.zeros(n), np.zeros(n),
                    {k: np.zeros(n) for k in LOG_KEYS}, t, pos, np.zeros(n, dtype=bool))  # fmt: skip


def test_step_overshoot_is_measured_past_the_new_setpoint_in_percent_of_the_step() -> None:
    t = np.arange(0.0, 7.0, 0.01)
    step = t >= 3.5
    ref = np.where(step, 1.0, -1.0)
    # a second-order-like response to +1 m overshooting by 0.1 m at its peak
    x = np.where(step, 1.0 - 2.0 * np.exp(-(t - 3.5) * 2.0) * np.cos((t - 3.5) * 2.0 * 1.2), -1.0)
    steps = step_metrics(_run(t, x, ref, step.astype(int)), [(0.0, 3.5), (3.5, 7.0)], 1, 0.05)
    peak = float(np.max(x[step]) - 1.0)
    assert len(steps) == 1 and steps[0]["to_m"] == 1.0 and steps[0]["from_m"] == -1.0
    assert steps[0]["overshoot_m"] == pytest.approx(peak, abs=1e-9)
    assert steps[0]["overshoot_percent"] == pytest.approx(100.0 * peak / 2.0, abs=1e-9)


def _ctx(t: float, applied: bool) -> ControlContext:
    state = VehicleState(t, (0.0, 0.0, -1.0), (0.0, 0.0, 0.0), euler_to_quat(0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    return ControlContext(t, state, Hover(origin_ned_m=(0.0, 0.0, -1.0), hold_s=100.0), setpoint_applied=applied)


def test_lbmpc_does_not_learn_from_setpoints_the_vehicle_does_not_fly() -> None:
    ctrl = LbmpcController.from_config(controller_config("lbmpc"))
    for i in range(20):  # priming: PX4 holds the vehicle, the output is not what moved it
        out = ctrl.step(_ctx(i * 0.025, applied=False))
        assert out.fallback is None
    assert ctrl.ekf.updates == 0 and np.all(ctrl.beta == 0.0)
    for i in range(20, 40):
        ctrl.step(_ctx(i * 0.025, applied=True))
    assert ctrl.ekf.updates == 20  # from the first applied tick on: one update a tick


@pytest.mark.sitl
def test_short_ground_effect_flight_learns_the_thrust_gain_and_reports(tmp_path: Path) -> None:
    """≈ 8 s simulated over UDP in lockstep: take off to 0.5 m, hover 1 s, 3 cm clearance for 3.5 s."""
    data = _read("lbmpc_ground_effect")
    # a quicker PX4 take-off than the default (3 s ramp, 1.5 m/s) keeps the flight short
    params = {"MPC_TKO_RAMP_T": 0.5, "MPC_TKO_SPEED": 3.0, "COM_SPOOLUP_TIME": 0.3}
    data["mission"] = {**data["mission"], "takeoff_altitude_m": 0.5, "hold_s": 0.0, "land": False, "params": params}
    hover, low = dict(data["segment"][0]), dict(data["segment"][1])
    hover.update(duration_s=1.0, trajectory={"name": "hover", "origin_ned_m": [0.0, 0.0, -0.5], "hold_s": 100.0})
    low["duration_s"] = 3.5
    data["segment"] = [hover, low, {**hover, "duration_s": 0.5}]
    data["lbmpc"] = {**data["lbmpc"], "hold_window_s": 1.0}
    lb = parse_lbmpc_scenario(data, "<short ground effect>")
    run = fly_run(lb, "lbmpc", seed=3)
    assert run.result == "ok", run.error
    assert run.sim_time_s <= 10.0  # simulated seconds, take-off included
    assert run.fallbacks == 0
    t, ratio = run.time_s, run.log["thrust_gain_ratio"]
    before, hold = t < 1.0, (t > 3.5) & (t < 4.5)
    assert np.all(np.abs(ratio[before] - 1.0) < 0.02)  # out of ground effect: the nominal K_T
    # 3 cm clearance, rotor plane ~0.19 m: the plant's gain is ~1.055-1.06; LBMPC learned it (paper: +6 %)
    assert 1.035 < float(np.mean(ratio[hold])) < 1.08
    summary = analyse(lb, {"lbmpc": run})
    m = summary["controllers"]["lbmpc"]
    assert abs(m["hold_error_m"]) < 0.015 and m["ground_contacts"] == 0
    assert m["ratio_error_percent"] is not None and abs(m["ratio_error_percent"]) < 1.5
    text = format_table(summary)
    assert "paper" in text and "true gain at hold" in text
    files = write_report(tmp_path, summary, {"lbmpc": run})
    assert {p.name for p in files} >= {"results.json", "results.txt", "fig2_thrust_ratio.png"}
    saved = json.loads((tmp_path / "results.json").read_text())
    assert saved["summary"]["controllers"]["lbmpc"]["ratio_hold"] == pytest.approx(m["ratio_hold"])
    assert len(saved["runs"]["lbmpc"]["log"]["thrust_gain_ratio"]) == len(t)
    assert (tmp_path / "fig2_thrust_ratio.png").stat().st_size > 10_000
