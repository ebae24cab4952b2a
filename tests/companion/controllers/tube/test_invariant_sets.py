"""Invariant sets of the tube MPC (companion/controllers/tube/invariant_sets.py): Raković 2005's α/s
condition holds, ε is what the bound says, the support function is the Minkowski sum's, the 2-D
polygon is exact, S is robustly invariant, tightening and its errors."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from companion.controllers.base import ControllerConfigError
from companion.controllers.model import dlqr, translational_model
from companion.controllers.tube.invariant_sets import (
    TubeSetError,
    alpha_for,
    axis_tube,
    benchmark_sets,
    box_support,
    mrpi_outer,
    rpi_set,
    tighten,
    translational_tube,
    zonotope_2d,
)

DT = 0.02
A = np.array([[1.0, DT], [0.0, 1.0]])
B = np.array([0.5 * DT * DT, DT])
ACCEL_BOUND = 1.0  # m/s²
W = np.abs(B) * ACCEL_BOUND  # bounding box of the ZOH image of |a| ≤ 1 m/s²


def ancillary_gain(q_p: float = 50.0, q_v: float = 5.0) -> np.ndarray:
    k, _ = dlqr(A, B[:, None], np.diag([q_p, q_v]), np.eye(1))
    return -k[0]


K = ancillary_gain()
AK = A + np.outer(B, K)


def corners(half_widths: np.ndarray) -> np.ndarray:
    return np.array(list(itertools.product(*[(-w, w) for w in half_widths])))


def directions(n: int = 64) -> np.ndarray:
    angles = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    return np.column_stack([np.cos(angles), np.sin(angles)])


def test_a_k_to_the_s_maps_w_into_alpha_w_and_s_is_the_smallest() -> None:
    eps = 1e-3
    rpi = mrpi_outer(AK, W, eps)
    image = corners(W) @ np.linalg.matrix_power(AK, rpi.s).T
    # A_K^s W ⊆ α W: every vertex of the image lies in the box α W (exact for a box W)
    assert np.all(np.abs(image) <= rpi.alpha * W * (1.0 + 1e-12))
    assert 0.0 < rpi.alpha < 1.0
    # ... and s is the first s that meets α ≤ ε / (ε + M(s))
    for s in range(1, rpi.s):
        reach = sum(np.abs(np.linalg.matrix_power(AK, i)) @ W for i in range(s))
        assert alpha_for(AK, W, s) > eps / (eps + reach.max())


@pytest.mark.parametrize("eps", [1e-2, 1e-3, 1e-4])
def test_epsilon_is_as_reported(eps: float) -> None:
    rpi = mrpi_outer(AK, W, eps)
    # ε = α/(1−α) M(s), M(s) = max_j h_{F_s}(±e_j)
    f_s = rpi_set(AK, W, rpi.s, alpha=0.0)
    m_s = float(f_s.bounding_half_widths().max())
    assert rpi.epsilon == pytest.approx(rpi.alpha / (1.0 - rpi.alpha) * m_s, rel=1e-12)
    assert rpi.epsilon <= eps
    # F∞ ⊆ F(α, s) ⊆ F∞ ⊕ B∞(ε); F_2000 ⊆ F∞ is an inner bound of F∞ (ρ(A_K)^2000 < 1e-30)
    inner = rpi_set(AK, W, 2000, alpha=0.0)
    c = directions()
    h, h_inf = rpi.support_many(c), inner.support_many(c)
    assert np.all(h >= h_inf - 1e-15)
    assert np.all(h - h_inf <= eps * np.abs(c).sum(axis=1) + 1e-15)  # h_{B∞(ε)}(c) = ε‖c‖₁


def test_support_function_equals_the_minkowski_sum_for_small_s() -> None:
    a_k = np.array([[0.5, 0.2], [-0.1, 0.6]])
    w = np.array([0.3, 0.1])
    for s in (1, 2, 3, 4):
        alpha = alpha_for(a_k, w, s)
        rpi = rpi_set(a_k, w, s)
        assert rpi.alpha == alpha < 1.0
        # explicit Minkowski sum: every choice of a W corner per term (4^s points)
        terms = [corners(w) @ np.linalg.matrix_power(a_k, i).T for i in range(s)]
        points = np.array([sum(combo) for combo in itertools.product(*terms)]) / (1.0 - alpha)
        c = directions(37)
        np.testing.assert_allclose(rpi.support_many(c), (points @ c.T).max(axis=0), rtol=1e-12, atol=1e-15)
        # the definition: (1−α)⁻¹ Σ_{i<s} h_W((A_K^i)ᵀ c)
        formula = sum(box_support(w, c @ np.linalg.matrix_power(a_k, i)) for i in range(s)) / (1.0 - alpha)
        np.testing.assert_allclose(rpi.support_many(c), formula, rtol=1e-12)
        # and the exact polygon has these points' hull: same support, every point inside
        polygon = zonotope_2d(rpi.generators)
        np.testing.assert_allclose((polygon.vertices @ c.T).max(axis=0), rpi.support_many(c), rtol=1e-12)
        assert all(polygon.contains(p) and polygon.contains_h(p) for p in points)


def test_polygon_is_exact_and_both_membership_tests_agree() -> None:
    tube = axis_tube("n", A, B, K, W, 1e-3)
    polygon = tube.polygon
    c = directions(360)
    np.testing.assert_allclose((polygon.vertices @ c.T).max(axis=0), tube.rpi.support_many(c), rtol=1e-10)
    assert all(polygon.contains(v) for v in polygon.vertices)  # the boundary belongs to S
    assert not any(polygon.contains(1.001 * v) for v in polygon.vertices)
    rng = np.random.default_rng(3)
    points = rng.uniform(-1.2, 1.2, (20000, 2)) * tube.state_margin
    fast = [polygon.contains(p) for p in points]
    assert fast == [polygon.contains_h(p) for p in points]
    assert 0.2 < np.mean(fast) < 0.9  # the sample straddles the boundary
    assert polygon.contains(2.0 * polygon.vertices[0], scale=2.0)
    assert polygon.contains(np.zeros(2))


def test_s_is_robustly_invariant_vertex_by_vertex() -> None:
    """A_K S ⊕ W ⊆ S, checked on every vertex of S and of W (convexity does the rest)."""
    tube = axis_tube("n", A, B, K, W, 1e-3)
    successors = (tube.polygon.vertices @ AK.T)[:, None, :] + corners(W)[None, :, :]
    assert all(tube.contains(p) for p in successors.reshape(-1, 2))


def test_tightened_margins_are_the_support_function() -> None:
    tube = axis_tube("n", A, B, K, W, 1e-3)
    rpi = tube.rpi
    powers = [np.linalg.matrix_power(AK, i) for i in range(rpi.s)]

    def h(c: np.ndarray) -> float:
        return float(sum(box_support(W, c @ p)[0] for p in powers) / (1.0 - rpi.alpha))

    assert tube.state_margin[0] == pytest.approx(h(np.array([1.0, 0.0])), rel=1e-12)
    assert tube.state_margin[1] == pytest.approx(h(np.array([0.0, 1.0])), rel=1e-12)
    assert tube.input_margin == pytest.approx(h(K), rel=1e-12)  # U ⊖ K S: h_S(Kᵀ)
    # for 1 m/s² at 50 Hz with K = [−6.77, −4.26]: the static error 1/6.77 m bounds the position
    assert tube.state_margin[0] == pytest.approx(1.0 / abs(K[0]), rel=0.05)
    assert tube.input_margin > ACCEL_BOUND  # cancelling w needs at least w
    lo, hi = tighten("n", "velocity", -3.0, 3.0, tube.state_margin[1], "m/s")
    assert (lo, hi) == (-3.0 + tube.state_margin[1], 3.0 - tube.state_margin[1])
    assert tighten("n", "position", -math.inf, math.inf, 0.5, "m") == (-math.inf, math.inf)


def test_translational_tube_stacks_the_axes() -> None:
    model = translational_model(DT)
    ones = np.ones(3)
    tube = translational_tube(model, np.array([1.0, 0.5, 1.0]), (50.0 * ones, 5.0 * ones, ones), 1e-3)
    assert [t.axis for t in tube.axes] == ["n", "e", "d"]
    np.testing.assert_allclose(tube.gain[0, [0, 3]], K, rtol=1e-9)
    assert tube.gain[0, 1] == 0.0 and tube.gain[0, 4] == 0.0  # decoupled axes
    # S scales with W (up to the ε of each approximation: s depends on the absolute ε)
    assert tube.velocity_margin[1] == pytest.approx(0.5 * tube.velocity_margin[0], abs=2e-3)
    e = np.zeros(6)
    e[1] = 0.9 * tube.position_margin[1]
    assert tube.contains(e)
    e[4] = 0.9 * tube.velocity_margin[1]  # both near their maxima at once: outside the polygon
    assert not tube.contains(e)
    assert tube.contains(e, scale=2.0)


def test_sets_are_cached() -> None:
    first = axis_tube("n", A, B, K, W, 1e-3)
    again = axis_tube("e", A.copy(), B.copy(), K.copy(), W.copy(), 1e-3)
    assert again.rpi is first.rpi and again.axis == "e"
    assert axis_tube("n", A, B, K, 2.0 * W, 1e-3).rpi is not first.rpi


def test_too_large_a_disturbance_names_axis_and_constraint() -> None:
    tube = axis_tube("e", A, B, K, 3.0 * W, 1e-3)
    with pytest.raises(TubeSetError, match=r"axis 'e': acceleration bound .* does not contain 0") as err:
        tighten("e", "acceleration", -3.37, 3.37, tube.input_margin, "m/s^2")
    assert "disturbance" in str(err.value)
    assert isinstance(err.value, ControllerConfigError)


def test_unstable_or_degenerate_inputs_raise() -> None:
    with pytest.raises(TubeSetError, match="not stable"):
        mrpi_outer(A, W, 1e-3)  # K = 0: the double integrator
    with pytest.raises(TubeSetError, match="positive finite half-widths"):
        mrpi_outer(AK, np.array([0.0, 0.02]), 1e-3)
    with pytest.raises(TubeSetError, match="epsilon"):
        mrpi_outer(AK, W, 0.0)
    with pytest.raises(TubeSetError, match=r"axis 'd'.*not stable"):
        axis_tube("d", A, B, np.zeros(2), W, 1e-3)
    with pytest.raises(TubeSetError, match="increase s"):
        rpi_set(AK, W, 2)  # A_K² W is nowhere near inside W
    with pytest.raises(TubeSetError, match="attitude_lag"):
        translational_tube(translational_model(DT, attitude_lag=True), np.ones(3), (np.ones(3),) * 3, 1e-3)


def test_benchmark_reports_numbers() -> None:
    report = benchmark_sets(repeats=1)
    assert report["s"] >= 1 and 0.0 < report["alpha"] < 1.0 and report["epsilon"] <= 1e-3
    assert all(report[k] >= 0.0 for k in ("search_ms", "polygon_ms", "tighten_ms"))
