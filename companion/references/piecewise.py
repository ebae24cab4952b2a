"""Piecewise trajectories: segments switched at junction times, previews across junctions.

:meth:`Piecewise.evaluate_stack` picks each time's segment (a time at a junction belongs to the
later one; a preview across a junction costs one ``np.where`` more); for previews on a fixed
grid (:mod:`companion.references.preview`) each segment evaluates only its own rows and the
pieces' coordinates are laid out so that the last segment's slot is the one it has on ticks
without a junction.
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Sequence
from typing import Protocol

import numpy as np

from companion.references.preview import PreviewGrid, PreviewPiece, first_at_or_after


class Segment(Protocol):
    """What :class:`Piecewise` needs of a segment (Quintic, Harmonic in ``segments``)."""

    preview_size: int

    def evaluate_stack(self, t_s: np.ndarray) -> np.ndarray:
        """Stack (n, 3, 4) at ``t_s``."""
        ...

    def preview_into(self, t0_s: float, grid: PreviewGrid, a: int, b: int, out: np.ndarray) -> None:
        """Rows a..b−1 of the preview into ``out`` (flat)."""
        ...

    def preview_pieces(
        self, t0_s: float, grid: PreviewGrid, a: int, b: int, end: int = -1
    ) -> tuple[PreviewPiece, ...] | None:
        """Rows a..b−1 as linear pieces, coordinates ending at ``end``."""
        ...

    def translate(self, offset_ned_m: np.ndarray) -> None:
        """Move the segment."""
        ...


class Piecewise:
    """Segments switched at junction times (the caller makes them agree there).

    Args:
        segments: S segments, each defined for all t.
        junctions_s: S − 1 increasing junction times; segment i rules between junction i − 1 and i.
    """

    def __init__(self, segments: Sequence[Segment], junctions_s: Sequence[float]) -> None:
        if len(junctions_s) != len(segments) - 1:
            raise ValueError(f"{len(segments)} segments need {len(segments) - 1} junctions, got {len(junctions_s)}")
        if any(b <= a for a, b in itertools.pairwise(junctions_s)):
            raise ValueError(f"junction times must increase: {list(junctions_s)}")
        self._segments = list(segments)
        self._edges = [-math.inf, *[float(j) for j in junctions_s], math.inf]
        self._last = 0

    def translate(self, offset_ned_m: np.ndarray) -> None:
        """Move every segment by ``offset_ned_m``."""
        for segment in self._segments:
            segment.translate(offset_ned_m)

    def evaluate_stack(self, t_s: np.ndarray) -> np.ndarray:
        """Stack (n, 3, 4) at ``t_s`` (non-decreasing times)."""
        lo = float(t_s[0])
        hi = float(t_s[-1])
        edges = self._edges
        i = self._last
        if not edges[i] <= lo < edges[i + 1]:  # the usual tick stays in last tick's segment
            i = bisect.bisect_right(edges, lo) - 1
            self._last = i
        stack = self._segments[i].evaluate_stack(t_s)
        while hi >= edges[i + 1]:  # the preview crosses junction i: switch where it does
            i += 1
            after = t_s >= edges[i]
            stack = np.where(after[:, None, None], self._segments[i].evaluate_stack(t_s), stack)
        return stack

    def preview_into(self, t0_s: float, grid: PreviewGrid, a: int, b: int, out: np.ndarray) -> None:
        """Rows a..b−1 of the stack at ``t0 + grid offsets`` into ``out`` (flat, n·12)."""
        for segment, lo, hi in self._split(t0_s, grid, a, b):
            segment.preview_into(t0_s, grid, lo, hi, out)

    def preview_pieces(
        self, t0_s: float, grid: PreviewGrid, a: int, b: int, end: int = -1
    ) -> tuple[PreviewPiece, ...] | None:
        """Each segment's pieces over its rows (None if a segment has none).

        The coordinates are written one after the other, the last piece's ending at ``end``
        (−1: the end of ``grid.coords_buffer``), so that piece's slot is the same as on
        one-segment ticks.
        """
        offsets, edges, segments = grid.offsets, self._edges, self._segments
        lo = t0_s + offsets[a]
        i = self._last
        if not edges[i] <= lo < edges[i + 1]:  # the usual tick stays in last tick's segment
            i = self._segment_at(lo)
        edge, hi = edges[i + 1], t0_s + offsets[b - 1]
        if hi < edge:  # the usual tick: one segment
            return segments[i].preview_pieces(t0_s, grid, a, b, end)
        if end < 0:
            end = grid.coords_buffer.shape[0]
        if hi < edges[i + 2]:  # one junction, the other ticks of 5 % of them
            k = first_at_or_after(t0_s, offsets, edge, a, b)
            after = segments[i + 1]
            if k == a:
                return after.preview_pieces(t0_s, grid, a, b, end)
            second = after.preview_pieces(t0_s, grid, k, b, end)
            first = segments[i].preview_pieces(t0_s, grid, a, k, end - after.preview_size)
            return None if first is None or second is None else first + second
        parts = self._split(t0_s, grid, a, b)
        pieces: tuple[PreviewPiece, ...] = ()
        for segment, lo_row, hi_row in reversed(parts):
            more = segment.preview_pieces(t0_s, grid, lo_row, hi_row, end)
            if more is None:
                return None
            pieces = more + pieces
            end -= segment.preview_size
        return pieces

    def _segment_at(self, t_s: float) -> int:
        edges = self._edges
        i = self._last
        if not edges[i] <= t_s < edges[i + 1]:  # the usual tick stays in last tick's segment
            i = bisect.bisect_right(edges, t_s) - 1
            self._last = i
        return i

    def _split(self, t0_s: float, grid: PreviewGrid, a: int, b: int) -> list[tuple[Segment, int, int]]:
        """(segment, first row, end row) over rows a..b−1.

        The same choice as :meth:`evaluate_stack`: a time at a junction belongs to the later
        segment.
        """
        offsets, edges = grid.offsets, self._edges
        i = self._segment_at(t0_s + offsets[a])
        hi = t0_s + offsets[b - 1]
        parts = []
        while hi >= edges[i + 1]:
            k = first_at_or_after(t0_s, offsets, edges[i + 1], a, b)
            if k > a:
                parts.append((self._segments[i], a, k))
            a = k
            i += 1
        parts.append((self._segments[i], a, b))
        return parts


__all__ = ["Piecewise", "Segment"]
