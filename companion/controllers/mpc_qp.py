"""The linear-MPC quadratic program, condensed, built once and updated with vectors per tick.

For x_{k+1} = A x_k + B u_k + d + E w over N steps (w: disturbance acceleration, constant over
the horizon; optional per-step offsets c_k for learned residuals):

    min  Σ_{k=1}^{N−1} ||x_k − r_k||²_Q + ||x_N − r_N||²_P + Σ_{k=0}^{N−1} ||u_k − u_ref,k||²_R
         + Σ_{k=0}^{N−1} ||u_k − u_{k−1}||²_S + ρ s² + λ s
    s.t. u_min ≤ u_k ≤ u_max,  |u_k − u_{k−1}| ≤ Δ  (u_{−1} = the input applied last tick),
         v_min − s ≤ v_k ≤ v_max + s  (k = 1..N, one slack s ≥ 0 keeps the QP feasible),

with P the solution of the discrete algebraic Riccati equation for (A, B, Q, R), so the
unconstrained problem reproduces the infinite-horizon LQR. The states are eliminated
(X = Φ x0 + Γ U + free terms), leaving N·nu + 1 variables: the dense form DAQP is fastest on
(performance_anchors.md §1.2: 28 µs median for 80 variables at N = 20).

Everything that depends only on (A, B, Q, R, S, N) — H, the constraint matrix and the maps from
(x0, w, references, bounds) to (f, lower, upper) — is computed here once; :meth:`MpcQp.update`
is a dozen vectorised numpy operations with no loop over the horizon.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.linalg

from companion.controllers.model import PredictionModel
from companion.controllers.qp_solvers import QpProblem, QpResult, QpSolver


class MpcPlan(NamedTuple):
    """A solved (or failed) QP: the input sequence (N, nu) and the solver's report.

    ``cost`` is the QP objective ½zᵀHz + fᵀz; :meth:`MpcQp.full_cost` adds the constant terms.
    (A NamedTuple: one is built every tick and that is several times cheaper than a dataclass.)
    """

    inputs: np.ndarray
    status_ok: bool
    iterations: int
    solve_time_s: float
    cost: float
    slack: float
    status: str

    @property
    def first_input(self) -> np.ndarray:
        """u_0 (nu,)."""
        first: np.ndarray = self.inputs[0]
        return first


# OpenBLAS runs a gemv on its thread pool from m·n ≥ 2304·4 = 9216 (interface/gemv.c); on this
# project's 2-core targets waking the pool costs more than the product (p50 +60 %, max ×10 measured).
_SINGLE_THREAD_GEMV = 9216


class _RowBlocks:
    """y = M x as row blocks small enough for OpenBLAS to stay on the calling thread."""

    def __init__(self, M: np.ndarray) -> None:
        rows = max(1, _SINGLE_THREAD_GEMV // max(1, M.shape[1]) - 1)
        self.blocks = [(slice(i, i + rows), np.ascontiguousarray(M[i : i + rows])) for i in range(0, M.shape[0], rows)]

    def into(self, x: np.ndarray, out: np.ndarray) -> np.ndarray:
        for rows, block in self.blocks:
            np.matmul(block, x, out=out[rows])
        return out


def dlqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Infinite-horizon discrete LQR: gain K (u = −K x) and Riccati solution P."""
    P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    return K, P


class MpcQp:
    """The condensed QP for a model and weights; one solver instance, set up once.

    Args:
        model: Prediction model.
        horizon: N.
        Q: State weight (nx, nx), R: input weight (nu, nu), S: input-rate weight (nu, nu).
        solver: A fresh :class:`QpSolver`; it is set up on the first :meth:`update`.
        rate_limit: Δ per input (nu,), or None for no rate constraints.
        velocity_limits: True to constrain the velocity states (softened by one slack).
        slack_weights: (λ linear, ρ quadratic) of the velocity slack.
    """

    def __init__(
        self,
        model: PredictionModel,
        horizon: int,
        Q: np.ndarray,
        R: np.ndarray,
        S: np.ndarray,
        solver: QpSolver,
        *,
        rate_limit: np.ndarray | None = None,
        velocity_limits: bool = True,
        slack_weights: tuple[float, float] = (1e4, 1e2),
    ) -> None:
        if horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon}")
        A, B = model.A, model.B
        nx, nu, N = model.nx, model.nu, horizon
        self.model, self.N, self.nx, self.nu = model, N, nx, nu
        self.solver = solver
        _, P = dlqr(A, B, Q, R)
        self.terminal_weight = P

        # prediction X = [x_1..x_N] = Φ x0 + Γ U + Λ c  (c_k: per-step affine terms)
        powers = [np.eye(nx)]
        for _ in range(N):
            powers.append(A @ powers[-1])
        Phi = np.vstack(powers[1:])
        Gamma = np.zeros((N * nx, N * nu))
        Lam = np.zeros((N * nx, N * nx))
        for k in range(N):
            for j in range(k + 1):
                Gamma[k * nx : (k + 1) * nx, j * nu : (j + 1) * nu] = powers[k - j] @ B
                Lam[k * nx : (k + 1) * nx, j * nx : (j + 1) * nx] = powers[k - j]
        C_const = Lam @ np.tile(np.eye(nx), (N, 1))  # response to a constant affine term
        self._Gamma = Gamma
        # free response Φ x0 + C (d + E w) = free_map @ θ with θ = [x0, w, 1]
        free_map = np.hstack([Phi, C_const @ model.E, (C_const @ model.d)[:, None]])
        self._theta = np.zeros(nx + 4)
        self._theta[-1] = 1.0
        self.x0 = self._theta[:nx]
        """State buffer (nx,): write x0 here, then :meth:`update`."""
        self.disturbance = self._theta[nx : nx + 3]
        """Disturbance-acceleration buffer (3,), NED."""

        Rbar = np.kron(np.eye(N), R)
        Sbar = np.kron(np.eye(N), S)
        Qbar = scipy.linalg.block_diag(*([Q] * (N - 1) + [P]))
        D = np.eye(N * nu) - np.eye(N * nu, k=-nu)  # (D U)_k = u_k − u_{k−1}
        self._Q, self._R, self._S = Q, R, S
        self._gq = _RowBlocks(2.0 * Gamma.T @ Qbar)
        self._two_r = 2.0 * np.diag(R)  # diagonal R, S: elementwise beats a matvec
        self._two_s = 2.0 * np.diag(S)
        if np.count_nonzero(R - np.diag(np.diag(R))) or np.count_nonzero(S - np.diag(np.diag(S))):
            raise ValueError("R and S must be diagonal")

        nU = N * nu
        self.soft = bool(velocity_limits)
        n = nU + (1 if self.soft else 0)
        H = np.zeros((n, n))
        H[:nU, :nU] = 2.0 * (Gamma.T @ Qbar @ Gamma + Rbar + D.T @ Sbar @ D)
        H = 0.5 * (H + H.T)
        rows: list[np.ndarray] = []
        self._rate_rows = rate_limit is not None
        self._rate_limit = np.zeros(nu)
        if rate_limit is not None:
            rows.append(np.hstack([D, np.zeros((nU, n - nU))]))
            self._rate_limit = np.asarray(rate_limit, dtype=float).reshape(nu)
        vel_index = np.array([k * nx + i for k in range(N) for i in (3, 4, 5)])
        if self.soft:
            H[-1, -1] = 2.0 * slack_weights[1]
            SvG = Gamma[vel_index]
            ones = np.ones((3 * N, 1))
            # v_k − s ≤ v_max and −v_k − s ≤ −v_min: both finite bounds in `upper`, one write
            rows.append(np.hstack([SvG, -ones]))
            rows.append(np.hstack([-SvG, -ones]))
        G = np.vstack(rows) if rows else np.zeros((0, n))
        m = G.shape[0]
        self.n, self.m = n, m
        self.H, self.G = H, G

        self._f = np.zeros(n)
        if self.soft:
            self._f[-1] = slack_weights[0]
        self._lower = np.full(n + m, -np.inf)
        self._upper = np.full(n + m, np.inf)
        if self.soft:
            self._lower[nU] = 0.0
        # views into the vectors, written in place each tick
        self._f_u = self._f[:nU]
        self._f_u2 = self._f_u.reshape(N, nu)
        self._lo_u = self._lower[:nU].reshape(N, nu)
        self._hi_u = self._upper[:nU].reshape(N, nu)
        r0 = n
        if self._rate_rows:
            self._lower[r0 : r0 + nU] = -np.tile(self._rate_limit, N)
            self._upper[r0 : r0 + nU] = np.tile(self._rate_limit, N)
            self._lo_rate0 = self._lower[r0 : r0 + nu]
            self._hi_rate0 = self._upper[r0 : r0 + nu]
            r0 += nU
        if self.soft:
            self._v_rows = self._upper[r0 : r0 + 6 * N]
            # ±v_k of the free response, appended to the free map: [x_1..x_N; v_1..v_N; −v_1..−v_N]
            free_map = np.vstack([free_map, free_map[vel_index], -free_map[vel_index]])
        self._free_map = _RowBlocks(free_map)
        self._lam_blocks = _RowBlocks(Lam)
        self._xall = np.zeros(free_map.shape[0])
        self._xfree = self._xall[: N * nx]
        self._vpm = self._xall[N * nx :]
        self._v_bound = np.zeros(6 * N)
        self._e = np.zeros(N * nx)
        self._plain = not model.attitude_lag and model.drag_per_s == 0.0 and nx == 6
        self._xfree3 = self._xfree.reshape(N, 2, 3) if self._plain else self._xfree
        self._e3 = self._e.reshape(N, 2, 3) if self._plain else self._e
        self._u_ref_buf = np.zeros((N, nu))
        self._u_min = np.full(nu, -np.inf)
        self._u_max = np.full(nu, np.inf)
        self._v_min = np.full(3, -np.inf)
        self._v_max = np.full(3, np.inf)
        self._u_ref = np.zeros((N, nu))
        self._up = np.zeros(nu)
        self._set_up = False

    def problem(self) -> QpProblem:
        """A snapshot of the current QP (copies of the vectors)."""
        return QpProblem(H=self.H, f=self._f.copy(), G=self.G, lower=self._lower.copy(), upper=self._upper.copy())

    @property
    def f(self) -> np.ndarray:
        """The current linear cost (a live buffer; copy to keep)."""
        return self._f

    @property
    def lower(self) -> np.ndarray:
        """The current lower bounds, simple bounds first (a live buffer)."""
        return self._lower

    @property
    def upper(self) -> np.ndarray:
        """The current upper bounds (a live buffer)."""
        return self._upper

    def set_input_bounds(self, u_min: np.ndarray, u_max: np.ndarray) -> None:
        """Box on every u_k, (nu,) each, or (N, nu) for per-step (e.g. tube-tightened) bounds."""
        self._lo_u[:] = u_min
        self._hi_u[:] = u_max
        self._u_min[:] = self._lo_u[0]
        self._u_max[:] = self._hi_u[0]

    def set_velocity_bounds(self, v_min: np.ndarray, v_max: np.ndarray) -> None:
        """Box on the predicted NED velocities, (3,) each (needs ``velocity_limits``)."""
        if not self.soft:
            raise ValueError("this QP was built without velocity constraints")
        self._v_min[:] = v_min
        self._v_max[:] = v_max
        self._v_bound[: 3 * self.N] = np.tile(self._v_max, self.N)
        self._v_bound[3 * self.N :] = -np.tile(self._v_min, self.N)

    def update(
        self,
        x_ref: np.ndarray,
        u_ref: np.ndarray,
        u_prev: np.ndarray,
        x0: np.ndarray | None = None,
        disturbance_ned_m_s2: np.ndarray | None = None,
        offsets: np.ndarray | None = None,
        *,
        push: bool = True,
    ) -> None:
        """Write the new linear cost and bounds and hand them to the solver.

        Args:
            x_ref: Reference states r_1..r_N, (N, nx).
            u_ref: Reference inputs, (N, nu) (feed-forward minus disturbance).
            u_prev: Input applied at the previous tick (nu,).
            x0: Current state (nx,); None if already written into :attr:`x0`.
            disturbance_ned_m_s2: Disturbance acceleration w (3,), constant over the horizon;
                None if already written into :attr:`disturbance`.
            offsets: Optional per-step affine terms c_k, (N, nx), added to d + E w.
            push: False builds the vectors without calling the solver (for replays).
        """
        if x0 is not None:
            self.x0[:] = x0
        if disturbance_ned_m_s2 is not None:
            self.disturbance[:] = disturbance_ned_m_s2
        xfree = self._free_response(offsets)
        np.subtract(xfree, x_ref.reshape(-1), out=self._e)
        self._finish(u_ref, u_prev, push)

    def update_from_stack(self, stack: np.ndarray, u_prev: np.ndarray, *, push: bool = True) -> np.ndarray:
        """:meth:`update` with the references taken from a trajectory stack (N + 1, 3, 4).

        The controller's fast path: x0 and the disturbance are already in :attr:`x0` and
        :attr:`disturbance`; r_k and u_ref,k (:meth:`PredictionModel.input_reference`) come
        from the stack directly.
        Returns u_ref (N, nu).
        """
        xfree = self._free_response(None)
        if self._plain:  # [p, v] states, no drag: two subtractions on views
            np.subtract(self._xfree3, stack[1:, :2, :3], out=self._e3)
            u_ref = np.subtract(stack[:-1, 2, :3], self.disturbance, out=self._u_ref_buf)
        else:
            self.model.reference_error(xfree, stack, self.disturbance, self._e)
            u_ref = self.model.input_reference(stack[:-1], self.disturbance)
        self._finish(u_ref, u_prev, push)
        return u_ref

    def _free_response(self, offsets: np.ndarray | None) -> np.ndarray:
        self._free_map.into(self._theta, self._xall)
        if offsets is not None:
            shift = self._lam_blocks.into(offsets.reshape(-1), np.empty(self.N * self.nx))
            self._xfree += shift
            if self.soft:
                v = shift.reshape(self.N, self.nx)[:, 3:6].reshape(-1)
                self._vpm[: 3 * self.N] += v
                self._vpm[3 * self.N :] -= v
        return self._xfree

    def _finish(self, u_ref: np.ndarray, u_prev: np.ndarray, push: bool) -> None:
        self._gq.into(self._e, self._f_u)
        self._f_u2 -= self._two_r * u_ref
        # the previous input may lie outside new bounds (hover thrust moved): keep it feasible
        up = np.minimum(np.maximum(u_prev, self._u_min, out=self._up), self._u_max, out=self._up)
        self._f_u2[0] -= self._two_s * up
        if self._rate_rows:
            np.subtract(up, self._rate_limit, out=self._lo_rate0)
            np.add(up, self._rate_limit, out=self._hi_rate0)
        if self.soft:
            np.subtract(self._v_bound, self._vpm, out=self._v_rows)
        self._u_ref = u_ref
        if not push:
            return
        if self._set_up:
            self.solver.update(self._f, self._lower, self._upper)
        else:
            # first update: set the solver up with real bounds (PIQP drops rows whose bounds are
            # both infinite at setup, so the placeholders of __init__ must not reach it)
            self.solver.setup(self.problem())
            self._set_up = True

    def solve(self) -> MpcPlan:
        """Solve the QP set by the last :meth:`update`."""
        return self.plan_from(self.solver.solve())

    def plan_from(self, result: QpResult) -> MpcPlan:
        """Turn a solver result for the current vectors into a plan (``cost`` = QP objective)."""
        nU = self.N * self.nu
        x = result.x
        slack = float(x[nU]) if self.soft and x.shape[0] > nU else 0.0
        return MpcPlan(
            x[:nU].reshape(self.N, self.nu),
            result.status_ok,
            result.iterations,
            result.solve_time_s,
            result.objective,
            slack,
            result.status,
        )

    def full_cost(self, plan: MpcPlan) -> float:
        """The plan's cost including the terms the QP drops (constant in U), for logs and tests."""
        E = self._e.reshape(self.N, self.nx)
        up = self._up
        return (
            plan.cost
            + float(np.sum((E[:-1] @ self._Q) * E[:-1]))
            + float(E[-1] @ self.terminal_weight @ E[-1])
            + float(np.sum(0.5 * self._two_r * self._u_ref * self._u_ref))
            + float(np.sum(0.5 * self._two_s * up * up))
        )

    def predict(self, inputs: np.ndarray) -> np.ndarray:
        """Predicted states x_1..x_N, (N, nx), for an input sequence under the last update."""
        states: np.ndarray = (self._xfree + self._Gamma @ inputs.reshape(-1)).reshape(self.N, self.nx)
        return states


__all__ = ["MpcPlan", "MpcQp", "dlqr"]
