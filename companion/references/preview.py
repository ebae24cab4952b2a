"""The reference preview as linear pieces: fixed per-grid tables times a few coordinates.

The MPC samples the reference at t0 + o_k (k = 0..N) every tick, always on the same offsets
o_k. For the segments here the stack over that grid is linear in a handful of numbers that
depend on t0 only:

* a quintic move, u_k = u0 + δ_k with δ_k = o_k/T: Σ_p c_p u_k^p = Σ_j u0^j Σ_{p≥j} C(p, j)
  δ_k^(p−j) c_p, i.e. a table times [1, u0, …, u0⁵] (:func:`quintic_table`); clamped before
  or after the move, the constant rows times (1, 0, …, 0) (:func:`held_table`);
* harmonic motion, by angle addition: cos(ω(t0 + o_k) + φ) = cos α cos ωo_k − sin α sin ωo_k,
  a table times [cos α, sin α, 1, t0] (:func:`harmonic_table`).

So a trajectory returns :class:`PreviewPiece` s — rows a..b−1 of the flattened stack are
``table @ coords`` — whose tables are built once per :class:`PreviewGrid` and whose
coordinates are written into the grid's buffer (right-aligned, struct writes: for a few floats
a third of numpy's per-call cost). A consumer applying a fixed linear map to the preview
composes it with the tables once (:mod:`companion.controllers.preview_maps`).
"""

from __future__ import annotations

import bisect
import math
import struct
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np

PACK6 = struct.Struct("6d").pack_into
"""Write 6 doubles into a buffer at a byte offset."""
PACK8 = struct.Struct("8d").pack_into
"""Write 8 doubles into a buffer at a byte offset."""


class PreviewGrid:
    """Fixed, non-decreasing time offsets of a preview: the reference at ``t0 + offsets``.

    A controller makes one and passes it every tick to
    :func:`~companion.references.evaluate_preview` or
    :func:`~companion.references.preview_pieces`; the trajectories here cache tables per
    grid and write the pieces' coordinates into ``coords_buffer``, the last piece's ending at
    the buffer's end — the consumer may pass in a slice of its own parameter vector, so nothing
    is copied. Evaluate previews on a grid for one consumer only: the next call overwrites it.
    """

    __slots__ = ("coords_buffer", "coords_view", "n", "offsets", "offsets_s")

    def __init__(self, offsets_s: Sequence[float] | np.ndarray, coords_buffer: np.ndarray | None = None) -> None:
        arr = np.array(offsets_s, dtype=float).reshape(-1)
        if arr.shape[0] < 1 or not np.isfinite(arr).all() or (np.diff(arr) < 0.0).any():
            raise ValueError("preview offsets must be finite, non-decreasing and not empty")
        arr.flags.writeable = False
        self.offsets_s = arr
        """The offsets (n,), read-only."""
        self.offsets: list[float] = arr.tolist()
        """The same offsets as Python floats."""
        self.n = int(arr.shape[0])
        """Number of preview points."""
        if coords_buffer is None:
            coords_buffer = np.zeros(32)
        if coords_buffer.ndim != 1 or coords_buffer.dtype != np.float64 or not coords_buffer.flags.c_contiguous:
            raise ValueError("coords_buffer must be a contiguous float64 vector")
        self.coords_buffer = coords_buffer
        """Where the pieces' coordinates are written, one after the other, right-aligned."""
        self.coords_view = coords_buffer.data
        """The same memory as a buffer for :data:`PACK6` / :data:`PACK8` (offsets in bytes)."""


class PreviewPiece(NamedTuple):
    """Rows a..b−1 of a flattened preview stack (12 numbers a row) are ``table @ coords``.

    The trajectories here return the same piece object (and tables) for the same segment,
    grid, rows and coordinate slot on every tick, with ``coords`` rewritten in place, so a
    consumer applying a fixed linear map to the preview can cache ``map @ full`` keyed on
    ``full``, and tell by identity whether ``coords`` is where it wants them.
    """

    table: np.ndarray
    """(12·(b − a), k) preview table of the rows."""
    coords: np.ndarray
    """(k,) coordinates at this tick's t0: a view of the grid's ``coords_buffer``."""
    a: int
    """First row."""
    b: int
    """End row (exclusive)."""
    full: np.ndarray
    """(12·n, k) the segment's table over the whole grid (``table`` is its rows a..b−1)."""


_Entry = tuple["PreviewGrid", np.ndarray, dict[int, tuple["PreviewPiece"]], dict[int, np.ndarray]]


class PieceTables:
    """One segment's preview table per grid, and its pieces by rows and coordinate slot.

    Args:
        build: The table (12·n, k) for a grid.
        k: Number of coordinates.
    """

    def __init__(self, build: Callable[[PreviewGrid], np.ndarray], k: int) -> None:
        self._build = build
        self.k = k
        self._entries: dict[int, _Entry] = {}

    def pieces(self, grid: PreviewGrid, a: int, b: int, end: int) -> tuple[PreviewPiece] | None:
        """The 1-tuple (piece,) for rows a..b−1, coordinates ending at ``end`` (None: no room)."""
        entry = self._entries.get(id(grid))
        if entry is None or entry[0] is not grid:
            if len(self._entries) >= 8:
                self._entries.clear()
            entry = (grid, self._build(grid), {}, {})  # the entry keeps the grid: its id stays unique
            self._entries[id(grid)] = entry
        key = (end * 4096 + a) * 4096 + b
        found = entry[2].get(key)
        if found is None:
            if not self.k <= end <= grid.coords_buffer.shape[0]:
                return None
            coords = entry[3].get(end)
            if coords is None:
                coords = entry[3][end] = grid.coords_buffer[end - self.k : end]
            full = entry[1]
            found = entry[2][key] = (PreviewPiece(full[12 * a : 12 * b], coords, a, b, full),)
        return found

    def clear(self) -> None:
        """Forget the tables (after the segment's coefficients changed)."""
        self._entries.clear()


def quintic_table(coef: np.ndarray, inv_span: float, grid: PreviewGrid) -> np.ndarray:
    """(12·n, 6) table of a quintic (coefficients (6, 12) in u) for coordinates [1, u0, …, u0⁵]."""
    delta = grid.offsets_s * inv_span
    table = np.zeros((grid.n, 12, 6))
    for j in range(6):
        for p in range(j, 6):
            table[:, :, j] += math.comb(p, j) * np.multiply.outer(delta ** (p - j), coef[p])
    return table.reshape(grid.n * 12, 6)


def held_table(row: np.ndarray, grid: PreviewGrid) -> np.ndarray:
    """(12·n, 6) table of a constant stack row for coordinates (1, 0, …, 0), a quintic's size."""
    table = np.zeros((grid.n * 12, 6))
    table[:, 0] = np.tile(np.asarray(row, dtype=float).reshape(12), grid.n)
    return table


def harmonic_table(coef: np.ndarray, omega_rad_s: np.ndarray, grid: PreviewGrid) -> np.ndarray:
    """(12·n, 8) table of harmonic motion for coordinates [cos α (3), sin α (3), 1, σ0].

    ``coef`` (8, 12) maps the basis [cos(ωσ + φ) (3), sin(ωσ + φ) (3), 1, σ] to the stack;
    row k: Σ_i c_i (C coef_i + S coef_3+i) + s_i (C coef_3+i − S coef_i) + coef_6 + σ_k coef_7
    with C, S = cos, sin of ω_i o_k.
    """
    beta = np.multiply.outer(grid.offsets_s, np.asarray(omega_rad_s, dtype=float)[:3])
    C, S = np.cos(beta), np.sin(beta)
    table = np.empty((grid.n, 12, 8))
    for i in range(3):
        table[:, :, i] = np.multiply.outer(C[:, i], coef[i]) + np.multiply.outer(S[:, i], coef[3 + i])
        table[:, :, 3 + i] = np.multiply.outer(C[:, i], coef[3 + i]) - np.multiply.outer(S[:, i], coef[i])
    table[:, :, 6] = coef[6] + np.multiply.outer(grid.offsets_s, coef[7])
    table[:, :, 7] = coef[7]
    return table.reshape(grid.n * 12, 8)


def first_at_or_after(t0_s: float, offsets: list[float], edge: float, a: int, b: int) -> int:
    """First row k in a..b with t0 + o_k >= edge (t0 + o_k: the same double as in t0 + offsets_s)."""
    k = bisect.bisect_left(offsets, edge - t0_s, a, b)
    while k > a and t0_s + offsets[k - 1] >= edge:
        k -= 1
    while k < b and t0_s + offsets[k] < edge:
        k += 1
    return k


__all__ = [
    "PACK6",
    "PACK8",
    "PieceTables",
    "PreviewGrid",
    "PreviewPiece",
    "first_at_or_after",
    "harmonic_table",
    "held_table",
    "quintic_table",
]
