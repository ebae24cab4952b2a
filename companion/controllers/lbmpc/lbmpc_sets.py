"""LBMPC terminal set ω with the tracking parameter θ (seed 002 §IV-A), per decoupled axis.

For one axis of the nominal model under the terminal law u = K (x − x_θ) + u_θ, with the steady
states (x_θ, u_θ) = (m θ, u₀) parametrised by θ ∈ R (the hover position of the axis; m the unit
vector on the position state, u₀ = 0 laterally and the hover thrust vertically — seed 002: "θ ∈ R³ is a
parametrization of points that can be feasibly tracked with a linear controller"), the error
e = x − m θ evolves as e⁺ = A_K e, A_K = A + B K, θ⁺ = θ. ω is the maximal output-admissible set of
(e, θ) (Gilbert & Tan, IEEE TAC 36(9), 1991):

    ω = {(e, θ) : x_lo ≤ A_K^t e + m θ ≤ x_hi,  u_lo ≤ K A_K^t e + u₀ ≤ u_hi  ∀ t ≥ 0}
        ∩ {m θ + margin ≤ x_hi, x_lo ≤ m θ − margin}

The steady states are kept ``margin`` inside the constraints, which makes ω finitely determined
(Gilbert & Tan's ε-contraction): O_t is grown one step at a time, each candidate row tested for
redundancy with an LP (``scipy.optimize.linprog``, HiGHS) after a cheap bounding-box test, and the
recursion stops when a whole step adds nothing (O_{t+1} = O_t ⇒ O_∞ = O_t). Redundant rows are then
pruned. With ``disturbance`` (a box D on e⁺ = A_K e + d) the row at t is tightened by
h_{R_t}(row), R_t = ⊕_{j<t} A_K^j D: the maximal output-admissible *disturbance-invariant* set
(Kolmanovsky & Gilbert 1998, the seed's ref. [22]). The result is returned in the QP's
coordinates (x̄_N, θ): rows G_x x̄ + g_θ θ ≤ b. Sets are cached per process by their inputs.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.optimize

from companion.controllers.base import ControllerConfigError

_TOL = 1e-9


class TerminalSetError(ControllerConfigError):
    """ω is empty, not finitely determined within the step limit, or the steady state is infeasible."""


@dataclass(frozen=True, eq=False)
class TerminalSet:
    """ω = {(x, θ) : rows_x x + rows_theta θ ≤ bounds} for one axis.

    Attributes:
        rows_x: (m, n) coefficients on the axis state x̄_N.
        rows_theta: (m,) coefficients on θ.
        bounds: (m,).
        determination_steps: t* with O_{t*} = O_∞.
        lp_count: LPs solved to build it.
        setup_time_s: Wall time to build it.
    """

    rows_x: np.ndarray
    rows_theta: np.ndarray
    bounds: np.ndarray
    determination_steps: int
    lp_count: int
    setup_time_s: float

    @property
    def size(self) -> int:
        """Number of rows."""
        return int(self.bounds.shape[0])

    def contains(self, x: np.ndarray, theta: float, tol: float = 1e-9) -> bool:
        """Whether (x, θ) ∈ ω."""
        return bool(np.all(self.rows_x @ x + self.rows_theta * theta <= self.bounds + tol))


def _support(v: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """h_D(v) for the box D = [lo, hi], one value per row of v."""
    result: np.ndarray = np.maximum(v * lo, v * hi).sum(axis=1)
    return result


def _rows_at(
    power: np.ndarray, gain: np.ndarray, m: np.ndarray, x_lo: np.ndarray, x_hi: np.ndarray, u_lo: float, u_hi: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Output rows at one step in (e, θ): (coefficients (r, n + 1), bounds (r,), direction rows (r, n))."""
    n = power.shape[0]
    coef, bounds, dirs = [], [], []
    for j in range(n):
        for sign, limit in ((1.0, x_hi[j]), (-1.0, -x_lo[j])):
            if np.isfinite(limit):
                d = sign * power[j]
                coef.append(np.append(d, sign * m[j]))
                bounds.append(limit)
                dirs.append(d)
    ku = gain @ power
    for sign, limit in ((1.0, u_hi), (-1.0, -u_lo)):
        if np.isfinite(limit):
            coef.append(np.append(sign * ku, 0.0))
            bounds.append(limit)
            dirs.append(sign * ku)
    return np.array(coef), np.array(bounds), np.array(dirs)


_BIG = 1e6  # |ζ_i| ≤ _BIG keeps every LP bounded (HiGHS' presolve may call an unbounded LP infeasible)


class _Lp:
    """max cᵀ ζ over {A ζ ≤ b, |ζ| ≤ _BIG}, counting the solves (≥ _BIG/10 reads as unbounded)."""

    def __init__(self) -> None:
        self.count = 0

    def max(self, c: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
        self.count += 1
        res = scipy.optimize.linprog(-c, A_ub=a, b_ub=b, bounds=[(-_BIG, _BIG)] * len(c), method="highs")
        if res.status == 0 and -res.fun >= 0.1 * _BIG:
            return np.inf
        if res.status == 2:
            raise TerminalSetError("the terminal set is empty (the constraints exclude every steady state)")
        if res.status != 0:
            raise TerminalSetError(f"LP failed while building the terminal set: {res.message}")
        return float(-res.fun)


def _box(lp: _Lp, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    dim = a.shape[1]
    eye = np.eye(dim)
    hi = np.array([lp.max(eye[i], a, b) for i in range(dim)])
    lo = np.array([-lp.max(-eye[i], a, b) for i in range(dim)])
    return lo, hi


def _box_max(c: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    with np.errstate(invalid="ignore"):
        terms = np.where(c > 0.0, c * hi, np.where(c < 0.0, c * lo, 0.0))
    return float(np.sum(terms))


_CACHE: dict[tuple[bytes, ...], TerminalSet] = {}


def terminal_set(
    closed_loop: np.ndarray,
    gain: np.ndarray,
    position_index: int,
    x_lo: np.ndarray,
    x_hi: np.ndarray,
    u_lo: float,
    u_hi: float,
    u_steady: float,
    margin: float,
    *,
    disturbance: tuple[np.ndarray, np.ndarray] | None = None,
    max_steps: int = 2000,
    axis: str = "",
) -> TerminalSet:
    """ω for one axis (see the module docstring).

    Args:
        closed_loop: A_K = A + B K (n, n), strictly stable.
        gain: K (n,), u = K (x − x_θ) + u_θ.
        position_index: The state x_θ moves (x_θ = θ e_position).
        x_lo: Lower state bounds (−inf: unconstrained).
        x_hi: Upper state bounds (inf: unconstrained).
        u_lo: Lower input bound.
        u_hi: Upper input bound.
        u_steady: u₀ = u_θ.
        margin: How far inside the constraints the steady states must lie (> 0).
        disturbance: Optional box (lo, hi) on the additive disturbance of e.
        max_steps: Give up after this many steps.
        axis: Name used in error messages.

    Raises:
        TerminalSetError: Naming the axis.
    """
    A, K = np.asarray(closed_loop, dtype=float), np.asarray(gain, dtype=float).reshape(-1)
    x_lo, x_hi = np.asarray(x_lo, dtype=float), np.asarray(x_hi, dtype=float)
    d_lo, d_hi = (np.zeros(A.shape[0]), np.zeros(A.shape[0])) if disturbance is None else disturbance
    key = tuple(
        np.asarray(v, dtype=float).tobytes()
        for v in (A, K, x_lo, x_hi, d_lo, d_hi, [position_index, u_lo, u_hi, u_steady, margin, max_steps])
    )
    cached = _CACHE.get(key)
    if cached is not None:
        return cached
    try:
        result = _build(A, K, position_index, x_lo, x_hi, u_lo, u_hi, u_steady, margin, d_lo, d_hi, max_steps)
    except TerminalSetError as exc:
        raise TerminalSetError(f"axis {axis!r}: {exc}") from exc
    _CACHE[key] = result
    return result


def _build(
    A: np.ndarray,
    K: np.ndarray,
    position_index: int,
    x_lo: np.ndarray,
    x_hi: np.ndarray,
    u_lo: float,
    u_hi: float,
    u_steady: float,
    margin: float,
    d_lo: np.ndarray,
    d_hi: np.ndarray,
    max_steps: int,
) -> TerminalSet:
    t0 = time.perf_counter()
    n = A.shape[0]
    rho = float(np.max(np.abs(np.linalg.eigvals(A))))
    if rho >= 1.0:
        raise TerminalSetError(f"A + B K is not stable (spectral radius {rho:.4f})")
    if not margin > 0.0:
        raise TerminalSetError(f"the steady-state margin must be > 0, got {margin}")
    if not (u_lo + margin <= u_steady <= u_hi - margin):
        raise TerminalSetError(f"the steady input {u_steady:.4g} is not inside [{u_lo:.4g}, {u_hi:.4g}] by {margin}")
    m = np.zeros(n)
    m[position_index] = 1.0
    rows: list[np.ndarray] = []
    bounds: list[float] = []
    for sign, limit in ((1.0, x_hi[position_index]), (-1.0, -x_lo[position_index])):
        if np.isfinite(limit):  # steady states strictly inside: x_θ ∈ X ⊖ margin
            rows.append(np.append(np.zeros(n), sign))
            bounds.append(limit - margin)
    for j in range(n):
        if j != position_index and not (x_lo[j] + margin <= 0.0 <= x_hi[j] - margin):
            raise TerminalSetError(f"state {j}: the steady state 0 is not inside [{x_lo[j]:.4g}, {x_hi[j]:.4g}]")
    power = np.eye(n)
    tight_state = np.zeros((n, 2))  # accumulated h_{R_t}(±e_j)
    tight_input = np.zeros(2)
    lp = _Lp()
    u_lo_s, u_hi_s = u_lo - u_steady, u_hi - u_steady
    coef, b, _ = _rows_at(power, K, m, x_lo, x_hi, u_lo_s, u_hi_s)
    rows += list(coef)
    bounds += list(b)
    box_lo, box_hi = _box(lp, np.array(rows), np.array(bounds))
    robust = bool(np.any(d_lo) or np.any(d_hi))
    steps = 0
    for t in range(1, max_steps + 1):
        if robust:  # R_t = R_{t−1} ⊕ A_K^{t−1} D
            tight_state[:, 0] += _support(power, d_lo, d_hi)
            tight_state[:, 1] += _support(-power, d_lo, d_hi)
            ku = (K @ power)[None]
            tight_input += (_support(ku, d_lo, d_hi)[0], _support(-ku, d_lo, d_hi)[0])
        power = A @ power
        xl = x_lo + tight_state[:, 1]
        xh = x_hi - tight_state[:, 0]
        coef, b, _ = _rows_at(power, K, m, xl, xh, u_lo_s + tight_input[1], u_hi_s - tight_input[0])
        added = 0
        a_mat, b_vec = np.array(rows), np.array(bounds)
        for c, bound in zip(coef, b, strict=True):
            if _box_max(c, box_lo, box_hi) <= bound + _TOL:
                continue
            if lp.max(c, a_mat, b_vec) > bound + _TOL:
                rows.append(c)
                bounds.append(float(bound))
                added += 1
        if not added:  # O_t = O_{t−1}: the recursion O_{t+1} = O_0 ∩ {ζ : Ā ζ ⊕ D ⊆ O_t} is at its fixed point
            steps = t - 1
            break
        if t % 10 == 0:
            box_lo, box_hi = _box(lp, np.array(rows), np.array(bounds))
    else:
        raise TerminalSetError(f"not finitely determined within {max_steps} steps")
    a_mat, b_vec = _prune(lp, np.array(rows), np.array(bounds))
    # (e, θ) → (x, θ): e = x − m θ
    rows_x = a_mat[:, :n]
    rows_theta = a_mat[:, n] - rows_x @ m
    return TerminalSet(rows_x.copy(), rows_theta, b_vec, steps, lp.count, time.perf_counter() - t0)


def _prune(lp: _Lp, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Drop rows implied by the others."""
    keep = np.ones(len(b), dtype=bool)
    for i in range(len(b)):
        keep[i] = False
        if lp.max(a[i], a[keep], b[keep]) > b[i] + 1e-7:
            keep[i] = True
    return a[keep], b[keep]


__all__ = ["TerminalSet", "TerminalSetError", "terminal_set"]
