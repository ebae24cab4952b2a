"""Frames and quaternions: NED/FRD <-> ENU/FLU, and scalar-first (w, x, y, z) helpers.

The only place that converts between conventions (see :mod:`mavlink_bridge.types`). SciPy's
``Rotation`` is scalar-last by default; here it is always used with ``scalar_first=True``.
The small helpers are plain-float code on purpose: a 4-tuple in ``math`` is several times
cheaper than a small numpy array on the flight path. SciPy is imported on the first call that
needs ``Rotation``, not with this module: ``scipy.spatial`` costs ~0.17 s of CPU to import, paid
by every ``plant-sitl`` process (once per campaign flight) that never converts ENU/FLU (issue 15).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from mavlink_bridge.types import Quat, Vec3

if TYPE_CHECKING:
    from scipy.spatial.transform import Rotation as RotationType

def _rotation() -> type[RotationType]:
    """``scipy.spatial.transform.Rotation``, imported on first use (see the module docstring)."""
    from scipy.spatial.transform import Rotation

    return Rotation


# ENU <-> NED swaps x/y and negates z; FLU <-> FRD negates y and z. The same matrix serves
# both directions (it is its own inverse).
_ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
_FLU_FRD = np.diag([1.0, -1.0, -1.0])


def quat_normalize(q: Quat) -> Quat:
    """Return q / |q|; raises ValueError for a zero or non-finite quaternion."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if not math.isfinite(n) or n < 1e-9:
        raise ValueError(f"quaternion {q} cannot be normalised")
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def quat_multiply(a: Quat, b: Quat) -> Quat:
    """Hamilton product a * b (apply b first, then a)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def quat_conjugate(q: Quat) -> Quat:
    """Inverse of a unit quaternion."""
    return (q[0], -q[1], -q[2], -q[3])


def quat_rotate(q: Quat, v: Vec3) -> Vec3:
    """Rotate v by unit quaternion q: R(q) @ v (FRD -> NED for an attitude)."""
    w, x, y, z = q
    # v' = v + 2w (u x v) + 2 u x (u x v), u = (x, y, z)
    tx = 2.0 * (y * v[2] - z * v[1])
    ty = 2.0 * (z * v[0] - x * v[2])
    tz = 2.0 * (x * v[1] - y * v[0])
    return (
        v[0] + w * tx + (y * tz - z * ty),
        v[1] + w * ty + (z * tx - x * tz),
        v[2] + w * tz + (x * ty - y * tx),
    )


def euler_to_quat(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Quat:
    """ZYX (yaw-pitch-roll, aerospace 3-2-1) Euler angles to (w, x, y, z)."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def quat_to_euler(q: Quat) -> Vec3:
    """(w, x, y, z) to ZYX Euler angles (roll, pitch, yaw) in radians."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    sinp = max(-1.0, min(1.0, 2.0 * (w * y - z * x)))
    pitch = math.asin(sinp)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return (roll, pitch, yaw)


def yaw_of(q: Quat) -> float:
    """Heading (yaw about NED z) of an attitude quaternion."""
    w, x, y, z = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def enu_to_ned(v_enu: Vec3) -> Vec3:
    """A world vector in ENU to NED (the same swap works NED -> ENU)."""
    return (v_enu[1], v_enu[0], -v_enu[2])


ned_to_enu = enu_to_ned


def flu_to_frd(v_flu: Vec3) -> Vec3:
    """A body vector in FLU (ROS) to FRD (PX4); its own inverse."""
    return (v_flu[0], -v_flu[1], -v_flu[2])


frd_to_flu = flu_to_frd


def attitude_enu_flu_to_ned_frd(q_enu_flu: Quat) -> Quat:
    """Convert an attitude FLU -> ENU (ROS) to FRD -> NED (PX4): R' = T_ned_enu R T_flu_frd.

    This is the conversion mavros#1586 / RVD#514 got wrong: both the world and the body
    frame change, so the quaternion cannot just be re-ordered.
    """
    r = _rotation().from_quat(np.asarray(q_enu_flu, dtype=float), scalar_first=True).as_matrix()
    m = _ENU_NED @ r @ _FLU_FRD
    out = _rotation().from_matrix(m).as_quat(scalar_first=True)
    if out[0] < 0.0:
        out = -out
    return (float(out[0]), float(out[1]), float(out[2]), float(out[3]))


attitude_ned_frd_to_enu_flu = attitude_enu_flu_to_ned_frd


def rotation_matrix(q: Quat) -> np.ndarray:
    """3x3 rotation matrix of (w, x, y, z), FRD -> NED."""
    return _rotation().from_quat(np.asarray(q, dtype=float), scalar_first=True).as_matrix()


__all__ = [
    "attitude_enu_flu_to_ned_frd",
    "attitude_ned_frd_to_enu_flu",
    "enu_to_ned",
    "euler_to_quat",
    "flu_to_frd",
    "frd_to_flu",
    "ned_to_enu",
    "quat_conjugate",
    "quat_multiply",
    "quat_normalize",
    "quat_rotate",
    "quat_to_euler",
    "rotation_matrix",
    "yaw_of",
]
