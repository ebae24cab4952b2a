"""Flatness planning / re-planning of seed 004 §3.6 (companion/ftc/bezier.py, companion/ftc/flatness.py)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.ftc.bezier import (
    REST_TO_REST_DEG9,
    BezierError,
    boundary_polynomial,
    polynomial_extremes,
    rest_to_rest,
    rest_to_rest_snap_peak,
    snap_extremum_taus,
)
from companion.ftc.flatness import (
    READINGS,
    PlanInfeasible,
    RotorLimits,
    analytic_rest_to_rest_t_f,
    chapter_iteration,
    make_plan,
    minimal_time_plan,
    reading,
    replan,
    rest_state,
)
from companion.ftc.qball_model import load_qball_airframe

P = load_qball_airframe()
HEALTHY = RotorLimits(8.0, 0.1)
FEASIBLE = ("margin", "headroom", "tilt_margin", "tilt_headroom")


def test_rest_to_rest_is_eq_79() -> None:
    poly = rest_to_rest(30.0, 0.0, 6.81)
    assert poly.coefficients == pytest.approx(30.0 * REST_TO_REST_DEG9, rel=1e-11, abs=1e-9)
    for k in range(1, 5):  # rest at both ends up to the snap
        assert float(poly.derivative(k, 0.0)) == pytest.approx(0.0, abs=1e-9)
        assert float(poly.derivative(k, 6.81)) == pytest.approx(0.0, abs=1e-9)


def test_snap_extrema_sit_at_eq_83() -> None:
    poly = rest_to_rest(1.0, 0.0, 1.0)
    crackle = poly.derivative(5, snap_extremum_taus())
    assert crackle == pytest.approx(np.zeros(4), abs=1e-8)
    dense = np.abs(poly.derivative(4, np.linspace(0, 1, 200001))).max()
    assert rest_to_rest_snap_peak() == pytest.approx(dense, rel=1e-9)


@settings(max_examples=40, deadline=None)
@given(
    start=st.lists(st.floats(-5, 5), min_size=5, max_size=5),
    end=st.lists(st.floats(-5, 5), min_size=5, max_size=5),
    t0=st.floats(0, 10),
    dur=st.floats(0.5, 20),
)
def test_boundary_polynomial_meets_both_ends(start, end, t0, dur) -> None:
    poly = boundary_polynomial(start, end, t0, dur)
    assert poly.state(t0, 5) == pytest.approx(tuple(start), abs=1e-7)
    assert poly.state(t0 + dur, 5) == pytest.approx(tuple(end), abs=1e-7)


def test_boundary_polynomial_rejects_bad_input() -> None:
    with pytest.raises(BezierError, match="duration"):
        boundary_polynomial([0, 0], [1, 0], 0.0, 0.0)
    with pytest.raises(BezierError, match="same number"):
        boundary_polynomial([0, 0], [1], 0.0, 1.0)
    with pytest.raises(BezierError, match="finite"):
        boundary_polynomial([0, float("nan")], [1, 0], 0.0, 1.0)


def test_polynomial_extremes_are_exact() -> None:
    lo, hi = polynomial_extremes(np.array([0.0, 1.0, -1.0]))  # tau - tau^2: max 1/4 at 1/2
    assert (lo, hi) == pytest.approx((0.0, 0.25))


def test_literal_reading_is_infeasible_and_says_why() -> None:
    with pytest.raises(PlanInfeasible, match="rotor 1"):
        minimal_time_plan(P, HEALTHY, READINGS["literal"], rest_state(0, 0), (20, 30, 0, 0))
    with pytest.raises(PlanInfeasible, match="m g / 4"):
        analytic_rest_to_rest_t_f(P, HEALTHY, READINGS["literal"], (20.0, 30.0))


@pytest.mark.parametrize("name", ["margin", "headroom"])
def test_bisection_chapter_steps_and_closed_form_agree(name: str) -> None:
    r = READINGS[name]
    closed = analytic_rest_to_rest_t_f(P, HEALTHY, r, (20.0, 30.0))
    bis = minimal_time_plan(P, HEALTHY, r, rest_state(0, 0), (20, 30, 0, 0))
    steps = chapter_iteration(P, HEALTHY, r, rest_state(0, 0), (20, 30, 0, 0))
    assert bis.t_f_s == pytest.approx(closed, abs=2e-4)
    assert steps.t_f_s == pytest.approx(closed, rel=1e-3)


def test_unknown_reading_and_bad_limits_are_named_errors() -> None:
    with pytest.raises(ValueError, match="known"):
        reading("optimistic")
    with pytest.raises(ValueError, match="rho"):
        RotorLimits(8.0, 0.0)
    with pytest.raises(ValueError, match="alpha"):
        RotorLimits(8.0, 0.1, (1.0, 1.0, 1.0, 1.5))


def _dense_excess(plan, limits: RotorLimits, n: int = 20001) -> float:
    bounds, offset = limits.bounds_n(P, plan.reading)
    t = np.linspace(plan.t0_s, plan.t_f_s, n)
    values = plan.rotor_thrusts_n(P, t) - offset
    return float(np.max(values.max(axis=1) - bounds))


@settings(max_examples=25, deadline=None)
@given(
    name=st.sampled_from(FEASIBLE),
    start=st.tuples(st.floats(-20, 20), st.floats(-20, 20)),
    goal=st.tuples(st.floats(-20, 20), st.floats(-20, 20)),
    dz=st.floats(-2, 2),
    alpha4=st.sampled_from([1.0, 0.9, 0.75]),
)
def test_planned_commands_stay_under_the_bound_and_t_f_is_minimal(name, start, goal, dz, alpha4) -> None:
    if max(abs(goal[0] - start[0]), abs(goal[1] - start[1])) < 1.0:
        return  # a pure hover hold has no minimal time
    limits = RotorLimits(8.0, 0.1, (1.0, 1.0, 1.0, alpha4))
    r = READINGS[name]
    res = minimal_time_plan(P, limits, r, rest_state(start[0], start[1], 1.0), (goal[0], goal[1], 1.0 + dz, 0.0))
    assert _dense_excess(res.plan, limits) <= 1e-9
    eps = 2e-3
    shorter = make_plan(res.plan.flat_state(0.0), (goal[0], goal[1], 1.0 + dz, 0.0), 0.0, res.t_f_s - eps, r)
    assert _dense_excess(shorter, limits) > 0.0


def test_replan_from_a_moving_state_continues_it_and_respects_the_damaged_bound() -> None:
    r = READINGS["margin"]
    slow = make_plan(rest_state(0, 0), (20, 30, 0, 0), 0.0, 10.0, r)  # well inside the healthy bound
    damaged = RotorLimits(8.0, 0.1, (1.0, 1.0, 1.0, 0.75))
    res = replan(slow, 2.5, P, damaged)
    assert res.plan.t0_s == 2.5
    for a, b in zip(res.plan.flat_state(2.5), slow.flat_state(2.5), strict=True):
        assert a == pytest.approx(b, abs=1e-7)
    assert _dense_excess(res.plan, damaged) <= 1e-9
    assert res.plan.position_m(res.t_f_s)[:2] == pytest.approx([20.0, 30.0], abs=1e-7)


def test_replan_that_starts_above_the_damaged_bound_is_a_named_error_or_relaxed() -> None:
    r = READINGS["tilt_margin"]
    nominal = minimal_time_plan(P, HEALTHY, r, rest_state(0, 0), (20, 30, 0, 0))
    damaged = RotorLimits(8.0, 0.1, (1.0, 1.0, 1.0, 0.75))
    with pytest.raises(PlanInfeasible, match="rotor 4"):
        replan(nominal.plan, 2.5, P, damaged)
    relaxed = replan(nominal.plan, 2.5, P, damaged, allow_initial_excess=True)
    assert relaxed.t_f_s > nominal.t_f_s


def test_chapter_steps_re_plan_from_a_moving_state_agrees_with_bisection() -> None:
    r = READINGS["headroom"]
    slow = make_plan(rest_state(0, 0), (20, 30, 0, 0), 0.0, 9.0, r)
    damaged = RotorLimits(8.0, 0.1, (1.0, 1.0, 1.0, 0.75))
    start = slow.flat_state(2.5)
    bis = minimal_time_plan(P, damaged, r, start, (20, 30, 0, 0), 2.5)
    steps = chapter_iteration(P, damaged, r, start, (20, 30, 0, 0), 2.5, t_f_guess_s=4.0)
    assert steps.t_f_s == pytest.approx(bis.t_f_s, rel=2e-3)
    assert bis.t_f_s - 2.5 > 0.0
