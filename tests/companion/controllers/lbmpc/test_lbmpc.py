"""The LBMPC controller (companion/controllers/lbmpc/lbmpc*.py): the QP against an independent monolithic
formulation of seed 002 eqs. (5)–(8) solved by another solver, feasibility under bounds, the terminal set,
mis-learning safety, learning the ground effect, fallbacks and the tick timing."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
import scipy.optimize
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.controller_configs import controller_config
from companion.controllers import make_controller
from companion.controllers.base import ControlContext, ControllerConfigError
from companion.controllers.lbmpc.lbmpc import LbmpcController
from companion.controllers.qp_solvers import QpProblem, make_solver
from companion.references import Hover, Waypoints
from mavlink_bridge.frames import euler_to_quat, quat_to_euler
from mavlink_bridge.types import AttitudeSetpoint, VehicleState

CTRL = LbmpcController.from_config(controller_config("lbmpc"))
MODEL = CTRL.model
DT = CTRL.config.dt_s


def fresh(overrides: dict[str, Any] | None = None) -> LbmpcController:
    return LbmpcController.from_config(controller_config("lbmpc", overrides or {}))


# Reference: the seed's QP in its own variables (c, θ ∈ R³, one slack per axis), all 10 states at once ------
def reference_first_input(ctrl: LbmpcController, x_hat: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, float]:
    """u_0 = K x̂ + c_0* of eqs. (5)–(8) built by simulating both models on affine maps of w = [c, θ, s]."""
    ekf, axes, N = ctrl.ekf, ctrl.setup.axes, ctrl.config.horizon_steps
    A, B, k = MODEL.A, MODEL.B, MODEL.k
    A_l, B_l, k_l = ekf.A_learned.copy(), ekf.B_learned.copy(), ekf.k_learned.copy()
    x_s, u_s = ctrl.target_state, ctrl.target_input
    nv = 3 * N + 6
    K = np.zeros((3, 10))
    Q, P, R = np.zeros((10, 10)), np.zeros((10, 10)), np.zeros((3, 3))
    for p in axes:
        s = list(p.states)
        K[p.input_index, s] = p.K
        Q[np.ix_(s, s)], P[np.ix_(s, s)], R[p.input_index, p.input_index] = p.Q, p.P, p.R
    xb = (np.zeros((10, nv)), x_hat.copy())
    xt = (np.zeros((10, nv)), x_hat.copy())
    inputs, nominal, learned = [], [], []
    for i in range(N):  # ũ_i = K x̄_i + c_i; x̄ nominal (8), x̃ learned (7)
        mu = K @ xb[0]
        mu[:, 3 * i : 3 * i + 3] += np.eye(3)
        vu = K @ xb[1]
        inputs.append((mu, vu))
        xb = (A @ xb[0] + B @ mu, A @ xb[1] + B @ vu + k)
        xt = (A_l @ xt[0] + B_l @ mu, A_l @ xt[1] + B_l @ vu + k_l)
        nominal.append(xb)
        learned.append(xt)
    H, f = np.zeros((nv, nv)), np.zeros(nv)

    def add(m: np.ndarray, v: np.ndarray, weight: np.ndarray, ref: np.ndarray) -> None:
        nonlocal H, f
        H += 2.0 * m.T @ weight @ m
        f += 2.0 * m.T @ weight @ (v - ref)

    for i in range(N - 1):
        add(*learned[i], Q, x_s)
    add(*learned[N - 1], P, x_s)
    for mu, vu in inputs:
        add(mu, vu, R, u_s)
    lam, rho = ctrl.config.slack_linear_weight, ctrl.config.slack_quadratic_weight
    lo_b, hi_b = np.full(nv, -np.inf), np.full(nv, np.inf)
    rows, lo, hi = [], [], []
    for a, p in enumerate(axes):
        th, sl = 3 * N + a, 3 * N + 3 + a
        H[th, th] += 2.0 * p.offset_weight
        f[th] -= 2.0 * p.offset_weight * target[a]
        H[sl, sl] += 2.0 * rho
        f[sl] += lam
        lo_b[th], hi_b[th], lo_b[sl] = p.theta_lo, p.theta_hi, 0.0
        s = list(p.states)
        for i in range(N):
            m, v = nominal[i]
            x_lo, x_hi = (p.x1_lo, p.x1_hi) if i == 0 else (p.x_lo, p.x_hi)
            for j, state in enumerate(s):
                for sign, limit in ((1.0, x_hi[j]), (-1.0, -x_lo[j])):
                    if np.isfinite(limit):
                        row = sign * m[state].copy()
                        row[sl] -= 1.0
                        rows.append(row)
                        lo.append(-np.inf)
                        hi.append(limit - sign * v[state])
            mu, vu = inputs[i]
            rows.append(mu[p.input_index])
            lo.append(p.u_lo - vu[p.input_index])
            hi.append(p.u_hi - vu[p.input_index])
        m, v = nominal[N - 1]
        for wx, wt, b in zip(p.omega.rows_x, p.omega.rows_theta, p.omega.bounds, strict=True):
            row = wx @ m[s]
            row[th] += wt
            row[sl] -= 1.0
            rows.append(row)
            lo.append(-np.inf)
            hi.append(b - wx @ v[s])
    G = np.array(rows)
    solver = make_solver("piqp")
    solver.setup(QpProblem(H, f, G, np.concatenate([lo_b, lo]), np.concatenate([hi_b, hi])))
    result = solver.solve()
    assert result.status_ok, result.status
    w = result.x
    u0 = inputs[0][0] @ w + inputs[0][1]
    return u0, float(np.max(w[3 * N + 3 :]))


def random_estimate(rng: np.random.Generator, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x = MODEL.equilibrium((rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-2.0, -0.5)))
    x += scale * rng.normal(size=10) * np.array([0.2, 0.5, 0.05, 0.2] * 2 + [0.1, 0.3])
    beta = rng.uniform(CTRL.ekf.beta_min, CTRL.ekf.beta_max)
    target = np.array([rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-2.0, -0.5)])
    return x, beta, target


@pytest.mark.parametrize(("seed", "scale"), [(s, 1.0) for s in range(5)] + [(s, 8.0) for s in range(3)])
def test_qp_equals_the_monolithic_formulation_solved_by_another_solver(seed: int, scale: float) -> None:
    """Random estimates, targets and β̂; scale 8 puts x̂ outside X (the slacks are active)."""
    rng = np.random.default_rng(seed)
    x, beta, target = random_estimate(rng, scale)
    u0, info = CTRL.solve_for(x, beta, target)
    ref, ref_slack = reference_first_input(CTRL, x, target)
    assert u0 == pytest.approx(ref, abs=2e-5)
    assert info["slack"] == pytest.approx(ref_slack, abs=1e-5)
    if scale > 1.0:
        assert ref_slack > 1e-3


def test_learned_target_is_a_steady_state_of_the_learned_model() -> None:
    rng = np.random.default_rng(5)
    x, beta, target = random_estimate(rng)
    CTRL.solve_for(x, beta, target)
    x_s, u_s = CTRL.target_state, CTRL.target_input
    ekf = CTRL.ekf
    step = ekf.A_learned @ x_s + ekf.B_learned @ u_s + ekf.k_learned
    rows = [1, 2, 3, 5, 6, 7, 9]  # x_s = F_O(x_s, u_s) except the position rows (discretisation detail)
    assert step[rows] == pytest.approx(x_s[rows], abs=1e-12)
    assert x_s[[0, 4, 8]] == pytest.approx(target)
    assert u_s[2] == pytest.approx(MODEL.params.hover_thrust_normalized / (1.0 + beta[6]), rel=0.05)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 100_000), scale=st.floats(0.0, 3.0))
def test_feasible_under_bounds(seed: int, scale: float) -> None:
    """Any estimate near the admissible set and any β in its box: the QP solves, U holds, plans satisfy X and ω."""
    rng = np.random.default_rng(seed)
    x, beta, target = random_estimate(rng, scale)
    u0, info = CTRL.solve_for(x, beta, target)
    lo = np.array([p.u_lo for p in CTRL.setup.axes])
    hi = np.array([p.u_hi for p in CTRL.setup.axes])
    assert np.all(u0 >= lo - 1e-9) and np.all(u0 <= hi + 1e-9)
    if scale <= 0.5:
        assert info["slack"] < 1e-6  # small deviations from hover: the hard constraints hold
    for p, qp in zip(CTRL.setup.axes, CTRL.qps, strict=True):
        assert qp.result is not None
        z = qp.result.x
        plan, theta, slack = z[: qp.N], z[qp.N], z[qp.N + 1]
        assert np.all(plan >= p.u_lo - 1e-9) and np.all(plan <= p.u_hi + 1e-9)
        xbar = qp.nominal_states(plan)
        tol = slack + 2e-6  # DAQP's primal feasibility tolerance is 1e-6 (hypothesis found 7.1e-7 on omega)
        assert np.all(xbar[0] <= p.x1_hi + tol) and np.all(xbar[0] >= p.x1_lo - tol)
        assert np.all(xbar[1:] <= p.x_hi + tol) and np.all(xbar[1:] >= p.x_lo - tol)
        assert p.omega.contains(xbar[-1], theta, tol)


@pytest.mark.parametrize("axis", [0, 2])
def test_terminal_set_is_invariant_and_admissible(axis: int) -> None:
    """ω is positively invariant under the terminal law (LP over ω) and keeps X ⊖ D and U (simulation)."""
    p = CTRL.setup.axes[axis]
    om = p.omega
    n = p.n
    a_k = p.A + np.outer(p.B, p.K)
    m = np.zeros(n)
    m[0] = 1.0
    # (x, θ)⁺ = (A_K x + (I − A_K) m θ, θ)
    a_aug = np.zeros((n + 1, n + 1))
    a_aug[:n, :n] = a_k
    a_aug[:n, n] = (np.eye(n) - a_k) @ m
    a_aug[n, n] = 1.0
    rows = np.column_stack([om.rows_x, om.rows_theta])
    for r, b in zip(rows, om.bounds, strict=True):
        res = scipy.optimize.linprog(
            -(r @ a_aug), A_ub=rows, b_ub=om.bounds, bounds=[(-1e4, 1e4)] * (n + 1), method="highs"
        )
        assert res.status == 0 and -res.fun <= b + 1e-7
    rng = np.random.default_rng(axis)
    u0 = MODEL.params.hover_thrust_normalized if p.input_index == 2 else 0.0
    found = 0
    for _ in range(400):
        theta = rng.uniform(max(p.theta_lo, -3.0), min(p.theta_hi, 3.0))
        x = m * theta + rng.normal(size=n) * np.array([0.3, 0.5, 0.1, 0.5][:n])
        if not om.contains(x, theta):
            continue
        found += 1
        for _ in range(300):
            u = p.K @ (x - m * theta) + u0
            assert p.u_lo - 1e-9 <= u <= p.u_hi + 1e-9
            assert np.all(x <= p.x1_hi + 1e-9) and np.all(x >= p.x1_lo - 1e-9)
            x = p.A @ x + p.B * u + p.k
    assert found > 20
    assert om.contains(
        m * 0.5 * (max(p.theta_lo, -3.0) + min(p.theta_hi, 3.0)), 0.5 * (max(p.theta_lo, -3.0) + min(p.theta_hi, 3.0))
    )


# Closed loops on the linear model ------------------------------------------------------------------------------
def fly_linear(
    ctrl: LbmpcController,
    reference: Any,
    seconds: float,
    *,
    thrust_gain: Any = 1.0,
    x0: tuple[float, float, float] = (0.0, 0.0, -1.0),
    period_s: float = DT,
) -> dict[str, np.ndarray]:
    """The nominal model as the plant (thrust column scaled by thrust_gain(t)), noise on y, ctrl at period_s."""
    rng = np.random.default_rng(0)
    x = MODEL.equilibrium(x0)
    b_true = MODEL.B.copy()
    rec: dict[str, list[float]] = {"x_d": [], "x_n": [], "ratio": [], "fallback": [], "slack": [], "held": []}
    u = MODEL.hover_input.copy()
    t_model = 0.0
    for i in range(int(round(seconds / period_s))):
        t = i * period_s
        y = MODEL.C @ x + rng.normal(size=5) * np.array([0.003, 0.002, 0.003, 0.002, 0.003])
        state = VehicleState(
            t, (y[0], y[2], y[4]), (x[1], x[5], x[9]), euler_to_quat(y[3], y[1], 0.0), (x[7], x[3], 0.0)
        )
        out = ctrl.step(ControlContext(t, state, reference))
        sp = out.setpoint
        assert isinstance(sp, AttitudeSetpoint) and sp.attitude_wxyz is not None
        roll, pitch, _ = quat_to_euler(sp.attitude_wxyz)
        u = np.array([pitch, roll, sp.thrust_normalized])
        while t_model <= t + 1e-9:  # the plant runs at the model rate, holding the last setpoint
            gain = thrust_gain(t_model) if callable(thrust_gain) else thrust_gain
            b_true[8:10, 2] = MODEL.B[8:10, 2] * gain
            x = MODEL.A @ x + b_true @ u + MODEL.k
            t_model += DT
            rec["x_d"].append(x[8])
            rec["x_n"].append(x[0])
        rec["ratio"].append(ctrl.thrust_gain_ratio)
        rec["fallback"].append(0.0 if out.fallback is None else 1.0)
        rec["slack"].append(out.log.get("slack", 0.0))
        rec["held"].append(out.log.get("held", 0.0))
    return {k: np.array(v) for k, v in rec.items()}


def test_learns_the_ground_effect_where_the_nominal_model_cannot_hold_the_height() -> None:
    """Seed 002 §VI-A on the linear plant: +6 % thrust per command near the ground (from 1 s on)."""
    hover = Hover(origin_ned_m=(0.0, 0.0, -0.3), hold_s=100.0)

    def ground_effect(t: float) -> float:
        return 1.06 if t >= 1.0 else 1.0

    lb = fly_linear(fresh(), hover, 5.0, thrust_gain=ground_effect, x0=(0.0, 0.0, -0.3))
    lin = fly_linear(fresh({"ekf": {"learning": False}}), hover, 5.0, thrust_gain=ground_effect, x0=(0.0, 0.0, -0.3))
    assert abs(np.mean(lb["ratio"][80:]) - 1.06) < 0.01  # learned within 1 s
    lb_err = abs(np.mean(lb["x_d"][120:]) + 0.3)
    lin_err = abs(np.mean(lin["x_d"][120:]) + 0.3)
    assert lb_err < 0.01 and lin_err > 3.0 * lb_err  # the nominal model floats above the commanded height
    assert lb["fallback"].sum() == 0 and lin["fallback"].sum() == 0


def test_mis_learning_keeps_the_qp_feasible_and_the_vehicle_off_the_ground() -> None:
    """Seed 002 §VI-C: Υ inflated until β̂ runs into its bounds; the nominal constraints still hold."""
    ctrl = fresh({"ekf": {"upsilon_scale": 1e4}})
    steps = Waypoints(
        points_ned_m=((0.0, 0.0, -0.85), (1.0, 0.0, -0.85), (0.0, 1.0, -0.5), (0.0, 0.0, -0.85)),
        max_speed_m_s=1.0,
        max_accel_m_s2=1.0,
        dwell_s=1.0,
    )
    run = fly_linear(ctrl, steps, 15.0, x0=(0.0, 0.0, -0.85))
    at_bound = np.isclose(np.abs(ctrl.beta), ctrl.ekf.beta_max, rtol=1e-9)
    assert at_bound.any() or ctrl.ekf.covariance_restarts > 0  # the estimates diverged
    assert run["fallback"].sum() == 0  # every QP feasible and solved
    floor = ctrl.config.constraints.min_altitude_m
    assert -np.max(run["x_d"]) >= floor - 0.03  # never below the floor (less the model's one-step reach)


def test_fifty_hertz_loop_runs_the_model_at_forty() -> None:
    hover = Hover(origin_ned_m=(0.0, 0.0, -1.0), hold_s=100.0)
    run = fly_linear(fresh(), hover, 4.0, period_s=0.02)
    assert np.mean(run["held"]) == pytest.approx(0.2, abs=0.02)
    assert np.max(np.abs(run["x_d"] + 1.0)) < 0.02


# Fallbacks, config -------------------------------------------------------------------------------------------
def _state(t: float, p: tuple[float, float, float] = (0.0, 0.0, -1.0)) -> VehicleState:
    return VehicleState(t, p, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))


def test_fallbacks_are_counted_and_never_raise() -> None:
    ctrl = fresh()
    hover = Hover(origin_ned_m=(0.0, 0.0, -1.0), hold_s=100.0)
    t = 0.0
    for _ in range(5):
        assert ctrl.step(ControlContext(t, _state(t), hover)).fallback is None
        t += DT
    ctrl.fail_next_solve(25)
    labels = []
    for _ in range(25):
        out = ctrl.step(ControlContext(t, _state(t), hover))
        labels.append(out.fallback)
        assert 0.0 <= out.setpoint.thrust_normalized <= 1.0  # type: ignore[union-attr]
        t += DT
    assert ctrl.fallback_counts == {"solver_failed:shifted_plan": 10, "solver_failed:lqr": 15}
    assert ctrl.step(ControlContext(t, _state(t), hover)).fallback is None
    t += DT
    out = ctrl.step(ControlContext(t, _state(t, (math.nan, 0.0, -1.0)), hover))
    assert out.fallback == "non_finite_state:hover"
    assert ctrl.fallback_count == 26
    t += DT
    assert ctrl.step(ControlContext(t, _state(t), hover)).fallback is None  # recovers


def test_log_has_the_oracle_and_the_solve_time() -> None:
    ctrl = fresh()
    hover = Hover(origin_ned_m=(0.0, 0.0, -1.0), hold_s=100.0)
    out = ctrl.step(ControlContext(0.0, _state(0.0), hover))
    for key in ("thrust_gain_ratio", "solve_time_s", "qp_time_s", "ekf_time_s", "slack", "theta_d", "c0_d"):
        assert math.isfinite(out.log[key]), key
    assert [out.log[f"beta_{i}"] for i in range(1, 13)] == pytest.approx(list(ctrl.beta))
    assert out.log["thrust_gain_ratio"] == pytest.approx(1.0 + ctrl.beta[6])


def test_config_and_registry() -> None:
    ctrl = make_controller(controller_config("lbmpc"))
    assert isinstance(ctrl, LbmpcController) and ctrl.config.horizon_steps == 15 and ctrl.config.dt_s == 0.025
    with pytest.raises(ControllerConfigError, match="unknown key"):
        LbmpcController.from_config({"horizon": 10})
    with pytest.raises(ControllerConfigError, match="not 'lbmpc'"):
        LbmpcController.from_config({"controller": "mpc"})
    with pytest.raises(ControllerConfigError, match="horizon_steps"):
        LbmpcController.default_config(horizon_steps=1)
