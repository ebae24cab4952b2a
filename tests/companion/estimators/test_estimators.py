from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.linalg

from companion.estimators import (
    ESTIMATORS,
    EstimatorConfigError,
    KalmanDisturbanceEstimator,
    PassthroughEstimator,
    make_estimator,
)
from companion.estimators.hover_thrust import HoverThrustEstimator
from companion.physics import GRAVITY_M_S2 as G
from mavlink_bridge.frames import euler_to_quat
from mavlink_bridge.types import AttitudeSetpoint, VehicleState

DT = 0.02


kalman_config = KalmanDisturbanceEstimator.default_config  # configs/estimators/kalman.toml + overrides


def measured(t: float, x: np.ndarray, rng: np.random.Generator | None = None) -> VehicleState:
    noise = np.zeros(6) if rng is None else np.concatenate([rng.normal(0, 0.01, 3), rng.normal(0, 0.03, 3)])
    y = x + noise
    return VehicleState(t, (y[0], y[1], y[2]), (y[3], y[4], y[5]), (1.0, 0.0, 0.0, 0.0))


def simulate(est: KalmanDisturbanceEstimator, disturbance: np.ndarray, seconds: float, drag: float = 0.0) -> np.ndarray:
    """Double integrator (with drag) under a known command and an unknown constant disturbance.

    Returns the mean disturbance estimate over the last 2 s (1 cm / 3 cm/s measurement noise).
    """
    rng = np.random.default_rng(7)
    x = np.zeros(6)
    estimates = []
    for k in range(int(seconds / DT)):
        t = k * DT
        u = np.array([0.3 * math.sin(0.5 * t), -0.2, 0.1 * math.cos(t)])
        estimates.append(est.update(t, measured(t, x, rng), (u[0], u[1], u[2])).disturbance_accel_ned_m_s2)
        for _ in range(10):  # integrate finer than the filter's step
            acc = u + disturbance - drag * x[3:]
            x[:3] += x[3:] * DT / 10 + 0.5 * acc * (DT / 10) ** 2
            x[3:] += acc * DT / 10
    return np.mean(estimates[-100:], axis=0)


def test_kalman_recovers_a_constant_disturbance() -> None:
    d = np.array([0.5, -0.3, 0.8])
    np.testing.assert_allclose(simulate(KalmanDisturbanceEstimator(), d, 15.0), d, atol=0.03)


def test_kalman_with_drag_model_separates_drag_from_disturbance() -> None:
    d = np.array([-0.4, 0.2, 0.0])
    estimate = simulate(KalmanDisturbanceEstimator(kalman_config(drag_per_s=1.0)), d, 15.0, drag=1.0)
    np.testing.assert_allclose(estimate, d, atol=0.03)


def test_kalman_smooths_the_state_only_when_asked() -> None:
    rng = np.random.default_rng(1)
    est = KalmanDisturbanceEstimator(kalman_config(smooth_state=True))
    x = np.array([1.0, 2.0, -3.0, 0.0, 0.0, 0.0])
    for k in range(200):
        out = est.update(k * DT, measured(k * DT, x, rng), (0.0, 0.0, 0.0))
    np.testing.assert_allclose(out.state.position_ned_m, x[:3], atol=0.01)
    raw = make_estimator("kalman")
    m = measured(0.0, x, rng)
    assert raw.update(0.0, m, None).state is m


def test_kalman_never_raises_on_bad_input() -> None:
    est = KalmanDisturbanceEstimator()
    x = np.zeros(6)
    good = est.update(0.0, measured(0.0, x), None)
    est.update(0.02, measured(0.02, x), (0.0, 0.0, 0.0))
    nan_state = VehicleState(0.04, (math.nan, 0.0, 0.0), (0.0, 0.0, 0.0), (1, 0, 0, 0))
    out = est.update(0.04, nan_state, (0.0, 0.0, 0.0))
    assert all(math.isfinite(c) for c in out.disturbance_accel_ned_m_s2)
    assert est.update(0.06, measured(0.06, x), (math.inf, 0.0, 0.0)).disturbance_accel_ned_m_s2 is not None
    assert est.update(0.06, measured(0.06, x), None) is not None  # same time twice
    restarted = est.update(10.0, measured(10.0, x), None)  # a gap longer than max_dt_s re-initialises
    assert restarted.disturbance_accel_ned_m_s2 == (0.0, 0.0, 0.0)
    assert good.state.time_s == 0.0


def test_passthrough_and_registry() -> None:
    assert set(ESTIMATORS) == {"passthrough", "kalman"}
    est = make_estimator("passthrough")
    assert isinstance(est, PassthroughEstimator)
    m = measured(0.0, np.ones(6))
    out = est.update(0.0, m, (1.0, 0.0, 0.0))
    assert out.state is m and out.disturbance_accel_ned_m_s2 == (0.0, 0.0, 0.0)
    assert isinstance(make_estimator({"estimator": "kalman", "drag_per_s": 1.0}), KalmanDisturbanceEstimator)
    with pytest.raises(EstimatorConfigError, match="'ukf'"):
        make_estimator("ukf")
    with pytest.raises(EstimatorConfigError, match="'position_noise'"):
        make_estimator({"estimator": "kalman", "position_noise": 0.1})
    with pytest.raises(EstimatorConfigError, match="accel_noise_m_s2"):
        make_estimator({"estimator": "kalman", "accel_noise_m_s2": -1.0})
    with pytest.raises(EstimatorConfigError, match="estimator"):
        make_estimator({"drag_per_s": 1.0})


def test_hover_thrust_estimator_converges_and_gates_outliers() -> None:
    true_hover = 0.42
    est = HoverThrustEstimator(0.5)
    rng = np.random.default_rng(2)
    for k in range(1500):  # 30 s at 50 Hz, thrust varied around the initial guess
        thrust = 0.5 + 0.05 * math.sin(0.3 * k * DT)
        accel_up = G * thrust / true_hover - G + rng.normal(0.0, 0.3)
        est.update(DT, thrust, accel_up)
    assert est.hover_thrust_normalized == pytest.approx(true_hover, abs=0.01)
    before = est.hover_thrust_normalized
    est.update(DT, 0.5, 50.0)  # a crash-like spike is rejected
    assert est.rejected >= 1 and est.hover_thrust_normalized == before
    assert est.update(math.nan, 0.5, 0.0) == before


def test_hover_thrust_from_telemetry_uses_the_tilted_thrust() -> None:
    true_hover = 0.55
    est = HoverThrustEstimator(0.45)
    q = euler_to_quat(math.radians(20.0), 0.0, 0.0)
    thrust = 0.6
    v_d = 0.0
    for k in range(1500):
        accel_up = G * thrust * math.cos(math.radians(20.0)) / true_hover - G
        v_d -= accel_up * DT
        est.update_from_telemetry(VehicleState(k * DT, (0, 0, 0), (0.0, 0.0, v_d), q), AttitudeSetpoint(q, thrust))
    assert est.hover_thrust_normalized == pytest.approx(true_hover, abs=0.01)


@pytest.mark.parametrize(("drag", "model"), [(0.0, "constant"), (0.8, "constant"), (0.0, "ramp"), (0.8, "ramp")])
def test_batched_kalman_equals_the_filterpy_reference(drag: float, model: str) -> None:
    """The stacked three-axis filter runs filterpy's equations: same estimates to 1e-12."""
    rng = np.random.default_rng(3)
    cfg = kalman_config(drag_per_s=drag, smooth_state=True, disturbance_model=model)
    batched = KalmanDisturbanceEstimator(cfg)
    reference = KalmanDisturbanceEstimator(dataclasses.replace(cfg, implementation="filterpy"))
    t = 0.0
    for k in range(400):
        t += DT if k % 50 else 0.013  # also changing dt (re-discretisation)
        x = rng.normal(0.0, 1.0, 6)
        u = rng.normal(0.0, 2.0, 3)
        a = batched.update(t, measured(t, x), (u[0], u[1], u[2]))
        b = reference.update(t, measured(t, x), (u[0], u[1], u[2]))
        np.testing.assert_allclose(a.disturbance_accel_ned_m_s2, b.disturbance_accel_ned_m_s2, atol=1e-12)
        np.testing.assert_allclose(a.state.position_ned_m, b.state.position_ned_m, atol=1e-12)
        np.testing.assert_allclose(a.state.velocity_ned_m_s, b.state.velocity_ned_m_s, atol=1e-12)
    assert batched.failures == reference.failures == 0


def ramp_tracking_error(model: str, seconds: float = 20.0) -> np.ndarray:
    """Mean d̂ − d (the lag, noise averaged out) over the last 5 s with d ramping at ±0.15 m/s³ (seed 003's sine
    at its zero crossing)."""
    est = KalmanDisturbanceEstimator(kalman_config(drag_per_s=1.9, disturbance_rate_m_s3=0.3, disturbance_model=model))
    rng = np.random.default_rng(11)
    x = np.zeros(6)
    errors = []
    for k in range(int(seconds / DT)):
        t = k * DT
        d = np.array([0.15, -0.15, 0.05]) * t
        u = np.array([0.3 * math.sin(0.5 * t), -0.2, 0.1])
        d_hat = np.array(est.update(t, measured(t, x, rng), (u[0], u[1], u[2])).disturbance_accel_ned_m_s2)
        errors.append(d_hat - d)
        for _ in range(10):
            acc = u + d - 1.9 * x[3:]
            x[:3] += x[3:] * DT / 10 + 0.5 * acc * (DT / 10) ** 2
            x[3:] += acc * DT / 10
    return np.mean(errors[-250:], axis=0)


def test_ramp_disturbance_model_removes_the_lag_on_a_ramp() -> None:
    constant, ramp = ramp_tracking_error("constant"), ramp_tracking_error("ramp")
    assert constant[0] < -0.02 and constant[1] > 0.02  # trails the ramp
    assert np.all(np.abs(ramp[:2]) < 0.2 * np.abs(constant[:2]))


@pytest.mark.parametrize("drag", [0.0, 1.893])
def test_ramp_discretisation_is_the_matrix_exponential(drag: float) -> None:
    est = KalmanDisturbanceEstimator(kalman_config(drag_per_s=drag, disturbance_model="ramp"))
    est._matrices(0.02)
    a = np.zeros((5, 5))  # [p, v, d, ḋ, u]
    a[0, 1], a[1, 1], a[1, 2], a[2, 3], a[1, 4] = 1.0, -drag, 1.0, 1.0, 1.0
    phi = scipy.linalg.expm(a * 0.02)
    np.testing.assert_allclose(est._F, phi[:4, :4], atol=1e-12)
    np.testing.assert_allclose(est._B, phi[:4, 4], atol=1e-12)


def test_kalman_disturbance_model_is_checked() -> None:
    with pytest.raises(EstimatorConfigError, match="disturbance_model"):
        kalman_config(disturbance_model="sine")


def test_kalman_implementation_is_checked() -> None:
    with pytest.raises(EstimatorConfigError, match="implementation"):
        kalman_config(implementation="fast")
