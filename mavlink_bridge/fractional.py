"""The fractional-order operator s^α and the PI^λ-D law (seed 001, eq. 17–18), shared by both sides.

Why here: the PI^λ-D law runs in two places, the onboard attitude loops (``plant_sitl``, SIM_INNER_LOOP 4) and
the companion's position loops (``companion.controllers.fractional``), and the two packages may not import each
other; ``mavlink_bridge`` is the one package both import. This module is pure math on floats (numpy only for
the frequency responses): no MAVLink, no I/O, no control policy beyond the SISO law itself.

The operator, :class:`OustaloupOperator`: Oustaloup's recursive approximation (A. Oustaloup, F. Levron,
B. Mathieu, F. M. Nanot, "Frequency-band complex noninteger differentiator: characterization and synthesis",
IEEE Trans. Circuits Syst. I 47(1):25-39, 2000) fits s^f, −1 < f < 1, over the band [ω_b, ω_h] with 2N+1
real zero/pole pairs::

    s^f ≈ ω_h^f · Π_{k=−N..N} (s + ω'_k)/(s + ω_k),
    ω'_k = ω_b (ω_h/ω_b)^((k + N + (1 − f)/2)/(2N + 1)),   ω_k = ω_b (ω_h/ω_b)^((k + N + (1 + f)/2)/(2N + 1)).

An order α with 1 ≤ |α| < 2 is split as s^α = s^n s^f (n = ±1, f = α − n ∈ [0, 1) or (−1, 0]); the integer
part is an exact integrator 1/s, or the band-limited derivative s/(1 + s/ω_d) with ω_d = 10 ω_h. Every
first-order section x' = −p x + u, y = d u + c x is integrated with the trapezoidal rule (Tustin's transform)
on its own continuous state, so the filter accepts a varying dt and stays well conditioned across the decades
(no high-order polynomial is ever formed).

Defaults for the 5 ms loop: fitted over [1e−5, 1e3] rad/s with N = 8 (17 sections), and *stated valid* over
VALIDATED_BAND_RAD_S = [1e−3, 30] rad/s (Oustaloup's fit degrades near both edges; 30 rad/s is 1/20 of the
628 rad/s Nyquist frequency, so the Tustin warp is 0.2 %). The errors against the closed forms are computed by
``companion.controllers.fractional.validation`` and printed by its test and by the benchmark.

The law, :class:`PiLambdaD` (Fig. 3): u = (K_p + K_i / s^λ) e − T_df s / (η T_df s + 1) y, e = r − y: the
fractional PI on the error, the derivative on the measured output only (no derivative kick on a setpoint
step). 1/s^λ is the Oustaloup filter (λ = 0 makes it the constant K_i); the derivative filter is discretised
by backward Euler, d_k = (η T_df d_{k−1} + T_df (y_k − y_{k−1})) / (η T_df + dt), whose pole lies in [0, 1) for
any η T_df (Tustin's would sit near −1 and ring when η T_df ≪ dt, as on the attitude loops). ``step`` raises
:class:`PildInputError` on a non-finite input or dt: the loop that owns the law decides the safe setpoint.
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


def check_order(alpha: float) -> None:
    """A :class:`FractionalOperatorError` unless 0 < |α| < 2."""
    if not (math.isfinite(alpha) and 0.0 < abs(alpha) < 2.0):
        raise FractionalOperatorError(f"fractional order must satisfy 0 < |alpha| < 2, got {alpha!r}")


def check_dt(dt: float) -> float:
    """``dt`` as a float, or a :class:`FractionalOperatorError` unless it is a finite number > 0 s."""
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
    check_order(alpha)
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
        self.dt = check_dt(dt)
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
            self._coefficients(check_dt(dt))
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
        t = self.dt if dt is None else check_dt(dt)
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


DEFAULT_ETA = 0.01


class PildInputError(ValueError):
    """A controller gain, error, measurement or dt was not a finite number in range."""


def finite_number(name: str, value: float, minimum: float | None = 0.0) -> float:
    """``value`` as a float, or a :class:`PildInputError` unless finite (and >= ``minimum`` when given)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise PildInputError(f"{name} must be a finite number, got {value!r}")
    if minimum is not None and value < minimum:
        raise PildInputError(f"{name} must be >= {minimum}, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class PildGains:
    """One loop's PI^λ-D parameters ρ = [K_p, K_i, λ, T_df] (eq. 30) and the filter constant η."""

    kp: float
    ki: float
    lam: float
    t_df: float
    eta: float = DEFAULT_ETA

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "t_df", "eta"):
            finite_number(name, getattr(self, name))
        if not (finite_number("lam", self.lam) < 2.0):
            raise PildInputError(f"lam must satisfy 0 <= lam < 2 (eq. 17), got {self.lam!r}")


class FilteredDerivative:
    """Backward-Euler T s / (τ s + 1), primed on the first sample (no kick)."""

    def __init__(self, gain: float, tau_s: float) -> None:
        """``gain`` T and filter time constant ``tau_s`` τ (η T_df in eq. 18)."""
        self.gain = gain
        self.tau_s = tau_s
        self.reset()

    def reset(self) -> None:
        """Forget the last sample and the filter output."""
        self._prev: float | None = None
        self._out = 0.0

    def step(self, x: float, dt: float) -> float:
        """Filtered derivative of ``x`` over ``dt`` (0 on the first sample)."""
        if self._prev is None:
            self._prev = x
        self._out = (self.tau_s * self._out + self.gain * (x - self._prev)) / (self.tau_s + dt)
        self._prev = x
        return self._out

    def step_rate(self, rate: float, dt: float) -> float:
        """The same filter fed with the derivative itself (a measured rate): T · rate through 1/(τ s + 1)."""
        self._out = (self.tau_s * self._out + self.gain * rate * dt) / (self.tau_s + dt)
        return self._out


def check_step_inputs(error: float, measurement: float, dt: float) -> None:
    """A :class:`PildInputError` unless error and measurement are finite and dt > 0."""
    finite_number("error", error, None)
    finite_number("measurement", measurement, None)
    if finite_number("dt", dt) <= 0.0:
        raise PildInputError(f"dt must be > 0 s, got {dt!r}")


class PiLambdaD:
    """Streaming PI^λ-D of eq. 17–18: ``step(error, measurement, dt) -> u``."""

    def __init__(
        self,
        gains: PildGains,
        dt: float = DEFAULT_SAMPLE_TIME_S,
        band_rad_s: tuple[float, float] = DEFAULT_BAND_RAD_S,
        oustaloup_n: int = DEFAULT_ORDER_N,
    ) -> None:
        """Build the 1/s^λ filter for ``dt`` (a different dt at ``step`` re-discretises it)."""
        self.gains = gains
        self.dt = dt
        self._integral = (
            OustaloupOperator(-gains.lam, dt=dt, band_rad_s=band_rad_s, n=oustaloup_n)
            if gains.lam > 0.0 and gains.ki > 0.0
            else None
        )
        self._derivative = FilteredDerivative(gains.t_df, gains.eta * gains.t_df)

    def reset(self) -> None:
        """Forget the fractional integral's memory and the derivative's last sample."""
        if self._integral is not None:
            self._integral.reset()
        self._derivative.reset()

    def step(
        self, error: float, measurement: float, dt: float | None = None, measurement_rate: float | None = None
    ) -> float:
        """One control sample from e = r − y and y; returns u (see the module docstring for units).

        With ``measurement_rate`` (ẏ measured, e.g. a velocity estimate) the derivative branch filters
        T_df ẏ instead of differencing y (the same C_D(s) y, without differencing the sensor noise).
        """
        h = self.dt if dt is None else dt
        check_step_inputs(error, measurement, h)
        g = self.gains
        if self._integral is not None:
            integral = self._integral.step(error, h)
        else:
            integral = error if g.lam == 0.0 else 0.0
        if measurement_rate is None:
            derivative = self._derivative.step(measurement, h)
        else:
            derivative = self._derivative.step_rate(finite_number("measurement_rate", measurement_rate, None), h)
        return g.kp * error + g.ki * integral - derivative


__all__ = [
    "DEFAULT_BAND_RAD_S",
    "DEFAULT_ETA",
    "DEFAULT_ORDER_N",
    "DEFAULT_SAMPLE_TIME_S",
    "DERIVATIVE_CORNER_FACTOR",
    "VALIDATED_BAND_RAD_S",
    "FilteredDerivative",
    "FractionalOperatorError",
    "OustaloupOperator",
    "PiLambdaD",
    "PildGains",
    "PildInputError",
    "Section",
    "check_dt",
    "check_order",
    "check_step_inputs",
    "finite_number",
    "oustaloup_sections",
    "oustaloup_zeros_poles",
    "split_order",
]
