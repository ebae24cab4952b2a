from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.controllers.model import dlqr, translational_model
from companion.controllers.mpc.mpc_qp import MpcQp
from companion.controllers.qp_solvers import make_solver
from companion.references import Circle

DT = 0.02
N = 20
Q = np.diag([8.0, 8.0, 10.0, 1.0, 1.0, 1.0])
R = np.diag([1.0, 1.0, 1.0])
S = np.diag([0.5, 0.5, 0.5])
U_MIN, U_MAX = np.array([-3.0, -3.0, -4.0]), np.array([3.0, 3.0, 3.0])
V_MIN, V_MAX = np.array([-1.0, -1.0, -1.0]), np.array([1.0, 1.0, 1.0])
RATE = np.full(3, 0.4)


def make_qp(solver: str = "daqp", *, constrained: bool = True, S_: np.ndarray = S, drag: float = 0.0) -> MpcQp:
    model = translational_model(DT, drag_per_s=drag)
    qp = MpcQp(
        model, N, Q, R, S_, make_solver(solver), rate_limit=RATE if constrained else None, velocity_limits=constrained
    )
    if constrained:
        qp.set_input_bounds(U_MIN, U_MAX)
        qp.set_velocity_bounds(V_MIN, V_MAX)
    else:
        qp.set_input_bounds(np.full(3, -np.inf), np.full(3, np.inf))
    return qp


def kkt_first_input(
    x0: np.ndarray, x_ref: np.ndarray, u_ref: np.ndarray, u_prev: np.ndarray, w: np.ndarray
) -> np.ndarray:
    """Independent solve: the sparse (states kept) equality-constrained QP via its KKT system."""
    model = translational_model(DT)
    A, B, c = model.A, model.B, model.d + model.E @ w
    _, P = dlqr(A, B, Q, R)
    nx, nu = 6, 3
    n_u, n_x = N * nu, N * nx
    n = n_u + n_x
    Hs = np.zeros((n, n))
    g = np.zeros(n)
    for k in range(N):  # inputs: R on u − u_ref, S on u_k − u_{k−1}
        iu = slice(k * nu, (k + 1) * nu)
        Hs[iu, iu] += R + S
        g[iu] -= R @ u_ref[k]
        if k == 0:
            g[iu] -= S @ u_prev
        else:
            ip = slice((k - 1) * nu, k * nu)
            Hs[ip, ip] += S
            Hs[iu, ip] -= S
            Hs[ip, iu] -= S
    for k in range(N):  # states x_1..x_N: Q, terminal P
        ix = slice(n_u + k * nx, n_u + (k + 1) * nx)
        W = P if k == N - 1 else Q
        Hs[ix, ix] += W
        g[ix] -= W @ x_ref[k]
    Aeq = np.zeros((n_x, n))
    beq = np.zeros(n_x)
    for k in range(N):  # x_{k+1} − A x_k − B u_k = c
        row = slice(k * nx, (k + 1) * nx)
        Aeq[row, n_u + k * nx : n_u + (k + 1) * nx] = np.eye(nx)
        Aeq[row, k * nu : (k + 1) * nu] = -B
        if k == 0:
            beq[row] = A @ x0 + c
        else:
            Aeq[row, n_u + (k - 1) * nx : n_u + k * nx] = -A
            beq[row] = c
    kkt = np.block([[Hs, Aeq.T], [Aeq, np.zeros((n_x, n_x))]])
    sol = np.linalg.solve(kkt, np.concatenate([-g, beq]))
    return sol[:nu]


def test_unconstrained_first_input_matches_an_independent_kkt_solve() -> None:
    rng = np.random.default_rng(3)
    qp = make_qp(constrained=False)
    for _ in range(5):
        x0 = rng.normal(0.0, 1.0, 6)
        x_ref = rng.normal(0.0, 1.0, (N, 6))
        u_ref = rng.normal(0.0, 0.5, (N, 3))
        u_prev = rng.normal(0.0, 0.5, 3)
        w = rng.normal(0.0, 0.3, 3)
        qp.update(x_ref, u_ref, u_prev, x0=x0, disturbance_ned_m_s2=w)
        plan = qp.solve()
        assert plan.status_ok
        np.testing.assert_allclose(plan.first_input, kkt_first_input(x0, x_ref, u_ref, u_prev, w), atol=1e-8)


@pytest.mark.parametrize("horizon", [5, 20, 80])
def test_unconstrained_regulation_is_the_lqr(horizon: int) -> None:
    # With the Riccati terminal weight the finite-horizon optimum is the infinite-horizon LQR.
    model = translational_model(DT)
    qp = MpcQp(model, horizon, Q, R, np.zeros((3, 3)), make_solver("daqp"), rate_limit=None, velocity_limits=False)
    qp.set_input_bounds(np.full(3, -np.inf), np.full(3, np.inf))
    K, _ = dlqr(model.A, model.B, Q, R)
    x0 = np.array([0.5, -0.3, 0.2, 0.1, 0.0, -0.2])
    qp.update(np.zeros((horizon, 6)), np.zeros((horizon, 3)), np.zeros(3), x0=x0)
    np.testing.assert_allclose(qp.solve().first_input, -K @ x0, atol=1e-8)


def test_active_constraints_daqp_agrees_with_piqp_and_the_plan_is_feasible() -> None:
    x0 = np.array([-3.0, 2.0, 1.0, 0.9, -0.5, 0.0])  # far from the reference: input bounds bind
    x_ref = np.zeros((N, 6))
    plans = {}
    for name in ("daqp", "piqp"):
        qp = make_qp(name)
        qp.update(x_ref, np.zeros((N, 3)), np.array([0.5, 0.0, 0.0]), x0=x0)
        plans[name] = (qp, qp.solve())
    qp, plan = plans["daqp"]
    assert plan.status_ok and plans["piqp"][1].status_ok
    np.testing.assert_allclose(plan.first_input, plans["piqp"][1].first_input, atol=1e-4)
    u = plan.inputs
    assert (u >= U_MIN - 1e-9).all() and (u <= U_MAX + 1e-9).all()
    du = np.diff(np.vstack([[0.5, 0.0, 0.0], u]), axis=0)
    assert np.abs(du).max() <= RATE[0] + 1e-9
    assert np.isclose(np.abs(du), RATE[0]).any()  # the rate limit is active
    v = qp.predict(u)[:, 3:6]
    assert (np.abs(v) <= V_MAX + plan.slack + 1e-9).all()
    assert np.isclose(np.abs(v), 1.0, atol=1e-6).any()  # the velocity limit is active


def test_slack_keeps_an_infeasible_velocity_limit_solvable() -> None:
    qp = make_qp()
    x0 = np.array([0.0, 0.0, 0.0, 2.5, 0.0, 0.0])  # 2.5 m/s against a 1 m/s limit, 0.4 m/s² per step
    qp.update(np.zeros((N, 6)), np.zeros((N, 3)), np.zeros(3), x0=x0)
    plan = qp.solve()
    assert plan.status_ok
    assert plan.slack > 0.5
    assert plan.first_input[0] < 0.0  # braking


finite = st.floats(-3.0, 3.0)


@settings(max_examples=40, deadline=None)
@given(st.lists(finite, min_size=6, max_size=6), st.lists(finite, min_size=3, max_size=3), st.floats(0.0, 6.28))
def test_every_solution_satisfies_every_row(x0: list[float], u_prev: list[float], phase: float) -> None:
    qp = make_qp()
    stack = Circle(radius_m=2.0, angular_speed_rad_s=1.0).evaluate_stack(phase + DT * np.arange(N + 1))
    qp.x0[:] = x0
    qp.update_from_stack(stack, np.array(u_prev))
    plan = qp.solve()
    assert plan.status_ok
    z = np.append(plan.inputs.reshape(-1), plan.slack)
    rows = np.concatenate([z, qp.G @ z])
    assert (rows >= qp.lower - 1e-6).all() and (rows <= qp.upper + 1e-6).all()


def test_fast_path_builds_the_same_vectors_as_the_generic_update() -> None:
    stack = Circle(radius_m=1.0, angular_speed_rad_s=0.7).evaluate_stack(3.0 + DT * np.arange(N + 1))
    x0 = np.array([1.1, 0.1, -0.2, 0.0, 0.6, 0.1])
    w = np.array([0.2, -0.1, 0.05])
    fast, slow = make_qp(), make_qp()
    fast.x0[:] = x0
    fast.disturbance[:] = w
    fast.update_from_stack(stack, np.array([0.1, 0.2, 0.0]), push=False)
    x_ref = np.concatenate([stack[1:, 0, :3], stack[1:, 1, :3]], axis=1)
    u_ref = 0.5 * (stack[:-1, 2, :3] + stack[1:, 2, :3]) - w  # the hold mean of a (no drag)
    slow.update(x_ref, u_ref, np.array([0.1, 0.2, 0.0]), x0=x0, disturbance_ned_m_s2=w, push=False)
    np.testing.assert_allclose(fast.f, slow.f, atol=1e-12)
    np.testing.assert_array_equal(fast.lower, slow.lower)
    np.testing.assert_allclose(fast.upper, slow.upper, atol=1e-12)


def test_prediction_matches_the_model_with_disturbance_and_offsets() -> None:
    qp = make_qp(drag=0.7)
    rng = np.random.default_rng(5)
    x0, w = rng.normal(0, 1, 6), rng.normal(0, 0.3, 3)
    offsets = rng.normal(0, 0.01, (N, 6))
    qp.update(np.zeros((N, 6)), np.zeros((N, 3)), np.zeros(3), x0=x0, disturbance_ned_m_s2=w, offsets=offsets)
    u = rng.normal(0, 1, (N, 3))
    x, rollout = x0, []
    for k in range(N):
        x = qp.model.step(x, u[k], w) + offsets[k]
        rollout.append(x)
    np.testing.assert_allclose(qp.predict(u), rollout, atol=1e-12)


def test_matrices_are_fixed_after_setup() -> None:
    qp = make_qp()
    H, G = qp.H.copy(), qp.G.copy()
    for k in range(3):
        qp.x0[:] = k
        qp.update(np.zeros((N, 6)), np.zeros((N, 3)), np.zeros(3))
        qp.solve()
    np.testing.assert_array_equal(qp.H, H)
    np.testing.assert_array_equal(qp.G, G)
    assert qp.n == N * 3 + 1 and qp.m == N * 3 + 6 * N  # rate rows + ± velocity rows


def test_full_cost_is_the_stated_objective() -> None:
    rng = np.random.default_rng(11)
    qp = make_qp()
    x0, w = rng.normal(0, 0.5, 6), rng.normal(0, 0.2, 3)
    x_ref, u_ref, u_prev = rng.normal(0, 0.5, (N, 6)), rng.normal(0, 0.5, (N, 3)), rng.normal(0, 0.2, 3)
    qp.update(x_ref, u_ref, u_prev, x0=x0, disturbance_ned_m_s2=w)
    plan = qp.solve()
    u = plan.inputs
    x = qp.predict(u)
    e = x - x_ref
    cost = sum(e[k] @ Q @ e[k] for k in range(N - 1)) + e[-1] @ qp.terminal_weight @ e[-1]
    cost += sum((u[k] - u_ref[k]) @ R @ (u[k] - u_ref[k]) for k in range(N))
    du = np.diff(np.vstack([u_prev, u]), axis=0)
    cost += sum(d @ S @ d for d in du)
    cost += 1e4 * plan.slack + 1e2 * plan.slack**2
    assert qp.full_cost(plan) == pytest.approx(cost, rel=1e-9)
