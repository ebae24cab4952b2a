"""The alpha moving-horizon estimator (companion/ftc/mhe.py) on data from the seed 004 §2 model."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from companion.ftc.mhe import AlphaMhe, MheConfig
from companion.ftc.mhe_report import CHAPTER_ALPHA, fault_draw_run, random_alphas
from companion.ftc.qball_model import load_qball_airframe
from companion.ftc.qball_sim import HoverPd, simulate

P = load_qball_airframe()
CONVERGENCE_S = 1.0  # stated: every |alpha_hat_i - alpha_i| <= 0.05 from 1 s after the fault on


def test_chapter_faults_at_5_s_are_identified_within_the_stated_time() -> None:
    r = fault_draw_run(P, CHAPTER_ALPHA, seed=11, fault_time_s=5.0, after_fault_s=3.0)
    assert r.convergence_s <= CONVERGENCE_S
    assert r.max_error_from_1s <= 0.05
    assert r.max_error_before_fault <= 0.05
    assert r.alpha_final == pytest.approx(CHAPTER_ALPHA, abs=0.05)


def test_twenty_random_fault_draws_with_sensor_noise_converge() -> None:
    draws = random_alphas(20, seed=2024)
    results = [fault_draw_run(P, a, seed=100 + i) for i, a in enumerate(draws)]
    for a, r in zip(draws, results, strict=True):
        assert r.convergence_s <= CONVERGENCE_S, (a, r)
        assert r.max_error_from_1s <= 0.05, (a, r)
        assert r.max_error_before_fault <= 0.05, (a, r)


def test_estimates_respect_the_bounds_when_the_data_say_more_than_one() -> None:
    """A motor 10 % stronger than the MHE's K would fit alpha = 1.11: the QP bound holds it at 1."""
    strong = dataclasses.replace(P, motor_gain_n=P.motor_gain_n * 1.1)
    mhe = AlphaMhe(P)
    pd = HoverPd(strong)
    est: list[np.ndarray] = []

    def hook(k: int, y: np.ndarray, u: np.ndarray) -> None:
        est.append(mhe.step(y, u if k > 0 else None).alpha)

    simulate(strong, lambda y, k: pd.pwm(y, np.array([2.0, 3.0, 4.0])), duration_s=3.0, fault_time_s=99.0, on_step=hook)
    final = est[-1]
    assert np.all(final <= 1.0) and np.all(final >= 0.0)
    assert final == pytest.approx(np.ones(4), abs=1e-6)


def test_bad_input_never_raises_and_says_what_happened() -> None:
    mhe = AlphaMhe(P)
    y = np.zeros(12)
    u = np.full(4, P.hover_thrust_per_rotor_n / P.motor_gain_n)
    assert mhe.step(y, None).status == "filling window"
    nan = y.copy()
    nan[7] = np.nan
    out = mhe.step(nan, u)
    assert "bad measurement" in out.status and np.all(out.alpha == 1.0)
    assert "bad pwm" in mhe.step(y, np.array([0.1, 0.1])).status
    assert "bad measurement" in mhe.step(np.zeros(5), u).status


def test_config_errors_are_named() -> None:
    with pytest.raises(ValueError, match="window"):
        MheConfig(window=1)
    with pytest.raises(ValueError, match="dt_s"):
        MheConfig(dt_s=0.0)
    with pytest.raises(ValueError, match="arrival_weight"):
        MheConfig(arrival_weight=-1.0)
