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

from dataclasses import dataclass

from mavlink_bridge.fractional import (
    DEFAULT_ETA,
    DEFAULT_SAMPLE_TIME_S,
    FilteredDerivative,
    PiLambdaD,
    PildGains,
    PildInputError,
    check_step_inputs,
    finite_number,
)

LOOPS = ("x", "y", "z", "roll", "pitch", "yaw")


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
            finite_number(name, getattr(self, name))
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


class IntegerPid:
    """Streaming integer PID / PD on the error: ``step(error, measurement, dt) -> u``."""

    def __init__(self, gains: PidGains, dt: float = DEFAULT_SAMPLE_TIME_S) -> None:
        """The derivative acts on the error (default) or, with ``derivative_on="measurement"``, on −y."""
        self.gains = gains
        self.dt = dt
        self._derivative = FilteredDerivative(gains.kd, gains.eta * gains.kd)
        self.reset()

    def reset(self) -> None:
        """Zero the integral and the derivative filter."""
        self._integral = 0.0
        self._prev_error = 0.0
        self._derivative.reset()

    def step(self, error: float, measurement: float, dt: float | None = None, rate: float | None = None) -> float:
        """One control sample; returns u.

        ``rate``, when given, is the measured derivative of what the derivative acts on (ė for ``"error"``,
        ẏ for ``"measurement"``): it is filtered instead of differencing the samples.
        """
        h = self.dt if dt is None else dt
        check_step_inputs(error, measurement, h)
        g = self.gains
        self._integral += 0.5 * h * (error + self._prev_error)
        self._prev_error = error
        signal = error if g.derivative_on == "error" else measurement
        if rate is None:
            derivative = self._derivative.step(signal, h)
        else:
            derivative = self._derivative.step_rate(finite_number("rate", rate, None), h)
        sign = 1.0 if g.derivative_on == "error" else -1.0
        return g.kp * error + g.ki * self._integral + sign * derivative


__all__ = [
    "DEFAULT_ETA",
    "DERIVATIVE_INPUTS",
    "LOOPS",
    "PAPER_TABLE2",
    "IntegerPid",
    "PiLambdaD",
    "PidGains",
    "PildGains",
    "PildInputError",
]
