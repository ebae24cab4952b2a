"""Integral sliding mode (seed 004 §3.3, eq. 35-46) and backstepping (§3.4, eq. 47-57) controllers, passive FTC.

Both give, per channel i of eq. 34 (x, y, z on the companion at 50 Hz; θ, φ, ψ onboard at 200 Hz), a wanted
second derivative a_i that eq. 43 / 57 turn into the lift u_z, the virtual inputs u_x, u_y (→ the attitude
setpoint, :func:`companion.ftc.laws_common.attitude_from_acceleration`) and the torques u_θ, u_φ, u_ψ:

* **ISMC** (eq. 36, 43, 46): e = x^d − x, s = ė + λ e + k ∫e, a = ẍ^d + λ ė + k e + l s + m sat(s) with the
  boundary layer sat of eq. 46 (s clipped to ±δ_b, as printed: m sat(s) saturates at m δ_b).
* **Backstepping** (eq. 49-57): z = x^d − x, z̄ = ẋ^d + k1 z − ẋ, a = ẍ^d + (1 − k1²) z + (k1 + k2) z̄ (the
  choice (56) that makes V̇2 = −k1 z² − k2 z̄²). [reading] Eq. 57 prints ẋ^d where (56) has the acceleration
  reference ẍ^d. The (k1, k2) pair of §4.4 acts on the altitude channel, which the §4.4 fault hits ("the z
  tracking error is greatly affected"); x, y keep (1, 3) [chosen: measured, (5, 30) on x, y keeps the rotors
  saturated 19 s of a 20 s circle and diverges with the fault, the 15 rad/s motors of eq. 7 being slower than
  that loop], and the attitude channels a fixed faster pair [chosen (k1, k2) = (10, 40); (20, 80) is unstable
  with the 15 rad/s motors of eq. 7].

Attitude references θ^d, φ^d come from the position part; their derivatives are taken as 0 [chosen]
(SET_ATTITUDE_TARGET carries the attitude, the laws' rate feed-forward is not sent). ψ^d = 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from companion.ftc.ftc_flight import AttitudeSetpoint
from companion.ftc.laws_common import attitude_from_acceleration, attitude_torques, lift_for, wrap_angle
from companion.ftc.qball_model import QballParams
from companion.ftc.references import Sample


@dataclass(frozen=True, slots=True)
class SmcGains:
    """ISMC gains per channel group ([chosen]: λ, k give ė + λe + k∫e a double pole, l s the reaching rate)."""

    lam_pos: float = 2.0
    k_pos: float = 0.5
    l_pos: float = 1.5
    m_pos: float = 2.0
    lam_att: float = 8.0
    k_att: float = 4.0
    l_att: float = 8.0
    m_att: float = 20.0
    boundary: float = 0.2
    """δ_b of eq. 46."""


class IntegralSmc:
    """Eq. 43 with eq. 46's boundary layer."""

    def __init__(self, params: QballParams, gains: SmcGains | None = None) -> None:
        self.p, self.g = params, gains or SmcGains()
        self._int_pos = np.zeros(3)
        self._int_att = np.zeros(3)

    def _law(
        self, e: np.ndarray, de: np.ndarray, integ: np.ndarray, lam: float, k: float, reach: float, m: float
    ) -> np.ndarray:
        s = de + lam * e + k * integ
        return np.asarray(lam * de + k * e + reach * s + m * np.clip(s, -self.g.boundary, self.g.boundary))

    def outer(self, t: float, y: np.ndarray, ref: Sample, alpha_hat: np.ndarray, dt: float) -> AttitudeSetpoint:
        """Position part (companion): attitude setpoint + lift."""
        g = self.g
        e, de = ref[0] - y[0:3], ref[1] - y[6:9]
        self._int_pos = np.clip(self._int_pos + e * dt, -2.0, 2.0)
        acc = ref[2] + self._law(e, de, self._int_pos, g.lam_pos, g.k_pos, g.l_pos, g.m_pos)
        lift = lift_for(self.p, float(acc[2]), y)
        return AttitudeSetpoint(lift, attitude_from_acceleration(self.p, float(acc[0]), float(acc[1]), lift, y))

    def inner(self, t: float, y: np.ndarray, sp: AttitudeSetpoint, alpha_hat: np.ndarray, dt: float) -> np.ndarray:
        """Attitude part (onboard): [u_z, u_θ, u_φ, u_ψ]."""
        g = self.g
        e = np.array([sp.angles_rad[0] - y[3], sp.angles_rad[1] - y[4], wrap_angle(sp.angles_rad[2] - y[5])])
        self._int_att = np.clip(self._int_att + e * dt, -0.5, 0.5)
        acc = self._law(e, -y[9:12], self._int_att, g.lam_att, g.k_att, g.l_att, g.m_att)
        return np.concatenate([[sp.thrust_n], attitude_torques(self.p, acc, y)])


class Backstepping:
    """Eq. 57 with the altitude pair (k1, k2), the x, y pair ``k_xy`` and the attitude pair ``k_att``."""

    def __init__(
        self,
        params: QballParams,
        k1: float,
        k2: float,
        k_xy: tuple[float, float] = (1.0, 3.0),
        k_att: tuple[float, float] = (10.0, 40.0),
    ) -> None:
        for name, v in (("k1", k1), ("k2", k2), ("k_xy", min(k_xy)), ("k_att", min(k_att))):
            if not v > 0:
                raise ValueError(f"backstepping {name} must be > 0 (eq. 56), got {v!r}")
        self.p, self.k1a, self.k2a = params, k_att[0], k_att[1]
        self.k1 = np.array([k_xy[0], k_xy[0], k1])
        self.k2 = np.array([k_xy[1], k_xy[1], k2])

    @staticmethod
    def _law(
        z: np.ndarray,
        dref: np.ndarray,
        ddref: np.ndarray,
        rate: np.ndarray,
        k1: np.ndarray | float,
        k2: np.ndarray | float,
    ) -> np.ndarray:
        zbar = dref + k1 * z - rate
        return np.asarray(ddref + (1.0 - k1 * k1) * z + (k1 + k2) * zbar)

    def outer(self, t: float, y: np.ndarray, ref: Sample, alpha_hat: np.ndarray, dt: float) -> AttitudeSetpoint:
        """Position part (companion): attitude setpoint + lift."""
        acc = self._law(ref[0] - y[0:3], ref[1], ref[2], y[6:9], self.k1, self.k2)
        lift = lift_for(self.p, float(acc[2]), y)
        return AttitudeSetpoint(lift, attitude_from_acceleration(self.p, float(acc[0]), float(acc[1]), lift, y))

    def inner(self, t: float, y: np.ndarray, sp: AttitudeSetpoint, alpha_hat: np.ndarray, dt: float) -> np.ndarray:
        """Attitude part (onboard): [u_z, u_θ, u_φ, u_ψ]."""
        z = np.array([sp.angles_rad[0] - y[3], sp.angles_rad[1] - y[4], wrap_angle(sp.angles_rad[2] - y[5])])
        acc = self._law(z, np.zeros(3), np.zeros(3), y[9:12], self.k1a, self.k2a)
        return np.concatenate([[sp.thrust_n], attitude_torques(self.p, acc, y)])


__all__ = ["Backstepping", "IntegralSmc", "SmcGains"]
