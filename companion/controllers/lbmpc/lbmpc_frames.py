"""Vehicle state ↔ LBMPC model coordinates, and model input → SET_ATTITUDE_TARGET (seed 002 §III-A).

Seed 002 holds the yaw ψ fixed and models pitch/roll per lateral axis. Here the model lives in a
heading frame at the yaw ψ₀ the estimator started with (:class:`HeadingFrame`): positions and
velocities are NED rotated by −ψ₀, and the model's "pitch" and "roll" are the tilt about that frame's
axes (small angles: the horizontal acceleration (−g θ, g φ) in the frame). A measured attitude at yaw
ψ_v has its tilt vector rotated by ψ_v − ψ₀; a commanded tilt is rotated into the reference yaw ψ_c the
setpoint carries (the identity whenever ψ_v = ψ_c = ψ₀, the seed's case, where these are exactly the
3-2-1 Euler pitch and roll).

The measurement is y = [x_N, θ, x_E, φ, x_D] (seed 002 eq. 2); the full state (velocities and
Euler-rate ≈ body-rate angle rates included) only initialises the estimator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.physics import GRAVITY_M_S2
from mavlink_bridge.frames import euler_to_quat, quat_rotate, quat_to_euler
from mavlink_bridge.types import AttitudeSetpoint, Vec3, VehicleState


@dataclass
class HeadingFrame:
    """The model frame's yaw ψ₀ and the yaw the setpoints carry."""

    frame_yaw_rad: float = 0.0
    command_yaw_rad: float = 0.0
    cos: float = 1.0
    sin: float = 0.0

    def reset(self, yaw_rad: float) -> None:
        """Put the frame at ``yaw_rad`` (0 if not finite); the command yaw too."""
        yaw = yaw_rad if math.isfinite(yaw_rad) else 0.0
        self.frame_yaw_rad = self.command_yaw_rad = yaw
        self.cos, self.sin = math.cos(yaw), math.sin(yaw)

    def to_frame_position(self, p_ned: Vec3 | tuple[float, ...]) -> np.ndarray:
        """NED position → frame coordinates (3,)."""
        c, s = self.cos, self.sin
        return np.array([c * p_ned[0] + s * p_ned[1], -s * p_ned[0] + c * p_ned[1], p_ned[2]])

    def to_ned_position(self, p_frame: np.ndarray) -> Vec3:
        """Frame coordinates → NED."""
        c, s = self.cos, self.sin
        return (c * p_frame[0] - s * p_frame[1], s * p_frame[0] + c * p_frame[1], float(p_frame[2]))


def measure(state: VehicleState, frame: HeadingFrame) -> tuple[np.ndarray, np.ndarray]:
    """(y (5,), x (10,)) of a vehicle state in the frame; raises FloatingPointError if not finite."""
    p, v, w = state.position_ned_m, state.velocity_ned_m_s, state.body_rates_frd_rad_s
    roll, pitch, yaw = quat_to_euler(state.attitude_wxyz)
    c, s = frame.cos, frame.sin
    d = yaw - frame.frame_yaw_rad
    cd, sd = math.cos(d), math.sin(d)
    an, ae = -pitch, roll  # tilt vector in the vehicle's heading frame
    rn, re = -w[1], w[0]
    pn, pe = c * p[0] + s * p[1], -s * p[0] + c * p[1]
    vn, ve = c * v[0] + s * v[1], -s * v[0] + c * v[1]
    theta, phi = -(cd * an - sd * ae), sd * an + cd * ae
    theta_rate, phi_rate = -(cd * rn - sd * re), sd * rn + cd * re
    x = np.array([pn, vn, theta, theta_rate, pe, ve, phi, phi_rate, p[2], v[2]])
    if not math.isfinite(float(x.sum())):
        raise FloatingPointError("non-finite vehicle state")
    return np.array([pn, theta, pe, phi, p[2]]), x


def command_setpoint(u: np.ndarray, frame: HeadingFrame, k_t_m_s2: float) -> tuple[AttitudeSetpoint, Vec3]:
    """[θ_s, φ_s, T] in the frame → the attitude setpoint at the command yaw and the acceleration it makes.

    The acceleration (gravity included, the thrust map of the nominal model) is what the flight
    hands its disturbance estimator as the applied input.
    """
    d = frame.frame_yaw_rad - frame.command_yaw_rad
    cd, sd = math.cos(d), math.sin(d)
    an, ae = -float(u[0]), float(u[1])
    pitch, roll = -(cd * an - sd * ae), sd * an + cd * ae
    thrust = min(max(float(u[2]), 0.0), 1.0)
    q = euler_to_quat(roll, pitch, frame.command_yaw_rad)
    zn, ze, zd = quat_rotate(q, (0.0, 0.0, 1.0))
    f = k_t_m_s2 * thrust
    return AttitudeSetpoint(q, thrust), (-f * zn, -f * ze, GRAVITY_M_S2 - f * zd)


__all__ = ["HeadingFrame", "command_setpoint", "measure"]
