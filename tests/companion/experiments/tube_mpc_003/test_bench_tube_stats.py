"""Seed 003's statistics (companion/experiments/tube_mpc_003/bench_tube_stats.py): mean ± 95 % CI per metric, and an
ordering only where the paired test over the same seeds separates two controllers (else "tie")."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats

from companion.experiments.tube_mpc_003.bench_tube_stats import (
    comparisons,
    confidence,
    format_comparisons,
    ordering_met,
    paired_values,
    pairs,
)


def rows(values: list[float], seeds: list[int] | None = None) -> list[dict[str, float]]:
    return [{"seed": float(s), "rmse_m": v} for s, v in zip(seeds or range(1, len(values) + 1), values, strict=True)]


def test_confidence_is_the_student_t_interval_and_drops_non_finite_runs() -> None:
    values = [0.021, 0.023, 0.022, 0.025, math.nan]
    ci = confidence(rows(values), ["rmse_m", "absent"])
    finite = np.array(values[:4])
    half = scipy.stats.t.ppf(0.975, 3) * finite.std(ddof=1) / 2.0
    assert ci["rmse_m"]["mean"] == pytest.approx(finite.mean()) and ci["rmse_m"]["half_width"] == pytest.approx(half)
    assert ci["rmse_m"]["n"] == 4 and ci["rmse_m"]["dropped"] == 1
    assert ci["absent"]["n"] == 0 and math.isnan(ci["absent"]["mean"])


def test_values_pair_by_seed_not_by_position() -> None:
    a, b, seeds = paired_values(rows([1.0, 2.0, 3.0], [3, 1, 2]), rows([10.0, 20.0], [1, 2]), "rmse_m")
    assert seeds == [1, 2] and a == [2.0, 3.0] and b == [10.0, 20.0]


def test_a_small_consistent_difference_is_an_ordering_and_noise_is_a_tie() -> None:
    rng = np.random.default_rng(3)
    base = 0.5 + 0.1 * rng.standard_normal(20)
    results = {
        "tube_mpc": {"per_seed": rows(list(base - 0.001))},  # 1 mm better on every seed: separated
        "mpc": {"per_seed": rows(list(base))},
        "pid": {"per_seed": rows(list(base + 0.01 * rng.standard_normal(20)))},  # noise only: a tie
    }
    found = comparisons(results, "tube_mpc", ["tube_mpc", "mpc", "pid"], metrics=["rmse_m"])
    verdicts = {(c["a"], c["b"]): c["verdict"] for c in found}
    assert verdicts[("tube_mpc", "mpc")] == "tube_mpc < mpc"
    assert verdicts[("mpc", "pid")] == "tie" and next(c for c in found if c["b"] == "pid")["p_value"] > 0.05
    assert ordering_met(found, ["tube_mpc", "mpc"]) and not ordering_met(found, ["tube_mpc", "mpc", "pid"])
    assert not ordering_met(found, ["mpc", "tube_mpc"])  # separated, but the other way round
    lines = format_comparisons(found, {"rmse_m": "m"})
    assert len(lines) == 1 and "tube_mpc vs mpc: tube_mpc < mpc (Δ -0.001 m, p" in lines[0] and "tie" in lines[0]


def test_pairs_are_the_goal_against_every_other_then_the_claimed_neighbours() -> None:
    assert pairs(["t", "m", "l", "p"], "t", ["t", "m", "l", "p"]) == [("t", "m"), ("t", "l"), ("t", "p"), ("m", "l"),
                                                                    ("l", "p")]
    assert pairs(["m", "l"], None, ["t", "m", "l"]) == [("m", "l")]
