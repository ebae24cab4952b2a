"""Gain-scheduled PID of seed 004 §3.1 (Sadeghzadeh et al. 2011): PID gain sets switched on the FDD's health estimate.

The scheduling variable GS is the actuators' health status from the FDD (§3.1: "the scheduling variable GS is the
actuator's health status"); here GS = mean α̂ (the §4.1 fault is a loss of all motors' power). The gains are
*piecewise constant* (Fig. 4(b)): one set per interval of GS, each pre-tuned for its fault level. [chosen] A set
tuned for health α_c is the nominal set divided by α_c (the loop gain K α_c of the faulty rotors is restored, and
the hover feed-forward becomes m g / α_c); the sets are α_c = 1.0 (GS ≥ 0.9), 0.8 (0.7 ≤ GS < 0.9), 0.6 (below).
Switching is abrupt, at the time the FDD reports (its ``report_delay_s``: 0 s "without time delay", 0.5 s as in
Fig. 6 middle); ``scheduled=False`` keeps the nominal set (a plain PID).

Position PID (x, y, z; companion, 50 Hz) → attitude setpoint + lift; attitude PID (θ, φ, ψ; onboard, 200 Hz).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from companion.ftc.ftc_flight import AttitudeSetpoint
from companion.ftc.laws_common import attitude_from_acceleration, attitude_torques, lift_for, wrap_angle
from companion.ftc.qball_model import QballParams
from companion.ftc.references import Sample

GAIN_SETS: tuple[tuple[float, float], ...] = ((0.9, 1.0), (0.7, 0.8), (0.0, 0.6))
"""(lower GS bound, α_c of the set), first match wins."""


@dataclass(frozen=True, slots=True)
class PidGains:
    """Nominal PID gains ([chosen] for the Qball-X4: position ω ≈ 1.6 rad/s, attitude ω ≈ 8 rad/s)."""

    kp_pos: tuple[float, float, float] = (2.5, 2.5, 4.0)
    ki_pos: tuple[float, float, float] = (0.3, 0.3, 1.0)
    kd_pos: tuple[float, float, float] = (2.5, 2.5, 3.0)
    kp_att: tuple[float, float, float] = (64.0, 64.0, 16.0)
    ki_att: tuple[float, float, float] = (4.0, 4.0, 1.0)
    kd_att: tuple[float, float, float] = (14.0, 14.0, 8.0)
    integral_limit: float = 2.0


def gain_set(alpha_hat: np.ndarray) -> float:
    """α_c of the set GS = mean α̂ falls in."""
    gs = float(np.mean(alpha_hat))
    return next(a for lo, a in GAIN_SETS if gs >= lo)


class GsPid:
    """GS-PID; ``scheduled=False`` is the fixed nominal PID."""

    def __init__(self, params: QballParams, gains: PidGains | None = None, scheduled: bool = True) -> None:
        self.p, self.g, self.scheduled = params, gains or PidGains(), scheduled
        self._i_pos = np.zeros(3)
        self._i_att = np.zeros(3)
        self.switch_times: list[tuple[float, float]] = []
        self._set = 1.0

    def _alpha_c(self, t: float, alpha_hat: np.ndarray) -> float:
        a = gain_set(alpha_hat) if self.scheduled else 1.0
        if a != self._set:
            self._set = a
            self.switch_times.append((t, a))
        return a

    def outer(self, t: float, y: np.ndarray, ref: Sample, alpha_hat: np.ndarray, dt: float) -> AttitudeSetpoint:
        """Position part (companion): attitude setpoint + lift."""
        g, ac = self.g, self._alpha_c(t, alpha_hat)
        e = ref[0] - y[0:3]
        lim = g.integral_limit
        self._i_pos = np.clip(self._i_pos + e * dt, -lim, lim)
        acc = np.asarray(g.kp_pos) * e + np.asarray(g.ki_pos) * self._i_pos + np.asarray(g.kd_pos) * (ref[1] - y[6:9])
        lift = lift_for(self.p, float(acc[2]), y) / ac
        angles = attitude_from_acceleration(self.p, float(acc[0]), float(acc[1]), lift * ac, y)
        return AttitudeSetpoint(lift, angles)

    def inner(self, t: float, y: np.ndarray, sp: AttitudeSetpoint, alpha_hat: np.ndarray, dt: float) -> np.ndarray:
        """Attitude part (onboard): [u_z, u_θ, u_φ, u_ψ]."""
        g, ac = self.g, self._set
        e = np.array([sp.angles_rad[0] - y[3], sp.angles_rad[1] - y[4], wrap_angle(sp.angles_rad[2] - y[5])])
        self._i_att = np.clip(self._i_att + e * dt, -0.5, 0.5)
        acc = np.asarray(g.kp_att) * e + np.asarray(g.ki_att) * self._i_att - np.asarray(g.kd_att) * y[9:12]
        return np.concatenate([[sp.thrust_n], attitude_torques(self.p, acc / ac, y)])


__all__ = ["GAIN_SETS", "GsPid", "PidGains", "gain_set"]
