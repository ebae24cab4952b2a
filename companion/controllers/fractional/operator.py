"""The fractional-order operator s^α as a streaming discrete filter (seed 001, eq. 17: K_i / s^λ).

Two discretisations from the literature, both streaming (``step(x) -> y``, ``reset()``):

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
from dataclasses import dataclass

import numpy as np

DEFAULT_SAMPLE_TIME_S = 0.005
DEFAULT_BAND_RAD_S = (1e-5, 1e3)
VALIDATED_BAND_RAD_S = (1e-3, 30.0)
DEFAULT_ORDER_N = 8
DERIVATIVE_CORNER_FACTOR = 10.0


class FractionalOperatorError(ValueError):
    """A fractional operator was asked for with an order, band, N, memory or dt it cannot realise."""


@dataclass(frozen=True)
class Section:
    """One first-order section x' = −p x + u, y = d u + c x (continuous time)."""

    p: float
    c: float
    d: float

    def response(self, s: complex | np.ndarray) -> complex | np.ndarray:
        """Continuous frequency response d + c/(s + p)."""
        return self.d + self.c / (s + self.p)


def _check_order(alpha: float) -> None:
    if not (math.isfinite(alpha) and 0.0 < abs(alpha) < 2.0):
        raise FractionalOperatorError(f"fractional order must satisfy 0 < |alpha| < 2, got {alpha!r}")


def _check_dt(dt: float) -> float:
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0.0):
        raise FractionalOperatorError(f"sample time dt must be a finite number > 0 s, got {dt!r}")
    return float(dt)


def oustaloup_zeros_poles(
    f: float, band_rad_s: tuple[float, float] = DEFAULT_BAND_RAD_S, n: int = DEFAULT_ORDER_N
) -> tuple[np.ndarray, np.ndarray, float]:
    """Oustaloup's zero and pole corner frequencies ω'_k, ω_k [rad/s] and the gain ω_h^f for s^f, −1 < f < 1."""
    wb, wh = band_rad_s
    if not (math.isfinite(wb) and math.isfinite(wh) and 0.0 < wb < wh):
        raise FractionalOperatorError(f"band must be 0 < w_b < w_h (rad/s), got {band_rad_s!r}")
    if not (isinstance(n, int) and 1 <= n <= 20):
        raise FractionalOperatorError(f"Oustaloup order N must be an integer in 1..20, got {n!r}")
    if not (math.isfinite(f) and -1.0 < f < 1.0):
        raise FractionalOperatorError(f"Oustaloup fits -1 < f < 1 only, got {f!r}")
    k = np.arange(-n, n + 1, dtype=float)
    ratio = wh / wb
    zeros = wb * ratio ** ((k + n + 0.5 * (1.0 - f)) / (2 * n + 1))
    poles = wb * ratio ** ((k + n + 0.5 * (1.0 + f)) / (2 * n + 1))
    return zeros, poles, wh**f


def split_order(alpha: float) -> tuple[int, float]:
    """s^α = s^n · s^f with n ∈ {−1, 0, 1} and −1 < f < 1 (f = 0 when α is ±1)."""
    _check_order(alpha)
    if abs(alpha) < 1.0:
        return 0, alpha
    n = 1 if alpha > 0 else -1
    return n, alpha - n


def oustaloup_sections(
    alpha: float, band_rad_s: tuple[float, float] = DEFAULT_BAND_RAD_S, n: int = DEFAULT_ORDER_N
) -> tuple[list[Section], float]:
    """The first-order sections of s^α and the overall gain (0 < |α| < 2)."""
    integer, f = split_order(alpha)
    sections: list[Section] = []
    gain = 1.0
    if f != 0.0:
        zeros, poles, gain = oustaloup_zeros_poles(f, band_rad_s, n)
        sections = [Section(p=float(p), c=float(z - p), d=1.0) for z, p in zip(zeros, poles, strict=True)]
    if integer == -1:
        sections.append(Section(p=0.0, c=1.0, d=0.0))
    elif integer == 1:
        wd = DERIVATIVE_CORNER_FACTOR * band_rad_s[1]
        sections.append(Section(p=wd, c=-wd * wd, d=wd))
    return sections, gain


class OustaloupOperator:
    """Streaming s^α (0 < |α| < 2): Oustaloup's sections over ``band_rad_s``, each integrated by Tustin.

    ``step(x, dt)`` takes the input sample and returns the output sample; ``dt`` defaults to the design
    sample time and may vary from call to call (the section coefficients are recomputed for a new dt).
    """

    def __init__(
        self,
        alpha: float,
        dt: float = DEFAULT_SAMPLE_TIME_S,
        band_rad_s: tuple[float, float] = DEFAULT_BAND_RAD_S,
        n: int = DEFAULT_ORDER_N,
    ) -> None:
        """Design s^α; raises :class:`FractionalOperatorError` on an order, band, N or dt out of range."""
        self.alpha = float(alpha)
        self.band_rad_s = (float(band_rad_s[0]), float(band_rad_s[1]))
        self.n = n
        self.dt = _check_dt(dt)
        self.sections, self.gain = oustaloup_sections(self.alpha, self.band_rad_s, n)
        self._coef_dt = -1.0
        self._a: list[float] = []
        self._b: list[float] = []
        self._coefficients(self.dt)
        self.reset()

    def _coefficients(self, dt: float) -> None:
        h = 0.5 * dt
        self._a = [(1.0 - s.p * h) / (1.0 + s.p * h) for s in self.sections]
        self._b = [h / (1.0 + s.p * h) for s in self.sections]
        self._coef_dt = dt

    def reset(self) -> None:
        """Zero every section's state (the input is taken as zero before the first step)."""
        self._x = [0.0] * len(self.sections)
        self._u_prev = [0.0] * len(self.sections)

    def step(self, x: float, dt: float | None = None) -> float:
        """Advance one sample with input ``x``; returns the output (the input must be finite)."""
        if dt is not None and dt != self._coef_dt:
            self._coefficients(_check_dt(dt))
        if not math.isfinite(x):
            raise FractionalOperatorError(f"fractional operator input must be finite, got {x!r}")
        u = float(x)
        states, prev, a, b = self._x, self._u_prev, self._a, self._b
        for i, s in enumerate(self.sections):
            xi = a[i] * states[i] + b[i] * (prev[i] + u)
            states[i] = xi
            prev[i] = u
            u = s.d * u + s.c * xi
        return self.gain * u

    def frequency_response(self, omega_rad_s: np.ndarray, dt: float | None = None) -> np.ndarray:
        """Response of the discrete filter at ω (e^{jωT}, through Tustin's s = (2/T)(z−1)/(z+1))."""
        t = self.dt if dt is None else _check_dt(dt)
        z = np.exp(1j * np.asarray(omega_rad_s, dtype=float) * t)
        s = (2.0 / t) * (z - 1.0) / (z + 1.0)
        return self.continuous_response(s)

    def continuous_response(self, s: np.ndarray) -> np.ndarray:
        """Response of the continuous Oustaloup approximation at the complex frequencies ``s``."""
        out = np.full(np.shape(s), self.gain, dtype=complex)
        for sec in self.sections:
            out = out * sec.response(s)
        return out

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """Continuous (A, B, C, D) of the cascade, for characteristic-root checks of loops built on it."""
        m = len(self.sections)
        a = np.zeros((m, m))
        b = np.zeros(m)
        # The input of section i is d_{i-1} u_{i-1} + c_{i-1} x_{i-1}: propagate the feedthrough products.
        feed = 1.0
        for i, sec in enumerate(self.sections):
            a[i, i] = -sec.p
            b[i] = feed
            for j in range(i):
                a[i, j] = _through(self.sections, j, i)
            feed *= sec.d
        c = np.array([self.gain * _through(self.sections, j, m) for j in range(m)])
        return a, b, c, self.gain * feed


def _through(sections: list[Section], j: int, i: int) -> float:
    """Gain from the state of section j to the input of section i > j: c_j · Π_{j<l<i} d_l."""
    g = sections[j].c
    for sec in sections[j + 1 : i]:
        g *= sec.d
    return g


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
        _check_order(alpha)
        self.alpha = float(alpha)
        self.dt = _check_dt(dt)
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
