"""Vectorised trajectory building blocks: quintic moves and transitions, harmonic motion.

* :class:`Quintic` is the quintic Hermite segment matching position, velocity and acceleration
  at both ends. From rest to rest it is the minimum-jerk move s = 10u³ − 15u⁴ + 6u⁵ (Flash &
  Hogan, :func:`rest_to_rest`), whose peak speed 1.875 d/T and peak acceleration 5.7735 d/T²
  give the duration that respects speed and acceleration limits (:func:`min_jerk_duration_s`);
  between two other segments (:func:`transition`) it replaces a velocity jump of a piecewise
  definition — e.g. the tube-MPC paper's trajectory at 10 s — by a C² piece with exact
  analytic feed-forward.
* :class:`Harmonic` is p(t) = c + A cos(ω σ + φ) + r σ per axis: circles, helices, Lissajous
  figure-eights, straight lines at constant velocity and holds. ``ramp_s`` warps time σ(t) so
  the motion starts from rest with continuous acceleration (σ̇ rises 0 → 1 as a quintic).
* :class:`~companion.references.piecewise.Piecewise` (re-exported here) switches between
  segments at junction times.

Segments return a "stack" of shape (n, 3, 4): ``[:, d, :3]`` is the d-th time derivative of the
local NED position and ``[:, d, 3]`` that of yaw, so yaw is interpolated like a fourth
coordinate. Every segment is one basis matrix times a constant coefficient matrix; for the MPC
preview (n ≈ 21 points on a fixed grid every tick, where numpy's per-call overhead dominates)
each also gives its preview as a fixed table times a few coordinates
(:mod:`companion.references.preview`).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from math import cos, sin

import numpy as np

from companion.references.piecewise import Piecewise  # re-exported: the segments' container
from companion.references.preview import (
    PACK6,
    PACK8,
    PieceTables,
    PreviewGrid,
    PreviewPiece,
    harmonic_table,
    held_table,
    quintic_table,
)

_PEAK_SPEED = 1.875  # max ds/du of the quintic
_PEAK_ACCEL = 10.0 / math.sqrt(3.0)  # max d2s/du2 of the quintic (5.7735)
_POW6 = np.arange(6, dtype=float)
# columns: s(u), s'(u), s''(u) of the quintic in the power basis u^0..u^5
_QUINTIC = np.array(
    [
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 60.0],
        [0.0, 30.0, -180.0],
        [10.0, -60.0, 120.0],
        [-15.0, 30.0, 0.0],
        [6.0, 0.0, 0.0],
    ]
)


def min_jerk_duration_s(distance_m: float, max_speed_m_s: float, max_accel_m_s2: float) -> float:
    """Shortest minimum-jerk move over ``distance_m`` that respects both limits."""
    if distance_m <= 0.0:
        return 0.0
    return max(_PEAK_SPEED * distance_m / max_speed_m_s, math.sqrt(_PEAK_ACCEL * distance_m / max_accel_m_s2))


def _unit(t_s: np.ndarray, t0_s: float, inv_span: float) -> np.ndarray:
    return np.minimum(np.maximum((t_s - t0_s) * inv_span, 0.0), 1.0)


def _quintic_basis(t_s: np.ndarray, t0_s: float, span_s: float) -> np.ndarray:
    """Rows [1, u, ..., u⁵] with u = (t − t0)/span clipped to [0, 1]."""
    basis: np.ndarray = _unit(t_s, t0_s, 1.0 / span_s)[:, None] ** _POW6
    return basis


def _scaled_quintic(span_s: float) -> np.ndarray:
    """Power-basis coefficients (6, 3) of s, ds/dt, d²s/dt² for a move lasting ``span_s``."""
    return _QUINTIC * np.array([1.0, 1.0 / span_s, 1.0 / (span_s * span_s)])


def _direct_into(segment: Quintic | Harmonic, t0_s: float, grid: PreviewGrid, a: int, b: int, out: np.ndarray) -> None:
    """The general path of ``preview_into``: evaluate the rows' times directly."""
    out[12 * a : 12 * b] = segment.evaluate_stack(t0_s + grid.offsets_s[a:b]).reshape(-1)


def _segment_into(segment: Quintic | Harmonic, t0_s: float, grid: PreviewGrid, a: int, b: int, out: np.ndarray) -> None:
    pieces = segment.preview_pieces(t0_s, grid, a, b)
    if pieces is None:
        _direct_into(segment, t0_s, grid, a, b, out)
    elif len(pieces) == 1 and a == 0 and b == grid.n:
        np.dot(pieces[0].table, pieces[0].coords, out=out)
    else:
        for p in pieces:
            np.dot(p.table, p.coords, out=out[12 * p.a : 12 * p.b])


class Quintic:
    """Quintic Hermite segment from ``start`` (at t0) to ``end`` (at t1); clamps outside.

    Args:
        start: Stack row (3, 4) at t0: position (+ yaw), velocity, acceleration.
        end: Stack row (3, 4) at t1.
        t0_s: Start time.
        t1_s: End time (> t0).
    """

    def __init__(self, start: np.ndarray, end: np.ndarray, t0_s: float, t1_s: float) -> None:
        self.t0_s = float(t0_s)
        self.span_s = max(float(t1_s) - self.t0_s, 1e-9)
        T = self.span_s
        p0, v0, a0 = start[0], start[1] * T, start[2] * T * T  # derivatives in u = (t − t0)/T
        p1, v1, a1 = end[0], end[1] * T, end[2] * T * T
        dp = p1 - p0
        c = np.array(
            [
                p0,
                v0,
                0.5 * a0,
                10.0 * dp - 6.0 * v0 - 4.0 * v1 - 1.5 * a0 + 0.5 * a1,
                -15.0 * dp + 8.0 * v0 + 7.0 * v1 + 1.5 * a0 - a1,
                6.0 * dp - 3.0 * (v0 + v1) - 0.5 * (a0 - a1),
            ]
        )  # (6 powers, 4 coordinates)
        coef = np.zeros((6, 3, 4))
        coef[:, 0] = c
        coef[:5, 1] = c[1:] * np.arange(1, 6)[:, None] / T
        coef[:4, 2] = c[2:] * (np.arange(2, 6) * np.arange(1, 5))[:, None] / (T * T)
        self._coef = coef.reshape(6, 12)

        self._inv_span = 1.0 / T
        self._tables = PieceTables(lambda grid: quintic_table(self._coef, self._inv_span, grid), 6)
        self._held_pieces = (self._held(0.0), self._held(1.0))

    def translate(self, offset_ned_m: np.ndarray) -> None:
        """Move the segment by ``offset_ned_m`` (baked into the coefficients once)."""
        self._coef[0, :3] += offset_ned_m
        self._tables.clear()
        for held in self._held_pieces:
            held.clear()

    def evaluate_stack(self, t_s: np.ndarray) -> np.ndarray:
        """Stack (n, 3, 4) at ``t_s``."""
        flat: np.ndarray = _quintic_basis(t_s, self.t0_s, self.span_s) @ self._coef
        return flat.reshape(-1, 3, 4)

    def preview_into(self, t0_s: float, grid: PreviewGrid, a: int, b: int, out: np.ndarray) -> None:
        """Rows a..b−1 of the stack at ``t0 + grid offsets`` into ``out`` (flat, n·12)."""
        _segment_into(self, t0_s, grid, a, b, out)

    preview_size = 6
    """Coordinates of a preview piece."""

    def preview_pieces(
        self, t0_s: float, grid: PreviewGrid, a: int, b: int, end: int = -1
    ) -> tuple[PreviewPiece, ...] | None:
        """Rows a..b−1 as ``table @ [1, u0, …, u0⁵]``, constant where the move is clamped.

        Rows straddling the start or the end give two pieces (moving and held); a move shorter
        than the rows gives None. The coordinates are written into ``grid.coords_buffer``
        ending at ``end`` (−1: its end).
        """
        offsets = grid.offsets
        inv, ts = self._inv_span, self.t0_s
        u_first = ((t0_s + offsets[a]) - ts) * inv
        u_last = ((t0_s + offsets[b - 1]) - ts) * inv
        if end < 0:
            end = grid.coords_buffer.shape[0]
        if u_first >= 1.0 or u_last <= 0.0:  # held at the end (clipped basis all ones) or start state
            pieces = self._held_pieces[1 if u_first >= 1.0 else 0].pieces(grid, a, b, end)
            if pieces is not None:
                PACK6(grid.coords_view, 8 * (end - 6), 1.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            return pieces
        if (u_first < 0.0) != (u_last > 1.0):  # the move starts or ends inside the preview
            rows = range(a, b)  # u of each row exactly as evaluate_stack computes it
            k = (
                bisect.bisect_left(rows, 0.0, key=lambda r: ((t0_s + offsets[r]) - ts) * inv)
                if u_first < 0.0
                else bisect.bisect_right(rows, 1.0, key=lambda r: ((t0_s + offsets[r]) - ts) * inv)
            )
            before = self.preview_pieces(t0_s, grid, a, a + k, end - 6)
            after = self.preview_pieces(t0_s, grid, a + k, b, end)
            return None if before is None or after is None else before + after
        if not (u_first >= 0.0 and u_last <= 1.0):
            return None
        pieces = self._tables.pieces(grid, a, b, end)
        if pieces is not None:
            u = (t0_s - ts) * inv
            u2 = u * u
            PACK6(grid.coords_view, 8 * (end - 6), 1.0, u, u2, u2 * u, u2 * u2, u2 * u2 * u)
        return pieces

    def _held(self, u: float) -> PieceTables:
        # the clamped rows as evaluate_stack computes them (u clipped to 0 or 1)
        t_s = self.t0_s + (2.0 * u - 0.5) * self.span_s
        return PieceTables(lambda grid: held_table(self.evaluate_stack(np.array([t_s]))[0], grid), 6)


def rest_to_rest(
    p0: Sequence[float] | np.ndarray,
    p1: Sequence[float] | np.ndarray,
    t0_s: float,
    t1_s: float,
    yaw0_rad: float = 0.0,
    yaw1_rad: float = 0.0,
) -> Quintic:
    """Minimum-jerk move from p0 (at t0) to p1 (at t1); holds p0 before and p1 after."""
    start = np.zeros((3, 4))
    end = np.zeros((3, 4))
    start[0] = (*p0, yaw0_rad)
    end[0] = (*p1, yaw1_rad)
    return Quintic(start, end, t0_s, t1_s)


def transition(before: Quintic | Harmonic, after: Quintic | Harmonic, t0_s: float, t1_s: float) -> Quintic:
    """C² quintic from ``before``'s state at t0 to ``after``'s state at t1."""
    t = np.array([t0_s, t1_s])
    return Quintic(before.evaluate_stack(t)[0], after.evaluate_stack(t)[1], t0_s, t1_s)


class Harmonic:
    """Per axis p = c + A cos(ω σ + φ) + r σ with σ = t − t_ref (optionally ramped from rest).

    Args:
        center: c, shape (3,).
        amplitude: A, shape (3,).
        omega_rad_s: ω, shape (3,).
        phase_rad: φ, shape (3,).
        rate: r (m/s), shape (3,).
        t_ref_s: time origin of σ.
        ramp_s: if > 0, σ̇ rises smoothly from 0 at t_ref to 1 at t_ref + ramp_s (the motion
            starts at rest at the σ = 0 point); σ = 0 before t_ref.
        yaw_rad: constant yaw.
    """

    def __init__(
        self,
        center: Sequence[float] | np.ndarray,
        amplitude: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
        omega_rad_s: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
        phase_rad: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
        rate: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
        t_ref_s: float = 0.0,
        ramp_s: float = 0.0,
        yaw_rad: float = 0.0,
    ) -> None:
        amp = np.asarray(amplitude, dtype=float)
        w = np.asarray(omega_rad_s, dtype=float)
        r = np.asarray(rate, dtype=float)
        self.t_ref_s = float(t_ref_s)
        self.ramp_s = float(ramp_s)
        phase = np.asarray(phase_rad, dtype=float)
        # Unramped, the basis is [cos (3), sin (3), 1, t] with t_ref folded into the phase and
        # the centre; cos of [ω t + φ', ω t + φ' − π/2] gives cos and sin in one call.
        self._omega2 = np.concatenate([w, w])
        self._phase2 = np.concatenate([phase, phase - 0.5 * math.pi])
        self._shift_s = 0.0 if self.ramp_s > 0.0 else self.t_ref_s
        self._phase2 -= self._omega2 * self._shift_s
        k = np.zeros((8, 3, 4))
        axes = np.arange(3)
        k[axes, 0, axes] = amp
        k[6, 0, :3] = np.asarray(center, dtype=float) - r * self._shift_s
        k[6, 0, 3] = yaw_rad
        k[7, 0, :3] = r
        k[3 + axes, 1, axes] = -amp * w
        k[6, 1, :3] = r
        k[axes, 2, axes] = -amp * w * w
        self._coef = k.reshape(8, 12)
        self._basis: dict[int, np.ndarray] = {}
        self._omega3 = tuple(float(x) for x in self._omega2[:3])
        self._phase3 = tuple(float(x) for x in self._phase2[:3])
        self._tables = PieceTables(lambda grid: harmonic_table(self._coef, self._omega2, grid), 8)

    def translate(self, offset_ned_m: np.ndarray) -> None:
        """Move the segment by ``offset_ned_m`` (baked into the coefficients once)."""
        self._coef[6, :3] += offset_ned_m
        self._tables.clear()

    def evaluate_stack(self, t_s: np.ndarray) -> np.ndarray:
        """Stack (n, 3, 4) at ``t_s``."""
        if self.ramp_s > 0.0:
            return self._ramped(t_s)
        return self._unramped(t_s)

    def preview_into(self, t0_s: float, grid: PreviewGrid, a: int, b: int, out: np.ndarray) -> None:
        """Rows a..b−1 of the stack at ``t0 + grid offsets`` into ``out`` (flat, n·12)."""
        _segment_into(self, t0_s, grid, a, b, out)

    preview_size = 8
    """Coordinates of a preview piece."""

    def preview_pieces(
        self, t0_s: float, grid: PreviewGrid, a: int, b: int, end: int = -1
    ) -> tuple[PreviewPiece, ...] | None:
        """Rows a..b−1 as ``table @ [cos α, sin α, 1, σ0]``, by angle addition on the grid.

        None during a ramp (σ is not linear in t there). The coordinates are written into
        ``grid.coords_buffer`` ending at ``end`` (−1: its end).
        """
        x = t0_s
        if self.ramp_s > 0.0:
            # after the ramp σ = t − t_ref − T/2 (σ̇ = 1, σ̈ = 0): the unramped motion
            if (t0_s + grid.offsets[a]) - self.t_ref_s - self.ramp_s < 0.0:
                return None
            x = t0_s - self.t_ref_s - 0.5 * self.ramp_s
        (w0, w1, w2), (f0, f1, f2) = self._omega3, self._phase3
        if end < 0:
            end = grid.coords_buffer.shape[0]
        pieces = self._tables.pieces(grid, a, b, end)
        if pieces is not None:
            a0, a1, a2 = x * w0 + f0, x * w1 + f1, x * w2 + f2
            PACK8(grid.coords_view, 8 * (end - 8), cos(a0), cos(a1), cos(a2), sin(a0), sin(a1), sin(a2), 1.0, x)
        return pieces

    def _ramped(self, t_s: np.ndarray) -> np.ndarray:
        # σ̇ is the quintic smoothstep over the ramp; σ = ∫ σ̇ = T (2.5u⁴ − 3u⁵ + u⁶), then linear
        T = self.ramp_s
        u = _unit(t_s, self.t_ref_s, 1.0 / T)
        u4 = u**4
        sigma = T * u4 * (2.5 + u * (-3.0 + u)) + np.maximum(t_s - self.t_ref_s - T, 0.0)
        warp = _quintic_basis(t_s, self.t_ref_s, T) @ _scaled_quintic(T)  # σ̇, σ̈ in columns 0, 1
        pva = self._unramped(sigma)
        dp = pva[:, 1].copy()
        sdot = warp[:, 0:1]
        pva[:, 1] = sdot * dp
        pva[:, 2] = sdot * sdot * pva[:, 2] + warp[:, 1:2] * dp
        return pva

    def _unramped(self, x: np.ndarray) -> np.ndarray:
        n = x.shape[0]
        basis = self._basis.get(n)
        if basis is None:  # scratch rows reused across calls; column 6 is the constant 1
            basis = self._basis.setdefault(n, np.ones((n, 8)))
        np.cos(np.multiply.outer(x, self._omega2) + self._phase2, out=basis[:, :6])
        basis[:, 7] = x
        flat: np.ndarray = basis @ self._coef
        return flat.reshape(n, 3, 4)


def hold(position: Sequence[float] | np.ndarray, yaw_rad: float = 0.0) -> Harmonic:
    """A segment that stays at ``position``."""
    return Harmonic(center=np.asarray(position, dtype=float), yaw_rad=yaw_rad)


__all__ = ["Harmonic", "Piecewise", "Quintic", "hold", "min_jerk_duration_s", "rest_to_rest", "transition"]
