"""PX4 ``ControlMath`` for the position controller: NaN-aware sums, XY and tilt limits, body z to attitude.

Pure functions on NED tuples, as in PX4 ``src/modules/mc_pos_control/PositionControl/ControlMath.cpp``
(``addIfNotNan``, ``constrainXY``, ``limitTilt``, ``bodyzToAttitude``) and ``math::constrain``. Quaternions are
(w, x, y, z) rotating FRD to NED.
"""

from __future__ import annotations

import math

from mavlink_bridge.types import Quat, Vec3

NAN = math.nan


_fin = math.isfinite  # an alias, not a wrapper: one call less on the 4 ms control path


def _add_if_not_nan(sp: float, add: float) -> float:
    # ControlMath::addIfNotNan: a NaN setpoint takes the addition, a NaN addition changes nothing.
    if _fin(sp):
        return sp + add if _fin(add) else sp
    return add


def _px4_constrain(x: float, lo: float, hi: float) -> float:
    # math::constrain keeps NaN and returns lo when lo > hi (the takeoff ramp relies on that).
    return lo if x < lo else (hi if x > hi else x)


def _constrain_xy(v0: tuple[float, float], v1: tuple[float, float], vmax: float) -> tuple[float, float]:
    """ControlMath::constrainXY: |v0 + v1| <= vmax, keeping as much of v0 (the priority part) as possible."""
    if not (_fin(v1[0]) and _fin(v1[1])):
        return (NAN, NAN)
    sx, sy = v0[0] + v1[0], v0[1] + v1[1]
    n0 = math.hypot(*v0)
    if math.hypot(sx, sy) <= vmax:
        return (sx, sy)
    if n0 >= vmax:
        return (v0[0] / n0 * vmax, v0[1] / n0 * vmax)
    n1 = math.hypot(*v1)
    if math.hypot(v1[0] - v0[0], v1[1] - v0[1]) < 0.001:
        return (v0[0] / n0 * vmax, v0[1] / n0 * vmax)
    if n0 < 0.001:
        return (v1[0] / n1 * vmax, v1[1] / n1 * vmax)
    ux, uy = v1[0] / n1, v1[1] / n1
    m = ux * v0[0] + uy * v0[1]
    s = -m + math.sqrt(max(m * m - (n0 * n0 - vmax * vmax), 0.0))
    return (v0[0] + ux * s, v0[1] + uy * s)


def _limit_tilt(bz: Vec3, max_angle: float) -> Vec3:
    """ControlMath::limitTilt of a unit body-z vector against world down."""
    dot = max(-1.0, min(1.0, bz[2]))
    angle = min(math.acos(dot), max_angle)
    rx, ry = bz[0], bz[1]
    n = math.hypot(rx, ry)
    if n * n < 1e-12:
        rx, ry, n = 1.0, 0.0, 1.0
    s = math.sin(angle)
    return (s * rx / n, s * ry / n, math.cos(angle))


def _quat_from_columns(bx: Vec3, by: Vec3, bz: Vec3) -> Quat:
    """Quaternion (w, x, y, z) of the rotation matrix with columns bx, by, bz (Shepperd's method)."""
    m00, m10, m20 = bx
    m01, m11, m21 = by
    m02, m12, m22 = bz
    tr = m00 + m11 + m22
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = (0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s)
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        q = ((m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s)
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        q = ((m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        q = ((m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s)
    return (-q[0], -q[1], -q[2], -q[3]) if q[0] < 0.0 else q


def body_z_to_attitude(body_z: Vec3, yaw_rad: float) -> Quat:
    """ControlMath::bodyzToAttitude: attitude whose body z is ``body_z`` (NED) and whose heading is ``yaw_rad``."""
    n = math.sqrt(body_z[0] ** 2 + body_z[1] ** 2 + body_z[2] ** 2)
    bz = (0.0, 0.0, 1.0) if not n > 1e-7 else (body_z[0] / n, body_z[1] / n, body_z[2] / n)
    yc = (-math.sin(yaw_rad), math.cos(yaw_rad), 0.0)
    bx = (yc[1] * bz[2] - yc[2] * bz[1], yc[2] * bz[0] - yc[0] * bz[2], yc[0] * bz[1] - yc[1] * bz[0])
    if bz[2] < 0.0:  # keep the nose to the front while inverted
        bx = (-bx[0], -bx[1], -bx[2])
    if abs(bz[2]) < 1e-6:
        bx = (0.0, 0.0, 1.0)
    nx = math.sqrt(bx[0] ** 2 + bx[1] ** 2 + bx[2] ** 2)
    bx = (bx[0] / nx, bx[1] / nx, bx[2] / nx)
    by = (bz[1] * bx[2] - bz[2] * bx[1], bz[2] * bx[0] - bz[0] * bx[2], bz[0] * bx[1] - bz[1] * bx[0])
    return _quat_from_columns(bx, by, bz)


__all__ = ["body_z_to_attitude"]
