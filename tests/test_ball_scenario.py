"""companion.ball_scenario: the scenario file validates, and errors name the file and the key."""

from __future__ import annotations

from pathlib import Path

import pytest

from companion.ball_catch import catch_mission, plant_params
from companion.ball_scenario import ScenarioError, load_scenario, parse_scenario
from companion.controller_configs import configs_dir

SCENARIO = configs_dir() / "scenarios" / "lbmpc_ball_catching.toml"


def test_the_shipped_scenario() -> None:
    s = load_scenario(SCENARIO)
    assert (s.throws, s.hover_altitude_m, s.airframe, s.controller) == (50, 0.5, "asctec_pelican", "mpc")
    assert s.ball.noise_m == 0.001 and s.observer.min_measurements == 20
    assert s.estimator_table()["estimator"] == s.estimator
    params = plant_params(s, 17447)
    assert params["SIM_BALL_EN"] == 1 and params["SIM_BALL_ZPORT"] == 17447 and params["SIM_BALL_ZLISTEN"] == 0
    assert params["SIM_BALL_AIM_D"] == pytest.approx(-0.6)
    mission = catch_mission(s, s.controller)
    assert mission.takeoff_altitude_m == 0.5 and mission.land
    assert mission.segments[0].duration_s == pytest.approx(s.first_throw_s + 50 * s.throw_period_s)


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
