from __future__ import annotations

import numpy as np
import pytest

from companion.controllers.qp_solvers import SOLVERS, QpProblem, QpSolverError, make_solver

# min ½ zᵀ diag(2, 2) z + fᵀ z, z ∈ [-1, 0.5]², z0 + z1 ≤ 0.6: unconstrained optimum −f/2
H = np.diag([2.0, 2.0])
G = np.array([[1.0, 1.0]])
LOWER = np.array([-1.0, -1.0, -np.inf])
UPPER = np.array([0.5, 0.5, 0.6])
TOLERANCE = {"daqp": 1e-9, "osqp": 1e-5, "osqp_default": 1e-2, "piqp": 1e-6, "piqp_sparse": 1e-6}


def problem(f: np.ndarray) -> QpProblem:
    return QpProblem(H=H, f=f, G=G, lower=LOWER.copy(), upper=UPPER.copy())


@pytest.mark.parametrize("name", sorted(SOLVERS))
def test_every_backend_solves_and_updates(name: str) -> None:
    solver = make_solver(name)
    solver.setup(problem(np.array([-0.4, 0.2])))
    result = solver.solve()
    assert result.status_ok
    np.testing.assert_allclose(result.x, [0.2, -0.1], atol=TOLERANCE[name])  # interior optimum −f/2
    # new linear term: the simple bound z0 ≤ 0.5 and the row z0 + z1 ≤ 0.6 become active
    solver.update(np.array([-2.0, -1.0]), LOWER, UPPER)
    result = solver.solve()
    assert result.status_ok and result.iterations >= 1
    np.testing.assert_allclose(result.x, [0.5, 0.1], atol=TOLERANCE[name])
    assert result.solve_time_s >= 0.0


@pytest.mark.parametrize("name", ["daqp", "osqp", "piqp"])
def test_infeasible_problem_is_reported_not_raised(name: str) -> None:
    solver = make_solver(name)
    lower = np.array([0.0, 0.0, 3.0])  # z ≤ 1 each but z0 + z1 ≥ 3
    upper = np.array([1.0, 1.0, np.inf])
    solver.setup(QpProblem(H=H, f=np.zeros(2), G=G, lower=lower, upper=upper))
    assert not solver.solve().status_ok


def test_unknown_backend_and_setting_are_named() -> None:
    with pytest.raises(QpSolverError, match="'cplex'"):
        make_solver("cplex")
    with pytest.raises(QpSolverError, match="'tolerance'"):
        make_solver("daqp", {"tolerance": 1e-9})
    with pytest.raises(QpSolverError, match="'eps'"):
        make_solver("piqp", {"eps": 1e-9})


def test_settings_reach_the_backend() -> None:
    solver = make_solver("daqp", {"iter_limit": 1})
    solver.setup(problem(np.array([-2.0, -1.0])))
    assert not solver.solve().status_ok  # two constraints to activate need more than one iteration


def test_reset_is_a_cold_start_with_the_current_data() -> None:
    solver = make_solver("daqp")
    solver.setup(problem(np.array([-0.4, 0.2])))
    solver.update(np.array([-2.0, -1.0]), LOWER, UPPER)
    first = solver.solve()
    solver.reset()
    again = solver.solve()
    np.testing.assert_allclose(first.x, again.x, atol=1e-12)


def test_problem_shapes_are_checked() -> None:
    with pytest.raises(QpSolverError, match="n \\+ m"):
        QpProblem(H=H, f=np.zeros(2), G=G, lower=np.zeros(2), upper=np.zeros(2))
    with pytest.raises(QpSolverError, match="shapes"):
        QpProblem(H=H, f=np.zeros(3), G=G, lower=LOWER, upper=UPPER)
