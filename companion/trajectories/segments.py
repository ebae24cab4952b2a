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
* :class:`Piecewise` switches between segments at junction times.

Segments return a "stack" of shape (n, 3, 4): ``[:, d, :3]`` is the d-th time derivative of the
local NED position and ``[:, d, 3]`` that of yaw, so yaw is interpolated like a fourth
coordinate. The code is written for the MPC preview (n ≈ 21 points every tick), where numpy's
per-call overhead dominates: every segment is one basis matrix times a constant coefficient
matrix, and a preview across a junction costs one ``np.where`` more.
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Sequence

import numpy as np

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

    def translate(self, offset_ned_m: np.ndarray) -> None:
        """Move the segment by ``offset_ned_m`` (baked into the coefficients once)."""
        self._coef[0, :3] += offset_ned_m

    def evaluate_stack(self, t_s: np.ndarray) -> np.ndarray:
        """Stack (n, 3, 4) at ``t_s``."""
        flat: np.ndarray = _quintic_basis(t_s, self.t0_s, self.span_s) @ self._coef
        return flat.reshape(-1, 3, 4)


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

    def translate(self, offset_ned_m: np.ndarray) -> None:
        """Move the segment by ``offset_ned_m`` (baked into the coefficients once)."""
        self._coef[6, :3] += offset_ned_m

    def evaluate_stack(self, t_s: np.ndarray) -> np.ndarray:
        """Stack (n, 3, 4) at ``t_s``."""
        if self.ramp_s > 0.0:
            return self._ramped(t_s)
        return self._unramped(t_s)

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


class Piecewise:
    """Segments switched at junction times (the caller makes them agree there).

    Args:
        segments: S segments, each defined for all t.
        junctions_s: S − 1 increasing junction times; segment i rules between junction i − 1 and i.
    """

    def __init__(self, segments: Sequence[Quintic | Harmonic], junctions_s: Sequence[float]) -> None:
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


__all__ = ["Harmonic", "Piecewise", "Quintic", "hold", "min_jerk_duration_s", "rest_to_rest", "transition"]
