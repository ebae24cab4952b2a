"""The experiments layer's tuner (rule 2): the search on a cheap analytic objective, the tuning table, the record."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from companion.controller_configs import configs_dir
from companion.experiments.scenario_config import ScenarioError, load_scenario
from companion.experiments.tuning import LogBox, Search, flight_objective, tune_all
from companion.experiments.tuning_config import (
    check_held_out,
    gain_overrides,
    hand_values,
    parse_tuning,
    read_record,
)

SCENARIO = configs_dir() / "scenarios" / "tube_mpc_paper.toml"


def bowl(gains: list[float]) -> float:
    """A smooth objective with its minimum at log10 g = 0.5 on every axis."""
    return sum((math.log10(g) - 0.5) ** 2 for g in gains)


def search(seed: int = 3, budget: int = 24, design: int = 16, rounds: int = 2) -> Search:
    return Search(LogBox((0.1, 0.1, 0.1), (10.0, 10.0, 10.0)), [1.0, 2.0, 0.5], budget, design, rounds, seed)


def run(s: Search, calls: list[int] | None = None) -> None:
    def evaluate(batch):  # type: ignore[no-untyped-def]
        if calls is not None:
            calls.append(len(batch))
        return [bowl(c.gains) for _, c in batch]

    tune_all({"a": s}, evaluate)


def test_budget_is_spent_exactly_and_candidate_0_is_the_hand_gains() -> None:
    s, calls = search(), []
    run(s, calls)
    assert calls == [16, 4, 4] and len(s.candidates) == 24 and s.done
    assert s.candidates[0].gains == [1.0, 2.0, 0.5] and s.candidates[0].round == 0
    assert s.best.objective <= s.candidates[0].objective
    assert s.best.objective < 0.2 < s.candidates[0].objective  # the search does find the bowl
    with pytest.raises(RuntimeError):
        s.ask()


def test_same_seed_same_candidates_other_seed_other_candidates() -> None:
    a, b, c = search(7), search(7), search(8)
    for s in (a, b, c):
        run(s)
    assert [x.gains for x in a.candidates] == [x.gains for x in b.candidates]
    assert [x.gains for x in a.candidates][1:] != [x.gains for x in c.candidates][1:]
    assert all(0.1 <= g <= 10.0 for x in a.candidates for g in x.gains)


def test_hand_gains_win_a_tie() -> None:
    s = search()
    tune_all({"a": s}, lambda batch: [1.0] * len(batch))
    assert s.best.index == 0


def test_bad_search_shapes_are_refused() -> None:
    with pytest.raises(ValueError):
        search(budget=24, design=16, rounds=3)  # 8 candidates do not split into 3 rounds
    with pytest.raises(ValueError):
        Search(LogBox((1.0,), (2.0,)), [3.0], 4, 4, 0, 1)  # hand gain outside its box
    with pytest.raises(ValueError):
        LogBox((0.0,), (1.0,))


def test_log_box_round_trip() -> None:
    box = LogBox((0.5, 0.05, 0.25), (200.0, 20.0, 4.0))
    rng = np.random.default_rng(0)
    for u in rng.random((50, 3)):
        np.testing.assert_allclose(box.encode(box.decode(u)), u, atol=1e-12)
    assert box.decode([0.0, 1.0, 0.5]) == pytest.approx([0.5, 20.0, 1.0])
    with pytest.raises(ValueError):
        box.encode([0.1, 1.0, 1.0])


def test_flight_objective_penalties() -> None:
    ok = {"ok": 1.0, "rmse_m": 0.1, "viol": 0.0}
    value, scores = flight_objective([ok, {**ok, "viol": 3.0}, {"ok": 0.0}], "rmse_m", ["viol"], 1.0, 10.0)
    assert scores == pytest.approx([0.1, 1.1, 10.0]) and value == pytest.approx(11.2 / 3)


def table(**changes: object) -> dict:
    t: dict = {
        "training_seeds": [9001, 9002],
        "budget": 8,
        "design_size": 4,
        "refine_rounds": 2,
        "record": "x",
        "controller": {"mpc": {"q": {"key": "weights.position", "axes": [0, 1], "box": [0.5, 200.0]}}},
    }
    t.update(changes)
    return t


@pytest.mark.parametrize(
    ("changes", "key"),
    [
        ({"budget": 7}, "budget 7"),
        ({"training_seeds": []}, "scenario.tuning.training_seeds"),
        ({"training_seeds": [1, 1]}, "scenario.tuning.training_seeds"),
        ({"surprise": 1}, "scenario.tuning.surprise"),
        ({"controller": {"nope": {}}}, "scenario.tuning.controller.nope"),
        ({"controller": {"mpc": {"q": {"key": "weights.position", "box": [2.0, 1.0]}}}}, "controller.mpc.q.box"),
        ({"controller": {"mpc": {"q": {"key": "w", "mode": "add", "box": [1.0, 2.0]}}}}, "controller.mpc.q.mode"),
        ({"untuned": {"mpc": "x"}}, "scenario.tuning.untuned.mpc"),
    ],
)
def test_bad_tuning_tables_name_file_and_key(changes: dict, key: str) -> None:
    with pytest.raises(ScenarioError, match=r"my\.toml") as err:
        parse_tuning("my.toml", table(**changes), ["mpc", "px4"])
    assert key in str(err.value)


def test_hand_values_check_the_box_and_tied_axes() -> None:
    path = configs_dir() / "controllers" / "mpc.toml"
    ok = parse_tuning("f", table(), ["mpc"]).gains["mpc"]
    assert hand_values(path, {}, ok, "f") == [8.0]
    tied = parse_tuning("f", table(controller={"mpc": {"q": {"key": "weights.position", "box": [1.0, 20.0]}}}),
                        ["mpc"]).gains["mpc"]  # fmt: skip
    with pytest.raises(ScenarioError, match="differ"):
        hand_values(path, {}, tied, "f")  # [8, 8, 10] tied as one gain
    one = {"key": "weights.position", "axes": [0], "box": [10.0, 20.0]}
    narrow = parse_tuning("f", table(controller={"mpc": {"q": one}}), ["mpc"]).gains["mpc"]
    with pytest.raises(ScenarioError, match="outside the box"):
        hand_values(path, {}, narrow, "f")


def test_gain_overrides_set_and_scale_over_the_scenario_overrides() -> None:
    specs = parse_tuning("f", table(controller={"pid": {
        "p": {"key": "position_p", "mode": "scale", "box": [0.25, 4.0]},
        "d": {"key": "velocity_d", "axes": [0, 1], "box": [0.02, 2.0]},
    }}), ["pid"]).gains["pid"]  # fmt: skip
    path = configs_dir() / "controllers" / "pid.toml"
    base = {"limits": {"max_jerk_m_s3": 10.0}}
    out = gain_overrides(path, base, specs, [2.0, 0.5])
    assert out == {**base, "position_p": [1.9, 1.9, 2.0], "velocity_d": [0.5, 0.5, 0.0]}
    assert base == {"limits": {"max_jerk_m_s3": 10.0}}  # the scenario's table is not changed


def test_overlapping_seeds_are_refused_naming_both() -> None:
    t = parse_tuning("f", table(), ["mpc"])
    check_held_out("f", t, [1, 2, 3])
    with pytest.raises(ScenarioError, match=r"\[9002, 9003\].*\[9001, 9002\].*\[9002\]"):
        check_held_out("f", t, [9002, 9003])


def test_scenario_reads_its_record_and_refuses_a_stale_one(tmp_path: Path) -> None:
    hand = load_scenario(SCENARIO, tuned=False)
    assert hand.tuning is not None and set(hand.tuning.gains) == {"tube_mpc", "mpc", "lqr", "lqr_ff", "pid"}
    assert hand.tuning.untuned["px4"].startswith("PX4 defaults [paper]")
    assert not set(hand.tuning.training_seeds) & set(hand.seed_values())
    tuned = load_scenario(SCENARIO)
    record = read_record(hand.tuning, hand.source)
    assert record is not None, "configs/tuning/tube_mpc_paper.json is committed (companion tune tube_mpc_paper)"
    for label, specs in hand.tuning.gains.items():
        c = hand.controller(label)
        want = [record["controllers"][label]["gains"][s.name]["tuned"] for s in specs]
        assert tuned.controller(label).overrides == gain_overrides(c.config_path, c.overrides, specs, want)
        assert tuned.gains[label].startswith("tuned (budget 24")
    stale = {**record, "training_seeds": [1]}
    (tmp_path / "r.json").write_text(json.dumps(stale))
    with pytest.raises(ScenarioError, match="stale"):
        read_record(parse_tuning("f", {**table(), "record": str(tmp_path / "r.json")}, ["mpc"]), "f")


def test_a_record_tuned_under_other_limits_is_stale(tmp_path: Path) -> None:
    """Rule 1 + 2: gains tuned under one jerk limit are not the tuned gains under another (re-run the tuner)."""
    head, tail = SCENARIO.read_text().split("[scenario.controller.lqr.overrides]", 1)
    line = "limits = { max_accel_horizontal_m_s2 = 10.5, max_accel_down_m_s2 = 2.5, max_jerk_m_s3 = 10.0 }"
    assert line in tail
    path = tmp_path / "other_limits.toml"
    tail = tail.replace(line, line.replace("10.0 }", "20.0 }"), 1)
    path.write_text(head + "[scenario.controller.lqr.overrides]" + tail)
    load_scenario(path, tuned=False)  # the hand gains need no record
    with pytest.raises(ScenarioError, match=r"stale.*lqr was tuned under the limits .*'max_jerk_m_s3': 10\.0.*20\.0"):
        load_scenario(path)
    assert load_scenario(SCENARIO).gains["lqr"].startswith("tuned")


def test_bench_refuses_a_table_on_the_training_seeds(tmp_path: Path) -> None:
    from companion.experiments.tube_mpc_003.bench_tube import run as bench_run

    text = SCENARIO.read_text().replace("first_seed = 1 ", "first_seed = 9001 ")
    path = tmp_path / "on_training.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match="training seeds"):
        bench_run(str(path), seeds=2, step=False)




def test_cli_tune_reaches_the_tuner_and_a_scenario_without_tuning_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from companion.cli import main
    from companion.experiments.tube_mpc_003.tune_tube import main as tune_main

    with pytest.raises(SystemExit) as exit_info:
        main(["tune", "tube_mpc_flight", "--jobs", "0"])  # the tuner's own parser answers
    assert exit_info.value.code == 2 and "usage: companion tune" in capsys.readouterr().err
    text = SCENARIO.read_text()
    start, end = text.index("\n[scenario.tuning]"), text.index("\n[scenario.paper]")
    path = tmp_path / "untuned.toml"
    path.write_text(text[:start] + text[end:])
    assert tune_main([str(path)]) == 2
    assert "no [scenario.tuning]" in capsys.readouterr().err
    assert load_scenario("tube_mpc_paper_step").tuning == load_scenario(SCENARIO).tuning  # inherited (scenario.base)
