"""companion.experiments.statistics: CIs and the paired test against values computed by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats
from hypothesis import given
from hypothesis import strategies as st

from companion.experiments.statistics import mean_ci, ordering, paired_test, wilson_interval


def test_mean_ci_matches_the_t_formula() -> None:
    values = [1.0, 2.0, 3.0, 4.0, 5.0]
    ci = mean_ci(values)
    # mean 3, s = sqrt(2.5), t_{0.975, 4} = 2.7764451051977987
    assert ci.mean == pytest.approx(3.0)
    assert ci.half_width == pytest.approx(2.7764451051977987 * math.sqrt(2.5) / math.sqrt(5), rel=1e-12)
    assert (ci.n, ci.dropped) == (5, 0)
    assert ci.low < 3.0 < ci.high
    assert ci.format(".2f") == "3.00 ± 1.96 (n = 5)"


def test_non_finite_runs_are_counted_not_averaged() -> None:
    ci = mean_ci([1.0, math.nan, 3.0, math.inf])
    assert (ci.mean, ci.n, ci.dropped) == (2.0, 2, 2)
    assert "2 non-finite left out" in ci.format()


def test_too_few_values_give_no_interval() -> None:
    assert math.isnan(mean_ci([]).mean)
    one = mean_ci([0.5])
    assert one.mean == 0.5 and math.isnan(one.half_width)
    with pytest.raises(ValueError, match="confidence must be in"):
        mean_ci([1.0, 2.0], confidence=1.0)


def test_paired_test_matches_the_t_statistic() -> None:
    a = [0.30, 0.32, 0.29, 0.35, 0.31]
    b = [0.33, 0.33, 0.31, 0.36, 0.35]
    d = np.subtract(a, b)
    t = d.mean() / (d.std(ddof=1) / math.sqrt(d.size))
    test = paired_test(a, b)
    assert test.mean_difference == pytest.approx(d.mean())
    # by hand: d = [-0.03, -0.01, -0.02, -0.01, -0.04], mean -0.022, s^2 = 680e-6 / 4, t = -0.022 / (s / sqrt 5)
    assert t == pytest.approx(-0.022 / math.sqrt(170e-6 / 5), rel=1e-9)
    assert test.p_value == pytest.approx(scipy.stats.ttest_rel(a, b).pvalue, rel=1e-9)
    assert 0.01 < test.p_value < 0.05
    assert ordering(a, b, ("tube", "mpc")) == "tube < mpc"
    assert ordering(b, a, ("mpc", "tube")) == "tube < mpc"


def test_an_unseparated_pair_is_a_tie() -> None:
    a = [0.0219, 0.0230, 0.0210, 0.0225]
    b = [0.0225, 0.0221, 0.0228, 0.0219]
    assert paired_test(a, b).p_value > 0.05
    assert ordering(a, b) == "tie"
    assert ordering([1.0], [2.0]) == "tie"  # one pair: no test


def test_paired_samples_must_match() -> None:
    with pytest.raises(ValueError, match="same length"):
        paired_test([1.0, 2.0], [1.0])


def test_a_constant_difference_is_decided() -> None:
    assert paired_test([1.0, 2.0, 3.0], [1.5, 2.5, 3.5]).p_value == 0.0
    assert paired_test([1.0, 2.0], [1.0, 2.0]).p_value == 1.0


@given(st.lists(st.floats(-1e3, 1e3), min_size=2, max_size=40), st.floats(-10, 10))
def test_the_interval_moves_with_a_shift(values: list[float], shift: float) -> None:
    base, moved = mean_ci(values), mean_ci([v + shift for v in values])
    assert moved.mean == pytest.approx(base.mean + shift, abs=1e-6)
    assert moved.half_width == pytest.approx(base.half_width, rel=1e-6, abs=1e-6)


def test_wilson_interval_matches_the_published_example() -> None:
    """Newcombe (1998), Stat. Med. 17, 857, table I: 81 of 263 -> 0.2553 .. 0.3662 (Wilson, no correction)."""
    w = wilson_interval(81, 263)
    assert w.rate == pytest.approx(81 / 263)
    assert (w.low, w.high) == pytest.approx((0.2553, 0.3662), abs=5e-5)
    assert "(81/263)" in w.format()


def test_wilson_interval_stays_in_0_1_and_rejects_bad_counts() -> None:
    all_caught, none = wilson_interval(20, 20), wilson_interval(0, 20)
    assert all_caught.high == 1.0 and 0.8 < all_caught.low < 0.9  # 20/20 is not "100 %, certainly"
    assert none.low == 0.0 and 0.1 < none.high < 0.2
    assert math.isnan(wilson_interval(0, 0).low)
    with pytest.raises(ValueError, match="successes"):
        wilson_interval(5, 3)


@given(st.integers(min_value=1, max_value=500), st.floats(min_value=0.0, max_value=1.0))
def test_wilson_interval_contains_the_rate(n: int, fraction: float) -> None:
    k = int(round(fraction * n))
    w = wilson_interval(k, n)
    assert 0.0 <= w.low <= k / n <= w.high <= 1.0
