"""Closed-loop Qball-X4 runs on the §2 model to generate data with known α (for the MHE and FT-MPC tests).

:class:`HoverPd` is a plain cascaded PD (position → attitude → rotor thrusts through the eq. 8 inverse),
the kind of fault-free baseline the chapter's GS-PID starts from (§3.1); with ``alpha_hat`` it divides
each rotor's thrust by the estimated effectiveness (command T_i / α̂_i, the eq. 65 compensation).
:func:`simulate` flies it with a timed α step and returns measurements with Gaussian sensor noise.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from companion.ftc.qball_model import QballModel, QballParams


@dataclass(frozen=True, slots=True)
class SensorNoise:
    """1-σ sensor noise ([chosen]: OptiTrack-grade position/velocity, MEMS gyro and attitude filter)."""

    position_m: float = 0.002
    angle_rad: float = 0.003
    velocity_m_s: float = 0.01
    rate_rad_s: float = 0.01

    def sigma_vector(self) -> np.ndarray:
        """σ for the 12 rigid-body states [pos, angles, vel, rates]."""
        return np.repeat([self.position_m, self.angle_rad, self.velocity_m_s, self.rate_rad_s], 3)


class HoverPd:
    """Cascaded PD to a position setpoint; output PWM clipped to [0, u_max]."""

    def __init__(self, params: QballParams, kp_pos: float = 1.5, kd_pos: float = 2.0, kp_att: float = 30.0) -> None:
        self.p = params
        self.kp_pos, self.kd_pos = kp_pos, kd_pos
        self.kp_att, self.kd_att = kp_att, 2.0 * 0.8 * np.sqrt(kp_att)
        self._alloc = params.allocation()

    def pwm(self, state: np.ndarray, target_m: np.ndarray, alpha_hat: np.ndarray | None = None) -> np.ndarray:
        """PWM for the measured rigid-body ``state`` (12 entries or more) and ``target_m`` = [x, y, z]."""
        p, g = self.p, self.p.gravity_m_s2
        acc = self.kp_pos * (target_m - state[0:3]) - self.kd_pos * state[6:9]
        acc = np.clip(acc, -4.0, 4.0)
        th_d, ph_d = np.clip(acc[0] / g, -0.3, 0.3), np.clip(-acc[1] / g, -0.3, 0.3)
        th, ph, ps = state[3], state[4], state[5]
        uz = p.mass_kg * (g + acc[2]) / max(np.cos(th) * np.cos(ph), 0.5)
        jx, jy, jz = p.inertia_kg_m2
        u_th = jx * (self.kp_att * (th_d - th) - self.kd_att * state[9])
        u_ph = jy * (self.kp_att * (ph_d - ph) - self.kd_att * state[10])
        u_ps = jz * (0.5 * self.kp_att * (0.0 - ps) - self.kd_att * state[11])
        thrust = self._alloc @ np.array([uz, u_th, u_ph, u_ps])
        if alpha_hat is not None:
            thrust = thrust / np.maximum(alpha_hat, 0.2)
        return np.asarray(np.clip(thrust / p.motor_gain_n, 0.0, p.max_pwm))


@dataclass(frozen=True)
class SimRecord:
    """One closed-loop run: true states, noisy measurements, applied PWM and true α, per step."""

    t_s: np.ndarray
    states: np.ndarray
    measurements: np.ndarray
    pwm: np.ndarray
    alpha: np.ndarray


Controller = Callable[[np.ndarray, int], np.ndarray]
"""(measurement (12,), step index) -> PWM (4,)."""


def simulate(
    params: QballParams,
    controller: Controller,
    *,
    duration_s: float,
    dt_s: float = 0.02,
    fault_time_s: float = 5.0,
    alpha_after: tuple[float, float, float, float] = (0.9, 0.7, 0.8, 1.0),
    start_m: tuple[float, float, float] = (2.0, 3.0, 4.0),
    noise: SensorNoise | None = None,
    seed: int = 0,
    on_step: Callable[[int, np.ndarray, np.ndarray], None] | None = None,
) -> SimRecord:
    """Fly ``controller`` for ``duration_s``; α steps from 1 to ``alpha_after`` at ``fault_time_s``.

    ``on_step(k, measurement, pwm_applied_before)`` runs first at each step (an estimator hook).
    """
    model = QballModel(params)
    rng = np.random.default_rng(seed)
    sigma = (noise or SensorNoise()).sigma_vector()
    n = int(round(duration_s / dt_s))
    x = model.hover_state(start_m)
    states, meas, pwms, alphas = (np.zeros((n, 16)), np.zeros((n, 12)), np.zeros((n, 4)), np.zeros((n, 4)))
    u_prev = np.full(4, params.hover_thrust_per_rotor_n / params.motor_gain_n)
    after = np.asarray(alpha_after, dtype=float)
    for k in range(n):
        t = k * dt_s
        y = x[:12] + sigma * rng.standard_normal(12)
        if on_step is not None:
            on_step(k, y, u_prev)
        u = np.clip(controller(y, k), 0.0, params.max_pwm)
        a = after if t >= fault_time_s else np.ones(4)
        states[k], meas[k], pwms[k], alphas[k] = x, y, u, a
        x = model.step(x, u, a, dt_s)
        u_prev = u
    return SimRecord(np.arange(n) * dt_s, states, meas, pwms, alphas)


__all__ = ["Controller", "HoverPd", "SensorNoise", "SimRecord", "simulate"]
