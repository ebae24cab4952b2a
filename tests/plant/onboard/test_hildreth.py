"""Hildreth's QP (seed 000's online optimiser) against DAQP on QPs of the onboard TCMPC's shape.

The QPs are the TCMPC's own (:meth:`TcmpcAttitudeLoop.qp`) at random states, setpoints, rotor speeds and
previous efforts: 9 moves (Nc 3 x U2..U4), 66 inequality rows (moves, efforts, outputs over 3 steps). The
tolerance mode must reach DAQP's optimum; the fixed 10-sweep mode (Table 4) is an approximation whose distance to
the optimum is printed in the test output (not asserted small: it is what the paper's n = 10 buys).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from companion.controllers.qp_solvers import DaqpSolver, QpProblem
from plant_sitl.onboard.inner_loops.hildreth import DenseQp, HildrethError, HildrethSolver, inequality_form
from plant_sitl.onboard.inner_loops.tcmpc_attitude import TcmpcAttitudeLoop, TcmpcAttitudeParams
from plant_sitl.physics.airframe import load_airframe

_LOOP = TcmpcAttitudeLoop(load_airframe("tcmpc_handmade"), TcmpcAttitudeParams())


def _tcmpc_qp(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One TCMPC QP at a random flight state (inside the output bounds, so it is feasible)."""
    x = np.concatenate(
        (
            [rng.uniform(-0.5, 0.5), rng.uniform(-0.6, 0.6), rng.uniform(-0.5, 0.5), rng.uniform(-0.6, 0.6)],
            [rng.uniform(-3, 3), rng.uniform(-0.8, 0.8)],
            rng.uniform(-0.3, 0.3, 2),
            rng.uniform(-0.02, 0.02, 1),
        )
    )
    _LOOP.reset()
    _LOOP.u_prev = x[6:9] + rng.uniform(-0.1, 0.1, 3) * np.array([1, 1, 0.1])
    _LOOP._x_prev = x - rng.uniform(-0.02, 0.02, 9)
    target = rng.uniform(-0.6, 0.6, 3)
    return _LOOP.qp(x, rng.uniform(-300, 300), target)


def _daqp(E: np.ndarray, F: np.ndarray, M: np.ndarray, gamma: np.ndarray) -> np.ndarray | None:
    n = E.shape[0]
    lower = np.concatenate((np.full(n, -np.inf), np.full(M.shape[0], -1e30)))
    upper = np.concatenate((np.full(n, np.inf), gamma))
    d = DaqpSolver()
    d.setup(QpProblem(E, F, M, lower, upper))
    r = d.solve()
    return r.x if r.status_ok else None


def _hildreth(E: np.ndarray, F: np.ndarray, M: np.ndarray, gamma: np.ndarray, it: int, tol: float) -> np.ndarray:
    h = HildrethSolver(it, tol)
    h.set_inequalities(E, F, M, gamma)
    r = h.solve()
    assert r.status_ok
    return r.x


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**32 - 1))
def test_hildreth_to_tolerance_reaches_the_daqp_optimum_on_tcmpc_qps(seed: int) -> None:
    E, F, M, gamma = _tcmpc_qp(np.random.default_rng(seed))
    exact = _daqp(E, F, M, gamma)
    assume(exact is not None)
    assert exact is not None
    # Coordinate ascent on the dual converges linearly, slowly when rows are nearly dependent (seed 2e9: 20k sweeps
    # leave 1.4e-4, 100k reach 2e-11); the sweep cap is generous, the tolerance stop ends most solves far sooner.
    x = _hildreth(E, F, M, gamma, 200_000, 1e-20)
    assert np.max(M @ x - gamma) < 1e-5  # feasible
    assert np.linalg.norm(x - exact) <= 1e-4 * (1.0 + np.linalg.norm(exact)), (x, exact)


def test_hildreth_10_sweeps_error_is_reported_and_shrinks_with_more_sweeps(capsys: pytest.CaptureFixture[str]) -> None:
    """Seed 000 Table 4's n = 10 on 300 TCMPC QPs: distance to DAQP's optimum, printed."""
    rng = np.random.default_rng(16)
    errs: dict[int, list[float]] = {10: [], 50: []}
    viol10, active = [], 0
    while len(errs[10]) < 300:
        E, F, M, gamma = _tcmpc_qp(rng)
        exact = _daqp(E, F, M, gamma)
        if exact is None:
            continue
        active += int(np.any(M @ exact - gamma > -1e-9))
        for it in errs:
            x = _hildreth(E, F, M, gamma, it, 0.0)
            errs[it].append(float(np.linalg.norm(x - exact)))
            if it == 10:
                viol10.append(float(max(0.0, np.max(M @ x - gamma))))
    e10, e50 = np.array(errs[10]), np.array(errs[50])
    with capsys.disabled():
        print(
            f"\n[Hildreth vs DAQP, 300 TCMPC QPs, {active} with an active constraint] |x - x*| over Delta U (N, N m):"
            f" 10 sweeps p50 {np.median(e10):.2e} p99 {np.quantile(e10, 0.99):.2e} max {e10.max():.2e};"
            f" 50 sweeps p50 {np.median(e50):.2e} p99 {np.quantile(e50, 0.99):.2e};"
            f" 10-sweep constraint violation p99 {np.quantile(viol10, 0.99):.2e} max {max(viol10):.2e}"
        )
    assert active > 30  # the sample exercises the constraints
    assert np.median(e50) <= np.median(e10) and np.quantile(e50, 0.99) <= np.quantile(e10, 0.99)
    assert np.all(np.isfinite(e10))


def test_the_daqp_layout_and_its_bounds_are_honoured() -> None:
    """The companion interface: lower <= [I; G] z <= upper, infinite bounds dropped, update() keeps G."""
    H = np.array([[2.0, 0.0], [0.0, 2.0]])
    G = np.array([[1.0, 1.0]])
    lower = np.array([-np.inf, -np.inf, -np.inf])
    upper = np.array([np.inf, 0.25, 1.0])
    M, gamma = inequality_form(G, lower, upper)
    assert M.shape == (2, 2) and gamma.tolist() == [0.25, 1.0]
    h = HildrethSolver(1000, 1e-16)
    h.setup(DenseQp(H, np.array([-2.0, -2.0]), G, lower, upper))
    r = h.solve()
    assert r.status == "converged" and r.x == pytest.approx([0.75, 0.25], abs=1e-6)  # z1 <= 0.25, z0 + z1 <= 1
    h.update(np.array([-0.2, -0.2]), lower, upper)  # the unconstrained optimum (0.1, 0.1) is feasible
    r = h.solve()
    assert r.status == "unconstrained" and r.iterations == 0 and r.x == pytest.approx([0.1, 0.1])
    assert r.objective == pytest.approx(-0.02)


def test_bad_settings_and_an_indefinite_hessian_are_refused_by_name() -> None:
    with pytest.raises(HildrethError, match="iterations >= 1"):
        HildrethSolver(0)
    with pytest.raises(HildrethError, match="tolerance >= 0"):
        HildrethSolver(10, math.nan)
    with pytest.raises(HildrethError, match="inconsistent QP shapes"):
        DenseQp(np.eye(2), np.zeros(3), np.zeros((1, 2)), np.zeros(3), np.zeros(3))
    h = HildrethSolver(10)
    h.set_inequalities(-np.eye(2), np.zeros(2), np.eye(2), np.ones(2))
    r = h.solve()
    assert not r.status_ok and r.status == "not_positive_definite"
