"""QP solver backends behind one small interface; the only module importing osqp, daqp, piqp.

Every backend solves the same problem form

    minimise ½ zᵀ H z + fᵀ z   subject to   lower ≤ [I; G] z ≤ upper,

where the first n rows of the bounds are simple bounds on z (DAQP's layout, so the MPC
writes one vector per side and DAQP and OSQP take it without copies). The life cycle is the
one OSQP and DAQP are built for: :meth:`QpSolver.setup` once (factorise), then per tick
:meth:`QpSolver.update` the vectors only and :meth:`QpSolver.solve` warm-started.

Backends (:data:`SOLVERS`): ``daqp`` (dual active set, dense, ``daqp.Model`` keeps the active
set between solves), ``osqp`` (ADMM, sparse, warm start, tightened eps and polishing),
``osqp_default`` (OSQP's default settings, for the comparison), ``piqp`` (interior point,
dense) and ``piqp_sparse``. piqp is an optional dependency (the ``bench`` extra).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol

import numpy as np
import scipy.sparse as sp


class QpSolverError(ValueError):
    """Unknown backend name, bad setting, unavailable package, or a failed setup."""


@dataclass(frozen=True, eq=False)
class QpProblem:
    """The QP data handed to :meth:`QpSolver.setup` (H and G fixed for the solver's life)."""

    H: np.ndarray
    f: np.ndarray
    G: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self) -> None:
        n = self.H.shape[0]
        m = self.G.shape[0]
        if self.H.shape != (n, n) or self.f.shape != (n,) or self.G.shape != (m, n):
            raise QpSolverError(f"inconsistent QP shapes H{self.H.shape} f{self.f.shape} G{self.G.shape}")
        if self.lower.shape != (n + m,) or self.upper.shape != (n + m,):
            raise QpSolverError(f"bounds need n + m = {n + m} entries (simple bounds first)")


class QpResult(NamedTuple):
    """Outcome of one solve; ``x`` is only meaningful when ``status_ok``.

    A NamedTuple rather than a dataclass: one is built per solve on the flight path, and
    tuple construction costs a fifth of a frozen dataclass's.
    """

    x: np.ndarray
    status_ok: bool
    iterations: int
    solve_time_s: float
    objective: float
    status: str


class QpSolver(Protocol):
    """Set up once, update vectors, solve."""

    name: str

    def setup(self, problem: QpProblem) -> None:
        """Take the matrices (factorise) and the first vectors."""
        ...

    def update(self, f: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
        """Replace the vectors; the matrices and their sparsity stay."""
        ...

    def solve(self) -> QpResult:
        """Solve with the current data, warm-started from the previous solve."""
        ...

    def reset(self) -> None:
        """Forget the warm start (after a failure)."""
        ...


def _check_settings(name: str, settings: Mapping[str, Any], allowed: set[str]) -> dict[str, Any]:
    for key in settings:
        if key not in allowed:
            raise QpSolverError(f"unknown setting {key!r} for QP solver {name!r}; expected one of {sorted(allowed)}")
    return dict(settings)


_DAQP_STATUS = {
    1: "optimal",
    2: "soft_optimal",
    -1: "infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "iteration_limit",
    -5: "nonconvex",
    -6: "initial_active_set_overdetermined",
}


class DaqpSolver:
    """DAQP dual active-set solver on the dense (condensed) QP."""

    name = "daqp"

    def __init__(self, settings: Mapping[str, Any] | None = None) -> None:
        import daqp

        self._daqp = daqp
        allowed = set(daqp.Model().settings)
        self._settings = _check_settings(self.name, settings or {}, allowed)
        self._model: Any = None
        self._problem: QpProblem | None = None
        self._f = np.zeros(0)
        self._lower = np.zeros(0)
        self._upper = np.zeros(0)

    def setup(self, problem: QpProblem) -> None:
        """Allocate the DAQP workspace and factorise H."""
        self._problem = problem
        self._f, self._lower, self._upper = problem.f.copy(), problem.lower.copy(), problem.upper.copy()
        self._setup_model()

    def _setup_model(self) -> None:
        assert self._problem is not None
        model = self._daqp.Model()
        p = self._problem
        flag, _ = model.setup(np.ascontiguousarray(p.H), self._f, np.ascontiguousarray(p.G), self._upper, self._lower)
        if flag < 0:
            raise QpSolverError(f"DAQP setup failed with exit flag {flag}")
        if self._settings:
            current = model.settings
            current.update(self._settings)
            model.settings = current
        self._model = model

    def update(self, f: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
        """New linear cost and bounds; DAQP keeps its active set (the warm start)."""
        self._f, self._lower, self._upper = f, lower, upper
        self._model.update(f=f, bupper=upper, blower=lower)

    def solve(self) -> QpResult:
        """Solve; exit flag > 0 is success (2 = soft constraints relaxed)."""
        x, fval, flag, info = self._model.solve()
        return QpResult(x, flag > 0, info["iterations"], info["solve_time"], fval, _DAQP_STATUS.get(flag, str(flag)))

    def reset(self) -> None:
        """Rebuild the workspace: a cold start with the current data."""
        if self._problem is not None:
            self._setup_model()


class OsqpSolver:
    """OSQP (ADMM) on the QP in CSC form; ``defaults=True`` keeps OSQP's own settings."""

    # Tried on the benchmark's QPs: eps 1e-6 hits max_iter on most solves; a fixed adaptive-rho
    # interval (25) is far worse than OSQP 1.x's time-based default; polishing gives exact
    # medians but not a control-grade worst case.
    TUNED: Mapping[str, Any] = {
        "eps_abs": 1e-5,
        "eps_rel": 1e-5,
        "polishing": True,
        "warm_starting": True,
        "max_iter": 10000,
    }

    def __init__(self, settings: Mapping[str, Any] | None = None, *, defaults: bool = False) -> None:
        import osqp

        self._osqp = osqp
        self.name = "osqp_default" if defaults else "osqp"
        base: dict[str, Any] = {} if defaults else dict(self.TUNED)
        base.update(settings or {})
        self._settings = base
        self._solver: Any = None
        self._problem: QpProblem | None = None

    def setup(self, problem: QpProblem) -> None:
        """Build the CSC matrices (upper triangle of H, [I; G]) and factorise."""
        self._problem = problem
        n = problem.H.shape[0]
        self._P = sp.triu(sp.csc_matrix(problem.H), format="csc")
        self._A = sp.vstack([sp.identity(n, format="csc"), sp.csc_matrix(problem.G)], format="csc")
        self._build(problem.f, problem.lower, problem.upper)

    def _build(self, f: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
        solver = self._osqp.OSQP()
        try:
            solver.setup(self._P, f, self._A, lower, upper, verbose=False, **self._settings)
        except (TypeError, ValueError) as exc:
            raise QpSolverError(f"OSQP setup failed: {exc}") from exc
        self._solver = solver
        self._last = (f, lower, upper)

    def update(self, f: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
        """New q, l, u; the KKT factorisation stays."""
        self._last = (f, lower, upper)
        self._solver.update(q=f, l=lower, u=upper)

    def solve(self) -> QpResult:
        """Solve; only OSQP_SOLVED counts as success."""
        res = self._solver.solve(raise_error=False)
        info = res.info
        ok = info.status_val == 1
        return QpResult(res.x, ok, int(info.iter), float(info.solve_time), float(info.obj_val), str(info.status))

    def reset(self) -> None:
        """Rebuild the solver (drops the warm start)."""
        if self._problem is not None:
            self._build(*self._last)


class PiqpSolver:
    """PIQP interior-point solver, dense or sparse."""

    def __init__(self, settings: Mapping[str, Any] | None = None, *, sparse: bool = False) -> None:
        try:
            import piqp
        except ImportError as exc:  # optional dependency
            raise QpSolverError("QP solver 'piqp' needs the piqp package (pip install '.[bench]')") from exc
        self._piqp = piqp
        self._sparse = sparse
        self.name = "piqp_sparse" if sparse else "piqp"
        probe = piqp.SparseSolver() if sparse else piqp.DenseSolver()
        allowed = {k for k in dir(probe.settings) if not k.startswith("_")}
        self._settings = _check_settings(self.name, settings or {}, allowed)
        self._solver: Any = None
        self._problem: QpProblem | None = None
        self._n = 0

    def setup(self, problem: QpProblem) -> None:
        """Set up PIQP (simple bounds as x_l/x_u, the rest as G with h_l/h_u)."""
        self._problem = problem
        self._n = problem.H.shape[0]
        self._build(problem.f, problem.lower, problem.upper)

    def _build(self, f: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
        assert self._problem is not None
        p, n = self._problem, self._n
        if self._sparse:
            solver = self._piqp.SparseSolver()
            H: Any = sp.triu(sp.csc_matrix(p.H), format="csc")
            G: Any = sp.csc_matrix(p.G)
        else:
            solver = self._piqp.DenseSolver()
            H, G = np.asfortranarray(p.H), np.asfortranarray(p.G)
        for key, value in self._settings.items():
            setattr(solver.settings, key, value)
        solver.settings.compute_timings = True
        solver.setup(H, f, None, None, G, lower[n:], upper[n:], lower[:n], upper[:n])
        self._solver = solver
        self._last = (f, lower, upper)

    def update(self, f: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
        """New c and bounds."""
        n = self._n
        self._last = (f, lower, upper)
        self._solver.update(c=f, h_l=lower[n:], h_u=upper[n:], x_l=lower[:n], x_u=upper[:n])

    def solve(self) -> QpResult:
        """Solve; only PIQP_SOLVED counts as success."""
        status = self._solver.solve()
        r = self._solver.result
        ok = status == self._piqp.PIQP_SOLVED
        return QpResult(r.x.copy(), ok, int(r.info.iter), float(r.info.run_time), float(r.info.primal_obj), str(status))

    def reset(self) -> None:
        """Rebuild the solver."""
        if self._problem is not None:
            self._build(*self._last)


def reset_quietly(solver: QpSolver) -> None:
    """Reset ``solver``'s warm start; a failing reset is logged, never raised (it runs in flight)."""
    try:
        solver.reset()
    except Exception:
        logging.getLogger(__name__).exception("QP solver reset failed")


SOLVERS: dict[str, Callable[[Mapping[str, Any] | None], QpSolver]] = {
    "daqp": DaqpSolver,
    "osqp": OsqpSolver,
    "osqp_default": lambda s: OsqpSolver(s, defaults=True),
    "piqp": PiqpSolver,
    "piqp_sparse": lambda s: PiqpSolver(s, sparse=True),
}


def make_solver(name: str, settings: Mapping[str, Any] | None = None) -> QpSolver:
    """Create a backend by name (see :data:`SOLVERS`)."""
    factory = SOLVERS.get(name)
    if factory is None:
        raise QpSolverError(f"unknown QP solver {name!r}; known: {sorted(SOLVERS)}")
    return factory(settings)


def timed_solve(solver: QpSolver, f: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> tuple[QpResult, int]:
    """Run update + solve; return the result and the wall time of both calls in ns (a bare solve)."""
    t0 = time.perf_counter_ns()
    solver.update(f, lower, upper)
    result = solver.solve()
    return result, time.perf_counter_ns() - t0


__all__ = [
    "SOLVERS",
    "DaqpSolver",
    "OsqpSolver",
    "PiqpSolver",
    "QpProblem",
    "QpResult",
    "QpSolver",
    "QpSolverError",
    "make_solver",
    "reset_quietly",
    "timed_solve",
]
