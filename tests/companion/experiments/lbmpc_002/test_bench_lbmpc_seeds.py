"""The LBMPC bench's tables over seeds (bench_lbmpc_seeds) and the ball-catching campaign's summary: pure math."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from companion.experiments.lbmpc_002.ball_campaign import markdown as ball_markdown
from companion.experiments.lbmpc_002.ball_campaign import summarise
from companion.experiments.lbmpc_002.bench_lbmpc import SCENARIOS
from companion.experiments.lbmpc_002.bench_lbmpc_scenario import load_lbmpc_scenario
from companion.experiments.lbmpc_002.bench_lbmpc_seeds import aggregate, markdown, model_error


def _steps(overshoots_m: list[float]) -> dict[str, Any]:
    return {
        "steps": [
            {"step": i + 1, "to_m": 1.0 if i % 2 == 0 else -1.0, "overshoot_m": o, "overshoot_percent": 50.0 * o,
             "rise_time_s": 1.2, "settling_time_s": 2.5, "end_error_m": 0.0}
            for i, o in enumerate(overshoots_m)
        ]
    }  # fmt: skip


def test_step_table_reduction_ci_and_paired_ordering() -> None:
    lb = load_lbmpc_scenario(SCENARIOS["step_response"])
    rng = np.random.default_rng(3)
    per_seed = {}
    for seed in range(1, 21):
        mpc = 0.08 + 0.005 * rng.standard_normal()
        per_seed[seed] = {
            "controllers": {
                # pair 1: LBMPC halves the overshoot on step 1, equal on step 2, no overshoot anywhere else
                "lbmpc": _steps([mpc / 2, 0.05 + 0.01 * rng.standard_normal(), 0.0]),
                "linear_mpc": _steps([mpc, 0.05 + 0.01 * rng.standard_normal(), 0.0]),
                **{lab: _steps([0.0, 0.0, 0.0]) for lab in lb.labels if lab not in ("lbmpc", "linear_mpc")},
            }
        }
    table = aggregate(lb, per_seed)
    pair = table["pairs"][0]
    assert pair["model"] == "asctec_pelican_paper"
    assert (pair["learner"], pair["baseline"], pair["inertia_ratio"], pair["thrust_effectiveness"]) == (
        "lbmpc", "linear_mpc", 1.0, 1.0,
    )  # fmt: skip
    s1, s2, s3 = pair["steps"]
    assert s1["reduction_percent"]["mean"] == pytest.approx(50.0) and s1["reduction_percent"]["n"] == 20
    assert s1["ordering"] == "lbmpc < linear_mpc" and s1["p_value"] < 1e-6
    assert s2["ordering"] in ("tie", "lbmpc < linear_mpc", "linear_mpc < lbmpc")
    if s2["p_value"] >= 0.05:
        assert s2["ordering"] == "tie"
    assert s3["ordering"] == "tie" and s3["reduction_percent"]["n"] == 0  # no MPC overshoot: nothing to reduce
    assert [p["inertia_ratio"] for p in table["pairs"]] == pytest.approx([1.0, 2.0, 3.0, 1.0])
    assert table["pairs"][3]["thrust_effectiveness"] == 0.8
    assert model_error(lb, "linear_mpc_i3")["inertia_ratio"] == pytest.approx(3.0)
    text = markdown(table)
    assert "| 1 | +1 m | " in text and "lbmpc < linear_mpc" in text and "| 3 | +1 m |" in text


def _throw(caught: bool, centre: bool, miss: float) -> dict[str, Any]:
    return {"caught": caught, "caught_centre": centre, "miss_distance_m": miss}


def test_ball_summary_counts_throws_with_a_wilson_interval() -> None:
    spread = {"aim_offset_m": [0.1, 0.4], "launch_distance_m": [2.6, 3.4], "launch_altitude_m": [1.1, 1.5],
              "launch_speed_m_s": [6.0, 7.5], "flight_time_s": [1.1, 1.4], "lift_coefficient": [0.0, 0.2]}  # fmt: skip
    results = [
        {"seed": 101, "scenario": "s", "controller_label": "lbmpc", "throws": 4, "catches": 3, "throw_spread": spread,
         "per_throw": [_throw(True, True, 0.01), _throw(True, True, 0.02), _throw(True, True, 0.03),
                       _throw(False, True, 0.06)], "feed": {"dropped": 10, "received": 200}, "flight": {}},
        {"seed": 102, "scenario": "s", "controller_label": "lbmpc", "throws": 2, "catches": 1, "throw_spread": spread,
         "per_throw": [_throw(True, True, 0.0), _throw(False, False, 0.5)], "feed": {"dropped": 5, "received": 100},
         "flight": {}},
    ]  # fmt: skip
    t = summarise(2012, results)
    assert (t["throws"], t["catches"], t["catches_centre"], t["misses"]) == (6, 4, 5, 2)
    assert t["catch_rate"] == pytest.approx(4 / 6)
    assert 0.2 < t["catch_rate_low"] < t["catch_rate"] < t["catch_rate_high"] < 0.95
    assert t["misses_within_two_ball_diameters"] == 1  # 6 cm is 1.15 cm past the usable 4.85 cm; 50 cm is not
    assert t["per_seed_catch_rate"]["mean"] == pytest.approx((0.75 + 0.5) / 2)
    assert t["throw_spread"]["lift_coefficient"] == [0.0, 0.2] and t["samples_dropped"] == 15
    text = ball_markdown(t)
    assert "(4/6)" in text and "seeds 101–102" in text and "tuned on seed 2012" in text
