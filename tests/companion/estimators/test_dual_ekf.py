"""Seed 002's modified EKF (companion/estimators/dual_ekf.py) against a line-by-line implementation of its
equations, the oracle's structure and bound, the robust observer check, and learning a thrust-gain change."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from companion.controllers.lbmpc.lbmpc_model import build_model, load_model_params
from companion.controllers.model import dlqr
from companion.estimators import EstimatorConfigError
from companion.estimators.dual_ekf import DualEkf
from companion.estimators.dual_ekf_math import (
    PARAMETER_NAMES,
    THRUST_GAIN_INDEX,
    ObserverDesignError,
    OracleParametrization,
    oracle_bound,
    robust_observer_check,
    seed_parametrization,
)

MODEL = build_model(load_model_params("asctec_pelican"))
ORACLE = seed_parametrization(MODEL.A, MODEL.B, MODEL.dt_s)


def make_ekf(**overrides: object) -> DualEkf:
    return DualEkf(MODEL.A, MODEL.B, MODEL.k, MODEL.C, ORACLE, DualEkf.default_config(**overrides))  # type: ignore[arg-type]


# The reference: seed 002 §IV-1 written out, nothing precomputed ----------------------------------------
def reference_step(
    ekf: DualEkf,
    oracle: OracleParametrization,
    x_hat: np.ndarray,
    beta: np.ndarray,
    P2: np.ndarray,
    P3: np.ndarray,
    y: np.ndarray,
    u: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    A, B, k, C = MODEL.A, MODEL.B, MODEL.k, MODEL.C
    K_hat, Xi, Upsilon, delta = ekf.gain, ekf.Xi, ekf.Upsilon, ekf.delta
    F = sum(beta[i] * oracle.F_templates[i] for i in range(oracle.p))
    H = sum(beta[i] * oracle.H_templates[i] for i in range(oracle.p))
    z = sum(beta[i] * oracle.z_templates[i] for i in range(oracle.p))
    # M := d/d(beta) (F x_hat + H u + z), column by column
    M = np.column_stack(
        [oracle.F_templates[i] @ x_hat + oracle.H_templates[i] @ u + oracle.z_templates[i] for i in range(oracle.p)]
    )
    zeta = y - C @ x_hat
    L = P2.T @ C.T @ np.linalg.inv(Xi)
    F_O = (A + F) @ x_hat + (B + H) @ u + k + z
    x_next = F_O + K_hat @ zeta
    P2_next = (A + F) @ P2 + M @ P3 - K_hat @ Xi @ L.T
    P3_next = P3 - L @ Xi @ L.T - delta * P3 @ P3.T + Upsilon
    beta_next = np.clip(beta + L @ zeta, ekf.beta_min, ekf.beta_max)
    return x_next, P2_next, P3_next, beta_next


def random_case(rng: np.random.Generator, ekf: DualEkf) -> tuple[np.ndarray, ...]:
    x = rng.normal(size=10) * np.array([1.0, 0.5, 0.1, 0.5] * 2 + [1.0, 0.5])
    beta = rng.uniform(ekf.beta_min, ekf.beta_max) * 0.9
    P2 = rng.normal(size=(10, 12)) * 1e-4
    a = rng.normal(size=(12, 12)) * 3e-3
    P3 = a @ a.T + 1e-5 * np.eye(12)
    y = MODEL.C @ x + rng.normal(size=5) * 0.01
    u = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(0.2, 0.8)])
    return x, beta, P2, P3, y, u


def load(ekf: DualEkf, x: np.ndarray, beta: np.ndarray, P2: np.ndarray, P3: np.ndarray) -> None:
    ekf.reset(x, beta)
    ekf.P2[:] = P2
    ekf.P3[:] = P3


@pytest.mark.parametrize("seed", range(8))
def test_one_update_equals_the_papers_equations(seed: int) -> None:
    rng = np.random.default_rng(seed)
    ekf = make_ekf()
    ekf.guard_covariance = False
    x, beta, P2, P3, y, u = random_case(rng, ekf)
    load(ekf, x, beta, P2, P3)
    assert ekf.update(y, u)
    x_ref, P2_ref, P3_ref, beta_ref = reference_step(ekf, ORACLE, x, beta, P2, P3, y, u)
    assert ekf.x_hat == pytest.approx(x_ref, rel=1e-11, abs=1e-13)
    assert ekf.P2 == pytest.approx(P2_ref, rel=1e-10, abs=1e-15)
    assert ekf.P3 == pytest.approx(0.5 * (P3_ref + P3_ref.T), rel=1e-10, abs=1e-15)  # symmetric in exact arithmetic
    assert ekf.beta == pytest.approx(beta_ref, rel=1e-11, abs=1e-14)
    # the learned model the QP gets is the one at the new beta
    F = np.tensordot(ekf.beta, ORACLE.F_templates, axes=1)
    assert ekf.A_learned == pytest.approx(MODEL.A + F, abs=1e-14)


def test_a_sequence_of_updates_tracks_the_reference_with_clipping() -> None:
    rng = np.random.default_rng(42)
    ekf = make_ekf()
    ekf.guard_covariance = False
    x, _, _, _, _, _ = random_case(rng, ekf)
    beta = 0.98 * ekf.beta_max * rng.choice([-1.0, 1.0], size=12)  # near the bounds: bound() acts
    P2, P3 = np.zeros((10, 12)), ekf.P3.copy()
    load(ekf, x, beta, P2, P3)
    clipped = 0
    for _ in range(40):
        y = MODEL.C @ x + rng.normal(size=5) * 0.02
        u = MODEL.hover_input + rng.normal(size=3) * 0.05
        x, P2, P3, beta = reference_step(ekf, ORACLE, x, beta, P2, P3, y, u)
        P3 = 0.5 * (P3 + P3.T)
        assert ekf.update(y, u)
        assert ekf.x_hat == pytest.approx(x, rel=1e-8, abs=1e-10)
        assert ekf.beta == pytest.approx(beta, rel=1e-8, abs=1e-10)
        clipped += int(np.sum((beta == ekf.beta_min) | (beta == ekf.beta_max)))
    assert clipped > 0  # bound() was exercised


def test_predict_is_the_update_without_a_measurement() -> None:
    rng = np.random.default_rng(7)
    ekf = make_ekf()
    x, beta, P2, P3, _, u = random_case(rng, ekf)
    load(ekf, x, beta, P2, P3)
    assert ekf.predict(u)
    F, H, z = ORACLE.matrices(beta)
    M = ORACLE.jacobian(x, u)
    assert ekf.x_hat == pytest.approx((MODEL.A + F) @ x + (MODEL.B + H) @ u + MODEL.k + z, abs=1e-12)
    assert ekf.P2 == pytest.approx((MODEL.A + F) @ P2 + M @ P3, abs=1e-15)
    assert ekf.P3 == pytest.approx(P3 - ekf.delta * P3 @ P3.T + ekf.Upsilon, abs=1e-15)
    assert ekf.beta == pytest.approx(beta)


@settings(max_examples=60, deadline=None)
@given(y=hnp.arrays(np.float64, 5, elements=st.floats(-1e3, 1e3)), seed=st.integers(0, 1000))
def test_beta_stays_in_its_box_for_any_measurement(y: np.ndarray, seed: int) -> None:
    rng = np.random.default_rng(seed)
    ekf = make_ekf()
    x, beta, P2, P3, _, u = random_case(rng, ekf)
    load(ekf, x, beta, P2, P3)
    for _ in range(3):
        ekf.update(y, u)
        assert np.all(ekf.beta >= ekf.beta_min) and np.all(ekf.beta <= ekf.beta_max)
        assert np.all(np.diagonal(ekf.P3) >= 0.0)  # the guard restarts a P3 that left its basin


def test_oracle_structure() -> None:
    """Linear in beta, decoupled per axis, beta_7 scales the thrust column (seed 002 Fig. 2's ratio)."""
    assert ORACLE.p == 12 and len(PARAMETER_NAMES) == 12 and PARAMETER_NAMES[THRUST_GAIN_INDEX] == "thrust_gain"
    rng = np.random.default_rng(1)
    b1, b2 = rng.normal(size=12), rng.normal(size=12)
    for m1, m2, m12 in zip(ORACLE.matrices(b1), ORACLE.matrices(b2), ORACLE.matrices(b1 + 2.0 * b2), strict=True):
        assert m12 == pytest.approx(m1 + 2.0 * m2, abs=1e-14)
    blocks = np.zeros((10, 10), dtype=bool)
    for s in ((0, 1, 2, 3), (4, 5, 6, 7), (8, 9)):
        blocks[np.ix_(s, s)] = True
    F, H, _ = ORACLE.matrices(rng.normal(size=12))
    assert np.all(F[~blocks] == 0.0)
    assert np.all(H[:8, 2] == 0.0) and np.all(H[8:, :2] == 0.0)
    beta = np.zeros(12)
    beta[THRUST_GAIN_INDEX] = 0.06
    _, H, _ = ORACLE.matrices(beta)
    assert (MODEL.B + H)[9, 2] / MODEL.B[9, 2] == pytest.approx(1.06)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_oracle_output_lies_in_its_bound(seed: int) -> None:
    rng = np.random.default_rng(seed)
    ekf = make_ekf()
    x_lo = np.array([-np.inf, -3.0, -0.4, -3.0] * 2 + [-np.inf, -2.0])
    x_hi = -x_lo
    u_lo, u_hi = np.array([-0.35, -0.35, 0.1]), np.array([0.35, 0.35, 0.9])
    d_lo, d_hi = oracle_bound(ORACLE, ekf.beta_min, ekf.beta_max, x_lo, x_hi, u_lo, u_hi)
    assert np.all(np.isfinite(d_lo)) and np.all(np.isfinite(d_hi))  # positions are never multiplied
    for _ in range(20):
        beta = rng.uniform(ekf.beta_min, ekf.beta_max)
        x = rng.uniform(np.where(np.isfinite(x_lo), x_lo, -100.0), np.where(np.isfinite(x_hi), x_hi, 100.0))
        u = rng.uniform(u_lo, u_hi)
        F, H, z = ORACLE.matrices(beta)
        o = F @ x + H @ u + z
        assert np.all(o >= d_lo - 1e-12) and np.all(o <= d_hi + 1e-12)


def test_observer_is_certified_over_the_box_and_the_check_can_fail() -> None:
    ekf = make_ekf()
    assert 0.0 < ekf.observer_contraction < 1.0
    # every vertex really is stable (spectral radius, a necessary condition)
    for sign in (-1.0, 1.0):
        F, _, _ = ORACLE.matrices(sign * ekf.beta_max)
        assert np.max(np.abs(np.linalg.eigvals(MODEL.A + F - ekf.gain @ MODEL.C))) < 1.0
    huge = np.full(12, 3.0)
    with pytest.raises(ObserverDesignError, match="vertex"):
        robust_observer_check(MODEL.A, MODEL.C, ekf.gain, ORACLE, -huge, huge)


def test_config_errors() -> None:
    with pytest.raises(EstimatorConfigError, match="beta_bound"):
        DualEkf.default_config(beta_bound=(0.1,) * 5)
    with pytest.raises(EstimatorConfigError, match="delta"):
        DualEkf.default_config(delta=0.0)
    assert dataclasses.replace(DualEkf.default_config(), upsilon_scale=1e4).upsilon_scale == 1e4


def test_learns_a_thrust_gain_change_and_unlearns_it() -> None:
    """Seed 002 §VI-A on the linear model: +6 % thrust per command learned within 1 s, reverted within 2 s."""
    ekf = make_ekf()
    K, _ = dlqr(MODEL.A, MODEL.B, np.diag([8, 1, 0.1, 0.01] * 2 + [10, 1]), np.diag([1.0, 1.0, 10.0]))
    rng = np.random.default_rng(1)
    x = MODEL.equilibrium((0.0, 0.0, -1.0))
    ref = x.copy()
    ekf.reset(x.copy())
    b_true = MODEL.B.copy()
    ratio = []
    for i in range(280):  # 1 s nominal, 3 s at +6 %, 3 s nominal
        b_true[8:10, 2] = MODEL.B[8:10, 2] * (1.06 if 40 <= i < 160 else 1.0)
        y = MODEL.C @ x + rng.normal(size=5) * 0.003
        u = np.clip(MODEL.hover_input - K @ (ekf.x_hat - ref), [-0.3, -0.3, 0.1], [0.3, 0.3, 0.9])
        assert ekf.update(y, u)
        x = MODEL.A @ x + b_true @ u + MODEL.k
        ratio.append(ekf.thrust_gain_ratio)
    r = np.array(ratio)
    assert abs(np.mean(r[20:40]) - 1.0) < 0.01
    assert abs(np.mean(r[80:160]) - 1.06) < 0.01  # within 1 s of the change (40 ticks)
    assert abs(np.mean(r[240:280]) - 1.0) < 0.01  # within 2 s of the change back
    assert ekf.covariance_restarts == 0


def test_a_drift_fault_walks_the_estimates_to_their_bounds_and_biases_the_estimate_up() -> None:
    """Seed 002 §VI-C as injected by ``beta_drift_per_step``: β̂₁₀ walks to its bound against the data, and the
    predictor, run on the wrong learned model, then holds x̂ above the true (measured) altitude."""
    bound = (0.3,) * 6 + (0.2, 0.05, 0.05, 1.0, 0.3, 0.3)
    drift = (0.0,) * 9 + (-0.0125, 0.0, 0.0)
    ekf, clean = make_ekf(beta_bound=bound, beta_drift_per_step=drift), make_ekf(beta_bound=bound)
    x = MODEL.equilibrium((0.0, 0.0, -0.85))
    for e in (ekf, clean):
        e.reset(x.copy())
    y = MODEL.C @ x  # the vehicle really hovers: the data say beta = 0
    for _ in range(200):
        assert ekf.update(y, MODEL.hover_input) and clean.update(y, MODEL.hover_input)
    assert ekf.beta[9] == pytest.approx(-1.0)  # at its bound, the wrong way
    assert abs(clean.beta[9]) < 1e-6  # without the fault the data keep it at 0
    assert -ekf.x_hat[8] > -x[8] + 0.01  # estimated altitude above the true one
    assert abs(clean.x_hat[8] - x[8]) < 1e-6
    with pytest.raises(EstimatorConfigError, match="beta_drift_per_step"):
        DualEkf.default_config(beta_drift_per_step=(0.0,) * 3)
