"""Fit seed 002's LBMPC model (§III.A) to step-test data flown over MAVLink.

Seed 002 §III.A: the closed-loop attitude dynamics of each lateral axis are "a second-order torsional
inertia-spring-damper SISO system, with the commanded pitch/roll angle as input and the actual angle
as output ... determined from tests using step inputs": ``G(s) = n0 / (s^2 + d1 s + d0)``. The vertical
axis is a double integrator ``z+ = A_t z + B_z T + k_z`` with ``B_z = -K_T [dt^2/2, dt]`` and gravity
``k_z = g [dt^2/2, dt]`` as the affine term, i.e. ``a_down = g - K_T T``.

Both fits simulate the continuous model against the *commanded* input exactly as it was streamed
(zero-order hold between ticks, so the input need not be a perfect step and the sample times need not
be uniform) from the measured initial state of each window, and minimise the output error with
:func:`scipy.optimize.least_squares`:

* angle: parameters ``(n0, d1, d0)``, state ``[angle, angle rate]``;
* vertical: ``a_down = K_T (T_hover - T_lag) - c_drag v_down``, ``dT_lag/dt = (T_cmd - T_lag) / tau``,
  fitted on the vertical velocity. ``K_T`` and ``T_hover`` go into the model (``K_T T_hover`` is the
  affine term, ``= g`` for a thrust linear in the command); drag and the motor lag ``tau`` are nuisance
  parameters the paper's model does not have, fitted so that they do not bias ``K_T``.

Fit quality is the coefficient of determination R² and the residual RMS over all fitted samples.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.optimize

GRAVITY_M_S2 = 9.81  # seed 002 §III.A


class FitError(ValueError):
    """The data cannot be fitted (too few samples, inconsistent windows, solver failure)."""


@dataclass(frozen=True, slots=True)
class SecondOrderModel:
    """``G(s) = n0 / (s^2 + d1 s + d0)``: commanded angle -> angle (seed 002 §III.A)."""

    n0: float
    d1: float
    d0: float

    @property
    def natural_frequency_rad_s(self) -> float:
        """Natural frequency omega_n = sqrt(d0)."""
        return math.sqrt(self.d0) if self.d0 > 0 else math.nan

    @property
    def damping_ratio(self) -> float:
        """Damping ratio zeta = d1 / (2 omega_n)."""
        wn = self.natural_frequency_rad_s
        return self.d1 / (2.0 * wn) if wn > 0 else math.nan

    @property
    def dc_gain(self) -> float:
        """Steady-state angle per commanded angle, n0 / d0."""
        return self.n0 / self.d0 if self.d0 != 0 else math.nan

    def state_space(self) -> tuple[np.ndarray, np.ndarray]:
        """(A, B) on the state [angle, angle rate]."""
        return np.array([[0.0, 1.0], [-self.d0, -self.d1]]), np.array([[0.0], [self.n0]])

    def discrete(self, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Zero-order-hold (A_r, B_r) at ``dt_s``, as in seed 002's [A_t | B_l] lower block."""
        a, b = self.state_space()
        return _zoh(a, b, dt_s)


@dataclass(frozen=True, slots=True)
class ThrustModel:
    """Vertical model: ``a_down = K_T (T_hover - T_lag) - drag v_down``, first-order thrust lag."""

    k_t_m_s2: float
    hover_thrust_normalized: float
    drag_per_s: float = 0.0
    lag_s: float = 0.0

    @property
    def implied_gravity_m_s2(self) -> float:
        """K_T T_hover: the affine term; g when thrust is linear in the command."""
        return self.k_t_m_s2 * self.hover_thrust_normalized

    def state_space(self) -> tuple[np.ndarray, np.ndarray]:
        """(A, B) on the state [v_down, T_lag] with inputs [T_cmd, 1]."""
        k, tau = self.k_t_m_s2, max(self.lag_s, 1e-4)
        a = np.array([[-self.drag_per_s, -k], [0.0, -1.0 / tau]])
        b = np.array([[0.0, k * self.hover_thrust_normalized], [1.0 / tau, 0.0]])
        return a, b


def _as_array(name: str, values: Sequence[float] | np.ndarray) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 1 or not np.all(np.isfinite(arr)):
        raise FitError(f"{name} must be a 1-D array of finite numbers")
    return arr


@dataclass(frozen=True, slots=True)
class InputOutputWindow:
    """One excitation: commands (each held until the next) and measurements on the vehicle's clock.

    Attributes:
        command_time_s: When each command took effect (increasing); the first is at or before the
            first measurement.
        command: Commanded angle (rad) or normalized thrust.
        measured_time_s: Measurement times (increasing); the first one is the initial state's.
        measured: Measured angle (rad) or vertical velocity (m/s, down).
        initial_rate: Angle rate (rad/s) at the first measurement (angle windows only).
    """

    command_time_s: np.ndarray = field(repr=False)
    command: np.ndarray = field(repr=False)
    measured_time_s: np.ndarray = field(repr=False)
    measured: np.ndarray = field(repr=False)
    initial_rate: float = 0.0

    def __post_init__(self) -> None:
        for name in ("command_time_s", "command", "measured_time_s", "measured"):
            object.__setattr__(self, name, _as_array(name, getattr(self, name)))
        if len(self.command_time_s) != len(self.command) or len(self.measured_time_s) != len(self.measured):
            raise FitError("every time stamp needs a value (command/measured lengths differ)")
        if len(self.measured) < 3 or len(self.command) < 1:
            raise FitError(f"a window needs >= 3 measurements and a command, got {len(self.measured)}")
        if np.any(np.diff(self.command_time_s) <= 0) or np.any(np.diff(self.measured_time_s) < 0):
            raise FitError("window time stamps must increase")
        if self.command_time_s[0] > self.measured_time_s[0] + 1e-9:
            raise FitError("the first command must be in effect at the first measurement")
        if not math.isfinite(self.initial_rate):
            raise FitError("initial_rate must be finite")


@dataclass(frozen=True, slots=True)
class FitQuality:
    """How well a model explains the data: R² and residual RMS (angle: rad, vertical: m/s)."""

    r_squared: float
    residual_rms: float
    samples: int
    windows: int


@dataclass(frozen=True, slots=True)
class AngleFit:
    """A fitted G(s) and its quality."""

    model: SecondOrderModel
    quality: FitQuality


@dataclass(frozen=True, slots=True)
class ThrustFit:
    """A fitted vertical model and its quality (on the vertical velocity)."""

    model: ThrustModel
    quality: FitQuality


def _zoh(a: np.ndarray, b: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = a, b
    e = scipy.linalg.expm(block * dt_s)
    return e[:n, :n], e[:n, n:]


def simulate_linear(
    a: np.ndarray, b: np.ndarray, x0: np.ndarray, window: InputOutputWindow, inputs: Callable[[float], np.ndarray]
) -> np.ndarray:
    """First state of ``x' = A x + B u`` at the window's measurement times, u held between commands.

    ``inputs(command)`` is the input vector for a command value. A measurement at the same instant as
    a command sees the state before that command acts (the command is computed from it).
    """
    t_u, t_y = window.command_time_s, window.measured_time_s
    cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    out = np.empty(len(t_y))
    x = np.array(x0, dtype=float)
    t = float(t_y[0])
    i = int(np.searchsorted(t_u, t + 1e-9, side="right")) - 1
    u = inputs(float(window.command[i]))
    j = 0
    while j < len(t_y):
        t_next_u = float(t_u[i + 1]) if i + 1 < len(t_u) else math.inf
        t_next = min(float(t_y[j]), t_next_u)
        dt = t_next - t
        if dt > 0.0:
            key = round(dt * 1e6)
            if key not in cache:
                cache[key] = _zoh(a, b, key * 1e-6)
            ad, bd = cache[key]
            x = ad @ x + bd @ u
            t = t_next
        if t_y[j] <= t_next_u:
            out[j] = x[0]
            j += 1
        else:
            i += 1
            u = inputs(float(window.command[i]))
    return out


def simulate_angle(model: SecondOrderModel, window: InputOutputWindow) -> np.ndarray:
    """G(s)'s angle at the window's measurement times from its measured initial angle and rate."""
    a, b = model.state_space()
    x0 = np.array([window.measured[0], window.initial_rate])
    return simulate_linear(a, b, x0, window, lambda c: np.array([c]))


def simulate_vertical(
    model: ThrustModel, window: InputOutputWindow, initial_velocity: float | None = None
) -> np.ndarray:
    """Vertical velocity (down) at the measurement times, from the first measured one unless given.

    The lagged thrust starts at the command in effect just before the first measurement (settled).
    """
    a, b = model.state_space()
    i0 = max(int(np.searchsorted(window.command_time_s, window.measured_time_s[0] - 1e-9, side="right")) - 1, 0)
    v0 = window.measured[0] if initial_velocity is None else initial_velocity
    x0 = np.array([v0, window.command[i0]])
    return simulate_linear(a, b, x0, window, lambda c: np.array([c, 1.0]))


def _quality(residual: np.ndarray, measured: np.ndarray, windows: int) -> FitQuality:
    ss_res = float(residual @ residual)
    centred = measured - measured.mean()
    ss_tot = float(centred @ centred)
    r2 = 1.0 - ss_res / ss_tot if ss_tot > 0 else math.nan
    return FitQuality(r2, math.sqrt(ss_res / len(residual)), len(residual), windows)


def _check(windows: Sequence[InputOutputWindow], what: str) -> np.ndarray:
    if not windows:
        raise FitError(f"no {what} windows to fit")
    return np.concatenate([w.measured for w in windows])


def angle_residual(model: SecondOrderModel, windows: Sequence[InputOutputWindow]) -> np.ndarray:
    """Simulated minus measured angle over all windows (rad)."""
    return np.concatenate([simulate_angle(model, w) - w.measured for w in windows])


def fit_angle(
    windows: Sequence[InputOutputWindow], *, initial_frequencies_rad_s: Sequence[float] = (4.0, 10.0, 25.0)
) -> AngleFit:
    """Least-squares ``(n0, d1, d0)`` on the angle step responses (multi-start in omega_n).

    Parameters are fitted as logarithms so that they stay positive and well scaled.
    """
    measured = _check(windows, "angle")

    def residual(p: np.ndarray) -> np.ndarray:
        n0, d1, d0 = np.exp(p)
        return angle_residual(SecondOrderModel(float(n0), float(d1), float(d0)), windows)

    best: scipy.optimize.OptimizeResult | None = None
    for wn in initial_frequencies_rad_s:
        start = np.log([wn * wn, 1.6 * wn, wn * wn])  # zeta 0.8, unit DC gain
        try:
            result = scipy.optimize.least_squares(residual, start, bounds=(np.log(1e-3), np.log(1e6)), x_scale=1.0)
        except (ValueError, np.linalg.LinAlgError) as exc:
            raise FitError(f"angle fit failed: {exc}") from exc
        if best is None or result.cost < best.cost:
            best = result
    assert best is not None
    n0, d1, d0 = (float(v) for v in np.exp(best.x))
    model = SecondOrderModel(n0, d1, d0)
    return AngleFit(model, _quality(angle_residual(model, windows), measured, len(windows)))


def vertical_residual(
    model: ThrustModel, windows: Sequence[InputOutputWindow], initial_velocities: Sequence[float] | None = None
) -> np.ndarray:
    """Simulated minus measured vertical velocity over all windows (m/s)."""
    v0s: Sequence[float | None] = [None] * len(windows) if initial_velocities is None else initial_velocities
    return np.concatenate([simulate_vertical(model, w, v0) - w.measured for w, v0 in zip(windows, v0s, strict=True)])


def fit_thrust(windows: Sequence[InputOutputWindow]) -> ThrustFit:
    """Least-squares ``(K_T, T_hover)`` (with drag and lag as nuisance parameters) on thrust steps.

    Each window's initial velocity is estimated too: with little drag the velocity integrates, so one
    noisy first sample would offset the whole window.
    """
    measured = _check(windows, "thrust")
    commands = np.concatenate([w.command for w in windows])
    if np.ptp(commands) < 1e-3:
        raise FitError("the thrust windows hold one thrust: K_T and the hover thrust are not identifiable")
    hover0 = float(np.clip(np.median(commands), 0.05, 0.95))

    n = len(windows)
    v_measured = np.array([w.measured[0] for w in windows])

    def model_of(p: np.ndarray) -> ThrustModel:
        return ThrustModel(float(np.exp(p[0])), float(p[1]), float(p[2]), float(np.exp(p[3])))

    def residual(p: np.ndarray) -> np.ndarray:
        return vertical_residual(model_of(p), windows, list(v_measured + p[4:]))

    start = np.concatenate([[math.log(GRAVITY_M_S2 / hover0), hover0, 0.3, math.log(0.05)], np.zeros(n)])
    lower = np.concatenate([[math.log(0.5), 0.01, 0.0, math.log(1e-3)], np.full(n, -0.5)])
    upper = np.concatenate([[math.log(500.0), 0.99, 20.0, math.log(0.5)], np.full(n, 0.5)])
    scale = np.concatenate([[1.0, 0.1, 1.0, 1.0], np.full(n, 0.01)])
    try:
        result = scipy.optimize.least_squares(residual, start, bounds=(lower, upper), x_scale=scale)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise FitError(f"thrust fit failed: {exc}") from exc
    model = model_of(result.x)
    return ThrustFit(model, _quality(residual(result.x), measured, n))


def angle_rms_rad(model: SecondOrderModel, windows: Sequence[InputOutputWindow]) -> float:
    """RMS angle error (rad) of ``model`` on windows it was not fitted on (validation)."""
    _check(windows, "validation")
    r = angle_residual(model, windows)
    return float(np.sqrt(np.mean(r * r)))


def vertical_rms_m_s(model: ThrustModel, windows: Sequence[InputOutputWindow]) -> float:
    """RMS vertical-velocity error (m/s) of ``model`` on windows it was not fitted on."""
    _check(windows, "validation")
    r = vertical_residual(model, windows)
    return float(np.sqrt(np.mean(r * r)))


__all__ = [
    "GRAVITY_M_S2",
    "AngleFit",
    "FitError",
    "FitQuality",
    "InputOutputWindow",
    "SecondOrderModel",
    "ThrustFit",
    "ThrustModel",
    "angle_residual",
    "angle_rms_rad",
    "fit_angle",
    "fit_thrust",
    "simulate_angle",
    "simulate_linear",
    "simulate_vertical",
    "vertical_residual",
    "vertical_rms_m_s",
]
