"""The condensed MPC's fixed linear algebra: prediction, cost and constraints, parameter maps.

Everything here depends only on the model, weights and horizon and is built once by
:class:`companion.controllers.mpc.mpc_qp.MpcQp`. The QP vectors are affine in the parameters:
f_u = K_s · stack + K_b · b with b = [x0, w, u_prev, 1] (:func:`stack_map`), the velocity
rows' bounds are affine in b. The trajectories give the preview as linear pieces, rows a..b−1
of the stack = T[a..b] · q with a table T fixed per segment and grid and a few coordinates q
per tick (:func:`companion.references.preview_pieces`), so per segment one matrix

    [velocity rows of upper | f | yaw] = M_X · [q_X, b],   M_X = [K_s T_X | base]

(:func:`segment_map`) gives what the solver needs from one ``np.dot`` of a 182 × 21 matrix.
Across a junction (rows < k from segment A, the rest from B) B's map — the segment that
continues — is used and D_k · [q_A, q_B] added to [f | yaw], D_k = [Σ_{r<k} K_r T_A,r,
−Σ_{r<k} K_r T_B,r] with K_r the columns of K_s for stack row r (:func:`junction_map`).

Sizes are chosen for memory and numpy calls more than for flops (measured on the 2-core target
VM): a 13 KB matrix costs ~1 µs in a dot when in cache and ~11 µs when not, and each extra
small numpy call ~0.3–1 µs in the control loop. Each junction split is used once per pass, so
anything per split is small (D_k: 7 KB); what most ticks use is shared and stays warm (M_B
serves both the crossing and the ticks after it).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.linalg

from companion.controllers.model import PredictionModel
from companion.references import PreviewPiece

# OpenBLAS runs a gemv on its thread pool from m·n ≥ 2304·4 = 9216 (interface/gemv.c); on this
# project's 2-core targets waking the pool costs more than the product (p50 +60 %, max ×10 measured).
_SINGLE_THREAD_GEMV = 9216


class Product:
    """out = M x on fixed buffers, as row blocks small enough for OpenBLAS's calling thread.

    Each block keeps only the columns between its first and last non-zero one (the condensed
    maps are block-triangular: later rows need a shorter part of x). ``np.dot`` with ``out=``
    on views made once: at these sizes numpy's per-call overhead is most of the cost, and
    ``np.dot`` has half of ``np.matmul``'s.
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
        """Compute the product into ``out``."""
        if self._single is not None:
            block, x, out = self._single
            np.dot(block, x, out=out)
            return
        for block, x, out in self._calls:
            np.dot(block, x, out=out)


def condensed_prediction(model: PredictionModel, N: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Γ, Λ and the free-response map of X = [x_1..x_N] = Φ x0 + Γ U + Λ c + C (d + E w).

    Returns Γ (N·nx, N·nu), Λ (N·nx, N·nx) (per-step affine terms c_k) and the map
    [Φ, C E, C d] of θ = [x0, w, 1] (N·nx, nx + 4), C the response to a constant term.
    """
    A, B, nx, nu = model.A, model.B, model.nx, model.nu
    powers = [np.eye(nx)]
    for _ in range(N):
        powers.append(A @ powers[-1])
    Gamma = np.zeros((N * nx, N * nu))
    Lam = np.zeros((N * nx, N * nx))
    for k in range(N):
        for j in range(k + 1):
            Gamma[k * nx : (k + 1) * nx, j * nu : (j + 1) * nu] = powers[k - j] @ B
            Lam[k * nx : (k + 1) * nx, j * nx : (j + 1) * nx] = powers[k - j]
    C_const = Lam @ np.tile(np.eye(nx), (N, 1))
    free_map = np.hstack([np.vstack(powers[1:]), C_const @ model.E, (C_const @ model.d)[:, None]])
    return Gamma, Lam, free_map


def cost_and_constraints(
    Gamma: np.ndarray,
    Q: np.ndarray,
    P: np.ndarray,
    R: np.ndarray,
    S: np.ndarray,
    N: int,
    *,
    rate_rows: bool,
    soft: bool,
    slack_quadratic: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """H, G and 2ΓᵀQ̄ of the condensed QP over z = [U, s] (s: the velocity slack if ``soft``).

    G stacks the rate rows D U ((D U)_k = u_k − u_{k−1}) if ``rate_rows``, then
    v_k − s ≤ v_max and −v_k − s ≤ −v_min (both finite bounds in ``upper``, one write).
    """
    nx, nu = Q.shape[0], R.shape[0]
    nU = N * nu
    n = nU + (1 if soft else 0)
    Qbar = scipy.linalg.block_diag(*([Q] * (N - 1) + [P]))
    D = np.eye(nU) - np.eye(nU, k=-nu)
    H = np.zeros((n, n))
    H[:nU, :nU] = 2.0 * (Gamma.T @ Qbar @ Gamma + np.kron(np.eye(N), R) + D.T @ np.kron(np.eye(N), S) @ D)
    H = 0.5 * (H + H.T)
    rows: list[np.ndarray] = []
    if rate_rows:
        rows.append(np.hstack([D, np.zeros((nU, n - nU))]))
    if soft:
        H[-1, -1] = 2.0 * slack_quadratic
        SvG = Gamma[[k * nx + i for k in range(N) for i in (3, 4, 5)]]
        ones = np.ones((3 * N, 1))
        rows.append(np.hstack([SvG, -ones]))
        rows.append(np.hstack([-SvG, -ones]))
    G = np.vstack(rows) if rows else np.zeros((0, n))
    return H, G, 2.0 * Gamma.T @ Qbar


def on_b(M: np.ndarray, nx: int, nb: int) -> np.ndarray:
    """A map of θ = (x0, w, 1) as one of b = (x0, w, u_prev, 1) (zero u_prev columns)."""
    out = np.zeros((M.shape[0], nb))
    out[:, : nx + 3] = M[:, : nx + 3]
    out[:, -1] = M[:, -1]
    return out


def stack_map(
    model: PredictionModel, free_x: np.ndarray, gq: np.ndarray, two_r: np.ndarray, two_s: np.ndarray, N: int
) -> np.ndarray:
    """K with f_u = K [b, stack], b = (x0, w, u_prev, 1), stack the flattened (N + 1, 3, 4) preview.

    f_u = 2ΓᵀQ̄ e − 2R u_ref − 2S u_prev (first step); e = x_free − r and u_ref are linear in
    [θ, stack], so their columns come from the model's own reference functions on unit
    vectors: every model variant gets exactly the map of ``MpcQp.update_from_stack``'s
    definition.

    Args:
        model: The prediction model (reference_error, input_reference).
        free_x: Free response map of θ (N·nx, nx + 4).
        gq: 2ΓᵀQ̄ (N·nu, N·nx).
        two_r: Diagonal of 2R (nu,).
        two_s: Diagonal of 2S (nu,).
        N: Horizon.
    """
    nx, nu = model.nx, model.nu
    ns, nth, nb = (N + 1) * 12, nx + 4, nx + 3 + nu + 1
    E_map = np.zeros((N * nx, nth + ns))
    U_map = np.zeros((N * nu, nth + ns))
    unit = np.zeros(nth + ns)
    e = np.zeros(N * nx)
    for j in range(nth + ns):
        unit[:] = 0.0
        unit[j] = 1.0
        theta, stack = unit[:nth], unit[nth:].reshape(N + 1, 3, 4)
        w = theta[nx : nx + 3]
        model.reference_error(free_x @ theta, stack, w, e)
        E_map[:, j] = e
        U_map[:, j] = model.input_reference(stack, w).reshape(-1)
    K_ts = gq @ E_map - np.tile(two_r, N)[:, None] * U_map
    K = np.zeros((N * nu, nb + ns))
    K[:, :nb], K[:, nb:] = on_b(K_ts[:, :nth], nx, nb), K_ts[:, nth:]
    K[:nu, nx + 3 : nx + 3 + nu] = -np.diag(two_s)
    return K


def same_memory(a: np.ndarray, b: np.ndarray) -> bool:
    """True if the two arrays are the same elements (one is written in place of the other)."""
    return bool(a.shape == b.shape and a.strides == b.strides and a.ctypes.data == b.ctypes.data)


class SegmentMap(NamedTuple):
    """M_X for one segment table, and where it reads the segment's coordinates."""

    full: np.ndarray  # the segment's preview table (kept alive: its id is the cache key)
    coords: np.ndarray  # the coordinates' slot in the parameter vector
    product: Product
    source: np.ndarray | None  # the piece coordinates that are that slot (written in place)


class JunctionMap(NamedTuple):
    """D_k for one pair of segment tables, by split row k."""

    first: np.ndarray  # the two tables (kept alive: their ids are the cache key)
    second: np.ndarray
    maps: list[np.ndarray]  # D_k (n + 1, k_first + k_second)
    coords: np.ndarray  # [first coordinates, second coordinates] in the parameter vector
    first_coords: np.ndarray  # the first segment's slot
    source: np.ndarray | None  # the first piece's coordinates if they are that slot


def segment_map(
    piece: PreviewPiece, k_stack: np.ndarray, base: np.ndarray, params: np.ndarray, f_rows: slice, out: np.ndarray
) -> SegmentMap | None:
    """M_X = [K_s T_X | base] for the piece's segment, reading [q_X, base parameters].

    Args:
        piece: A piece of the segment whose coordinates sit right before the base parameters.
        k_stack: K_s, (N·nu, (N + 1)·12).
        base: Columns of the base parameters, (len(out), p).
        params: The parameter vector from the first coordinate slot on: [slots | base params].
        f_rows: Rows of f_u in ``out``; the last row of ``out`` is the yaw at row 0.
        out: The output vector, [velocity rows of upper | f | yaw].
    """
    full, k = piece.full, piece.coords.shape[0]
    n_slots = params.shape[0] - base.shape[1]
    if k > n_slots or full.shape != (k_stack.shape[1], k):
        return None
    col = np.zeros((out.shape[0], k))
    col[f_rows] = k_stack @ full
    col[-1] = full[3]  # stack[0, 0, 3]: the yaw at t0
    slot = params[n_slots - k : n_slots]
    product = Product(np.hstack([col, base]), params[n_slots - k :], out)
    return SegmentMap(full, slot, product, piece.coords if same_memory(piece.coords, slot) else None)


def junction_map(
    first: PreviewPiece, second: PreviewPiece, k_stack: np.ndarray, slots: np.ndarray, n_f: int
) -> JunctionMap | None:
    """D_k for rows < k from ``first``'s segment instead of ``second``'s, for every k.

    Args:
        first: The piece before the junction.
        second: The piece after it, whose coordinates end the slots.
        k_stack: K_s, (N·nu, (N + 1)·12).
        slots: The coordinate slots of the parameter vector.
        n_f: Length of f; D_k maps onto [f | yaw].
    """
    ka, kb = first.coords.shape[0], second.coords.shape[0]
    if ka + kb > slots.shape[0]:
        return None
    nU, rows = k_stack.shape[0], k_stack.shape[1] // 12

    def per_row(full: np.ndarray) -> np.ndarray:
        return np.stack([k_stack[:, 12 * r : 12 * r + 12] @ full[12 * r : 12 * r + 12] for r in range(rows)])

    f_a, f_b = per_row(first.full), per_row(second.full)
    # stored by decreasing k: a crossing visits k = N, N − 1, ..., so memory is read forwards
    stored = np.zeros((rows, n_f + 1, ka + kb))
    maps = [stored[rows - 1 - k] for k in range(rows)]
    for k in range(1, rows):
        maps[k][:nU, :ka] = f_a[:k].sum(axis=0)
        maps[k][:nU, ka:] = -f_b[:k].sum(axis=0)
        maps[k][n_f, :ka] = first.full[3]  # row 0 is the first segment's: its yaw
        maps[k][n_f, ka:] = -second.full[3]
    coords = slots[slots.shape[0] - ka - kb :]
    source = first.coords if same_memory(first.coords, coords[:ka]) else None
    return JunctionMap(first.full, second.full, maps, coords, coords[:ka], source)


__all__ = [
    "JunctionMap",
    "Product",
    "SegmentMap",
    "condensed_prediction",
    "cost_and_constraints",
    "junction_map",
    "on_b",
    "same_memory",
    "segment_map",
    "stack_map",
]
