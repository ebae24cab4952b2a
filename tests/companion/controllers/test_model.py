from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal
from shipped_configs import model_config, tracking_weights

from companion.controllers.model import (
    GRAVITY_M_S2,
    ModelConfigError,
    tilt_acceleration,
    translational_model,
)
from companion.references import Circle
from mavlink_bridge.frames import euler_to_quat
from mavlink_bridge.types import VehicleState

DT = 0.02


def test_double_integrator_is_the_exact_zoh() -> None:
    m = translational_model(DT)
    eye = np.eye(3)
    np.testing.assert_allclose(m.A, np.block([[eye, DT * eye], [0 * eye, eye]]), atol=1e-15)
    np.testing.assert_allclose(m.B, np.vstack([0.5 * DT**2 * eye, DT * eye]), atol=1e-15)
    np.testing.assert_allclose(m.E, m.B, atol=1e-15)  # a disturbance acceleration acts like the input
    assert m.state_names == ("p_n", "p_e", "p_d", "v_n", "v_e", "v_d")
    assert m.nx == 6 and m.nu == 3 and m.dt_s == DT


def test_drag_decays_velocity_exponentially() -> None:
    k = 1.3
    m = translational_model(DT, drag_per_s=k)
    x = m.step(np.array([0, 0, 0, 2.0, 0, 0]), np.zeros(3))
    assert x[3] == pytest.approx(2.0 * math.exp(-k * DT), rel=1e-12)
    assert x[0] == pytest.approx(2.0 * (1 - math.exp(-k * DT)) / k, rel=1e-12)


def test_attitude_lag_matches_the_second_order_response() -> None:
    n0, d1, d0 = 150.0, 27.5, 150.0
    m = translational_model(DT, attitude_lag=True, lag_n0=n0, lag_d1=d1, lag_d0=d0)
    assert m.nx == 10 and m.attitude_lag
    # step in the north command: the tilt acceleration follows G(s) = n0 / (s² + d1 s + d0)
    steps = 60
    x = np.zeros(10)
    a_n = []
    for _ in range(steps):
        x = m.step(x, np.array([1.0, 0.0, 0.0]))
        a_n.append(x[6])
    ss = (np.array([[0.0, 1.0], [-d0, -d1]]), np.array([[0.0], [n0]]), np.array([[1.0, 0.0]]), np.zeros((1, 1)))
    _, y = scipy.signal.dstep((*scipy.signal.cont2discrete(ss, DT, method="zoh")[:4], DT), n=steps + 1)
    np.testing.assert_allclose(a_n, np.squeeze(y[0])[1:], atol=1e-9)
    assert a_n[-1] == pytest.approx(1.0, abs=1e-3)  # unit DC gain
    assert x[4] == 0.0 and x[7] == 0.0  # east untouched


def test_tilt_acceleration_sign_nose_down_accelerates_north() -> None:
    pitch = math.radians(-10.0)  # nose down
    state = VehicleState(0.0, (0, 0, 0), (0, 0, 0), euler_to_quat(0.0, pitch, 0.0))
    a_n, a_e, _, _ = tilt_acceleration(state)
    assert a_n == pytest.approx(GRAVITY_M_S2 * math.tan(-pitch), rel=1e-12)
    assert a_e == pytest.approx(0.0, abs=1e-12)
    roll_right = VehicleState(0.0, (0, 0, 0), (0, 0, 0), euler_to_quat(math.radians(5.0), 0.0, 0.0))
    assert tilt_acceleration(roll_right)[1] > 0.0  # right wing down accelerates east at yaw 0


def test_tilt_rate_from_body_rates() -> None:
    q = euler_to_quat(0.0, 0.0, 0.0)
    # pitching nose down at 0.2 rad/s (negative body y rate) increases the north acceleration
    state = VehicleState(0.0, (0, 0, 0), (0, 0, 0), q, (0.0, -0.2, 0.0))
    _, _, da_n, da_e = tilt_acceleration(state)
    assert da_n == pytest.approx(0.2 * GRAVITY_M_S2, rel=1e-12)
    assert da_e == pytest.approx(0.0, abs=1e-12)


def test_state_vector_and_references() -> None:
    m = translational_model(DT, drag_per_s=0.5)
    state = VehicleState(1.0, (1.0, 2.0, -3.0), (0.1, 0.2, 0.3), (1.0, 0.0, 0.0, 0.0))
    np.testing.assert_allclose(m.state_vector(state), [1, 2, -3, 0.1, 0.2, 0.3])
    stack = Circle(radius_m=1.0, angular_speed_rad_s=1.0).evaluate_stack(np.array([0.0, 0.1]))
    w = np.array([0.1, 0.0, -0.2])
    u = m.input_reference(stack, w)
    cont = stack[:, 2, :3] + 0.5 * stack[:, 1, :3]  # a + k v
    np.testing.assert_allclose(u, 0.5 * (cont[:-1] + cont[1:]) - w)  # its mean over the hold, − w
    assert u.shape == (1, 3)
    x_ref, u0 = m.reference_point(stack, w)
    np.testing.assert_allclose(x_ref, np.concatenate([stack[0, 0, :3], stack[0, 1, :3]]))
    np.testing.assert_allclose(u0, u[0])


def test_reference_is_a_model_trajectory_with_drag() -> None:
    # Feeding the reference inputs (a + k v) reproduces the reference: the feed-forward is consistent.
    k = 0.8
    m = translational_model(DT, drag_per_s=k)
    traj = Circle(radius_m=1.0, angular_speed_rad_s=1.0)
    t = DT * np.arange(101)
    stack = traj.evaluate_stack(t)
    x = np.concatenate([stack[0, 0, :3], stack[0, 1, :3]])
    u = m.input_reference(stack, np.zeros(3))
    assert u.shape == (100, 3)  # one hold input per interval
    for j in range(100):
        x = m.step(x, u[j])
    np.testing.assert_allclose(x[:3], stack[-1, 0, :3], atol=2e-4)
    np.testing.assert_allclose(x[3:], stack[-1, 1, :3], atol=1e-4)  # the hold mean: O(dt³) per step
    # The start-of-interval input lags the feed-forward by dt/2: the velocity ends visibly off.
    xs = np.concatenate([stack[0, 0, :3], stack[0, 1, :3]])
    cont = stack[:, 2, :3] + k * stack[:, 1, :3]
    for j in range(100):
        xs = m.step(xs, cont[j])
    assert np.abs(xs[3:] - stack[-1, 1, :3]).max() > 10 * np.abs(x[3:] - stack[-1, 1, :3]).max()


def test_config_errors_and_weights() -> None:
    with pytest.raises(ValueError, match="t_k and t_k"):
        translational_model(DT).reference_point(np.zeros((3, 4)), np.zeros(3))
    with pytest.raises(ModelConfigError, match="dt_s"):
        translational_model(0.0)
    with pytest.raises(ModelConfigError, match="drag_per_s"):
        translational_model(DT, drag_per_s=-1.0)
    with pytest.raises(ModelConfigError, match="lag"):
        translational_model(DT, attitude_lag=True, lag_d1=-1.0)
    lag = model_config(attitude_lag=True).build(DT)
    q = tracking_weights().state_weight(lag)
    assert q.shape == (10, 10)
    with pytest.raises(ValueError, match="acceleration"):
        tracking_weights(acceleration=(1.0, 0.0, 1.0))
