"""companion.references.ball_intercept: crossing prediction and the smoothed vehicle target."""

from __future__ import annotations

import math

import pytest

from companion.estimators.ball_observer import GRAVITY_M_S2, BallEstimate, BallModel
from companion.references.ball_intercept import BallInterceptor, InterceptConfig, predict_crossing

NO_DRAG = BallModel.shipped(drag_coefficient=0.0)
G = GRAVITY_M_S2


def estimate(p: tuple[float, float, float], v: tuple[float, float, float], *, t: float = 10.0, n: int = 20,
             ready: bool = True) -> BallEstimate:
    return BallEstimate(t, p, v, n, ready)


def analytic_crossing(p: tuple[float, float, float], v: tuple[float, float, float], plane: float) -> float:
    """Later root of p_d + v_d t + g t^2 / 2 = plane."""
    a, b, c = 0.5 * G, v[2], p[2] - plane
    return (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)


@pytest.mark.parametrize(("p", "v"), [((0.0, 0.0, -2.0), (1.0, -0.5, -3.0)),   # rising, above the plane
                                      ((1.0, 2.0, -1.0), (-2.0, 0.0, 2.0)),    # falling, above
                                      ((0.0, 0.0, -0.2), (1.5, 1.0, -6.0))])   # rising from below the plane
def test_no_drag_crossing_matches_the_parabola(p: tuple[float, float, float], v: tuple[float, float, float]) -> None:
    plane = -0.6
    t = analytic_crossing(p, v, plane)
    crossing = predict_crossing(estimate(p, v), plane, NO_DRAG, step_s=0.002)
    assert crossing is not None
    assert crossing.time_s == pytest.approx(10.0 + t, abs=1e-3)
    assert crossing.position_ned_m[0] == pytest.approx(p[0] + v[0] * t, abs=2e-3)
    assert crossing.position_ned_m[1] == pytest.approx(p[1] + v[1] * t, abs=2e-3)
    assert crossing.position_ned_m[2] == plane


def test_drag_brings_the_crossing_closer() -> None:
    p, v = (0.0, 0.0, -1.3), (2.5, 0.0, -5.0)
    free = predict_crossing(estimate(p, v), -0.6, NO_DRAG)
    drag = predict_crossing(estimate(p, v), -0.6, BallModel.shipped())
    assert free is not None and drag is not None
    assert drag.position_ned_m[0] < free.position_ned_m[0] - 0.05


def test_no_crossing_when_already_below_and_falling_or_beyond_the_horizon() -> None:
    assert predict_crossing(estimate((0.0, 0.0, -0.3), (1.0, 0.0, 3.0)), -0.6, BallModel.shipped()) is None
    far = estimate((0.0, 0.0, -30.0), (0.0, 0.0, 0.0))
    assert predict_crossing(far, -0.6, BallModel.shipped(), max_horizon_s=1.0) is None


def test_interceptor_waits_for_a_ready_estimate_then_smooths() -> None:
    icp = BallInterceptor(InterceptConfig(plane_down_m=-0.6, cup_height_m=0.1, smoothing=0.5), NO_DRAG)
    assert icp.update(None) is None
    assert icp.update(estimate((0.0, 0.0, -2.0), (1.0, 0.0, 0.0), ready=False)) is None
    first = icp.update(estimate((0.0, 0.0, -2.0), (1.0, 0.0, 0.0)))
    assert first is not None and first.crossing_ned_m == first.raw_crossing_ned_m
    assert first.vehicle_ned_m == (first.crossing_ned_m[0], first.crossing_ned_m[1], -0.5)
    # the next estimate says 0.2 m further north: the target moves halfway
    second = icp.update(estimate((0.2, 0.0, -2.0), (1.0, 0.0, 0.0), t=10.0 + 1e-6, n=21))
    assert second is not None
    assert second.raw_crossing_ned_m[0] == pytest.approx(first.raw_crossing_ned_m[0] + 0.2, abs=1e-6)
    assert second.crossing_ned_m[0] == pytest.approx(first.crossing_ned_m[0] + 0.1, abs=1e-6)
    assert icp.predictions == 2
    # no crossing any more: the last target stays
    assert icp.update(estimate((0.0, 0.0, -0.1), (0.0, 0.0, 5.0), n=22)) is second and icp.misses == 1
    icp.reset()
    assert icp.target is None


def test_the_plane_follows_the_cup_height() -> None:
    icp = BallInterceptor(InterceptConfig(plane_down_m=-0.6, smoothing=1.0), NO_DRAG)
    est = estimate((0.0, 0.0, -2.0), (2.0, 0.0, 0.0))
    low = icp.update(est)
    assert low is not None
    high = icp.update(est, plane_down_m=-0.7)  # the vehicle hovers 10 cm high: the ball meets the cup earlier
    assert high is not None and high.crossing_ned_m[2] == -0.7
    assert high.crossing_ned_m[0] < low.crossing_ned_m[0]
    assert high.vehicle_ned_m[2] == pytest.approx(-0.5)  # the vehicle's target altitude is the hover one


def test_smoothing_must_be_a_weight() -> None:
    with pytest.raises(ValueError):
        InterceptConfig(smoothing=0.0)
