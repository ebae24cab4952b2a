"""Validation of the discrete s^α (:mod:`.operator`) against the closed forms.

* Frequency response: |(jω)^α| = ω^α at phase απ/2; the error is the largest |gain error| [dB] and
  |phase error| [deg] over a log grid of the stated band.
* Step response: L^{-1}{s^α / s} = t^−α / Γ(1 − α) for 0 < α < 1 (a fractional derivative of the unit
  step), and t^λ / Γ(1 + λ) for the integral s^−λ, 0 < λ < 2 (Podlubny 1999, eq. 2.118 with the
  Riemann–Liouville power rule). The error is the largest relative error over t ∈ [t_min, t_max], a
  window inside the band (t_min ≈ 1/ω of the upper edge, t_max well below 1/ω_b).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.controllers.fractional.operator import (
    DEFAULT_SAMPLE_TIME_S,
    VALIDATED_BAND_RAD_S,
    GrunwaldLetnikovOperator,
    OustaloupOperator,
)

STEP_WINDOW_S = (0.2, 100.0)


@dataclass(frozen=True)
class OperatorError:
    """Worst-case errors of one discrete s^α against the closed forms."""

    alpha: float
    band_rad_s: tuple[float, float]
    gain_error_db: float
    phase_error_deg: float
    step_window_s: tuple[float, float]
    step_relative_error: float  # nan when α has no closed-form step check (1 <= α < 2)

    def line(self) -> str:
        """One line for test and benchmark output."""
        step = (
            f"step rel. error {self.step_relative_error:.2e} over t in [{self.step_window_s[0]:g}, "
            f"{self.step_window_s[1]:g}] s"
            if math.isfinite(self.step_relative_error)
            else "no closed-form step check"
        )
        return (
            f"s^{self.alpha:+.3f}: band [{self.band_rad_s[0]:g}, {self.band_rad_s[1]:g}] rad/s: "
            f"gain error {self.gain_error_db:.3f} dB, phase error {self.phase_error_deg:.3f} deg; {step}"
        )


def closed_form_step(alpha: float, t_s: np.ndarray) -> np.ndarray:
    """Step response of s^α: t^−α/Γ(1−α) (0 < α < 1) or t^λ/Γ(1+λ) for α = −λ, 0 < λ < 2."""
    if not (0.0 < alpha < 1.0 or -2.0 < alpha < 0.0):
        raise ValueError(f"closed-form step response needs 0 < alpha < 1 or -2 < alpha < 0, got {alpha}")
    return np.asarray(t_s, dtype=float) ** (-alpha) / math.gamma(1.0 - alpha)


def frequency_error(response: np.ndarray, omega_rad_s: np.ndarray, alpha: float) -> tuple[float, float]:
    """Largest |gain error| [dB] and |phase error| [deg] of a response against (jω)^α."""
    gain_db = 20.0 * np.log10(np.abs(response) / omega_rad_s**alpha)
    phase_deg = np.degrees(np.angle(response * np.exp(-1j * alpha * math.pi / 2.0)))
    return float(np.max(np.abs(gain_db))), float(np.max(np.abs(phase_deg)))


def step_response(op: OustaloupOperator | GrunwaldLetnikovOperator, duration_s: float, dt: float) -> np.ndarray:
    """Output of the streaming operator to a unit step applied at t = 0 (samples at t = 0, dt, 2dt, ...)."""
    op.reset()
    n = int(round(duration_s / dt)) + 1
    return np.array([op.step(1.0) for _ in range(n)])


def step_error(
    op: OustaloupOperator | GrunwaldLetnikovOperator,
    alpha: float,
    window_s: tuple[float, float] = STEP_WINDOW_S,
    dt: float = DEFAULT_SAMPLE_TIME_S,
) -> float:
    """Largest relative error of the streaming step response against the closed form over ``window_s``."""
    y = step_response(op, window_s[1], dt)
    t = np.arange(y.size) * dt
    mask = (t >= window_s[0]) & (t <= window_s[1])
    exact = closed_form_step(alpha, t[mask])
    return float(np.max(np.abs(y[mask] / exact - 1.0)))


def validate_oustaloup(
    alpha: float,
    dt: float = DEFAULT_SAMPLE_TIME_S,
    band_rad_s: tuple[float, float] = VALIDATED_BAND_RAD_S,
    window_s: tuple[float, float] = STEP_WINDOW_S,
) -> OperatorError:
    """Errors of the default :class:`OustaloupOperator` for s^α over the stated band and step window."""
    op = OustaloupOperator(alpha, dt=dt)
    omega = np.logspace(math.log10(band_rad_s[0]), math.log10(band_rad_s[1]), 400)
    gain_db, phase_deg = frequency_error(op.frequency_response(omega), omega, alpha)
    has_step = 0.0 < alpha < 1.0 or -2.0 < alpha < 0.0
    step = step_error(op, alpha, window_s, dt) if has_step else math.nan
    return OperatorError(alpha, band_rad_s, gain_db, phase_deg, window_s, step)


def validate_grunwald_letnikov(
    alpha: float,
    dt: float = DEFAULT_SAMPLE_TIME_S,
    memory: int = 24000,
    band_rad_s: tuple[float, float] = (0.1, 30.0),
    window_s: tuple[float, float] = STEP_WINDOW_S,
) -> OperatorError:
    """Errors of :class:`GrunwaldLetnikovOperator` (memory ``memory`` samples) for s^α."""
    op = GrunwaldLetnikovOperator(alpha, dt=dt, memory=memory)
    omega = np.logspace(math.log10(band_rad_s[0]), math.log10(band_rad_s[1]), 200)
    gain_db, phase_deg = frequency_error(op.frequency_response(omega), omega, alpha)
    has_step = 0.0 < alpha < 1.0 or -2.0 < alpha < 0.0
    step = step_error(op, alpha, window_s, dt) if has_step else math.nan
    return OperatorError(alpha, band_rad_s, gain_db, phase_deg, window_s, step)


VALIDATION_ORDERS = (0.124, 0.5, 0.9, 1.5, -0.124, -0.5, -0.9, -1.5)


def validation_table(orders: tuple[float, ...] = VALIDATION_ORDERS) -> list[OperatorError]:
    """Oustaloup errors for the orders the loops use (λ ≈ 0.12) and across 0 < |α| < 2."""
    return [validate_oustaloup(a) for a in orders]
