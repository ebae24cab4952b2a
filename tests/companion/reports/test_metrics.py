"""Flight metrics (companion/reports/metrics.py) on synthetic runs whose answers are known in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.reports.metrics import percentiles_us, step_metrics, tracking_metrics

DT_S = 0.02
finite = st.floats(min_value=-10.0, max_value=10.0, allow_nan=False)


def line(n: int = 101) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(n) * DT_S
    ref = np.stack([t, 0.5 * t, -1.0 - 0.1 * t], axis=1)
    return t, ref


def step_run(
    overshoot_m: float, settle_at_s: float, size_m: float = 2.0, t1_s: float = 6.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reference steps from 0 to size_m (north) at t=0; the position rises linearly to size_m + overshoot_m
    by t=1 s, then decays linearly back to size_m, arriving at settle_at_s and staying there."""
    t = np.arange(round(t1_s / DT_S) + 1) * DT_S
    ref = np.zeros((len(t), 3))
    ref[:, 0] = size_m
    ref[0, 0] = 0.0  # r0 = 0 (the step's start), r1 = size_m
    north = np.where(
        t <= 1.0,
        (size_m + overshoot_m) * t,
        np.where(t < settle_at_s, size_m + overshoot_m * (settle_at_s - t) / (settle_at_s - 1.0), size_m),
    )
    pos = np.zeros((len(t), 3))
    pos[:, 0] = north
    return t, pos, ref


def test_constant_offset_rmse() -> None:
    t, ref = line()
    offset = np.array([0.3, -0.4, 0.0])  # |offset| = 0.5 m
    m = tracking_metrics(t, ref + offset, ref)
    assert m.samples == len(t)
    assert m.rmse_m == pytest.approx(0.5, abs=1e-12)
    assert m.max_error_m == pytest.approx(0.5, abs=1e-12)
    assert m.rmse_xyz_m == pytest.approx((0.3, 0.4, 0.0), abs=1e-12)
    assert m.steps == ()


def test_rmse_of_alternating_error() -> None:
    """±a along one axis gives RMSE a; a sine of amplitude a over whole periods gives a/√2."""
    t, ref = line(200)
    sign = np.where(np.arange(len(t)) % 2 == 0, 1.0, -1.0)
    pos = ref.copy()
    pos[:, 2] += 0.2 * sign
    assert tracking_metrics(t, pos, ref).rmse_m == pytest.approx(0.2, abs=1e-12)
    pos = ref.copy()
    pos[:, 1] += 0.2 * np.sin(2 * np.pi * np.arange(len(t)) / 40)  # 5 whole periods, peaks sampled
    m = tracking_metrics(t, pos, ref)
    assert m.rmse_m == pytest.approx(0.2 / math.sqrt(2), abs=1e-12)
    assert m.rmse_xyz_m[1] == pytest.approx(0.2 / math.sqrt(2), abs=1e-12)
    assert m.max_error_m == pytest.approx(0.2, abs=1e-12)


def test_single_large_error_sample() -> None:
    t, ref = line(100)
    pos = ref.copy()
    pos[37] += (0.0, 0.0, 1.0)
    m = tracking_metrics(t, pos, ref)
    assert m.rmse_m == pytest.approx(math.sqrt(1.0 / 100), abs=1e-12)
    assert m.max_error_m == pytest.approx(1.0)


def test_empty_run_is_nan() -> None:
    m = tracking_metrics(np.array([]), np.zeros((0, 3)), np.zeros((0, 3)))
    assert m.samples == 0
    assert math.isnan(m.rmse_m) and math.isnan(m.max_error_m) and all(math.isnan(x) for x in m.rmse_xyz_m)


@given(finite, finite, finite)
def test_rmse_of_constant_offset_is_its_norm(dx: float, dy: float, dz: float) -> None:
    t, ref = line(20)
    m = tracking_metrics(t, ref + np.array([dx, dy, dz]), ref)
    norm = math.sqrt(dx * dx + dy * dy + dz * dz)
    assert m.rmse_m == pytest.approx(norm, rel=1e-9, abs=1e-9)
    assert m.max_error_m == pytest.approx(norm, rel=1e-9, abs=1e-9)
    # the per-axis RMSEs compose into the 3-D one
    assert math.hypot(*m.rmse_xyz_m) == pytest.approx(m.rmse_m, rel=1e-9, abs=1e-9)


def test_step_overshoot_and_settling() -> None:
    # 2 m step, 0.3 m past the target (15 %), back inside the 0.1 m band (5 % of 2 m) when
    # the linear decay from 0.3 m reaches 0.1 m: 1 + (3 - 1) * (0.3 - 0.1) / 0.3 = 2.333 s.
    t, pos, ref = step_run(overshoot_m=0.3, settle_at_s=3.0)
    s = step_metrics(t, pos, ref, 0.0, 6.0)
    assert s.overshoot_percent == pytest.approx(15.0, abs=1e-9)
    assert s.settling_time_s == pytest.approx(1.0 + 2.0 * (0.2 / 0.3), abs=DT_S + 1e-9)


def test_step_without_overshoot_settles_on_the_way_up() -> None:
    # monotone rise to the 2 m target at t = 1 s: inside the 0.1 m band from t = 0.95 s on
    t, pos, ref = step_run(overshoot_m=0.0, settle_at_s=2.0)
    s = step_metrics(t, pos, ref, 0.0, 6.0)
    assert s.overshoot_percent == 0.0
    assert s.settling_time_s == pytest.approx(0.96, abs=DT_S + 1e-9)


def test_small_step_uses_the_absolute_band() -> None:
    # 0.4 m step: the band is max(5 % * 0.4, 0.05) = 0.05 m, not 0.02 m
    t, pos, ref = step_run(overshoot_m=0.1, settle_at_s=3.0, size_m=0.4)
    s = step_metrics(t, pos, ref, 0.0, 6.0)
    assert s.overshoot_percent == pytest.approx(25.0, abs=1e-9)
    assert s.settling_time_s == pytest.approx(1.0 + 2.0 * (0.05 / 0.1), abs=DT_S + 1e-9)


def test_step_that_never_settles_is_nan() -> None:
    t, pos, ref = step_run(overshoot_m=0.3, settle_at_s=3.0)
    pos[-1, 0] += 1.0  # outside the band at the last sample
    assert math.isnan(step_metrics(t, pos, ref, 0.0, 6.0).settling_time_s)


def test_window_selects_samples() -> None:
    # the same step, shifted by 10 s, inside a longer run
    t, pos, ref = step_run(overshoot_m=0.3, settle_at_s=3.0)
    pre = np.arange(1, 500) * DT_S
    t_all = np.concatenate([pre, 10.0 + t])
    pos_all = np.concatenate([np.zeros((len(pre), 3)), pos])
    ref_all = np.concatenate([np.zeros((len(pre), 3)), ref])
    m = tracking_metrics(t_all, pos_all, ref_all, [(10.0, 16.0)])
    assert len(m.steps) == 1
    s = m.steps[0]
    assert (s.start_s, s.end_s) == (10.0, 16.0)
    assert s.overshoot_percent == pytest.approx(15.0, abs=1e-9)
    assert s.settling_time_s == pytest.approx(1.0 + 2.0 * (0.2 / 0.3), abs=DT_S + 1e-9)


def test_window_without_samples_or_step() -> None:
    t, pos, ref = step_run(overshoot_m=0.3, settle_at_s=3.0)
    empty = step_metrics(t, pos, ref, 100.0, 101.0)
    assert math.isnan(empty.overshoot_percent) and math.isnan(empty.settling_time_s)
    flat = step_metrics(t, pos, np.full_like(ref, 2.0), 0.0, 6.0)  # reference does not move
    assert (flat.overshoot_percent, flat.settling_time_s) == (0.0, 0.0)


def test_undershoot_is_not_overshoot() -> None:
    t, pos, ref = step_run(overshoot_m=0.0, settle_at_s=2.0)
    pos[:, 0] = np.minimum(pos[:, 0], 1.5)  # stops 0.5 m short
    s = step_metrics(t, pos, ref, 0.0, 6.0)
    assert s.overshoot_percent == 0.0
    assert math.isnan(s.settling_time_s)


def test_percentiles_us() -> None:
    samples = np.arange(1, 101) * 1e-6  # 1..100 us
    p = percentiles_us(samples)
    assert p["count"] == 100
    assert p["p50_us"] == pytest.approx(50.5)
    assert p["p99_us"] == pytest.approx(99.01)
    assert p["max_us"] == pytest.approx(100.0)


def test_percentiles_skip_nan_and_empty() -> None:
    p = percentiles_us([math.nan, 2e-6, math.nan])
    assert p["count"] == 1 and p["p50_us"] == pytest.approx(2.0) and p["max_us"] == pytest.approx(2.0)
    e = percentiles_us([])
    assert e["count"] == 0 and math.isnan(e["p50_us"]) and math.isnan(e["p99_us"]) and math.isnan(e["max_us"])
