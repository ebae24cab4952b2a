"""Hildreth's QP procedure, the online optimiser of seed 000 (TCMPC paper, section III, its reference [41]).

C. Hildreth, "A quadratic programming procedure", Naval Research Logistics Quarterly 4 (1957) 79-85, as L. Wang
writes it out for MPC ("Model Predictive Control System Design and Implementation Using MATLAB", Springer 2009,
section 2.4): the unconstrained optimum if it is feasible, otherwise coordinate ascent on the dual
``min_{lambda >= 0} 1/2 lambda' M E^-1 M' lambda + lambda' (gamma - M x_unc)``, one constraint at a time, no
matrix inversion but E's factor. The sweeps run in C (``plant_sitl/onboard/csrc/hildreth.c``, part of the kernel
extension) [chosen, measured]: a Python loop over 66 constraints x 10 sweeps costs ~1 ms, the C solve 13-45 us
(``companion bench tcmpc_step``). The onboard TCMPC calls the C file's ``hildreth_qp_pairs``: the same iterates
on its two-sided rows (``+row`` then ``-row`` in the sweep, as :meth:`TcmpcAttitudeLoop.qp` orders M), a quarter
of the work for ``M E^-1 M'`` and half per sweep.

Two modes (:class:`HildrethSolver`):

* fixed iterations: exactly ``iterations`` sweeps (seed 000 Table 4: n = 10 [paper]); the answer is then only
  approximately optimal and may violate constraints slightly (the dual iterate is not primal feasible). Its error
  against an exact solver is measured in tests/plant/onboard/test_hildreth.py and in ``companion bench tcmpc_step``.
* tolerance: sweeps until ``|lambda_k - lambda_{k-1}|^2 < tolerance`` (Wang's test) or ``iterations`` sweeps.
  Table 4 prints the convergence error garbled ("10^-0"), so no value is taken from it [reading]: the tolerance
  is the caller's (TCMPC_QP_TOL, 0 = fixed mode by default; the tests use 1e-12 to 1e-20) [chosen].

The interface is the companion's QP layer's (``companion/controllers/qp_solvers.py``, which plant_sitl may not
import): the problem ``min 1/2 z'Hz + f'z  s.t.  lower <= [I; G] z <= upper`` (DAQP's layout, simple bounds
first, +-inf for none), :meth:`~HildrethSolver.setup` / :meth:`~HildrethSolver.update` /
:meth:`~HildrethSolver.solve` / :meth:`~HildrethSolver.reset`, and a result with the same fields as its
``QpResult``. Hildreth needs ``M z <= gamma``: each finite bound becomes one row (``+row <= upper``,
``-row <= -lower``).
"""

from __future__ import annotations

import ctypes
import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from plant_sitl.physics.kernel_abi import LIB as _LIB

_D = ctypes.c_void_p
_LIB.hildreth_qp.argtypes = [
    ctypes.c_int, ctypes.c_int, _D, _D, _D, _D, ctypes.c_int, ctypes.c_double, _D, _D, _D, _D,
]  # fmt: skip
_LIB.hildreth_qp.restype = ctypes.c_int
_C_HILDRETH = _LIB.hildreth_qp


class HildrethError(ValueError):
    """Inconsistent QP shapes, bad settings, or an E that is not positive definite."""


@dataclass(frozen=True, eq=False)
class DenseQp:
    """``min 1/2 z'Hz + f'z`` s.t. ``lower <= [I; G] z <= upper`` (the companion QpProblem's fields)."""

    H: np.ndarray
    f: np.ndarray
    G: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self) -> None:
        n, m = self.H.shape[0], self.G.shape[0]
        if self.H.shape != (n, n) or self.f.shape != (n,) or self.G.shape != (m, n):
            raise HildrethError(f"inconsistent QP shapes H{self.H.shape} f{self.f.shape} G{self.G.shape}")
        if self.lower.shape != (n + m,) or self.upper.shape != (n + m,):
            raise HildrethError(f"bounds need n + m = {n + m} entries (simple bounds first)")


class HildrethResult(NamedTuple):
    """One solve (the companion ``QpResult`` fields)."""

    x: np.ndarray
    status_ok: bool
    iterations: int
    solve_time_s: float
    objective: float
    status: str
    """"unconstrained" (the unconstrained optimum is feasible), "converged", "iteration_limit" (fixed mode:
    always, once a constraint is active), or "not_positive_definite"."""


def inequality_form(G: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``lower <= [I; G] z <= upper`` -> ``M z <= gamma`` with one row per finite bound (upper rows first)."""
    n = G.shape[1]
    rows = np.vstack((np.eye(n), G))
    up = np.isfinite(upper)
    lo = np.isfinite(lower)
    M = np.vstack((rows[up], -rows[lo]))
    gamma = np.concatenate((upper[up], -lower[lo]))
    return np.ascontiguousarray(M), np.ascontiguousarray(gamma)


class HildrethSolver:
    """Hildreth's method behind the companion QP layer's interface (fixed sweeps, or a tolerance)."""

    name = "hildreth"

    def __init__(self, iterations: int = 10, tolerance: float = 0.0, *, warm_start: bool = False) -> None:
        """``iterations``: sweeps (fixed mode, Table 4's n = 10) or the cap (tolerance mode, ``tolerance`` > 0).

        ``warm_start``: start the dual from the previous answer when the constraint rows keep their count
        (the TCMPC's rows keep their meaning from sample to sample) [chosen]; off, every solve starts at zero
        as Wang's listing does.
        """
        if iterations < 1 or not np.isfinite(tolerance) or tolerance < 0.0:
            raise HildrethError(f"Hildreth needs iterations >= 1 and tolerance >= 0, got {iterations}, {tolerance}")
        self.iterations = int(iterations)
        self.tolerance = float(tolerance)
        self.warm_start = warm_start
        self._H = np.zeros((0, 0))
        self._G = np.zeros((0, 0))
        self._f = np.zeros(0)
        self._M = np.zeros((0, 0))
        self._gamma = np.zeros(0)
        self._lambda = np.zeros(0)
        self._work = np.zeros(0)
        self._x = np.zeros(0)
        self._flag = np.zeros(1, dtype=np.int32)

    def setup(self, problem: DenseQp) -> None:
        """Take H, G and the bounds (Hildreth factorises E per solve; a new H is just another setup)."""
        self._H = np.ascontiguousarray(problem.H, dtype=float)
        self._G = np.asarray(problem.G, dtype=float)
        M, gamma = inequality_form(self._G, problem.lower, problem.upper)
        self.set_inequalities(self._H, np.asarray(problem.f, dtype=float), M, gamma)

    def set_inequalities(self, E: np.ndarray, F: np.ndarray, M: np.ndarray, gamma: np.ndarray) -> None:
        """The paper's own form (eq 10): ``min 1/2 x'Ex + x'F  s.t.  M x <= gamma`` (C-contiguous float arrays)."""
        if E.shape[0] != E.shape[1] or F.shape != (E.shape[0],) or M.shape[1:] != (E.shape[0],):
            raise HildrethError(f"inconsistent QP shapes E{E.shape} F{F.shape} M{M.shape}")
        if gamma.shape != (M.shape[0],):
            raise HildrethError(f"gamma needs {M.shape[0]} entries, got {gamma.shape}")
        self._H, self._f, self._M, self._gamma = E, F, M, gamma
        if self._lambda.shape != (M.shape[0],):
            self._lambda = np.zeros(M.shape[0])
        self._size_work()

    def _size_work(self) -> None:
        n, m = self._H.shape[0], self._M.shape[0]
        need = n * n + n * m + m * m + 2 * m + n
        if self._work.shape[0] < need:
            self._work = np.zeros(need)
        if self._x.shape != (n,):
            self._x = np.zeros(n)

    def update(self, f: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
        """New linear cost and bounds, same H and G (as the companion's solvers)."""
        self._f = np.ascontiguousarray(f, dtype=float)
        self._M, self._gamma = inequality_form(self._G, lower, upper)
        if self._lambda.shape != (self._M.shape[0],):
            self._lambda = np.zeros(self._M.shape[0])
        self._size_work()

    def solve(self) -> HildrethResult:
        """Run the sweeps; ``x`` is the primal answer, ``status_ok`` False only for a non-PD E."""
        t0 = time.perf_counter()
        n, m = self._H.shape[0], self._M.shape[0]
        if not self.warm_start:
            self._lambda.fill(0.0)
        it = _C_HILDRETH(
            n, m, self._H.ctypes.data, self._f.ctypes.data, self._M.ctypes.data, self._gamma.ctypes.data,
            self.iterations, self.tolerance, self._lambda.ctypes.data, self._x.ctypes.data, self._flag.ctypes.data,
            self._work.ctypes.data,
        )  # fmt: skip
        dt = time.perf_counter() - t0
        x = self._x.copy()
        if it < 0:
            return HildrethResult(x, False, 0, dt, float("nan"), "not_positive_definite")
        status = "unconstrained" if it == 0 else ("converged" if self._flag[0] else "iteration_limit")
        objective = float(0.5 * x @ self._H @ x + self._f @ x)
        return HildrethResult(x, True, it, dt, objective, status)

    def reset(self) -> None:
        """Forget the warm start."""
        self._lambda = np.zeros(self._M.shape[0])


__all__ = ["DenseQp", "HildrethError", "HildrethResult", "HildrethSolver", "inequality_form"]
