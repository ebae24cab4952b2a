"""companion.references.ball_reference: time-optimal moves to the catch point, continuous through re-targets."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.references import Trajectory
from companion.references.ball_reference import InterceptReference, ReferenceLimits, plan_axis


def sample_axis(pieces: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    ref = InterceptReference((0.0, 0.0, 0.0))
    ref._axes = [pieces, pieces, pieces]  # evaluate one planned axis through the public stack
    stack = ref.evaluate_stack(t)
    return stack[:, 0, 0], stack[:, 1, 0], stack[:, 2, 0]


def test_rest_to_rest_is_bang_bang_in_the_optimal_time() -> None:
    pieces = plan_axis(0.0, 0.0, 0.0, 0.5, 3.0, 4.0)
    t_end = pieces[-1, 0]
    assert t_end == pytest.approx(2 * math.sqrt(0.5 / 4.0))
    p, v, a = sample_axis(pieces, np.array([0.0, t_end / 2, t_end, t_end + 1.0]))
    np.testing.assert_allclose(p, [0.0, 0.25, 0.5, 0.5], atol=1e-12)
    np.testing.assert_allclose(v, [0.0, math.sqrt(0.5 * 4.0), 0.0, 0.0], atol=1e-9)
    assert a[0] == 4.0 and a[-1] == 0.0


def test_long_moves_coast_at_the_speed_limit() -> None:
    pieces = plan_axis(0.0, 0.0, 0.0, -10.0, 2.0, 4.0)
    t = np.linspace(0.0, pieces[-1, 0], 400)
    _, v, _ = sample_axis(pieces, t)
    assert v.min() == pytest.approx(-2.0) and pieces[-1, 0] == pytest.approx(10.0 / 2.0 + 2.0 / 4.0)


@settings(max_examples=200, deadline=None)
@given(p0=st.floats(-2, 2), v0=st.floats(-3, 3), target=st.floats(-2, 2), v_max=st.floats(0.2, 3),
       a_max=st.floats(0.5, 8))
def test_any_move_ends_at_rest_on_target_within_limits(p0: float, v0: float, target: float, v_max: float,
                                                       a_max: float) -> None:
    pieces = plan_axis(1.0, p0, v0, target, v_max, a_max)
    t = np.linspace(1.0, pieces[-1, 0] + 0.5, 2000)
    p, v, a = sample_axis(pieces, t)
    assert p[-1] == pytest.approx(target, abs=1e-6) and abs(v[-1]) < 1e-9
    assert np.all(np.abs(v) <= max(v_max, min(abs(v0), v_max)) + 1e-6)
    assert np.all(np.abs(a) <= a_max + 1e-9)
    assert abs(p[0] - p0) < 1e-12  # starts where it is


def test_retarget_keeps_position_and_velocity_continuous() -> None:
    ref = InterceptReference((0.0, 0.0, -0.5), ReferenceLimits(max_speed_m_s=3.0, max_accel_m_s2=4.0))
    assert isinstance(ref, Trajectory)
    assert ref.retarget(0.0, (0.4, -0.3, -0.5))
    before = ref.evaluate_stack(np.array([0.2]))[0]
    assert ref.retarget(0.2, (0.5, -0.2, -0.5))
    after = ref.evaluate_stack(np.array([0.2]))[0]
    np.testing.assert_allclose(after[:2, :3], before[:2, :3], atol=1e-12)
    end = ref.sample(5.0)
    assert end.position_ned_m == pytest.approx((0.5, -0.2, -0.5)) and end.velocity_ned_m_s == (0.0, 0.0, 0.0)
    assert ref.target_ned_m == (0.5, -0.2, -0.5) and ref.retargets == 2


def test_a_move_from_rest_is_straight_and_within_the_total_acceleration() -> None:
    ref = InterceptReference((0.0, 0.0, -0.5), ReferenceLimits(max_speed_m_s=3.0, max_accel_m_s2=4.0))
    ref.retarget(0.0, (0.3, 0.4, -0.5))
    stack = ref.evaluate_stack(np.linspace(0.0, 2.0, 500))
    p, a = stack[:, 0, :2], stack[:, 2, :2]
    assert np.all(np.linalg.norm(a, axis=1) <= 4.0 + 1e-9)
    cross = p[:, 0] * 0.4 - p[:, 1] * 0.3  # distance from the straight line, times 0.5
    assert np.max(np.abs(cross)) < 1e-9


def test_small_target_moves_are_ignored_and_bad_targets_refused() -> None:
    ref = InterceptReference((0.0, 0.0, -0.5), ReferenceLimits(retarget_threshold_m=0.002))
    assert not ref.retarget(0.0, (0.001, 0.0, -0.5))
    assert not ref.retarget(0.0, (math.nan, 0.0, -0.5))
    assert ref.sample(1.0).position_ned_m == (0.0, 0.0, -0.5)


def test_unlimited_acceleration_is_a_step() -> None:
    ref = InterceptReference((0.0, 0.0, -0.5), ReferenceLimits(max_accel_m_s2=math.inf))
    ref.retarget(1.0, (0.3, 0.0, -0.5))
    assert ref.sample(1.0).position_ned_m == pytest.approx((0.3, 0.0, -0.5))


def test_limits_must_be_positive() -> None:
    with pytest.raises(ValueError):
        ReferenceLimits(max_accel_m_s2=0.0)
