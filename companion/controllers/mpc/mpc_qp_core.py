"""The linear-MPC quadratic program, condensed, built once and updated with vectors per tick (the core).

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
(x0, w, references, bounds) to (f, lower, upper) — is computed here once. f_u is affine in
p = [x0, w, 1, u_prev, stack]: :meth:`MpcQp.update_from_stack` is one product with that map;
:meth:`MpcQp.update_from_pieces` (the controller's path) composes it with the trajectory's
preview tables (:mod:`companion.controllers.mpc.mpc_maps`) and needs one small product a tick.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from companion.controllers.model import PredictionModel, dlqr
from companion.controllers.mpc.mpc_maps import (
    JunctionMap,
    Product,
    SegmentMap,
    condensed_prediction,
    cost_and_constraints,
    on_b,
    stack_map,
)
from companion.controllers.qp_solvers import QpProblem, QpResult, QpSolver
from companion.references import PreviewPiece

PIECE_SLOTS = 48  # room for preview coordinates in the parameter vector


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


_new_tuple = tuple.__new__


class MpcQpCore:
    """The condensed QP for a model and weights; one solver instance, set up once.

    :class:`companion.controllers.mpc.mpc_qp.MpcQp` adds the controller's fast path (:meth:`update_from_pieces`).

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
        if np.count_nonzero(R - np.diag(np.diag(R))) or np.count_nonzero(S - np.diag(np.diag(S))):
            raise ValueError("R and S must be diagonal")
        A, B = model.A, model.B
        nx, nu, N = model.nx, model.nu, horizon
        self.model, self.N, self.nx, self.nu = model, N, nx, nu
        self.solver = solver
        _, P = dlqr(A, B, Q, R)
        self.terminal_weight = P

        Gamma, Lam, free_map = condensed_prediction(model, N)
        self._Gamma, self._lam = Gamma, Lam

        # parameters [preview coordinate slots | b = (x0, w, clipped u_prev, 1) | stack]
        ns, nb, L = (N + 1) * 12, nx + 3 + nu + 1, PIECE_SLOTS
        self._ns, self._nb = ns, nb
        self._param = np.zeros(L + nb + ns)
        self.coords_buffer = self._param[:L]
        """Slots for preview coordinates: build the controller's
        :class:`~companion.references.PreviewGrid` on them and the trajectory writes the
        coordinates where :meth:`update_from_pieces` reads them."""
        self._b = self._param[L : L + nb]
        self._b[-1] = 1.0
        self.x0 = self._b[:nx]
        """State buffer (nx,): write x0 here, then :meth:`update`."""
        self.disturbance = self._b[nx : nx + 3]
        """Disturbance-acceleration buffer (3,), NED."""
        self.x0_disturbance = self._b[: nx + 3]
        """x0 then the disturbance (nx + 3,): both buffers above in one view."""
        self._up = self._b[nx + 3 : nx + 3 + nu]
        self._pack_b = struct.Struct(f"{nx + 3 + nu}d").pack_into
        self._pack_up = struct.Struct(f"{nu}d").pack_into
        self._b_byte, self._up_byte = 8 * L, 8 * (L + nx + 3)
        self._param_view = self._param.data
        self._stack_flat = self._param[L + nb :]
        self.stack_buffer = self._stack_flat.reshape(N + 1, 3, 4)
        """Reference stack buffer (N + 1, 3, 4): fill it, then :meth:`update_from_preview`."""

        self._Q, self._R, self._S = Q, R, S
        self._two_r = 2.0 * np.diag(R)  # diagonal R, S: elementwise beats a matvec
        self._two_s = 2.0 * np.diag(S)
        self.soft = bool(velocity_limits)
        self._rate_rows = rate_limit is not None
        self._rate_limit = np.zeros(nu) if rate_limit is None else np.asarray(rate_limit, dtype=float).reshape(nu)
        H, G, self._gq = cost_and_constraints(
            Gamma, Q, P, R, S, N, rate_rows=self._rate_rows, soft=self.soft, slack_quadratic=slack_weights[1]
        )
        nU, n, m = N * nu, H.shape[0], G.shape[0]
        vel_index = np.array([k * nx + i for k in range(N) for i in (3, 4, 5)])
        self.n, self.m = n, m
        self.H, self.G = H, G

        # one buffer [lower | upper | f | yaw]: the velocity rows (last in `upper`), f and the preview's
        # yaw are contiguous, so the pieces path writes all of them with one product
        vec = np.zeros(2 * (n + m) + n + 1)
        self._lower, self._upper = vec[: n + m], vec[n + m : 2 * (n + m)]
        self._f, self._f_yaw, self._yaw = vec[2 * (n + m) : -1], vec[2 * (n + m) :], vec[-1:]
        self._out = vec[2 * (n + m) - (6 * N if self.soft else 0) :]  # [velocity rows | f | yaw]
        self._lower[:] = -np.inf
        self._upper[:] = np.inf
        self._vec_items: Any = vec.data  # element access without numpy's per-call cost
        self._lo_rate_item, self._hi_rate_item = n, (n + m) + n  # first rate rows in vec
        self._slack_linear = float(slack_weights[0])
        if self.soft:
            self._f[-1] = self._slack_linear
            self._lower[nU] = 0.0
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
        self._v_rows = self._upper[r0 : r0 + 6 * N] if self.soft else self._upper[:0]
        if self.soft:  # ±v_k of the free response: [x_1..x_N; v_1..v_N; −v_1..−v_N]
            free_map = np.vstack([free_map, free_map[vel_index], -free_map[vel_index]])
        self._xall = np.zeros(free_map.shape[0])
        self._xfree = self._xall[: N * nx]
        self._vpm = self._xall[N * nx :]
        self._free_map = free_map
        self._free_product = Product(on_b(free_map, nx, nb), self._b, self._xall)
        self._free_pm = free_map[N * nx :]
        self._v_bound = np.zeros(6 * N)
        self._e = np.zeros(N * nx)
        self._u_min = np.full(nu, -np.inf)
        self._u_max = np.full(nu, np.inf)
        self._u_lo: tuple[float, ...] = tuple(self._u_min.tolist())
        self._u_hi: tuple[float, ...] = tuple(self._u_max.tolist())
        self._rate: tuple[float, ...] = tuple(self._rate_limit.tolist())
        self._v_min = np.full(3, -np.inf)
        self._v_max = np.full(3, np.inf)
        self._u_ref = np.zeros((N, nu))
        self._plan_shape = (N, nu)
        self._set_up = False
        # after the fast paths, e and xfree (_stale_x), u_ref (_stale_u) and the stack buffer
        # (_stale_stack, pieces path) are computed on demand
        self._stale_x = self._stale_u = self._stale_stack = False
        self._segments: dict[int, SegmentMap] = {}
        self._junctions: dict[tuple[int, int], JunctionMap] = {}
        self._pieces: tuple[tuple[PreviewPiece, np.ndarray], ...] = ()
        self._corr = np.zeros(n + 1)
        self._build_stack_map()
        self._build_base()

    def _build_stack_map(self) -> None:
        K = stack_map(self.model, self._free_map[: self.N * self.nx], self._gq, self._two_r, self._two_s, self.N)
        nb = self._nb
        self._k_b, self._k_stack = K[:, :nb], np.ascontiguousarray(K[:, nb:])
        self._k_product = Product(K, self._param[PIECE_SLOTS:], self._f_u)

    def _build_base(self) -> None:
        """Build the velocity rows' map v_bound − v_free = K_v b and the pieces path's base.

        The base is the b columns of the map onto [velocity rows | f | yaw]: velocity rows,
        f_u and the slack weight (λ · 1 is exact).
        """
        N, nU, nb = self.N, self.N * self.nu, self._nb
        nv = 6 * N if self.soft else 0
        base = np.zeros((self._out.shape[0], nb))
        self._v_product: Product | None = None
        if self.soft:
            base[:nv] = on_b(-self._free_pm, self.nx, nb)
            base[:nv, -1] += self._v_bound
            base[nv + nU, -1] = self._slack_linear
            self._v_product = Product(base[:nv], self._b, self._v_rows)
        base[nv : nv + nU] = self._k_b
        self._base = base
        self._segments.clear()
        self._junctions.clear()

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

    @property
    def reference_yaw(self) -> float:
        """Yaw of the reference at k = 0 of the last stack, preview or pieces update."""
        yaw: float = self._vec_items[-1]
        return yaw

    def set_input_bounds(self, u_min: np.ndarray, u_max: np.ndarray) -> None:
        """Box on every u_k, (nu,) each, or (N, nu) for per-step (e.g. tube-tightened) bounds."""
        self._lo_u[:] = u_min
        self._hi_u[:] = u_max
        self._u_min[:] = self._lo_u[0]
        self._u_max[:] = self._hi_u[0]
        self._u_lo = tuple(self._u_min.tolist())
        self._u_hi = tuple(self._u_max.tolist())

    def set_velocity_bounds(self, v_min: np.ndarray, v_max: np.ndarray) -> None:
        """Box on the predicted NED velocities, (3,) each (needs ``velocity_limits``)."""
        if not self.soft:
            raise ValueError("this QP was built without velocity constraints")
        self._v_min[:] = v_min
        self._v_max[:] = v_max
        self._v_bound[: 3 * self.N] = np.tile(self._v_max, self.N)
        self._v_bound[3 * self.N :] = -np.tile(self._v_min, self.N)
        self._build_base()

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
        self._stale_x = self._stale_u = self._stale_stack = False
        xfree = self._free_response(offsets)
        np.subtract(xfree, x_ref.reshape(-1), out=self._e)
        np.dot(self._gq, self._e, out=self._f_u)
        self._f_u2 -= self._two_r * u_ref
        self._u_ref = u_ref
        up = self._clip_previous(u_prev)
        self._f_u2[0] -= self._two_s * up
        if self.soft:
            np.subtract(self._v_bound, self._vpm, out=self._v_rows)
        if push:
            self.push()

    def update_from_stack(self, stack: np.ndarray, u_prev: np.ndarray, *, push: bool = True) -> np.ndarray:
        """:meth:`update` with the references taken from a trajectory stack (N + 1, 3, 4).

        x0 and the disturbance are already in :attr:`x0` and :attr:`disturbance`; r_k and
        u_ref,k (:meth:`PredictionModel.input_reference`) come from the stack (copied into
        :attr:`stack_buffer` unless it is that buffer). Returns u_ref (N, nu).
        """
        if stack is not self.stack_buffer:
            if stack.shape != self.stack_buffer.shape:
                raise ValueError(f"stack must have shape {self.stack_buffer.shape}, got {stack.shape}")
            self.stack_buffer[...] = stack
        self.update_from_preview(u_prev, push=push)
        self._u_ref = self.model.input_reference(self.stack_buffer, self.disturbance)
        self._stale_u = False
        return self._u_ref

    def update_from_preview(self, u_prev: Sequence[float] | np.ndarray, *, push: bool = True) -> None:
        """:meth:`update_from_stack` on :attr:`stack_buffer`, already filled (no u_ref returned).

        f_u is one product of a precomputed map with [x0, w, 1, u_prev, stack] and the
        velocity rows one with [x0, w, 1]; ``u_prev`` is the input applied last tick.
        """
        self._clip_previous(u_prev)
        self._k_product()
        if self._v_product is not None:
            self._v_product()
        self._yaw[0] = self._stack_flat[3]
        self._stale_x = self._stale_u = True
        self._stale_stack = False
        if push:
            self.push()

    def push(self) -> None:
        """Hand the current vectors to the solver (what ``push=True`` of the updates does)."""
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
        x, status_ok, iterations, solve_time_s, objective, status = result
        nU = self.N * self.nu
        slack = float(x[nU]) if self.soft and len(x) > nU else 0.0
        # tuple.__new__ is what MpcPlan._make does, without its argument checks
        return _new_tuple(
            MpcPlan, (x[:nU].reshape(self._plan_shape), status_ok, iterations, solve_time_s, objective, slack, status)
        )

    def _clip_previous(
        self, u_prev: Sequence[float] | np.ndarray, x0_disturbance: Sequence[float] | None = None
    ) -> np.ndarray:
        """Write u_prev clipped to the first input box into b and the first rate rows.

        The previous input may lie outside new bounds (hover thrust moved): keep it feasible,
        np.minimum(np.maximum(u, lo), hi) in floats for nu = 3 (NaN stays NaN), with struct
        and memoryview writes (a few floats: a third of numpy's per-call cost); x0 and w too
        if given.
        """
        if self.nu != 3:
            if x0_disturbance is not None:
                self.x0_disturbance[:] = x0_disturbance
            up = np.minimum(np.maximum(np.asarray(u_prev, dtype=float), self._u_min), self._u_max, out=self._up)
            if self._rate_rows:
                np.subtract(up, self._rate_limit, out=self._lo_rate0)
                np.add(up, self._rate_limit, out=self._hi_rate0)
            return up
        a, b, c = u_prev
        (l0, l1, l2), (h0, h1, h2) = self._u_lo, self._u_hi
        a = l0 if a < l0 else a
        a = h0 if a > h0 else a
        b = l1 if b < l1 else b
        b = h1 if b > h1 else b
        c = l2 if c < l2 else c
        c = h2 if c > h2 else c
        if x0_disturbance is None:
            self._pack_up(self._param_view, self._up_byte, a, b, c)
        else:
            self._pack_b(self._param_view, self._b_byte, *x0_disturbance, a, b, c)
        if self._rate_rows:
            d0, d1, d2 = self._rate
            items, lo, hi = self._vec_items, self._lo_rate_item, self._hi_rate_item
            items[lo], items[lo + 1], items[lo + 2] = a - d0, b - d1, c - d2
            items[hi], items[hi + 1], items[hi + 2] = a + d0, b + d1, c + d2
        return self._up

    def _refresh(self) -> None:
        """The stack, x_free, e and u_ref of the last fast-path update, where not computed yet."""
        if self._stale_stack:
            self._stale_stack = False
            for p, coords in self._pieces:
                np.dot(p.table, coords, out=self._stack_flat[12 * p.a : 12 * p.b])
        stack, w = self.stack_buffer, self.disturbance
        if self._stale_x:
            self._stale_x = False
            xfree = self._free_response(None)
            self.model.reference_error(xfree, stack, w, self._e)
        if self._stale_u:
            self._stale_u = False
            self._u_ref = self.model.input_reference(stack, w)

    def _free_response(self, offsets: np.ndarray | None) -> np.ndarray:
        self._free_product()
        if offsets is not None:
            shift = self._lam @ offsets.reshape(-1)
            self._xfree += shift
            if self.soft:
                v = shift.reshape(self.N, self.nx)[:, 3:6].reshape(-1)
                self._vpm[: 3 * self.N] += v
                self._vpm[3 * self.N :] -= v
        return self._xfree


__all__ = ["PIECE_SLOTS", "MpcPlan", "MpcQpCore"]
