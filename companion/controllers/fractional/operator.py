"""The fractional-order operator s^α as a streaming discrete filter (seed 001, eq. 17: K_i / s^λ).

Two discretisations from the literature, both streaming (``step(x) -> y``, ``reset()``). Oustaloup's lives in
:mod:`mavlink_bridge.fractional` (the onboard attitude loop of plant_sitl runs the same filter, and
mavlink_bridge is the one package both sides import) and is re-exported here; Grünwald–Letnikov, the
cross-check, is companion-only:

* :class:`OustaloupOperator`, the main one. Oustaloup's recursive approximation (A. Oustaloup, F. Levron,
  B. Mathieu, F. M. Nanot, "Frequency-band complex noninteger differentiator: characterization and
  synthesis", IEEE Trans. Circuits Syst. I 47(1):25-39, 2000) fits s^f, −1 < f < 1, over the band
  [ω_b, ω_h] with 2N+1 real zero/pole pairs::

      s^f ≈ ω_h^f · Π_{k=−N..N} (s + ω'_k)/(s + ω_k),
      ω'_k = ω_b (ω_h/ω_b)^((k + N + (1 − f)/2)/(2N + 1)),   ω_k = ω_b (ω_h/ω_b)^((k + N + (1 + f)/2)/(2N + 1)).

  An order α with 1 ≤ |α| < 2 is split as s^α = s^n s^f (n = ±1, f = α − n ∈ [0, 1) or (−1, 0]); the integer
  part is an exact integrator 1/s, or the band-limited derivative s/(1 + s/ω_d) with ω_d = 10 ω_h. Every
  first-order section x' = −p x + u, y = d u + c x is integrated with the trapezoidal rule (Tustin's
  transform) on its own continuous state, so the filter accepts a varying dt and stays well conditioned
  across the decades (no high-order polynomial is ever formed).
* :class:`GrunwaldLetnikovOperator`, the cross-check: D^α x(t_k) ≈ h^−α Σ_{j=0..L} w_j x_{k−j}, w_0 = 1,
  w_j = w_{j−1} (1 − (α + 1)/j) (Podlubny, "Fractional Differential Equations", 1999, §7.2), with the
  memory length L stated (the short-memory principle); it needs a fixed sample time.

Defaults for the 5 ms loop: fitted over [1e−5, 1e3] rad/s with N = 8 (17 sections), and *stated valid* over
VALIDATED_BAND_RAD_S = [1e−3, 30] rad/s, two decades inside the low edge and 1.5 decades inside the high one
(Oustaloup's fit degrades near both edges; 30 rad/s is 1/20 of the 628 rad/s Nyquist frequency, so the
Tustin warp is 0.2 %). The errors against the closed forms (ω^α at phase απ/2; step responses t^−α/Γ(1−α)
and t^λ/Γ(1+λ)) are computed by :mod:`.validation` and printed by its test and by the benchmark.
"""

from __future__ import annotations

import math

import numpy as np

from mavlink_bridge.fractional import (
    DEFAULT_BAND_RAD_S,
    DEFAULT_ORDER_N,
    DEFAULT_SAMPLE_TIME_S,
    DERIVATIVE_CORNER_FACTOR,
    VALIDATED_BAND_RAD_S,
    FractionalOperatorError,
    OustaloupOperator,
    Section,
    check_dt,
    check_order,
    oustaloup_sections,
    oustaloup_zeros_poles,
    split_order,
)


def grunwald_letnikov_weights(alpha: float, memory: int) -> np.ndarray:
    """w_j = (−1)^j C(α, j) for j = 0..memory, by the recursion w_j = w_{j−1}(1 − (α + 1)/j)."""
    if not (isinstance(memory, int) and memory >= 1):
        raise FractionalOperatorError(f"Grünwald–Letnikov memory must be an integer >= 1 sample, got {memory!r}")
    w = np.empty(memory + 1)
    w[0] = 1.0
    for j in range(1, memory + 1):
        w[j] = w[j - 1] * (1.0 - (alpha + 1.0) / j)
    return w


class GrunwaldLetnikovOperator:
    """Streaming Grünwald–Letnikov s^α at a fixed sample time with a memory of ``memory`` samples."""

    def __init__(self, alpha: float, dt: float = DEFAULT_SAMPLE_TIME_S, memory: int = 12000) -> None:
        """``memory`` samples of history (12000 at 5 ms = 60 s); orders 0 < |α| < 2."""
        check_order(alpha)
        self.alpha = float(alpha)
        self.dt = check_dt(dt)
        self.memory = memory
        self._w = grunwald_letnikov_weights(self.alpha, memory) * self.dt ** (-self.alpha)
        self.reset()

    def reset(self) -> None:
        """Forget the history (the input is taken as zero before the first step)."""
        self._hist = np.zeros(self.memory + 1)
        self._pos = 0

    def step(self, x: float, dt: float | None = None) -> float:
        """Advance one sample; ``dt`` other than the design sample time is refused."""
        if dt is not None and dt != self.dt:
            raise FractionalOperatorError(f"Grünwald–Letnikov operator is built for dt={self.dt} s, got dt={dt!r}")
        if not math.isfinite(x):
            raise FractionalOperatorError(f"fractional operator input must be finite, got {x!r}")
        self._pos = (self._pos - 1) % (self.memory + 1)
        self._hist[self._pos] = x
        p = self._pos
        head = self._hist[p:]
        return float(self._w[: head.size] @ head + self._w[head.size :] @ self._hist[:p])

    def frequency_response(self, omega_rad_s: np.ndarray) -> np.ndarray:
        """Response of the truncated GL sum at ω."""
        z1 = np.exp(-1j * np.outer(np.asarray(omega_rad_s, dtype=float) * self.dt, np.arange(self.memory + 1)))
        return z1 @ self._w


__all__ = [
    "DEFAULT_BAND_RAD_S",
    "DEFAULT_ORDER_N",
    "DEFAULT_SAMPLE_TIME_S",
    "DERIVATIVE_CORNER_FACTOR",
    "VALIDATED_BAND_RAD_S",
    "FractionalOperatorError",
    "GrunwaldLetnikovOperator",
    "OustaloupOperator",
    "Section",
    "grunwald_letnikov_weights",
    "oustaloup_sections",
    "oustaloup_zeros_poles",
    "split_order",
]
