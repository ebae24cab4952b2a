"""``companion bench tube_mpc_paper`` (companion/experiments/tube_mpc_003/bench_tube*.py): the metric definitions on
made-up flights, the table / JSON / Markdown / PNG output, and a short lockstep flight of the scenario over UDP
(tube MPC and the PX4 baseline side by side, two at a time) through the bench's own entry point."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from shipped_configs import attitude_limits, motion_limits

from companion.benches.bench_tube_step import record, time_steps
from companion.cli import build_parser
from companion.controllers.attitude_map import acceleration_bounds
from companion.controllers.base import ControllerConfigError
from companion.controllers.tube.tube_mpc import TubeMpcController
from companion.experiments.scenario_config import load_scenario, parse_scenario, scenario_path
from companion.experiments.tube_mpc_003.bench_tube import fly_run, parse_param_assignments, run
from companion.experiments.tube_mpc_003.bench_tube import main as bench_main
from companion.experiments.tube_mpc_003.bench_tube_metrics import (
    Box,
    RunData,
    active_constraints,
    aggregate,
    run_metrics,
    step_response,
    turn_excursions,
    turn_overshoot,
    violations,
)
from companion.experiments.tube_mpc_003.bench_tube_report import (
    check_goals,
    format_markdown,
    format_table,
    summarise,
    write_report,
)
from companion.runtime.mission_config import StepWindow

DT = 0.02
BOX = Box(motion_limits(max_velocity_horizontal_m_s=3.0), attitude_limits(max_tilt_deg=35.0))


def made_up(label: str = "tube_mpc", seed: int = 1, seconds: float = 70.0, scale: float = 1.0) -> RunData:
    """A flight that follows x = 2 cos(0.1 pi t) north at ``scale`` times the amplitude, hovering level."""
    t = np.arange(0.0, seconds, DT)
    n = t.size
    ref = np.zeros((n, 3))
    ref[:, 0] = 2.0 * np.cos(0.1 * math.pi * t)
    ref[:, 2] = -1.0
    pos = ref.copy()
    pos[:, 0] *= scale
    nan3 = np.full((n, 3), math.nan)
    return RunData(
        label=label,
        seed=seed,
        time_s=t,
        position_ned_m=pos,
        reference_ned_m=ref,
        velocity_ned_m_s=np.zeros((n, 3)),
        euler_rad=np.zeros((n, 3)),
        thrust_setpoint=np.full(n, 0.5),
        solve_time_s=np.full(n, 20e-6),
        step_time_s=np.full(n, 60e-6),
        u0_ned_m_s2=np.zeros((n, 3)) if label != "px4" else nan3,
        nominal_state=np.hstack([ref, np.zeros((n, 3))]) if label == "tube_mpc" else None,
        in_tube=np.ones(n) if label == "tube_mpc" else np.full(n, math.nan),
        tube_half_widths=np.array([0.5, 0.5, 0.5, 0.7, 0.7, 0.7]) if label == "tube_mpc" else None,
        hover_thrust=0.5,
        flight={"overshoot_percent": 1.0, "settling_time_s": 2.0, "fallbacks": 0},
        result="ok",
        error=None,
        wall_time_s=3.0,
    )


def test_turn_overshoot_is_the_excursion_past_the_reference_turning_points() -> None:
    window = StepWindow(10.0, 50.0)
    wide, lagging = made_up(scale=1.1), made_up(scale=0.9)
    metres, percent = turn_overshoot(wide.time_s, wide.position_ned_m, wide.reference_ned_m, window)
    assert metres == pytest.approx(0.2, abs=1e-3) and percent == pytest.approx(10.0, abs=0.1)  # 10 % of 2 m
    inside_m, inside_pct = turn_overshoot(lagging.time_s, lagging.position_ned_m, lagging.reference_ned_m, window)
    assert inside_m == pytest.approx(-0.2, abs=1e-3) and inside_pct == pytest.approx(-10.0, abs=0.1)  # turns inside


def test_turn_overshoot_is_systematic_not_the_noise() -> None:
    window = StepWindow(10.0, 50.0)
    rng = np.random.default_rng(3)
    for true_excess_m in (0.0, 0.005):  # an exact path, then one 5 mm wider at every turn
        run_data = made_up(scale=1.0 + true_excess_m / 2.0)
        t, r = run_data.time_s, run_data.reference_ned_m
        noisy = run_data.position_ned_m + rng.normal(0.0, 0.003, run_data.position_ned_m.shape)  # sensor, 3 mm rms
        metres, _ = turn_overshoot(t, noisy, r, window)
        assert metres == pytest.approx(true_excess_m, abs=0.0015)
        raw = max(float(np.max(np.abs(noisy[:, 0]))) - 2.0, 0.0)  # the raw samples' peak reads the noise
        assert raw > true_excess_m + 0.005
    # A constant 1 cm offset pushes the maxima out and the minima in: not an overshoot, though the worst turn
    # excursion is the offset.
    shifted = made_up()
    shifted.position_ned_m[:, 0] += 0.01
    four = StepWindow(15.0, 55.0)  # turning points at 20, 30, 40 and 50 s: two maxima, two minima
    found = turn_excursions(shifted.time_s, shifted.position_ned_m, shifted.reference_ned_m, four)
    assert sorted(round(e, 4) for _, _, e, _ in found) == [-0.01, -0.01, 0.01, 0.01]
    overshoot_m, _ = turn_overshoot(shifted.time_s, shifted.position_ned_m, shifted.reference_ned_m, four)
    assert overshoot_m == pytest.approx(0.0, abs=1e-4)


def test_violations_count_ticks_outside_x_and_u() -> None:
    run_data = made_up(seconds=2.0)
    mask = np.ones(run_data.time_s.size, dtype=bool)
    assert violations(run_data, BOX, mask) == (0, 0)
    run_data.velocity_ned_m_s[:5, 0] = 3.1  # |v_n| > 3 m/s for 5 ticks
    run_data.velocity_ned_m_s[5:7, 2] = -2.5  # climbing faster than 2 m/s for 2 ticks
    _, u_hi = acceleration_bounds(0.5, BOX.attitude, BOX.limits)
    run_data.u0_ned_m_s2[10:13, 1] = u_hi[1] + 0.01  # u0 outside U for 3 ticks
    run_data.euler_rad[20:24, 0] = math.radians(35.0 + 0.6)  # tilt past the limit and its tolerance, 4 ticks
    run_data.euler_rad[30, 0] = math.radians(35.0 + 0.4)  # within the inner loop's tolerance
    run_data.thrust_setpoint[40] = 1.2  # thrust setpoint outside [min, max]
    assert violations(run_data, BOX, mask) == (7, 8)
    assert violations(run_data, BOX, run_data.time_s >= 0.2) == (0, 8)  # ticks 0-9 are left out


def test_input_violations_use_the_box_the_controller_logged() -> None:
    run_data = made_up(seconds=2.0)
    mask = np.ones(run_data.time_s.size, dtype=bool)
    _, u_hi = acceleration_bounds(0.5, BOX.attitude, BOX.limits)
    run_data.u0_ned_m_s2[:, 0] = -(u_hi[0] + 1.0)  # past the square on every tick
    assert violations(run_data, BOX, mask) == (0, mask.size)
    boxes = np.full((mask.size, 2), u_hi[0] + 2.0)  # the disturbance box was wider along north ...
    boxes[:10, 0] = u_hi[0] + 0.5  # ... except on 10 ticks
    boxes[10:20] = np.nan  # not logged: the square
    with_box = dataclasses.replace(run_data, u_box_ne_m_s2=boxes)
    assert violations(with_box, BOX, mask) == (0, 20)


def test_run_metrics_windows_and_aggregate() -> None:
    run_data = made_up()
    run_data.position_ned_m[run_data.time_s > 60.01, 1] += 1.0  # blown 1 m east in the "wind"
    m = run_metrics(run_data, BOX, StepWindow(0.0, 60.0), StepWindow(10.0, 50.0), StepWindow(60.0, 70.0))
    assert m["rmse_m"] == pytest.approx(0.0, abs=1e-12) and m["max_wind_error_m"] == pytest.approx(1.0)
    assert 0.3 < m["rmse_all_m"] < 0.5  # a sixth of the flight 1 m off
    assert m["tube_exit_ticks_before_wind"] == 0.0 and m["solve_p50_us"] == pytest.approx(20.0)
    other = dict(m, rmse_m=0.2, state_violations=3.0)
    agg = aggregate([m, other])
    assert agg["mean"]["rmse_m"] == pytest.approx(0.1) and agg["std"]["rmse_m"] == pytest.approx(0.1)
    assert agg["total"]["state_violations"] == 3.0 and "rmse_m" not in agg["total"]
    empty = RunData(**{**made_up(seconds=0.0).__dict__, "result": "error", "error": "no vehicle"})
    assert math.isnan(run_metrics(empty, BOX, None, None, None)["rmse_m"])


def test_table_json_markdown_and_plots(tmp_path: Path) -> None:
    scenario = load_scenario("tube_mpc_paper")
    runs = [made_up(label, seed, scale=s) for seed in (1, 2) for label, s in (("tube_mpc", 1.0), ("px4", 1.05))]
    windows = (scenario.rmse_window, scenario.turn_window, scenario.mission.wind_window)
    measured = [(r, run_metrics(r, BOX, *windows)) for r in runs]
    summary = summarise(scenario, measured, wall_time_s=12.3, jobs=2)
    assert summary["controllers"] == ["tube_mpc", "px4"] and summary["seeds"] == [1, 2]
    table = format_table(summary)
    assert "tube_mpc" in table and "0.072" in table and "0.693†" in table  # ours next to the paper's
    assert "goal met      tube_mpc rmse_m <= 0.05" in table
    md = format_markdown(summary)
    assert md.count("\n| tube_mpc |") == 1 and "RMSE [m] (paper)" in md
    files = write_report(tmp_path / "out", summary, [r for r, _ in measured])
    names = {p.name for p in files}
    assert {"results.json", "results.md", "paths_3d.png", "error.png", "tube_tube_mpc.png"} <= names
    data = json.loads((tmp_path / "out" / "results.json").read_text())
    assert data["results"]["px4"]["paper"]["rmse_m"] == pytest.approx(0.693)
    assert data["results"]["tube_mpc"]["mean"]["settling_time_s"] == pytest.approx(2.0)
    assert len(data["results"]["tube_mpc"]["per_seed"]) == 2
    # rule 3: mean ± 95 % CI per metric, orderings through the paired test (px4 1.05x off on both seeds: separated)
    assert data["results"]["tube_mpc"]["ci"]["rmse_m"]["n"] == 2
    assert "paired test max_wind_error_m" in table and "tube_mpc vs px4: tube_mpc < px4" in table
    assert "estimator kalman drag 1.893 1/s" in table and "px4 = px4 (px4.toml), estimator none" in table
    assert all(p.stat().st_size > 1000 for p in files if p.suffix == ".png")
    # the wind's lower bound (bench_tube_wind_bound) for the goal controller's box sits beside the goals
    bound = data["wind_bound"]
    assert bound["wind_m_s"] == 3.5 and bound["box_m"] > bound["physics_m"] > 0.05
    assert "wind error lower bound" in table and "wind error lower bound" in md


def test_step_response_is_measured_from_the_reference_s_jump() -> None:
    t = np.arange(0.0, 20.0, DT)
    ref = np.zeros((t.size, 3))
    ref[t >= 5.0, 0] = 2.0  # a 2 m north step at 5 s
    pos = ref.copy()
    after = t >= 5.0
    tau = t[after] - 5.0
    pos[after, 0] = 2.0 - 2.0 * np.exp(-tau) * np.cos(2.0 * tau)  # overshoots, then settles
    overshoot, settling = step_response(t, pos, ref, StepWindow(4.9, 20.0))
    past = (pos[after, 0] - 2.0).max()
    assert overshoot == pytest.approx(100.0 * past / 2.0) and overshoot > 5.0
    outside = np.nonzero(np.abs(pos[after, 0] - 2.0) > 0.1)[0][-1]  # the 5 % band of the 2 m step
    assert settling == pytest.approx(tau[outside + 1], abs=1e-9) and 1.0 < settling < 3.0
    # a window without a jump has no step; a response that never enters the band has no settling time
    assert all(math.isnan(x) for x in step_response(t, pos, ref, StepWindow(6.0, 20.0)))
    assert math.isnan(step_response(t, ref * 0.5, ref, StepWindow(4.9, 20.0))[1])


def test_active_constraints_count_ticks_on_the_box_the_rate_limit_and_the_tightened_box() -> None:
    run_data = made_up()
    n = run_data.time_s.size
    _lo, hi = acceleration_bounds(0.5, BOX.attitude, BOX.limits)
    u = np.zeros((n, 3))
    u[10, 0] = hi[0]  # on U for one tick: a jump there and back (two rate ticks, 3.4 m/s^2 > 40 m/s^3 * dt)
    u[20:23, 1] = [0.0, 0.8, 0.0]  # a jump of 0.8 m/s^2 in one tick and back: two rate ticks more
    nominal = np.full((n, 9), math.nan)
    nominal[:, :3], nominal[:, 3:6], nominal[:, 6:9] = 0.0, -1.0, 1.0
    nominal[30, 2] = 1.0  # u_bar on the tightened box
    data = dataclasses.replace(run_data, u0_ned_m_s2=u, nominal_input=nominal, u_box_ne_m_s2=None)
    everywhere = np.ones(n, dtype=bool)
    assert active_constraints(data, BOX, everywhere) == (1.0, 4.0, 1.0)
    assert math.isnan(active_constraints(data, dataclasses.replace(BOX, rate_limited=False), everywhere)[1])
    no_jerk = dataclasses.replace(BOX, limits=motion_limits(max_velocity_horizontal_m_s=3.0, max_jerk_m_s3=math.inf))
    assert math.isnan(active_constraints(data, no_jerk, everywhere)[1])  # a limit of inf is no limit: not counted
    before = run_data.time_s < 0.5  # the first 25 ticks: the box and the jumps, not the tightened box
    assert active_constraints(data, BOX, before) == (1.0, 4.0, 0.0)


def test_set_option_parses_plant_parameters() -> None:
    parsed = parse_param_assignments(["SIM_DIST_SIG=0.0", " SIM_WIND_E = 1.5", "SIM_NOISE_EN=0"])
    assert parsed == {"SIM_DIST_SIG": 0.0, "SIM_WIND_E": 1.5, "SIM_NOISE_EN": 0}
    assert type(parsed["SIM_NOISE_EN"]) is int  # plant-sitl refuses "0.0" for an INT32 parameter
    for bad in ("SIM_DIST_SIG", "=1", "SIM_DIST_SIG=nan", "SIM_DIST_SIG=x"):
        with pytest.raises(ValueError, match="PARAM=VALUE"):
            parse_param_assignments([bad])


def test_goals_are_checked_against_means_and_totals() -> None:
    scenario = load_scenario("tube_mpc_paper")
    row = {"mean": {"rmse_m": 0.04, "max_wind_error_m": 0.2, "turn_overshoot_percent": 0.0}, "total": {}}
    rows = {"tube_mpc": row, "mpc": {"mean": {"rmse_m": 0.03}, "total": {}}}
    goals = {g["goal"].split(" (")[0]: g["met"] for g in check_goals(scenario, rows)}
    assert goals["tube_mpc rmse_m <= 0.05"] and not goals["tube_mpc max_wind_error_m <= 0.05"]
    assert not goals["RMSE ordering tube_mpc < mpc"]


def test_cli_entry() -> None:
    args = build_parser().parse_args(["bench", "tube_mpc_paper", "--seeds", "2", "--report", "x"])
    assert (args.which, args.seeds, args.report) == ("tube_mpc_paper", 2, Path("x"))
    assert build_parser().parse_args(["bench", "tube_step"]).which == "tube_step"
    for which in ("tube_mpc_wind", "tube_mpc_flight"):
        assert build_parser().parse_args(["bench", which, "--seeds", "20", "--jobs", "2"]).which == which


def test_the_step_benchmark_records_and_times_the_scenario() -> None:
    scenario = load_scenario("tube_mpc_paper")
    contexts, rmse = record(scenario, steps=150)
    assert len(contexts) == 150 and rmse < 0.2
    timing = time_steps(TubeMpcController(), contexts[:50], repeats=1)
    assert timing["steps"] == 50.0 and 0.0 < timing["p50_us"] <= timing["p99_us"] <= timing["max_us"]


SHORT_S = 7.0  # the take-off and the start of the point-to-point leg


@pytest.fixture(scope="module")
def short_scenario(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The paper scenario cut to its first seconds (before the wind), in a file the bench's workers can load."""
    text = scenario_path("tube_mpc_paper").read_text()
    assert text.count("duration_s = 70.0") == 1
    path = tmp_path_factory.mktemp("bench") / "tube_mpc_paper_short.toml"
    path.write_text(text.replace("duration_s = 70.0", f"duration_s = {SHORT_S}"))
    return path


@pytest.mark.sitl
def test_a_short_flight_of_the_scenario_through_the_bench(short_scenario: Path, tmp_path: Path) -> None:
    labels = ["tube_mpc", "px4"]
    summary = run(str(short_scenario), seeds=1, report=tmp_path, jobs=2, controllers=labels, progress=False, step=False)
    tube, px4 = (summary["results"][label]["per_seed"][0] for label in ("tube_mpc", "px4"))
    print(f"\ntube MPC {tube['rmse_m']:.3f} m, PX4 baseline {px4['rmse_m']:.3f} m RMSE over {SHORT_S:.0f} s")
    for m in (tube, px4):
        assert m["ok"] == 1.0 and m["samples"] >= SHORT_S / DT - 2 and m["fallbacks"] == 0
        assert m["state_violations"] == 0 and m["input_violations"] == 0
    assert tube["rmse_m"] < 0.15  # take-off and the 2 m move under the paper's disturbance
    assert tube["tube_exit_ticks_before_wind"] == 0  # x − x̄ stayed in S
    assert px4["rmse_m"] < 0.6
    assert (tmp_path / "tube_tube_mpc.png").is_file() and (tmp_path / "results.md").is_file()


@pytest.mark.sitl
def test_a_vehicle_that_never_answers_is_a_failed_run_not_an_exception(short_scenario: Path) -> None:
    data = load_scenario(short_scenario)
    table = {
        "scenario": {"name": "x", "airframe": "no_such_airframe", "controllers": ["px4"]},
        "mission": {"takeoff": "offboard"},
        "segment": [{"controller": "px4", "duration_s": 1.0, "trajectory": {"name": "hover"}}],
    }
    broken = parse_scenario(table, "<broken>")
    assert data.airframe == "tube_mpc_sim"
    failed = fly_run(broken, "px4", 1, vehicle_timeout_s=2.0)
    assert failed.result == "error" and failed.error is not None and failed.time_s.size == 0


def test_bad_controller_tables_seeds_and_labels_fail_before_anything_flies(tmp_path: Path, capsys) -> None:
    text = scenario_path("tube_mpc_paper").read_text()
    bad = tmp_path / "bad.toml"
    tube_attitude = 'attitude = { max_tilt_deg = 55.0, horizontal_box = "disturbance" }'  # the first: tube_mpc's
    bad.write_text(text.replace(tube_attitude, tube_attitude.replace("disturbance", "circle"), 1))
    with pytest.raises(ControllerConfigError, match=r"controller 'tube_mpc'.*horizontal_box"):
        run(str(bad), seeds=1, report=tmp_path / "r", progress=False)
    assert not (tmp_path / "r").exists()  # nothing flew, nothing was written
    assert bench_main([str(bad), "--seeds", "1", "--no-progress", "--report", str(tmp_path / "r")]) == 2
    assert bench_main(["--controllers", "nope", "--no-progress"]) == 2
    assert bench_main(["--seeds", "0", "--no-progress", "--report", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "horizontal_box must be one of" in err
    assert "unknown controller label 'nope'" in err and "seeds must be >= 1" in err
