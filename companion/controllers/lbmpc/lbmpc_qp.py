"""The LBMPC quadratic program of seed 002 eqs. (5)–(8), condensed per decoupled axis.

At step m, from x̃_m = x̄_m = x̂_m (eq. 6), with ũ_i = K x̄_i + c_i:

    min_{c, θ}  ‖x̃_N − x_s‖²_P + Σ_{i=1}^{N−1} ‖x̃_i − x_s‖²_Q + Σ_{i=0}^{N−1} ‖ũ_i − u_s‖²_R      (5)
    s.t.  x̃_{i+1} = (A + F) x̃_i + (B + H) ũ_i + k + z        learned model: the cost            (7)
          x̄_{i+1} = A x̄_i + B ũ_i + k                        nominal model: the constraints     (8)
          x̄_i ∈ X (i = 2..N),  x̄_1 ∈ X ⊖ D,  ũ_i ∈ U,  (x̄_N, θ) ∈ ω

Implementation notes (each an exact reformulation unless said otherwise):

* **Variables.** ũ_i = K x̄_i + c_i is a bijection between the c and the ũ sequences given x̂ (x̄_i
  depends only on the earlier inputs), and both predictions are driven by ũ alone (B ũ = B K x̄ + B c),
  so the QP is solved in (ũ, θ): U becomes simple bounds. c_i = ũ_i − K x̄_i is recovered from the
  plan (:attr:`AxisQp.c_plan`); K (the LQR gain of the terminal law) also defines ω.
* **Decoupling.** Model, oracle (:mod:`companion.estimators.dual_ekf_math`), weights, boxes and ω are
  block-diagonal over the axes N (pitch, 4 states), E (roll, 4) and D (thrust, 2), so the QP splits
  exactly into three QPs, one per axis, with θ ∈ R³ one entry each.
* **Seed's typos read as in its ref. [12]:** the terminal constraint is on x̄_N (the seed prints
  x̄_{m+1}); X ⊖ D is the first-step tightening the seed prints (x̄_{m+1} ∈ X ⊖ D).
* **Soft state constraints.** One slack s ≥ 0 per axis relaxes every state row and ω (exact penalty
  λ s + ρ s²: the hard solution whenever one exists), so the QP is always feasible; U stays hard.
* **θ's offset cost.** The seed's cost has no θ term, which leaves the Hessian singular; a small
  w_θ (θ − x_s,pos)² (the offset cost of tracking MPC, Limon et al. 2008) makes it definite and
  picks the admissible steady state nearest the target.

Set up once: the nominal prediction, the constraint matrix and the map x̂ → bounds. Per tick: the
learned prediction (powers of A + F), Hessian and linear cost, then the solver is set up with the new
Hessian (the learned model changes it every tick; :meth:`QpSolver.update` only takes vectors) —
unless β̂ did not move, when only the vectors are updated and the solver keeps its warm start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.controllers.lbmpc.lbmpc_sets import TerminalSet
from companion.controllers.qp_solvers import QpProblem, QpResult, QpSolver


@dataclass(frozen=True, eq=False)
class AxisProblem:
    """The fixed data of one axis.

    Attributes:
        name: "n", "e" or "d".
        states: Indices of the axis states in the 10-state model.
        input_index: Index of the axis input (0 pitch, 1 roll, 2 thrust).
        A, B, k: Nominal axis model (n, n), (n,), (n,).
        Q: Stage weight (n, n); R: input weight; P: terminal weight (n, n).
        K: Terminal / prestabilising gain (n,): ũ = K x̄ + c.
        x_lo, x_hi: X for x̄_2..x̄_N; x1_lo, x1_hi: X ⊖ D for x̄_1.
        u_lo, u_hi: U.
        theta_lo, theta_hi: Admissible steady positions θ.
        omega: Terminal set in (x̄_N, θ).
        offset_weight: w_θ.
    """

    name: str
    states: tuple[int, ...]
    input_index: int
    A: np.ndarray
    B: np.ndarray
    k: np.ndarray
    Q: np.ndarray
    R: float
    P: np.ndarray
    K: np.ndarray
    x_lo: np.ndarray
    x_hi: np.ndarray
    x1_lo: np.ndarray
    x1_hi: np.ndarray
    u_lo: float
    u_hi: float
    theta_lo: float
    theta_hi: float
    omega: TerminalSet
    offset_weight: float

    @property
    def n(self) -> int:
        """Number of axis states."""
        return int(self.A.shape[0])


def _powers(A: np.ndarray, count: int) -> np.ndarray:
    out = np.empty((count + 1, *A.shape))
    out[0] = np.eye(A.shape[0])
    for i in range(count):
        np.matmul(A, out[i], out=out[i + 1])
    return out


class LearnedPrediction:
    """x̃_i = Ã^i x0 + Σ_{j<i} Ã^j k̃ + Σ_j Ã^{i−1−j} B̃ ũ_j for the full (block-diagonal) learned model.

    Computed once a tick for all axes (the axis QPs take slices: the blocks are decoupled, so the
    products of the full matrices hold each axis' products exactly).

    Attributes:
        markov: (N, nx, nu): Ã^j B̃, j = 0..N−1.
        free: (N, nx): the free response x̃_1..x̃_N with ũ = 0.
    """

    def __init__(self, nx: int, nu: int, horizon: int) -> None:
        self.N = horizon
        self._pw = np.zeros((horizon + 1, nx, nx))
        self._pw[0] = np.eye(nx)
        self.markov = np.zeros((horizon, nx, nu))
        self.free = np.zeros((horizon, nx))
        self._pk = np.zeros((horizon, nx))

    def compute(self, A: np.ndarray, B: np.ndarray, k: np.ndarray, x0: np.ndarray) -> None:
        """Fill :attr:`markov` and :attr:`free` for (Ã, B̃, k̃) = (A, B, k) from x0."""
        pw = self._pw
        for i in range(self.N):
            np.matmul(A, pw[i], out=pw[i + 1])
        np.matmul(pw[: self.N], B, out=self.markov)
        np.matmul(pw[1:], x0, out=self.free)
        np.matmul(pw[: self.N], k, out=self._pk)
        np.cumsum(self._pk, axis=0, out=self._pk)
        self.free += self._pk


class AxisQp:
    """The condensed QP of one axis; variables z = [ũ_0..ũ_{N−1}, θ, s].

    Args:
        problem: Fixed data of the axis.
        horizon: N.
        solver: A fresh QP backend.
        slack_weights: (λ, ρ).
    """

    def __init__(self, problem: AxisProblem, horizon: int, solver: QpSolver, slack_weights: tuple[float, float]):
        pb = problem
        n, N = pb.n, horizon
        self.problem, self.N, self.n, self.solver = pb, N, n, solver
        self.nz = N + 2
        # nominal prediction x̄_i = Φ̄_i x0 + Γ̄_i ũ + κ̄_i, i = 1..N
        pw = _powers(pb.A, N)
        self._phi_bar = pw[1:]  # (N, n, n)
        markov = pw[:N] @ pb.B  # (N, n): A^j B
        gamma = np.zeros((N, n, N))
        for i in range(N):
            for c in range(i + 1):
                gamma[i, :, c] = markov[i - c]
        self._gamma_bar = gamma.reshape(N * n, N)
        self._kappa_bar = np.cumsum(pw[:N] @ pb.k, axis=0).reshape(-1)  # Σ_{j<i} A^j k
        rows, c0, cx = [], [], []
        phi_flat = self._phi_bar.reshape(N * n, n)
        for i in range(N):
            lo, hi = (pb.x1_lo, pb.x1_hi) if i == 0 else (pb.x_lo, pb.x_hi)
            for j in range(n):
                r = i * n + j
                for sign, limit in ((1.0, hi[j]), (-1.0, -lo[j])):
                    if np.isfinite(limit):
                        rows.append(np.concatenate([sign * self._gamma_bar[r], [0.0, -1.0]]))
                        c0.append(limit - sign * self._kappa_bar[r])
                        cx.append(-sign * phi_flat[r])
        last = slice((N - 1) * n, N * n)
        om = pb.omega
        for wx, wt, b in zip(om.rows_x, om.rows_theta, om.bounds, strict=True):
            rows.append(np.concatenate([wx @ self._gamma_bar[last], [wt, -1.0]]))
            c0.append(b - wx @ self._kappa_bar[last])
            cx.append(-wx @ phi_flat[last])
        self.G = np.ascontiguousarray(np.array(rows))
        self.m = self.G.shape[0]
        self._c0, self._cx = np.array(c0), np.array(cx)
        self.lower = np.full(self.nz + self.m, -np.inf)
        self.upper = np.full(self.nz + self.m, np.inf)
        self.lower[:N], self.upper[:N] = pb.u_lo, pb.u_hi
        self.lower[N], self.upper[N] = pb.theta_lo, pb.theta_hi
        self.lower[N + 1] = 0.0
        self._rows_upper = self.upper[self.nz :]
        # cost
        self.H = np.zeros((self.nz, self.nz))
        self.f = np.zeros(self.nz)
        self._two_r = 2.0 * pb.R
        self.H[N, N] = 2.0 * pb.offset_weight
        self.H[N + 1, N + 1] = 2.0 * slack_weights[1]
        self.f[N + 1] = slack_weights[0]
        self._q_diag = np.tile(np.diag(pb.Q), N - 1)
        gather = np.full((N, n, N), N * n, dtype=np.intp)  # Γ̃ from the flat Markov parameters
        for i in range(N):
            for c in range(i + 1):
                gather[i, :, c] = (i - c) * n + np.arange(n)
        self._gather = gather.reshape(N * n, N)
        self._markov_flat = np.zeros(N * n + 1)
        self.gamma = np.zeros((N * n, N))
        """Γ̃ of the last :meth:`update` (learned model)."""
        self._w = np.zeros((N * n, N))
        self._xfree = np.zeros((N, n))
        self._err = np.zeros(N * n)
        self._huu = self.H[:N, :N]  # views: the products write into H and f
        self._fu = self.f[:N]
        self._diag_view = self.H.reshape(-1)[: N * (self.nz + 1) : self.nz + 1]
        self._q2 = 2.0 * self._q_diag
        self._p2 = 2.0 * pb.P
        self._set_up = False
        self.result: QpResult | None = None
        self.x0 = np.zeros(n)

    def update(self, x0: np.ndarray, markov: np.ndarray, free: np.ndarray, x_s: np.ndarray, u_s: float) -> None:
        """Build H, f and the bounds for x̂ = x0 and the learned prediction of this axis.

        Args:
            x0: x̂ of the axis (n,).
            markov: (N, n): Ã^j B̃ of the axis (a slice of :attr:`LearnedPrediction.markov`).
            free: (N, n): its free response x̃_1..x̃_N.
            x_s: Target state (n,).
            u_s: Target input.
        """
        N, n = self.N, self.n
        self.x0[:] = x0
        self._markov_flat[:-1].reshape(N, n)[:] = markov
        np.take(self._markov_flat, self._gather, out=self.gamma)
        self._xfree[:] = free
        np.subtract(free, x_s, out=self._err.reshape(N, n))
        w = self._w  # 2 Q̄ Γ̃ (the factor 2 of ½ zᵀ H z is in the weights)
        head = (N - 1) * n
        np.multiply(self.gamma[:head], self._q2[:, None], out=w[:head])
        np.matmul(self._p2, self.gamma[head:], out=w[head:])
        np.matmul(self.gamma.T, w, out=self._huu)
        np.add(self._diag_view, self._two_r, out=self._diag_view)
        np.matmul(w.T, self._err, out=self._fu)
        np.subtract(self._fu, self._two_r * u_s, out=self._fu)
        self.f[N] = -2.0 * self.problem.offset_weight * x_s[0]
        np.matmul(self._cx, x0, out=self._rows_upper)
        self._rows_upper += self._c0

    def solve(self, new_hessian: bool = True) -> QpResult:
        """Solve the QP of the last :meth:`update` (``new_hessian`` False: vectors only, warm start)."""
        if new_hessian or not self._set_up:
            self.solver.setup(QpProblem(H=self.H, f=self.f, G=self.G, lower=self.lower, upper=self.upper))
            self._set_up = True
        else:
            self.solver.update(self.f, self.lower, self.upper)
        self.result = self.solver.solve()
        return self.result

    def reset(self) -> None:
        """Forget the warm start (the next solve sets the solver up again)."""
        self._set_up = False

    # Plans --------------------------------------------------------------------------------------
    def nominal_states(self, inputs: np.ndarray) -> np.ndarray:
        """x̄_1..x̄_N (N, n) for an input sequence from the last x0 (nominal model)."""
        x: np.ndarray = (self._phi_bar @ self.x0).reshape(-1) + self._kappa_bar + self._gamma_bar @ inputs
        return x.reshape(self.N, self.n)

    def learned_states(self, inputs: np.ndarray) -> np.ndarray:
        """x̃_1..x̃_N (N, n) for an input sequence under the last update's learned model."""
        x: np.ndarray = self._xfree.reshape(-1) + self.gamma @ inputs
        return x.reshape(self.N, self.n)

    def c_plan(self, inputs: np.ndarray) -> np.ndarray:
        """c_i = ũ_i − K x̄_i, i = 0..N−1 (the seed's decision variables)."""
        xbar = np.vstack([self.x0[None], self.nominal_states(inputs)[:-1]])
        c: np.ndarray = inputs - xbar @ self.problem.K
        return c

    def problem_snapshot(self) -> QpProblem:
        """Copies of the current QP data (tests, replays)."""
        return QpProblem(H=self.H.copy(), f=self.f.copy(), G=self.G, lower=self.lower.copy(), upper=self.upper.copy())


def learned_target(
    axes: tuple[AxisProblem, ...],
    A_l: np.ndarray,
    B_l: np.ndarray,
    k_l: np.ndarray,
    position: np.ndarray,
    hover_input: np.ndarray,
    x_s: np.ndarray,
    u_s: np.ndarray,
) -> None:
    """Write the target of cost (5): x_s at ``position`` and u_s with x_s = F_O(x_s, u_s) (seed 002).

    Per axis, rows 1..n−1 of x = Ã x + B̃ u + k̃ with x = [pos, 0, free states] (the position row is
    the ZOH's consequence of the others): laterally three equations in (angle, rate, u), by Cramer's rule
    (plain floats: a few µs), vertically one in u. Singular → the nominal hover input; u_s is clipped to U.
    """
    a, b, k = A_l.tolist(), B_l.tolist(), k_l.tolist()
    x_s[:] = 0.0
    for axis, p in enumerate(axes):
        s, i = p.states, p.input_index
        pos = float(position[axis])
        x_s[s[0]] = pos
        u = float(hover_input[i])
        if len(s) == 2:  # 0 = Ã_v,p pos + B̃_v u + k̃_v
            bv = b[s[1]][i]
            if abs(bv) > 1e-12:
                u = -(k[s[1]] + a[s[1]][s[0]] * pos) / bv
        else:
            rows = [
                [a[r][s[2]] - (r == s[2]), a[r][s[3]] - (r == s[3]), b[r][i], -(k[r] + a[r][s[0]] * pos)] for r in s[1:]
            ]
            det = _det3([row[:3] for row in rows])
            if abs(det) > 1e-12:
                sol = [
                    _det3([[row[3] if c == j else row[c] for c in range(3)] for row in rows]) / det for j in range(3)
                ]
                x_s[s[2]], x_s[s[3]], u = sol
        u_s[i] = min(max(u, p.u_lo), p.u_hi) if math.isfinite(u) else float(hover_input[i])


def _det3(m: list[list[float]]) -> float:
    return (
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    )


__all__ = ["AxisProblem", "AxisQp", "LearnedPrediction", "learned_target"]
