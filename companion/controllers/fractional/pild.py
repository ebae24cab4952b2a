"""PI^λ-D (seed 001, Fig. 3, eq. 16–20) and the integer PD / PID baselines, as streaming controllers.

PI^λ-D, as the paper draws it::

    u = C_PI^λ(s) e − C_D(s) y,    C_PI^λ = K_p + K_i / s^λ   (eq. 17),    C_D = T_df s / (η T_df s + 1)   (eq. 18)

with e = r − y: the fractional PI acts on the error, the derivative on the measured output only (no
derivative kick on a setpoint step). 1/s^λ is the streaming Oustaloup filter of :mod:`.operator`
(λ = 0 makes it the constant K_i); the derivative filter is discretised by backward Euler,
d_k = (η T_df d_{k−1} + T_df (y_k − y_{k−1})) / (η T_df + dt), whose pole (η T_df)/(η T_df + dt) lies in
[0, 1) for any η T_df (Tustin's would sit near −1 and ring when η T_df ≪ dt, as on the attitude loops).

The baselines ([reading]: the paper says only "integer-order PD and PID", tuned by the same GA): the
textbook parallel form on the error, u = K_p e + K_i ∫e dt + K_d s/(η_d s + 1) e, the integral by the
trapezoidal rule, the derivative filtered as above with η_d = η · K_d; PD is K_i = 0. The variant with the
derivative on the measurement (``derivative_on="measurement"``, the λ = 1 / K_i = 0 special cases of
PI^λ-D's own structure) is there to show how much of the comparison the baseline's structure decides.

Table 2 defaults (paper) and the choices made here (reading):

============  =======  =======  =======  =======  ==========================================================
loop          K_p      K_i      λ        T_df     source
============  =======  =======  =======  =======  ==========================================================
z             4.002    0.062    0.124    0.832    [paper] Table 2
x             3.959    0.055    0.120    1.225    [paper] Table 2
y             3.959    0.055    0.120    1.225    [paper] Table 2
roll          0.026    0.001    0.129    0.001    [paper] Table 2
pitch         0.039    0.001    0.121    0.002    [paper] Table 2
yaw           0.028    0.001    0.121    0.003    [paper] Table 2
η (all)       0.01                                [reading] "significantly minimal, assumed zero" (§III-C)
============  =======  =======  =======  =======  ==========================================================

Units: position loops take metres and return the plant input of eq. 32 (x, y: attitude angle in rad;
z: thrust in N); attitude loops take rad and return torque in N m. ``step`` raises
:class:`PildInputError` on a non-finite input or dt: the loop that owns the controller decides the safe
setpoint (no silent pass).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.controllers.fractional.operator import (
    DEFAULT_BAND_RAD_S,
    DEFAULT_ORDER_N,
    DEFAULT_SAMPLE_TIME_S,
    OustaloupOperator,
)

LOOPS = ("x", "y", "z", "roll", "pitch", "yaw")
DEFAULT_ETA = 0.01


class PildInputError(ValueError):
    """A controller gain, error, measurement or dt was not a finite number in range."""


def _finite(name: str, value: float, minimum: float | None = 0.0) -> float:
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
            _finite(name, getattr(self, name))
        if not (_finite("lam", self.lam) < 2.0):
            raise PildInputError(f"lam must satisfy 0 <= lam < 2 (eq. 17), got {self.lam!r}")


DERIVATIVE_INPUTS = ("error", "measurement")


@dataclass(frozen=True)
class PidGains:
    """One loop's integer PID (K_i = 0: PD), derivative filter η_d = η K_d on the error or the measurement."""

    kp: float
    ki: float
    kd: float
    eta: float = DEFAULT_ETA
    derivative_on: str = "error"

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd", "eta"):
            _finite(name, getattr(self, name))
        if self.derivative_on not in DERIVATIVE_INPUTS:
            raise PildInputError(f"derivative_on must be one of {DERIVATIVE_INPUTS}, got {self.derivative_on!r}")


PAPER_TABLE2: dict[str, PildGains] = {
    "z": PildGains(4.002, 0.062, 0.124, 0.832),
    "x": PildGains(3.959, 0.055, 0.120, 1.225),
    "y": PildGains(3.959, 0.055, 0.120, 1.225),
    "roll": PildGains(0.026, 0.001, 0.129, 0.001),
    "pitch": PildGains(0.039, 0.001, 0.121, 0.002),
    "yaw": PildGains(0.028, 0.001, 0.121, 0.003),
}


class _FilteredDerivative:
    """Backward-Euler T s / (τ s + 1), primed on the first sample (no kick)."""

    def __init__(self, gain: float, tau_s: float) -> None:
        self.gain = gain
        self.tau_s = tau_s
        self.reset()

    def reset(self) -> None:
        self._prev: float | None = None
        self._out = 0.0

    def step(self, x: float, dt: float) -> float:
        if self._prev is None:
            self._prev = x
        self._out = (self.tau_s * self._out + self.gain * (x - self._prev)) / (self.tau_s + dt)
        self._prev = x
        return self._out


def _check_step(error: float, measurement: float, dt: float) -> None:
    _finite("error", error, None)
    _finite("measurement", measurement, None)
    if _finite("dt", dt) <= 0.0:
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
        self._derivative = _FilteredDerivative(gains.t_df, gains.eta * gains.t_df)

    def reset(self) -> None:
        """Forget the fractional integral's memory and the derivative's last sample."""
        if self._integral is not None:
            self._integral.reset()
        self._derivative.reset()

    def step(self, error: float, measurement: float, dt: float | None = None) -> float:
        """One control sample from e = r − y and y; returns u (see the module docstring for units)."""
        h = self.dt if dt is None else dt
        _check_step(error, measurement, h)
        g = self.gains
        if self._integral is not None:
            integral = self._integral.step(error, h)
        else:
            integral = error if g.lam == 0.0 else 0.0
        return g.kp * error + g.ki * integral - self._derivative.step(measurement, h)


class IntegerPid:
    """Streaming integer PID / PD on the error: ``step(error, measurement, dt) -> u``."""

    def __init__(self, gains: PidGains, dt: float = DEFAULT_SAMPLE_TIME_S) -> None:
        """The derivative acts on the error (default) or, with ``derivative_on="measurement"``, on −y."""
        self.gains = gains
        self.dt = dt
        self._derivative = _FilteredDerivative(gains.kd, gains.eta * gains.kd)
        self.reset()

    def reset(self) -> None:
        """Zero the integral and the derivative filter."""
        self._integral = 0.0
        self._prev_error = 0.0
        self._derivative.reset()

    def step(self, error: float, measurement: float, dt: float | None = None) -> float:
        """One control sample; returns u."""
        h = self.dt if dt is None else dt
        _check_step(error, measurement, h)
        g = self.gains
        self._integral += 0.5 * h * (error + self._prev_error)
        self._prev_error = error
        if g.derivative_on == "error":
            return g.kp * error + g.ki * self._integral + self._derivative.step(error, h)
        return g.kp * error + g.ki * self._integral - self._derivative.step(measurement, h)
