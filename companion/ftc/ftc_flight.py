"""Closed-loop Qball-X4 flights of seed 004 §4.1-4.4: a controller split into its companion and onboard parts.

The split mirrors where each part runs in this stack: the *position part* (``outer``: position → attitude
setpoint + collective thrust, what SET_ATTITUDE_TARGET carries) at the companion's setpoint rate
(``outer_rate_hz``, 50 Hz), the *attitude part* (``inner``: attitude setpoint → torques) at the vehicle's 200 Hz
(§4: "run on-board with a frequency of 200 Hz"), then the eq. 8 inverse to rotor thrusts, PWM u = T / K clipped to
[0, u_max] (T_max = 8 N, §4.6). The plant is :class:`companion.ftc.qball_model.QballModel` with the α fault of
eq. 65 stepping in at ``fault_time_s``; the measurement carries :class:`companion.ftc.qball_sim.SensorNoise`.
The FDD (:mod:`companion.ftc.fdd`) runs at the companion's rate on the measurements and the PWM applied over
the period (its mean: the inner loop changes it 4 times per FDD period, which a held sample would not model);
controllers that schedule on it read ``fdd.alpha_reported()``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from companion.ftc.fdd import FddConfig, FddReport, QballFdd
from companion.ftc.qball_model import QballModel, QballParams, check_alpha
from companion.ftc.qball_sim import SensorNoise
from companion.ftc.references import Sample


@dataclass(frozen=True, slots=True)
class AttitudeSetpoint:
    """What the companion sends: collective thrust u_z [N] and Euler angles (θ pitch, φ roll, ψ yaw) [rad]."""

    thrust_n: float
    angles_rad: np.ndarray


class FtcController(Protocol):
    """A §3 controller: position part (companion) and attitude part (onboard)."""

    def outer(self, t: float, y: np.ndarray, ref: Sample, alpha_hat: np.ndarray, dt: float) -> AttitudeSetpoint:
        """Position part from the measurement ``y`` (12) and the reference."""
        ...

    def inner(self, t: float, y: np.ndarray, sp: AttitudeSetpoint, alpha_hat: np.ndarray, dt: float) -> np.ndarray:
        """Attitude part: [u_z, u_θ, u_φ, u_ψ] (N, N m)."""
        ...


@dataclass(frozen=True)
class FlightRecord:
    """One flight, sampled at the inner rate."""

    t_s: np.ndarray
    position_m: np.ndarray
    reference_m: np.ndarray
    angles_rad: np.ndarray
    pwm: np.ndarray
    saturated: np.ndarray
    alpha_true: np.ndarray
    alpha_hat: np.ndarray
    fdd: FddReport
    fault_time_s: float
    diverged: bool


@dataclass(frozen=True, slots=True)
class FlightSetup:
    """Timing, fault and noise of one flight."""

    duration_s: float
    fault_time_s: float
    alpha_after: tuple[float, float, float, float]
    inner_rate_hz: float = 200.0
    outer_rate_hz: float = 50.0
    fdd: FddConfig = field(default_factory=FddConfig)
    noise: SensorNoise = field(default_factory=SensorNoise)
    start_m: tuple[float, float, float] | None = None


def fly(
    params: QballParams,
    controller: FtcController,
    reference: Callable[[float], Sample],
    setup: FlightSetup,
    seed: int,
) -> FlightRecord:
    """Fly ``controller`` on ``reference``; α steps to ``setup.alpha_after`` at ``setup.fault_time_s``."""
    after = check_alpha(setup.alpha_after)
    model = QballModel(params)
    rng = np.random.default_rng(seed)
    sigma = setup.noise.sigma_vector()
    dt = 1.0 / setup.inner_rate_hz
    ratio = max(1, int(round(setup.inner_rate_hz / setup.outer_rate_hz)))
    dt_outer = dt * ratio
    fdd = QballFdd(params, dt_outer, setup.fdd)
    n = int(round(setup.duration_s / dt))
    start = setup.start_m if setup.start_m is not None else tuple(reference(0.0)[0])
    x = model.hover_state(start)  # type: ignore[arg-type]
    if setup.start_m is None:
        x[6:9] = reference(0.0)[1]  # on the reference, at its speed
    alloc, gain, umax = params.allocation(), params.motor_gain_n, params.max_pwm
    rec_pos, rec_ref, rec_ang = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
    rec_pwm, rec_sat = np.zeros((n, 4)), np.zeros(n, dtype=bool)
    rec_a, rec_ah = np.zeros((n, 4)), np.zeros((n, 4))
    sp = AttitudeSetpoint(params.mass_kg * params.gravity_m_s2, np.zeros(3))
    pwm = np.full(4, params.hover_thrust_per_rotor_n / gain)
    y_fdd_prev: np.ndarray | None = None
    pwm_sum, pwm_count = np.zeros(4), 0
    diverged = False
    for k in range(n):
        t = k * dt
        y = x[:12] + sigma * rng.standard_normal(12)
        ref = reference(t)
        if k % ratio == 0:
            if y_fdd_prev is not None and pwm_count:
                fdd.update(t, y_fdd_prev, pwm_sum / pwm_count, y)
            y_fdd_prev, pwm_sum, pwm_count = y, np.zeros(4), 0
            sp = controller.outer(t, y, ref, fdd.alpha_reported(), dt_outer)
        alpha_hat = fdd.alpha_reported()
        wrench = controller.inner(t, y, sp, alpha_hat, dt)
        thrust = alloc @ wrench
        raw = thrust / gain
        pwm = np.clip(raw, 0.0, umax)
        a = after if t >= setup.fault_time_s else np.ones(4)
        rec_pos[k], rec_ref[k], rec_ang[k] = x[0:3], ref[0], x[3:6]
        rec_pwm[k], rec_sat[k], rec_a[k], rec_ah[k] = pwm, bool(np.any(raw >= umax) or np.any(raw <= 0.0)), a, alpha_hat
        pwm_sum, pwm_count = pwm_sum + pwm, pwm_count + 1
        x = model.step(x, pwm, a, dt, substeps=1)
        if not np.all(np.isfinite(x)) or abs(x[2]) > 100.0 or np.any(np.abs(x[3:5]) > 1.5):
            diverged = True
            rec_pos[k + 1 :] = np.nan
            break
    return FlightRecord(
        np.arange(n) * dt,
        rec_pos,
        rec_ref,
        rec_ang,
        rec_pwm,
        rec_sat,
        rec_a,
        rec_ah,
        fdd.report,
        setup.fault_time_s,
        diverged,
    )


__all__ = ["AttitudeSetpoint", "FlightRecord", "FlightSetup", "FtcController", "fly"]
