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

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import scipy.linalg

from companion.controllers.model import PredictionModel
from companion.controllers.qp_solvers import QpProblem, QpResult, QpSolver
from companion.trajectories import PreviewPiece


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

# OpenBLAS runs a gemv on its thread pool from m·n ≥ 2304·4 = 9216 (interface/gemv.c); on this
# project's 2-core targets waking the pool costs more than the product (p50 +60 %, max ×10 measured).
_SINGLE_THREAD_GEMV = 9216
_MAX_PIECE_COORDS = 48  # coordinates of a preview's pieces the parameter vector has room for


class _Product:
    """out = M x on fixed buffers, as row blocks small enough for OpenBLAS's calling thread.

    Each block keeps only the columns between its first and last non-zero one (the condensed
    maps are block-triangular: later rows need a shorter suffix of x). ``np.dot`` with ``out=``
    on views made once: at these sizes numpy's per-call overhead is most of the cost.
    """

    def __init__(self, M: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
        m, n = M.shape
        nz = M != 0.0
        any_nz = nz.any(axis=1)
        first = np.where(any_nz, nz.argmax(axis=1), n)
        last = np.where(any_nz, n - nz[:, ::-1].argmax(axis=1), 0)
        self._calls: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        i = 0
        while i < m:
            j, c0, c1 = i + 1, int(first[i]), int(last[i])
            while j < m:  # grow the block while its product stays below the threading threshold
                a, b = min(c0, int(first[j])), max(c1, int(last[j]))
                if (j + 1 - i) * max(b - a, 1) >= _SINGLE_THREAD_GEMV:
                    break
                c0, c1, j = a, b, j + 1
            if c1 <= c0:  # all-zero rows
                c0, c1 = 0, 1
            self._calls.append((np.ascontiguousarray(M[i:j, c0:c1]), x[c0:c1], out[i:j]))
            i = j
        self._single = self._calls[0] if len(self._calls) == 1 else None

    def __call__(self) -> None:
        if self._single is not None:
            block, x, out = self._single
            np.dot(block, x, out=out)
            return
        for block, x, out in self._calls:
            np.dot(block, x, out=out)


class _Combo(NamedTuple):
    """The pieces path's product for one segment table (see :meth:`MpcQp.update_from_pieces`)."""

    full: np.ndarray  # the segment's preview table (kept alive: its id is the cache key)
    coords: np.ndarray  # the segment coordinates' slot in the parameter vector
    product: _Product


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
        if np.count_nonzero(R - np.diag(np.diag(R))) or np.count_nonzero(S - np.diag(np.diag(S))):
            raise ValueError("R and S must be diagonal")

        # prediction X = [x_1..x_N] = Φ x0 + Γ U + Λ c  (c_k: per-step affine terms)
        powers = [np.eye(nx)]
        for _ in range(N):
            powers.append(A @ powers[-1])
        Gamma = np.zeros((N * nx, N * nu))
        Lam = np.zeros((N * nx, N * nx))
        for k in range(N):
            for j in range(k + 1):
                Gamma[k * nx : (k + 1) * nx, j * nu : (j + 1) * nu] = powers[k - j] @ B
                Lam[k * nx : (k + 1) * nx, j * nx : (j + 1) * nx] = powers[k - j]
        C_const = Lam @ np.tile(np.eye(nx), (N, 1))  # response to a constant affine term
        self._Gamma = Gamma
        # free response Φ x0 + C (d + E w) = free_map @ θ with θ = [x0, w, 1]
        free_map = np.hstack([np.vstack(powers[1:]), C_const @ model.E, (C_const @ model.d)[:, None]])

        # parameter vector p = [stack (N + 1)·12 | θ (nx + 4) | clipped u_prev (nu) | piece coords]
        ns, nth = (N + 1) * 12, nx + 4
        self._ns, self._nth = ns, nth
        self._param = np.zeros(ns + nth + nu + _MAX_PIECE_COORDS)
        self._stack_flat = self._param[:ns]
        self.stack_buffer = self._stack_flat.reshape(N + 1, 3, 4)
        """Reference stack buffer (N + 1, 3, 4): fill it, then :meth:`update_from_preview`."""
        self._theta = self._param[ns : ns + nth]
        self._theta[-1] = 1.0
        self.x0 = self._theta[:nx]
        """State buffer (nx,): write x0 here, then :meth:`update`."""
        self.disturbance = self._theta[nx : nx + 3]
        """Disturbance-acceleration buffer (3,), NED."""
        self.x0_disturbance = self._theta[: nx + 3]
        """x0 then the disturbance (nx + 3,): both buffers above in one view."""
        self._up = self._param[ns + nth : ns + nth + nu]

        Qbar = scipy.linalg.block_diag(*([Q] * (N - 1) + [P]))
        D = np.eye(N * nu) - np.eye(N * nu, k=-nu)  # (D U)_k = u_k − u_{k−1}
        self._Q, self._R, self._S = Q, R, S
        self._gq = 2.0 * Gamma.T @ Qbar
        self._two_r = 2.0 * np.diag(R)  # diagonal R, S: elementwise beats a matvec
        self._two_s = 2.0 * np.diag(S)

        nU = N * nu
        self.soft = bool(velocity_limits)
        n = nU + (1 if self.soft else 0)
        H = np.zeros((n, n))
        H[:nU, :nU] = 2.0 * (Gamma.T @ Qbar @ Gamma + np.kron(np.eye(N), R) + D.T @ np.kron(np.eye(N), S) @ D)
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

        # f and the preview's yaw in one buffer: the pieces path writes both with one product
        self._f_yaw = np.zeros(n + 1)
        self._f = self._f_yaw[:n]
        self._yaw = self._f_yaw[n:]
        self._lower = np.full(n + m, -np.inf)
        self._upper = np.full(n + m, np.inf)
        self._slack_linear = float(slack_weights[0])
        if self.soft:
            self._f[-1] = self._slack_linear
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
        self._v_rows = self._upper[r0 : r0 + 6 * N] if self.soft else self._upper[:0]
        if self.soft:  # ±v_k of the free response: [x_1..x_N; v_1..v_N; −v_1..−v_N]
            free_map = np.vstack([free_map, free_map[vel_index], -free_map[vel_index]])
        self._xall = np.zeros(free_map.shape[0])
        self._xfree = self._xall[: N * nx]
        self._vpm = self._xall[N * nx :]
        self._free_map = free_map
        self._free_product = _Product(free_map, self._theta, self._xall)
        self._free_pm = free_map[N * nx :]
        self._lam = Lam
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
        self._combos: dict[int, _Combo] = {}
        self._pieces: tuple[PreviewPiece, ...] = ()
        self._piece_coords: list[np.ndarray] = []
        self._diff = np.zeros(ns)
        self._tmp = np.zeros(ns)
        self._corr = np.zeros(N * nu)
        self._build_stack_map()
        self._build_base()

    def _build_stack_map(self) -> None:
        """f_u = K p for p = [stack, θ, u_prev], as one product (the stack path).

        e = x_free − r and u_ref are linear in [stack, θ]; their columns come from the model's
        own reference functions on unit vectors, so every model variant gets exactly the map
        of :meth:`update_from_stack`'s definition.
        """
        N, nx, nu, ns = self.N, self.nx, self.nu, self._ns
        npar = ns + self._nth
        free_x = self._free_map[: N * nx]
        E_map = np.zeros((N * nx, npar))
        U_map = np.zeros((N * nu, npar))
        unit = np.zeros(npar)
        e = np.zeros(N * nx)
        for j in range(npar):
            unit[:] = 0.0
            unit[j] = 1.0
            stack, theta = unit[:ns].reshape(N + 1, 3, 4), unit[ns:]
            w = theta[nx : nx + 3]
            self.model.reference_error(free_x @ theta, stack, w, e)
            E_map[:, j] = e
            U_map[:, j] = self.model.input_reference(stack[:-1], w).reshape(-1)
        K = np.zeros((N * nu, npar + nu))
        K[:, :npar] = self._gq @ E_map - np.tile(self._two_r, N)[:, None] * U_map
        K[:nu, npar:] = -np.diag(self._two_s)
        self._k_param = K
        self._k_stack_t = np.ascontiguousarray(K[:, :ns].T)
        self._k_product = _Product(K, self._param[: npar + nu], self._f_u)

    def _build_base(self) -> None:
        """The velocity rows v_bound − v_free = K_v θ, and the θ and u_prev columns of the
        pieces path's map onto [f | yaw] (f_u and the slack weight)."""
        nU, nth = self.N * self.nu, self._nth
        base = np.zeros((self.n + 1, nth + self.nu))
        base[:nU] = self._k_param[:, self._ns :]
        if self.soft:
            base[nU, nth - 1] = self._slack_linear  # λ · 1, exact
            k_v = -self._free_pm
            k_v[:, -1] += self._v_bound
            self._v_product: _Product | None = _Product(k_v, self._theta, self._v_rows)
        else:
            self._v_product = None
        self._base = base
        self._combos.clear()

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
        """Yaw of the reference at k = 0 of the last stack or pieces update."""
        return float(self._yaw[0])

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
        self._u_ref = self.model.input_reference(self.stack_buffer[:-1], self.disturbance)
        self._stale_u = False
        return self._u_ref

    def update_from_preview(self, u_prev: Sequence[float] | np.ndarray, *, push: bool = True) -> None:
        """:meth:`update_from_stack` on :attr:`stack_buffer`, already filled (no u_ref returned).

        f is one product of a precomputed map with [stack, x0, w, 1, u_prev] and the velocity
        rows one with [x0, w, 1]; ``u_prev`` is the input applied last tick, nu floats.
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

    def update_from_pieces(
        self, pieces: Sequence[PreviewPiece], u_prev: Sequence[float] | np.ndarray, *, push: bool = True
    ) -> None:
        """:meth:`update_from_preview` for a preview given as linear pieces, rows 0..N.

        With stack = Σ table @ coords (:func:`companion.trajectories.preview_pieces`), f and
        the reference yaw are one product of a cached map (this QP's map times the pieces'
        tables) with [x0, w, 1, u_prev, coords]. The stack buffer is filled only when
        something asks for it (:meth:`reference_stack`).
        """
        if len(pieces) == 1:
            main = pieces[0]
        elif len(pieces) == 2:  # across a junction: the segment flown so far, corrected below
            main = pieces[0]
        else:
            main = None
        combo = None if main is None else self._combos.get(id(main.full))  # it keeps `full` alive
        if combo is None:
            combo = None if main is None else self._new_combo(main)
            if combo is None:
                self._fill_stack(pieces, [p.coords for p in pieces])
                self.update_from_preview(u_prev, push=push)
                return
        combo.coords[:] = main.coords
        self._clip_previous(u_prev)
        combo.product()
        if len(pieces) == 2:
            other = pieces[1] if main is pieces[0] else pieces[0]
            self._correct(other, main)
            kept = other.coords.copy()  # for reference_stack: the trajectory reuses its buffers
            self._piece_coords = [combo.coords, kept] if main is pieces[0] else [kept, combo.coords]
        else:
            self._piece_coords = [combo.coords]
        if self._v_product is not None:
            self._v_product()
        self._pieces = tuple(pieces)
        self._stale_x = self._stale_u = self._stale_stack = True
        if push:
            self.push()

    def reference_stack(self) -> np.ndarray:
        """The reference stack (N + 1, 3, 4) of the last update (:attr:`stack_buffer`)."""
        self._refresh()
        return self.stack_buffer

    def _new_combo(self, piece: PreviewPiece) -> _Combo | None:
        """The map [f | yaw] = [base | K_stack · full] [θ, u_prev, coords] of a segment's table."""
        full, ns, nth_u = piece.full, self._ns, self._nth + self.nu
        k = piece.coords.shape[0]
        if k > _MAX_PIECE_COORDS or full.shape != (ns, k):
            return None
        col = np.zeros((self.n + 1, k))
        col[: self.N * self.nu] = self._k_param[:, :ns] @ full
        col[-1] = full[3]  # stack[0, 0, 3]: the yaw at t0
        product = _Product(np.hstack([self._base, col]), self._param[ns : ns + nth_u + k], self._f_yaw)
        if len(self._combos) >= 64:
            self._combos.clear()
        combo = _Combo(full, self._param[ns + nth_u : ns + nth_u + k], product)
        self._combos[id(full)] = combo
        return combo

    def _correct(self, other: PreviewPiece, main: PreviewPiece) -> None:
        """Add K_stack (stack_other − stack_main) over ``other``'s rows to f (and to the yaw).

        Each junction split is used once per pass, so a map cached per split would be cold
        memory when used; the segment maps and K_stack stay warm (measured: 4–13 µs saved).
        """
        rows = slice(12 * other.a, 12 * other.b)
        diff, tmp = self._diff[rows], self._tmp[rows]
        np.dot(other.table, other.coords, out=diff)
        np.dot(main.full[rows], main.coords, out=tmp)
        np.subtract(diff, tmp, out=diff)
        np.dot(diff, self._k_stack_t[rows], out=self._corr)  # row slices of Kᵀ stay contiguous
        np.add(self._f_u, self._corr, out=self._f_u)
        if other.a == 0:
            self._yaw[0] += diff[3]

    def _fill_stack(self, pieces: Sequence[PreviewPiece], coords: Sequence[np.ndarray]) -> None:
        for p, q in zip(pieces, coords, strict=True):
            np.dot(p.table, q, out=self._stack_flat[12 * p.a : 12 * p.b])

    def _clip_previous(self, u_prev: Sequence[float] | np.ndarray) -> np.ndarray:
        """Write u_prev clipped to the first input box into p and the first rate rows.

        The previous input may lie outside new bounds (hover thrust moved): keep it feasible.
        np.minimum(np.maximum(u, lo), hi) in floats for nu = 3 (NaN stays NaN).
        """
        if self.nu == 3:
            a, b, c = u_prev
            (l0, l1, l2), (h0, h1, h2) = self._u_lo, self._u_hi
            a = l0 if a < l0 else a
            a = h0 if a > h0 else a
            b = l1 if b < l1 else b
            b = h1 if b > h1 else b
            c = l2 if c < l2 else c
            c = h2 if c > h2 else c
            self._up[:] = (a, b, c)
            if self._rate_rows:
                d0, d1, d2 = self._rate
                self._lo_rate0[:] = (a - d0, b - d1, c - d2)
                self._hi_rate0[:] = (a + d0, b + d1, c + d2)
            return self._up
        up = np.minimum(np.maximum(np.asarray(u_prev, dtype=float), self._u_min), self._u_max, out=self._up)
        if self._rate_rows:
            np.subtract(up, self._rate_limit, out=self._lo_rate0)
            np.add(up, self._rate_limit, out=self._hi_rate0)
        return up

    def _refresh(self) -> None:
        """The stack, x_free, e and u_ref of the last fast-path update, where not computed yet."""
        if self._stale_stack:
            self._stale_stack = False
            self._fill_stack(self._pieces, self._piece_coords)
        stack, w = self.stack_buffer, self.disturbance
        if self._stale_x:
            self._stale_x = False
            xfree = self._free_response(None)
            self.model.reference_error(xfree, stack, w, self._e)
        if self._stale_u:
            self._stale_u = False
            self._u_ref = self.model.input_reference(stack[:-1], w)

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

    def full_cost(self, plan: MpcPlan) -> float:
        """The plan's cost including the terms the QP drops (constant in U), for logs and tests."""
        self._refresh()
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
        """Predicted states x_1..x_N, (N, nx), for an input sequence under the last update.

        After the fast paths the free response is computed here, from the current :attr:`x0`
        and :attr:`disturbance`.
        """
        self._refresh()
        states: np.ndarray = (self._xfree + self._Gamma @ inputs.reshape(-1)).reshape(self.N, self.nx)
        return states


__all__ = ["MpcPlan", "MpcQp", "dlqr"]
