"""Ball catching end to end: plant-sitl in lockstep throws, zenoh carries the 120 Hz feed, LBMPC catches.

A short run of the shipped scenario with its controller, LBMPC (3 throws, then 2 again with the same seed),
and 2 throws with its linear-MPC entry. Assertions are on the intercept (enough measurements, early and
accurate predictions) and the flight outcome (catches, the vehicle's truth), plus lockstep determinism;
measured numbers are printed (``pytest -s``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from companion.controller_configs import configs_dir
from companion.experiments.lbmpc_002.ball_catch import run_ball_catching
from mavlink_bridge.flight_log import read_log

pytestmark = pytest.mark.sitl

SCENARIO = configs_dir() / "scenarios" / "lbmpc_ball_catching.toml"


@pytest.fixture(scope="module")
def three(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], Path]:
    folder = tmp_path_factory.mktemp("ball_catch")
    return run_ball_catching(SCENARIO, throws=3, report_dir=folder), folder


def test_intercept_and_flight_outcome(three: tuple[dict[str, Any], Path]) -> None:
    result, folder = three
    assert result["flight"]["result"] == "ok" and result["flight"]["error"] is None
    assert result["flight"]["fallbacks"] == 0 and result["flight"]["deadline_misses"] == 0
    assert (result["controller"], result["controller_label"], result["rate_hz"]) == ("lbmpc", "lbmpc", 40.0)
    assert result["reference_limits"]["max_accel_m_s2"] == math.inf  # seed 002: the reference is the catch point
    assert result["throws"] == 3
    for throw in result["per_throw"]:
        assert throw["measurements"] > 100  # ~1.3 s of flight at 120 Hz before the cup plane
        assert throw["first_prediction_lead_s"] > 0.8  # paper: "roughly 1 second"
        assert throw["first_prediction_error_m"] < 0.05
        assert throw["final_prediction_error_m"] < 0.01
        assert math.isfinite(throw["miss_distance_m"]) and throw["tilt_deg"] < 15.0
    assert result["catches"] >= 2, result["miss_distance_m"]
    assert result["feed"]["decode_errors"] == 0 and result["feed"]["param_failures"] == 0
    assert result["feed"]["received"] >= sum(t["measurements"] for t in result["per_throw"])
    # the files: JSON equal to the result, the figure, the vehicle's log with the ball's truth
    assert json.loads((folder / "ball_catching.json").read_text())["catches"] == result["catches"]
    assert (folder / "ball_catching.png").stat().st_size > 10_000
    topics = {topic for topic, _, _ in read_log(folder / "plant.mcap")}
    assert {"/ball/throw", "/ball/truth", "/ball/landed", "/vehicle/truth"} <= topics
    print(f"\nball catching (LBMPC), 3 throws: {result['catches']} caught, misses "
          f"{[round(100 * m, 1) for m in result['miss_distance_m']]} cm, "
          f"{result['flight']['sim_time_s']:.0f} s simulated in {result['flight']['wall_time_s']:.1f} s wall")


def test_same_seed_same_catches(three: tuple[dict[str, Any], Path]) -> None:
    again = run_ball_catching(SCENARIO, throws=2)
    if again["feed"]["late_samples"] or three[0]["feed"]["late_samples"]:
        pytest.skip("a feed sample arrived after its tick (machine overloaded): the runs may differ")
    assert again["miss_distance_m"] == three[0]["miss_distance_m"][:2]  # to the last bit
    assert "files" not in again  # no report folder: nothing written


def test_linear_mpc_entry_catches() -> None:
    result = run_ball_catching(SCENARIO, throws=2, controller="mpc")
    assert (result["controller"], result["controller_label"], result["rate_hz"]) == ("mpc", "mpc", 50.0)
    assert result["reference_limits"]["max_accel_m_s2"] == 2.5
    assert result["flight"]["result"] == "ok" and result["flight"]["fallbacks"] == 0
    assert result["catches"] == 2, result["miss_distance_m"]
    print(f"\nball catching (linear MPC), 2 throws: misses {[round(100 * m, 1) for m in result['miss_distance_m']]} cm")
