"""companion.experiments.lbmpc_002.ball_scenario: the scenario file validates, and errors name the file and the key."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from companion.controller_configs import configs_dir
from companion.experiments.lbmpc_002.ball_catch import catch_mission, plant_params
from companion.experiments.lbmpc_002.ball_scenario import ScenarioError, load_scenario, parse_scenario

SCENARIO = configs_dir() / "scenarios" / "lbmpc_ball_catching.toml"


def test_the_shipped_scenario() -> None:
    s = load_scenario(SCENARIO)
    assert (s.throws, s.hover_altitude_m, s.airframe, s.controller) == (50, 0.5, "asctec_pelican", "lbmpc")
    assert set(s.controllers) == {"lbmpc", "linear_mpc", "mpc"}
    assert s.ball.noise_m == 0.001 and s.observer.min_measurements == 20
    assert s.estimator_table()["estimator"] == s.estimator
    params = plant_params(s, 17447)
    assert params["SIM_BALL_EN"] == 1 and params["SIM_BALL_ZPORT"] == 17447 and params["SIM_BALL_ZLISTEN"] == 0
    assert params["SIM_BALL_AIM_D"] == pytest.approx(-0.6)
    flown = s.flown_by()
    mission = catch_mission(flown, flown.controller)
    assert mission.takeoff_altitude_m == 0.5 and mission.land
    assert mission.segments[0].duration_s == pytest.approx(s.first_throw_s + 50 * s.throw_period_s)
    segment = mission.segments[0]
    assert segment.controller == "lbmpc" and segment.controller_config == flown.controller_config


def test_controllers_fly_with_their_own_settings() -> None:
    s = load_scenario(SCENARIO)
    lbmpc = s.flown_by()  # seed 002: 40 Hz, reference = the predicted catch point, LBMPC's own estimator
    assert (lbmpc.controller, lbmpc.label, lbmpc.rate_hz, lbmpc.estimator) == ("lbmpc", "lbmpc", 40.0, "passthrough")
    assert lbmpc.reference.max_accel_m_s2 == math.inf and lbmpc.reference.max_speed_m_s == math.inf
    assert lbmpc.controller_config["constraints"]["max_angle_command_deg"] == 30.0
    assert lbmpc.flown_by() is lbmpc and lbmpc.controllers == {}
    mpc = s.flown_by("mpc")
    assert (mpc.controller, mpc.rate_hz, mpc.estimator, mpc.reference.max_accel_m_s2) == ("mpc", 50.0, "kalman", 2.5)
    assert mpc.controller_config["model"]["attitude_lag"] and mpc.estimator_config == {"disturbance_rate_m_s3": 0.05}
    linear = s.flown_by("linear_mpc")
    assert linear.controller == "lbmpc" and linear.controller_config["ekf"] == {"learning": False}
    assert linear.flown_by("lbmpc").controller_config == {}  # resolved: no entries left, a name flies bare
    bare = s.flown_by("pid")  # a registry name without an entry: its own config, the shared values
    assert (bare.controller, bare.controller_config, bare.estimator_config, bare.rate_hz) == ("pid", {}, {}, 50.0)
    assert bare.reference == s.reference


def test_single_controller_form_keeps_its_overrides() -> None:
    s = parse_scenario({"scenario": {"controller": "mpc"}, "controller_config": {"horizon_steps": 30},
                        "estimator_config": {"disturbance_rate_m_s3": 0.05}})
    assert s.flown_by().controller_config == {"horizon_steps": 30}
    assert s.flown_by("mpc").estimator_config == {"disturbance_rate_m_s3": 0.05}
    assert s.flown_by("lbmpc").controller_config == {}  # written for another controller: dropped


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"scenario": {"throws": 0}}, "scenario.throws"),
        ({"scenario": {"throws": 2.5}}, "scenario.throws must be an integer"),
        ({"scenario": {"colour": "red"}}, "unknown key scenario.colour"),
        ({"ball": {"noise": 1.0}}, "unknown key ball.noise"),
        ({"balls": {}}, "unknown section [balls]"),
        ({"intercept": {"smoothing": 2.0}}, "intercept.smoothing"),
        ({"observer": {"drag_coefficient": "high"}}, "observer.drag_coefficient must be a finite number"),
        ({"controller_config": 3}, "[controller_config] must be a table"),
        ({"reference": {"max_accel_m_s2": -math.inf}}, "reference.max_accel_m_s2 must be a number (inf allowed)"),
        ({"ball": {"noise_m": math.inf}}, "ball.noise_m must be a finite number"),
        ({"controllers": {"x": {"rate": 40.0}}}, "unknown key controllers.x.rate"),
        ({"controllers": {"x": {"rate_hz": 0.0}}}, "controllers.x.rate_hz is out of range"),
        ({"controllers": {"x": {"reference": {"max_jerk": 1.0}}}}, "unknown key controllers.x.reference.max_jerk"),
        ({"controllers": {"x": {"controller_config": []}}}, "[controllers.x.controller_config] must be a table"),
        ({"scenario": {"controller": "x"}, "controllers": {"x": {}}, "controller_config": {"a": 1}},
         "both configure the default controller"),
    ],
)
def test_errors_name_the_key(data: dict[str, object], message: str) -> None:
    with pytest.raises(ScenarioError, match=None) as err:
        parse_scenario(data, "x.toml")
    assert message in str(err.value) and "x.toml" in str(err.value)


def test_missing_and_broken_files(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[scenario\n")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(bad)
