"""companion.estimators.ball_observer: the paper's Luenberger observer on balls flown by the plant's own physics."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from companion.estimators.ball_observer import BallModel, BallObserver, ObserverConfig, predict_step
from companion.references.ball_intercept import predict_crossing
from plant_sitl.physics.ball import GRAVITY_M_S2, SUBSTEPS, BallProperties, ThrowDistribution, make_throw, rk4_step

RATE_HZ = 120.0
NOISE_M = 0.001


def truth_samples(seed: int, index: int, c_l: float = 0.0) -> tuple[Any, list[tuple[float, Any, Any]]]:
    """(throw, [(t, position, velocity)]) at 120 Hz from release until the aim plane."""
    b = BallProperties()
    th = make_throw(seed, index, ThrowDistribution(max_lift_coefficient=c_l), b)
    h = 1.0 / (RATE_HZ * SUBSTEPS)
    p, v = th.launch_position_ned_m, th.launch_velocity_ned_m_s
    out = []
    k = 0
    while p[2] < th.aim_crossing_ned_m[2]:
        if k % SUBSTEPS == 0:
            out.append((k * h, p, v))
        p, v = rk4_step(p, v, h, GRAVITY_M_S2, b.drag_per_m, b.lift_per_m(th.lift_coefficient), th.spin_axis_ned)
        k += 1
    return th, out


def noisy(samples: list[tuple[float, Any, Any]], seed: int) -> list[tuple[float, tuple[float, float, float]]]:
    rng = np.random.default_rng(seed)
    return [(t, tuple((np.array(p) + rng.normal(0.0, NOISE_M, 3)).tolist())) for t, p, _ in samples]  # type: ignore[misc]


def test_the_fixed_gain_gives_stable_error_dynamics() -> None:
    cfg = ObserverConfig.shipped()
    l_p, l_v = cfg.gain()
    dt = cfg.nominal_dt_s
    a = np.array([[1.0, dt], [0.0, 1.0]])
    err = (np.eye(2) - np.array([[l_p], [l_v]]) @ np.array([[1.0, 0.0]])) @ a
    assert max(abs(np.linalg.eigvals(err))) < 0.95
    assert 0.0 < l_p < 1.0 and l_v > 0.0


def test_model_matches_the_plant_without_drag_and_with_drag() -> None:
    b = BallProperties()
    assert BallModel.shipped().drag_per_m == pytest.approx(b.drag_per_m)
    p, v = (0.0, 0.0, -1.0), (2.0, 1.0, -5.0)
    q, w = p, v
    for _ in range(120):  # 1 s in the observer's 1/120 s steps vs the plant's RK4
        q, w = predict_step(q, w, 1 / 120, GRAVITY_M_S2, b.drag_per_m)
    for _ in range(480):
        p, v = rk4_step(p, v, 1 / 480, GRAVITY_M_S2, b.drag_per_m)
    assert math.dist(p, q) < 0.01  # neglecting drag in the position update costs millimetres
    assert math.dist(v, w) < 0.01


def test_velocity_is_initialised_by_a_finite_difference() -> None:
    obs = BallObserver()
    assert obs.update(0.0, (1.0, 2.0, -1.0)) is None
    est = obs.update(0.01, (1.03, 2.0, -1.05))
    assert est is not None and not est.ready and est.measurements == 2
    np.testing.assert_allclose(est.velocity_ned_m_s, (3.0, 0.0, -5.0), atol=1e-9)
    assert est.position_ned_m == (1.03, 2.0, -1.05)


def test_ready_after_min_measurements() -> None:
    obs = BallObserver(ObserverConfig.shipped(min_measurements=20))
    _, samples = truth_samples(1, 0)
    for i, (t, p, _) in enumerate(samples[:20]):
        est = obs.update(t, p)
        assert (est is not None and est.ready) == (i == 19)


@pytest.mark.parametrize("index", range(6))
def test_converges_on_noisy_data(index: int) -> None:
    _, samples = truth_samples(2, index)
    obs = BallObserver()
    for t, y in noisy(samples, index)[:60]:
        est = obs.update(t, y)
    assert est is not None
    _, p, v = samples[59]
    assert math.dist(est.position_ned_m, p) < 0.003  # 3 sigma of the 1 mm noise
    assert math.dist(est.velocity_ned_m_s, v) < 0.10


def test_prediction_after_20_samples_is_within_a_few_centimetres() -> None:
    errors = []
    model = BallModel.shipped()
    for index in range(20):
        th, samples = truth_samples(4, index)
        obs = BallObserver()
        for t, y in noisy(samples, 100 + index)[:20]:
            est = obs.update(t, y)
        assert est is not None and est.ready
        crossing = predict_crossing(est, th.aim_crossing_ned_m[2], model)
        assert crossing is not None
        errors.append(math.hypot(crossing.position_ned_m[0] - th.aim_crossing_ned_m[0],
                                 crossing.position_ned_m[1] - th.aim_crossing_ned_m[1]))
        assert crossing.time_s == pytest.approx(th.aim_flight_time_s, abs=0.02)
    # the cup radius is 65 mm: the first prediction must already point the vehicle the right way
    assert float(np.mean(errors)) < 0.02 and max(errors) < 0.05


def test_magnus_is_corrected_by_the_measurements() -> None:
    """The observer neglects Magnus (as the paper); late predictions still converge on the truth."""
    model = BallModel.shipped()
    th, samples = truth_samples(6, 1, c_l=0.2)
    assert th.lift_coefficient > 0.1
    obs = BallObserver()
    data = noisy(samples, 1)
    for t, y in data[: len(data) - 15]:  # 1/8 s before the crossing
        est = obs.update(t, y)
    crossing = predict_crossing(est, th.aim_crossing_ned_m[2], model)  # type: ignore[arg-type]
    assert crossing is not None
    assert math.dist(crossing.position_ned_m[:2], th.aim_crossing_ned_m[:2]) < 0.02


def test_bad_samples_are_counted_and_a_gap_starts_a_new_track() -> None:
    obs = BallObserver()
    obs.update(0.0, (0.0, 0.0, -1.0))
    est = obs.update(1 / 120, (0.02, 0.0, -1.05))
    assert obs.update(math.nan, (0.0, 0.0, 0.0)) is est
    assert obs.update(2 / 120, (math.inf, 0.0, 0.0)) is est
    assert obs.update(1 / 240, (0.0, 0.0, 0.0)) is est  # older than the last one
    assert obs.counters.non_finite == 2 and obs.counters.stale == 1
    obs.update(5.0, (1.0, 1.0, -1.0))  # after a 5 s gap: a new ball
    assert obs.counters.tracks == 2 and obs.estimate is None  # the new track has one measurement so far
    obs.reset()
    assert obs.estimate is None and not obs.ready
