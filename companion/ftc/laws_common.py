"""Pieces every §3 controller shares: the virtual inputs u_x, u_y → attitude setpoint, and eq. 43/57's inversion.

Eq. 34 writes the translational dynamics as ẍ = u_z u_x − k_x ẋ / m, ÿ = u_z u_y − k_y ẏ / m with the virtual
inputs u_x = (cφ sθ cψ + sφ sψ) / m, u_y = (cφ sθ sψ − sφ cψ) / m. Given the accelerations a_x, a_y a law wants
and the lift u_z, :func:`attitude_from_acceleration` solves them for (θ, φ) at the measured ψ:
cφ sθ = m (u_x cψ + u_y sψ), sφ = m (u_x sψ − u_y cψ); the tilt is limited to ``max_tilt_rad`` [chosen 0.35].
:func:`lift_for` is the u_z of eq. 43/57 (m (z̈_cmd + g + k_z ż / m) / (cφ cθ)).
:func:`attitude_torques` is eq. 43/57's attitude rows: J (acceleration wanted) minus the Coriolis terms plus the
rotational drag.
"""

from __future__ import annotations

import math

import numpy as np

from companion.ftc.qball_model import QballParams

MAX_TILT_RAD = 0.35
MIN_TILT_COS = 0.5


def lift_for(params: QballParams, az_cmd: float, y: np.ndarray) -> float:
    """u_z [N] giving vertical acceleration ``az_cmd`` at the measured attitude (eq. 43's u_z row)."""
    tilt = max(math.cos(y[3]) * math.cos(y[4]), MIN_TILT_COS)
    kz = params.linear_drag_n_s_m[2]
    return max(params.mass_kg * (az_cmd + params.gravity_m_s2 + kz * y[8] / params.mass_kg) / tilt, 0.0)


def attitude_from_acceleration(
    params: QballParams, ax: float, ay: float, lift_n: float, y: np.ndarray, yaw_rad: float = 0.0
) -> np.ndarray:
    """[θ, φ, ψ] setpoint making u_z u_x = a_x + k_x ẋ / m and u_z u_y = a_y + k_y ẏ / m (eq. 34)."""
    m = params.mass_kg
    kx, ky, _ = params.linear_drag_n_s_m
    lift = max(lift_n, 0.1 * m * params.gravity_m_s2)
    ux = (ax + kx * y[6] / m) / lift
    uy = (ay + ky * y[7] / m) / lift
    cps, sps = math.cos(y[5]), math.sin(y[5])
    lim = math.sin(MAX_TILT_RAD)
    sph = float(np.clip(m * (ux * sps - uy * cps), -lim, lim))
    ph = math.asin(sph)
    sth = float(np.clip(m * (ux * cps + uy * sps) / math.cos(ph), -lim, lim))
    return np.array([math.asin(sth), ph, yaw_rad])


def attitude_torques(params: QballParams, acc_cmd: np.ndarray, y: np.ndarray) -> np.ndarray:
    """[u_θ, u_φ, u_ψ] for the angular accelerations ``acc_cmd`` (eq. 43/57: J a − Coriolis + drag)."""
    jx, jy, jz = params.inertia_kg_m2
    kth, kph, kps = params.rotational_drag_n_m_s_rad
    dth, dph, dps = y[9], y[10], y[11]
    return np.array(
        [
            jx * acc_cmd[0] - (jy - jz) * dph * dps + kth * dth,
            jy * acc_cmd[1] - (jz - jx) * dth * dps + kph * dph,
            jz * acc_cmd[2] - (jx - jy) * dth * dph + kps * dps,
        ]
    )


def wrap_angle(a: float) -> float:
    """A in (−π, π]."""
    return math.atan2(math.sin(a), math.cos(a))


__all__ = ["MAX_TILT_RAD", "attitude_from_acceleration", "attitude_torques", "lift_for", "wrap_angle"]
