"""MAVLink's NED / FRD and PX4's rotor order <-> the seed 004 §2 model's frame and rotor numbering.

The chapter's model (companion/ftc/qball_model.py) is written in an inertial frame with z up and x along the
vehicle's front rotor at ψ = 0, i.e. NWU (x north, y west, z up) with a FLU body: rotating NED/FRD by 180° about x
gives R_NWU = Rx(π) R_NED Rx(π), so for ZYX Euler angles φ = roll, θ = −pitch, ψ = −yaw (the chapter's θ > 0 tilts
the thrust towards +x, i.e. nose down; its ψ > 0 is counter-clockwise seen from above). Angle rates are the ZYX
Euler-angle rates of the body rates (p, q, r) with the same signs.

Rotors (configs/airframes/qball_x4.toml): the chapter's 1 back, 2 front, 3 left, 4 right are PX4 quad-+ motors
index 3, 2, 1, 0, so a chapter-ordered vector is a PX4-ordered one reversed. The PWM u of eq. 7 maps to PX4's
normalised motor command u / u_max (the plant's static thrust is T_max × command, plant_sitl/physics/airframe.py).
"""

from __future__ import annotations

import math

import numpy as np

from mavlink_bridge.frames import quat_to_euler
from mavlink_bridge.types import VehicleState

CHAPTER_FROM_PX4 = (3, 2, 1, 0)
"""chapter rotor i (0-based) is PX4 motor CHAPTER_FROM_PX4[i]."""


def euler_rates_frd(roll: float, pitch: float, rates_frd: tuple[float, float, float]) -> tuple[float, float, float]:
    """ZYX Euler-angle rates (φ̇, θ̇, ψ̇) from body rates (p, q, r) (the kinematics of eq. 1)."""
    p, q, r = rates_frd
    cp, sp = math.cos(roll), math.sin(roll)
    ct = max(math.cos(pitch), 1e-3)
    tt = math.sin(pitch) / ct
    return p + sp * tt * q + cp * tt * r, cp * q - sp * r, (sp * q + cp * r) / ct


def chapter_state(state: VehicleState) -> np.ndarray:
    """The 12 rigid-body states [x, y, z, θ, φ, ψ, ẋ, ẏ, ż, θ̇, φ̇, ψ̇] of the §2 model from a MAVLink state."""
    n, e, d = state.position_ned_m
    vn, ve, vd = state.velocity_ned_m_s
    roll, pitch, yaw = quat_to_euler(state.attitude_wxyz)
    droll, dpitch, dyaw = euler_rates_frd(roll, pitch, state.body_rates_frd_rad_s)
    return np.array([n, -e, -d, -pitch, roll, -yaw, vn, -ve, -vd, -dpitch, droll, -dyaw])


def ned_from_chapter_xyz(xyz: np.ndarray) -> tuple[float, float, float]:
    """A chapter-frame position (x, y, z up) in NED."""
    return float(xyz[0]), float(-xyz[1]), float(-xyz[2])


def px4_motor_commands(pwm: np.ndarray, max_pwm: float) -> list[float]:
    """Chapter-ordered PWM (eq. 7) -> PX4-ordered normalised motor commands in [0, 1]."""
    u = np.clip(np.asarray(pwm, dtype=float) / max_pwm, 0.0, 1.0)
    return [float(u[CHAPTER_FROM_PX4.index(k)]) for k in range(4)]


def chapter_alpha_from_px4(alpha_px4: tuple[float, float, float, float]) -> np.ndarray:
    """SIM_MOT{k}_EFF (PX4 order) -> α in the chapter's rotor order."""
    return np.array([alpha_px4[CHAPTER_FROM_PX4[i]] for i in range(4)])


def px4_alpha_params(alpha_chapter: tuple[float, ...]) -> dict[str, float]:
    """The SIM_MOT{k}_EFF values that give chapter-ordered effectiveness ``alpha_chapter``."""
    return {f"SIM_MOT{CHAPTER_FROM_PX4[i]}_EFF": float(alpha_chapter[i]) for i in range(4)}


__all__ = [
    "CHAPTER_FROM_PX4",
    "chapter_alpha_from_px4",
    "chapter_state",
    "euler_rates_frd",
    "ned_from_chapter_xyz",
    "px4_alpha_params",
    "px4_motor_commands",
]
