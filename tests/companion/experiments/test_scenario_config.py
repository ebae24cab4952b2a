"""Scenario TOML files (companion/experiments/scenario_config.py): the shipped ones parse into what the bench needs, and
every mistake is refused with a ScenarioError naming the file and the key, before anything flies."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path
from typing import Any

import pytest

from companion.controller_configs import configs_dir
from companion.experiments.scenario_config import (
    Scenario,
    ScenarioError,
    estimator_model_mismatches,
    load_scenario,
    parse_scenario,
    scenario_path,
)
from companion.runtime.mission_config import MissionError

PAPER = configs_dir() / "scenarios" / "tube_mpc_paper.toml"


def paper_data() -> dict[str, Any]:
    with open(PAPER, "rb") as f:
        return tomllib.load(f)


def test_the_paper_scenario_parses_with_its_controllers_numbers_and_goals() -> None:
    s = load_scenario("tube_mpc_paper")
    assert isinstance(s, Scenario) and s.source == str(PAPER)
    assert [c.label for c in s.controllers] == ["tube_mpc", "mpc", "lqr", "lqr_ff", "pid", "px4"]
    # the paper's LQR is the regulator; lqr_ff the same controller with the MPC's feed-forward
    assert s.controller("lqr").overrides["feedforward"] == "none"
    assert s.controller("lqr_ff").controller == "lqr" and s.controller("lqr_ff").overrides["feedforward"] == "full"
    assert s.airframe == "tube_mpc_sim" and s.seeds >= 1
    tube = s.controller("tube_mpc")
    assert tube.config_path.name == "tube_mpc.toml" and tube.overrides["tube"]["design_hover_thrust"] == 0.40
    assert s.controller("px4").controller == "px4"
    # seed 003's tables: simulation values first, the real-flight table where the simulation has none
    assert s.paper["tube_mpc"].values["rmse_m"] == pytest.approx(0.072)
    assert s.paper["pid"].values["rmse_m"] == pytest.approx(0.693)
    assert s.paper["px4"].experiment["rmse_m"] == "flight"
    assert s.paper["mpc"].experiment == {
        **s.paper["mpc"].experiment,
        "rmse_m": "simulation",
        "max_wind_error_m": "flight",
    }
    assert s.goals.controller == "tube_mpc" and s.goals.bounds["rmse_m"] == pytest.approx(0.05)
    assert s.goals.ordering == ("tube_mpc", "mpc", "lqr", "pid")
    # the mission part: >= 70 s of tracking, the wind from 60 to 70 s
    assert s.mission.tracking_duration_s >= 70.0
    assert s.mission.wind_window is not None and (s.mission.wind_window.start_s, s.mission.wind_window.end_s) == (
        60,
        70,
    )
    first = s.mission.events[0]
    assert (first.time_s, first.param, first.value) == (60.0, "SIM_WIND_N", 3.5)


def test_vehicle_parameters_merge_per_controller_and_keep_integers() -> None:
    s = load_scenario(PAPER)
    tube, px4 = s.vehicle_params_for("tube_mpc", 7), s.vehicle_params_for("px4", 7)
    assert tube["SIM_SEED"] == 7 and isinstance(tube["SIM_SEED"], int)
    assert tube["SIM_INNER_LOOP"] == 1 and isinstance(tube["SIM_INNER_LOOP"], int)  # INT32: "1.0" is refused
    assert px4["SIM_INNER_LOOP"] == 0 and px4["SIM_DIST_AMP"] == pytest.approx(0.5)
    assert s.seed_values(3) == [s.first_seed, s.first_seed + 1, s.first_seed + 2]


def test_each_controller_flies_the_estimator_of_its_own_model() -> None:
    """Rule 1: the drag-modelling controllers share the drag-1.893 filter, the PID gets drag 0, PX4 none."""
    s = load_scenario(PAPER)
    assert estimator_model_mismatches(s) == []
    for label in ("tube_mpc", "mpc", "lqr", "lqr_ff"):
        assert s.estimator_for(label) == s.estimator and s.estimator["drag_per_s"] == pytest.approx(1.893)
    pid = s.estimator_for("pid")
    assert pid["drag_per_s"] == 0.0 and {**pid, "drag_per_s": s.estimator["drag_per_s"]} == s.estimator
    assert s.estimator_for("px4") == {"estimator": "passthrough"}


def test_an_estimator_set_up_for_another_controller_s_model_is_named() -> None:
    data = copy.deepcopy(paper_data())
    del data["scenario"]["controller"]["pid"]["estimator"]  # the PID back on the MPCs' drag-1.893 filter
    data["scenario"]["controller"]["mpc"]["estimator"] = {"estimator": "kalman"}  # the shipped drag 0
    found = estimator_model_mismatches(parse_scenario(data, "bad.toml"))
    assert len(found) == 2
    assert "controller 'mpc' models drag 1.893 1/s but its Kalman estimator 0 1/s" in found[0]
    assert "controller 'pid' models drag 0 1/s but its Kalman estimator 1.893 1/s" in found[1]


def test_the_step_scenario_takes_the_paper_scenario_s_keys_it_does_not_set() -> None:
    base, step = load_scenario(PAPER), load_scenario("tube_mpc_paper_step")
    assert base.step_scenario == "tube_mpc_paper_step" and step.step_scenario is None
    assert step.airframe == base.airframe and step.controllers == base.controllers
    assert step.estimator == base.estimator and step.vehicle_params == base.vehicle_params and step.seeds == base.seeds
    assert step.estimator_for("pid") == base.estimator_for("pid")
    # its own: the paper's overshoot and settling columns only, no goals, the step mission
    assert step.paper["pid"].values == {"overshoot_percent": 15.2, "settling_time_s": 10.12}
    assert step.goals.controller is None and step.mission.wind_window is None
    assert [(w.start_s, w.end_s) for w in step.mission.step_windows] == [(7.9, 28.0)]


def test_the_real_flight_scenario_is_the_paper_s_sec_4_3_on_its_own_airframe() -> None:
    s = load_scenario("tube_mpc_flight")
    assert s.airframe == "zy_x150" and [c.label for c in s.controllers] == ["tube_mpc", "mpc", "px4"]
    assert s.telemetry_rates_hz == {"LOCAL_POSITION_NED": 120.0} and s.vehicle_params["SIM_INNER_LOOP"] == 0
    assert estimator_model_mismatches(s) == [] and s.estimator_for("px4") == {"estimator": "passthrough"}
    assert {k: p.values["rmse_m"] for k, p in s.paper.items()} == {"tube_mpc": 0.072, "mpc": 0.141, "px4": 0.693}
    assert all(set(p.experiment.values()) == {"flight"} for p in s.paper.values())
    winds = [e.value for e in s.mission.events]
    assert max(winds) == pytest.approx(3.5) and winds[-1] == 0.0 and winds[:-1] == sorted(winds[:-1])
    with open(configs_dir() / "airframes" / "zy_x150.toml", "rb") as f:
        airframe = tomllib.load(f)
    assert airframe["mass_kg"] == 0.35 and 2 * airframe["arm_length_m"] == pytest.approx(0.150)


def test_telemetry_rates_must_be_message_names_and_positive_rates() -> None:
    _expect(_with(("scenario", "telemetry_rates_hz"), {"position": 10.0}), r"is not a MAVLink message name")
    _expect(_with(("scenario", "telemetry_rates_hz"), {"ODOMETRY": 0.0}), r"telemetry_rates_hz.ODOMETRY must be > 0")
    _expect(_with(("scenario", "telemetry_rates_hz"), 120.0), r"telemetry_rates_hz must be a table")


def test_a_bad_base_is_named(tmp_path: Path) -> None:
    data = {"scenario": {"base": str(tmp_path / "nowhere.toml")}}
    _expect(data, r"nowhere.toml: scenario file not found")
    loop = tmp_path / "loop.toml"
    loop.write_text(f'[scenario]\nbase = "{loop}"\n')
    with pytest.raises(ScenarioError, match=r"scenario.base nests more than"):
        load_scenario(loop)
    _expect(_with(("scenario", "step_scenario"), 3), r"scenario.step_scenario must be a non-empty string")


def _expect(data: dict[str, Any], match: str) -> None:
    with pytest.raises(ScenarioError, match=match):
        parse_scenario(data, "bad.toml")


def _with(path: tuple[str, ...], value: Any) -> dict[str, Any]:
    data = copy.deepcopy(paper_data())
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return data


@pytest.mark.parametrize(
    ("path", "value", "match"),
    [
        (("scenario", "colour"), "red", r"bad.toml: unknown key scenario.colour"),
        (("scenario", "controllers"), [], r"bad.toml: scenario.controllers must be a non-empty list"),
        (("scenario", "controllers"), ["mpc", "mpc"], r"lists a controller twice"),
        (("scenario", "seeds"), 0, r"bad.toml: scenario.seeds must be an integer >= 1"),
        (("scenario", "rmse_window_s"), [60.0, 10.0], r"scenario.rmse_window_s end must be after start"),
        (("scenario", "estimator"), {"estimator": "magic"}, r"scenario.estimator must be"),
        (("scenario", "vehicle_params", "SIM_DIST_AMP"), "much", r"scenario.vehicle_params.SIM_DIST_AMP must be"),
        (
            ("scenario", "controller", "tube_mpc", "config"),
            "no_such_file",
            r"controller.tube_mpc.config: no controller",
        ),
        (("scenario", "controller", "mpc", "controller"), "warp", r"scenario.controller.mpc.controller: unknown"),
        (("scenario", "controller", "mpc", "gains"), {}, r"unknown key scenario.controller.mpc.gains"),
        (("scenario", "controller", "pid", "estimator"), "magic", r"scenario.controller.pid.estimator must be"),
        (("scenario", "paper", "simulation", "mpc", "rmse"), 0.1, r"unknown key scenario.paper.simulation.mpc.rmse"),
        (("scenario", "paper", "simulation", "ghost"), {"rmse_m": 1.0}, r"unknown key scenario.paper.simulation.ghost"),
        (("scenario", "goals", "controller"), "ghost", r"scenario.goals.controller 'ghost' is not in"),
        (("scenario", "goals", "ordering"), ["tube_mpc", "ghost"], r"scenario.goals.ordering must list"),
        (("mission", "takeoff"), "jump", r"bad.toml: mission.takeoff must be"),
    ],
)
def test_bad_values_name_the_file_and_the_key(path: tuple[str, ...], value: Any, match: str) -> None:
    _expect(_with(path, value), match)


def test_mission_errors_are_scenario_errors_and_the_cli_catches_them_as_mission_errors() -> None:
    data = paper_data()
    del data["segment"]
    with pytest.raises(ScenarioError, match=r"bad.toml: a mission needs at least one \[\[segment\]\]") as info:
        parse_scenario(data, "bad.toml")
    assert isinstance(info.value, MissionError)
    _expect({"mission": {}}, r"bad.toml: a scenario needs a \[scenario\] table")


def test_file_errors_name_the_file(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match=r"nowhere.toml: scenario file not found \(known: .*tube_mpc_paper"):
        load_scenario(tmp_path / "nowhere.toml")
    broken = tmp_path / "broken.toml"
    broken.write_text("[scenario\nname = 1\n")
    with pytest.raises(ScenarioError, match=r"broken.toml: not valid TOML"):
        load_scenario(broken)
    assert scenario_path("tube_mpc_paper") == PAPER and scenario_path(broken) == broken
