"""FDD of seed 004 (companion/ftc/tskf.py, fdd.py, fdd_trials.py): the TSKF is the augmented Kalman filter, and the
detector/isolator/identifier meets the issue's acceptance on random fault draws (in-process, the §2 model)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.ftc.fdd import FddConfig, FddError, QballFdd
from companion.ftc.fdd_trials import draw_fault, run_trial
from companion.ftc.qball_model import load_qball_airframe
from companion.ftc.tskf import TskfError, TwoStageKalmanFilter

DETECTION_TIME_S = 0.3
"""The FDD's stated detection time (README, bench ftc_paper)."""


@pytest.fixture(scope="module")
def params():  # type: ignore[no-untyped-def]
    return load_qball_airframe()


@pytest.mark.parametrize("seed", range(5))
def test_two_stage_filter_equals_the_augmented_state_kalman_filter(seed: int) -> None:
    rng = np.random.default_rng(seed)
    nx, ng, ny = 5, 3, 3
    c = rng.standard_normal((ny, nx))
    q_x, q_g, r = np.eye(nx) * 0.01, np.eye(ng) * 1e-3, np.eye(ny) * 0.1
    f = TwoStageKalmanFilter(c, q_x, q_g, r)
    s = f.initial(np.zeros(nx), np.eye(nx), np.zeros(ng), np.eye(ng) * 0.5)
    xa, pa = np.zeros(nx + ng), np.zeros((nx + ng, nx + ng))
    pa[:nx, :nx], pa[nx:, nx:] = np.eye(nx), np.eye(ng) * 0.5
    ca = np.hstack([c, np.zeros((ny, ng))])
    qa = np.zeros_like(pa)
    qa[:nx, :nx], qa[nx:, nx:] = q_x, q_g
    for _ in range(40):
        a = np.eye(nx) + 0.1 * rng.standard_normal((nx, nx))
        bu, e, y = rng.standard_normal(nx), rng.standard_normal((nx, ng)), rng.standard_normal(ny)
        s, _ = f.step(s, a, bu, e, y)
        aa = np.eye(nx + ng)
        aa[:nx, :nx], aa[:nx, nx:] = a, e
        xp = aa @ xa
        xp[:nx] += bu
        pp = aa @ pa @ aa.T + qa
        k = pp @ ca.T @ np.linalg.inv(ca @ pp @ ca.T + r)
        xa, pa = xp + k @ (y - ca @ xp), (np.eye(nx + ng) - k @ ca) @ pp
    np.testing.assert_allclose(s.x_hat(), xa[:nx], atol=1e-9)
    np.testing.assert_allclose(s.gamma, xa[nx:], atol=1e-9)
    np.testing.assert_allclose(s.p_x(), pa[:nx, :nx], atol=1e-9)


def test_random_fault_draws_are_detected_isolated_and_identified_within_0_05(params) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(18)
    for seed in range(10):
        draw = draw_fault(rng)
        trial = run_trial(params, draw, seed)
        assert not trial.false_alarm, draw
        assert 0.0 <= trial.detection_delay_s <= DETECTION_TIME_S, (draw, trial)
        assert trial.isolation_correct, (draw, trial)
        assert trial.identification_error <= 0.05, (draw, trial)
        assert trial.identification_delay_s <= 1.5, (draw, trial)


def test_no_false_alarm_in_20_fault_free_square_flights(params) -> None:  # type: ignore[no-untyped-def]
    alarms = [run_trial(params, None, seed, duration_s=4.0).false_alarm for seed in range(20)]
    assert not any(alarms), alarms


def test_the_report_reaches_the_controllers_after_the_configured_delay(params) -> None:  # type: ignore[no-untyped-def]
    fdd = QballFdd(params, 0.02, FddConfig(report_delay_s=0.5))
    hover = np.zeros(12)
    hover[2] = 1.0
    u = np.full(4, params.hover_thrust_per_rotor_n / params.motor_gain_n)
    y = hover.copy()
    t = 0.0
    for _ in range(200):  # rotor 0 gives 40 % less thrust: the vehicle pitches and sinks as eq. 8 says
        y_new = y.copy()
        y_new[8] -= 0.02 * 0.4 * 0.25 * 9.81
        y_new[9] -= 0.02 * 0.4 * params.hover_thrust_per_rotor_n * params.arm_length_m / params.inertia_kg_m2[0]
        t += 0.02
        rep = fdd.update(t, y, u, y_new)
        y = y_new
        if rep.detected_s is not None and rep.reported_s is None:
            assert np.all(fdd.alpha_reported() == 1.0)
    assert rep.detected_s is not None and rep.reported_s is not None
    assert rep.reported_s - rep.detected_s == pytest.approx(0.5, abs=0.021)
    assert rep.isolated == (0,)
    assert fdd.alpha_reported()[0] < 0.8


def test_bad_settings_and_inputs_are_named_and_nan_telemetry_is_skipped(params) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(FddError, match="detect_loss"):
        FddConfig(detect_loss=1.5)
    with pytest.raises(FddError, match="report_delay_s"):
        FddConfig(report_delay_s=math.nan)
    with pytest.raises(FddError, match="period"):
        QballFdd(params, 0.0)
    fdd = QballFdd(params, 0.02)
    with pytest.raises(FddError, match="12 measurements"):
        fdd.update(0.0, np.zeros(6), np.zeros(4), np.zeros(12))
    y = np.zeros(12)
    bad = y.copy()
    bad[7] = math.nan
    rep = fdd.update(0.02, y, np.full(4, 0.03), bad)
    assert rep.detected_s is None and np.all(np.isfinite(rep.alpha_hat))
    with pytest.raises(TskfError, match="R"):
        TwoStageKalmanFilter(np.eye(2), np.eye(2), np.eye(1), np.eye(3))
