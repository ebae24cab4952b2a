"""Polynomial ("Bézier", eq. 74) references of seed 004 §3.6.2 with boundary conditions at both ends.

A flat output F on [t0, t0 + T] is ``F(t) = Σ_k a_k τ^k`` with ``τ = (t − t0) / T``. Imposing F and its
first n−1 derivatives at both ends fixes a polynomial of degree 2n − 1: degree 5 (n = 3: F, Ḟ, F̈) for
altitude and yaw (eq. 75) and degree 9 (n = 5: up to F⁽⁴⁾) for x and y (eq. 76). Working in τ keeps the
linear system well conditioned for any T.

Rest-to-rest from 0 to D (eq. 79): ``F = D (126τ⁵ − 420τ⁶ + 540τ⁷ − 315τ⁸ + 70τ⁹)``; its snap F⁽⁴⁾
(eq. 80) has its extrema where the derivative of τ⁴(1 − τ)⁴'s fourth derivative vanishes, i.e. at the
Legendre-P4 points ``τ = (1 ± sqrt(3/7 ∓ (2/35) sqrt 30)) / 2`` (eq. 83).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.polynomial import polynomial as npoly

REST_TO_REST_DEG9 = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 126.0, -420.0, 540.0, -315.0, 70.0])
"""Coefficients (ascending powers of τ) of eq. 79 divided by F(t_f)."""


class BezierError(ValueError):
    """Boundary conditions of the wrong length, a non-positive duration, or non-finite values."""


@lru_cache(maxsize=8)
def _boundary_inverse(n: int) -> np.ndarray:
    """Inverse of the (2n x 2n) matrix mapping τ-coefficients to τ-derivatives at τ = 0 and τ = 1."""
    deg = 2 * n - 1
    a = np.zeros((2 * n, deg + 1))
    for j in range(n):
        a[j, j] = math.factorial(j)
        for k in range(j, deg + 1):
            a[n + j, k] = math.factorial(k) / math.factorial(k - j)
    return np.linalg.inv(a)


@dataclass(frozen=True, slots=True)
class BoundaryPolynomial:
    """F(t) on [t0, t0 + duration] as ascending τ-coefficients (τ = (t − t0) / duration)."""

    t0_s: float
    duration_s: float
    coefficients: np.ndarray

    @property
    def t_end_s(self) -> float:
        """t0 + duration."""
        return self.t0_s + self.duration_s

    def derivative(self, order: int, t_s: np.ndarray | float) -> np.ndarray:
        """d^order F / dt^order at times ``t_s`` (clamped to the interval; after the end F holds)."""
        tau = np.clip((np.asarray(t_s, dtype=float) - self.t0_s) / self.duration_s, 0.0, 1.0)
        c = npoly.polyder(self.coefficients, order) if order else self.coefficients
        return np.asarray(npoly.polyval(tau, c) / self.duration_s**order)

    def derivative_coefficients(self, order: int) -> np.ndarray:
        """τ-coefficients of d^order F / dt^order (already divided by duration^order)."""
        c = npoly.polyder(self.coefficients, order) if order else self.coefficients.copy()
        return np.asarray(c / self.duration_s**order)

    def state(self, t_s: float, n: int) -> tuple[float, ...]:
        """(F, Ḟ, ..., F^(n−1)) at ``t_s``: the initial conditions of a re-plan from there."""
        return tuple(float(self.derivative(j, t_s)) for j in range(n))


def boundary_polynomial(
    start: tuple[float, ...] | list[float], end: tuple[float, ...] | list[float], t0_s: float, duration_s: float
) -> BoundaryPolynomial:
    """The degree 2n−1 polynomial meeting ``start`` = (F, Ḟ, ...) at t0 and ``end`` at t0 + duration."""
    n = len(start)
    if n == 0 or len(end) != n:
        raise BezierError(f"start and end need the same number (>= 1) of conditions, got {len(start)} and {len(end)}")
    if not (math.isfinite(duration_s) and duration_s > 0.0) or not math.isfinite(t0_s):
        raise BezierError(f"duration must be a positive finite time, got {duration_s!r} (t0 {t0_s!r})")
    b = np.array([*start, *end], dtype=float)
    if not np.all(np.isfinite(b)):
        raise BezierError(f"boundary conditions must be finite, got start {start!r} end {end!r}")
    scale = np.array([duration_s**j for j in range(n)] * 2)
    coeffs = _boundary_inverse(n) @ (b * scale)
    return BoundaryPolynomial(float(t0_s), float(duration_s), coeffs)


def rest_to_rest(
    displacement: float, t0_s: float, duration_s: float, start_value: float = 0.0, n: int = 5
) -> BoundaryPolynomial:
    """Rest-to-rest reference from ``start_value`` to ``start_value + displacement`` (eq. 79 for n = 5)."""
    start = [start_value] + [0.0] * (n - 1)
    end = [start_value + displacement] + [0.0] * (n - 1)
    return boundary_polynomial(start, end, t0_s, duration_s)


def snap_extremum_taus() -> np.ndarray:
    """The four τ of eq. 83 where the snap of the degree-9 rest-to-rest reference is extremal."""
    r = math.sqrt(30.0) * 2.0 / 35.0
    inner, outer = math.sqrt(3.0 / 7.0 - r), math.sqrt(3.0 / 7.0 + r)
    return np.array([(1 - outer) / 2, (1 - inner) / 2, (1 + inner) / 2, (1 + outer) / 2])


def rest_to_rest_snap_peak() -> float:
    """max_τ |d⁴/dτ⁴ of eq. 79's shape|: the constant of eq. 84 (≈ 622.53) at the eq. 83 points."""
    c4 = npoly.polyder(REST_TO_REST_DEG9, 4)
    return float(np.max(np.abs(npoly.polyval(snap_extremum_taus(), c4))))


def polynomial_extremes(coefficients: np.ndarray) -> tuple[float, float]:
    """(min, max) of a τ-polynomial over [0, 1], exactly (end points and real critical points)."""
    c = np.asarray(coefficients, dtype=float)
    candidates = [0.0, 1.0]
    d = npoly.polyder(c)
    if d.size and np.any(d != 0):
        trimmed = np.trim_zeros(d, "b")
        if trimmed.size > 1:
            roots = np.roots(trimmed[::-1])
            candidates.extend(float(r.real) for r in roots if abs(r.imag) < 1e-9 and 0.0 <= r.real <= 1.0)
    vals = npoly.polyval(np.array(candidates), c)
    return float(np.min(vals)), float(np.max(vals))


__all__ = [
    "REST_TO_REST_DEG9",
    "BezierError",
    "BoundaryPolynomial",
    "boundary_polynomial",
    "polynomial_extremes",
    "rest_to_rest",
    "rest_to_rest_snap_peak",
    "snap_extremum_taus",
]
