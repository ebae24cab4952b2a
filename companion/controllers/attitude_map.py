"""Desired NED acceleration + yaw → attitude quaternion + normalised thrust (PX4's geometry).

This is PX4's ``PositionControl::_accelerationControl`` + ``ControlMath::limitTilt`` /
``bodyzToAttitude`` in Python: the specific thrust is f = a − g e_z (NED, gravity down), the
body z axis is −f/|f|, the body x axis lies in the plane of the reference yaw
(x = y_C × z with y_C = (−sin ψ, cos ψ, 0)), and the collective thrust is
|f| / g · hover_thrust. Limits, in PX4's priority order (vertical first):

1. the thrust must point up with at least ``thrust_min`` (f_d ≤ −g·thr_min/hover) and at most
   ``thrust_max``;
2. the tilt is limited to ``max_tilt_rad`` by shrinking the horizontal part only;
3. if |f| exceeds the maximum thrust, the horizontal part shrinks to what is left.

The result is always a valid :class:`AttitudeSetpoint` (unit quaternion, thrust in [0, 1]);
non-finite input gives a level hover setpoint. Plain ``math`` on floats: at this size it is
several times cheaper than numpy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from math import acos, cos, isfinite, sin, sqrt

from companion.physics import GRAVITY_M_S2
from mavlink_bridge.types import AttitudeSetpoint, Vec3

DEFAULT_HOVER_THRUST = 0.5  # PX4 MPC_THR_HOVER default, used when the given one is unusable


HORIZONTAL_BOXES = ("square", "disturbance")
"""How :func:`acceleration_bounds` fits the horizontal box into the tilt cone (``AttitudeLimits.horizontal_box``)."""


@dataclass(frozen=True, slots=True)
class AttitudeLimits:
    """Tilt and thrust limits of the map (PX4 MPC_TILTMAX_AIR 45°, MPC_THR_MIN/MAX 0.12/1.0).

    ``horizontal_box`` is how the outer loops' per-axis box is fitted into the tilt cone
    (:func:`acceleration_bounds`): "square" or "disturbance".
    """

    max_tilt_deg: float
    thrust_min: float
    thrust_max: float
    horizontal_box: str
    tan_max_tilt: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.horizontal_box not in HORIZONTAL_BOXES:
            raise ValueError(f"horizontal_box must be one of {HORIZONTAL_BOXES}, got {self.horizontal_box!r}")
        if not 0.0 < self.max_tilt_deg < 89.0:
            raise ValueError(f"max_tilt_deg must be in (0, 89), got {self.max_tilt_deg}")
        if not 0.0 <= self.thrust_min < self.thrust_max <= 1.0:
            raise ValueError(f"need 0 <= thrust_min < thrust_max <= 1, got {self.thrust_min}, {self.thrust_max}")
        object.__setattr__(self, "tan_max_tilt", math.tan(math.radians(self.max_tilt_deg)))


@dataclass(frozen=True, slots=True)
class MotionLimits:
    """Velocity, acceleration and jerk limits of the outer loop (PX4 MPC_* style), NED axes.

    ``math.inf`` disables a limit (for velocity and jerk this removes the QP rows).
    """

    max_velocity_horizontal_m_s: float
    max_velocity_up_m_s: float
    max_velocity_down_m_s: float
    max_accel_horizontal_m_s2: float
    max_accel_up_m_s2: float
    max_accel_down_m_s2: float
    max_jerk_m_s3: float

    def __post_init__(self) -> None:
        for name in (
            "max_velocity_horizontal_m_s",
            "max_velocity_up_m_s",
            "max_velocity_down_m_s",
            "max_accel_horizontal_m_s2",
            "max_accel_up_m_s2",
            "max_accel_down_m_s2",
            "max_jerk_m_s3",
        ):
            value = getattr(self, name)
            if not value > 0.0:
                raise ValueError(f"{name} must be > 0 (math.inf to disable), got {value}")

    @property
    def velocity_limited(self) -> bool:
        """True if any velocity limit is finite."""
        limits = (self.max_velocity_horizontal_m_s, self.max_velocity_up_m_s, self.max_velocity_down_m_s)
        return any(math.isfinite(v) for v in limits)

    def velocity_box(self) -> tuple[Vec3, Vec3]:
        """(v_min, v_max) in NED (up is negative down)."""
        h = self.max_velocity_horizontal_m_s
        return (-h, -h, -self.max_velocity_up_m_s), (h, h, self.max_velocity_down_m_s)


@dataclass(frozen=True, slots=True)
class AttitudeCommand:
    """The setpoint plus what it achieves (for estimators and logs)."""

    setpoint: AttitudeSetpoint
    acceleration_ned_m_s2: Vec3
    tilt_rad: float
    saturated: bool
    valid_input: bool


def usable_hover_thrust(hover_thrust_normalized: float) -> float:
    """The hover thrust if it is a plausible number in (0.05, 0.95), else PX4's default."""
    if math.isfinite(hover_thrust_normalized) and 0.05 < hover_thrust_normalized < 0.95:
        return hover_thrust_normalized
    return DEFAULT_HOVER_THRUST


def level_hover(yaw_rad: float, hover_thrust_normalized: float) -> AttitudeCommand:
    """Level attitude at the given yaw (0 if not finite) with hover thrust."""
    yaw = yaw_rad if math.isfinite(yaw_rad) else 0.0
    hover = usable_hover_thrust(hover_thrust_normalized)
    q = (math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw))
    return AttitudeCommand(AttitudeSetpoint(q, hover), (0.0, 0.0, 0.0), 0.0, False, False)


def acceleration_to_attitude(
    acceleration_ned_m_s2: Vec3 | tuple[float, ...],
    yaw_rad: float,
    hover_thrust_normalized: float,
    limits: AttitudeLimits,
) -> AttitudeCommand:
    """Map a desired acceleration (gravity excluded) and yaw to an attitude setpoint."""
    setpoint, achieved, tilt, saturated = map_acceleration(
        acceleration_ned_m_s2, yaw_rad, hover_thrust_normalized, limits
    )
    if setpoint is None:
        return level_hover(yaw_rad, hover_thrust_normalized)
    return AttitudeCommand(setpoint, achieved, tilt, saturated, True)


def map_acceleration(
    acceleration_ned_m_s2: Vec3 | tuple[float, ...],
    yaw_rad: float,
    hover_thrust_normalized: float,
    limits: AttitudeLimits,
) -> tuple[AttitudeSetpoint | None, Vec3, float, bool]:
    """The geometry; setpoint None for non-finite input. Runs every tick, so it stays flat.

    The quaternion is PX4's ControlMath::bodyzToAttitude (body x = y_C × z, y = z × x, then
    Shepperd's method), inlined.
    """
    an, ae, ad = acceleration_ned_m_s2
    if not isfinite(an + ae + ad + yaw_rad):
        return None, (0.0, 0.0, 0.0), 0.0, False
    g = GRAVITY_M_S2
    hover = hover_thrust_normalized
    if not 0.05 < hover < 0.95:
        hover = usable_hover_thrust(hover)
    thrust_min, thrust_max = limits.thrust_min, limits.thrust_max
    f_min = g * thrust_min / hover
    f_max = g * thrust_max / hover
    fn, fe, fd = an, ae, ad - g
    saturated = False
    # vertical priority: at least minimum thrust upwards, at most maximum thrust
    if fd > -f_min:
        fd, saturated = -f_min, True
    elif fd < -f_max:
        fd, saturated = -f_max, True
    fh2 = fn * fn + fe * fe
    room = f_max * f_max - fd * fd
    fh_max = -fd * limits.tan_max_tilt
    if room < 0.0:
        room = 0.0
    room = sqrt(room)
    if room < fh_max:  # min(tilt limit, what the maximum thrust leaves)
        fh_max = room
    if fh2 > fh_max * fh_max:
        scale = fh_max / sqrt(fh2)
        fn, fe, saturated = fn * scale, fe * scale, True
        fh2 = fh_max * fh_max
    norm = sqrt(fh2 + fd * fd)
    thrust = norm / g * hover
    thrust = thrust_min if thrust < thrust_min else (thrust_max if thrust > thrust_max else thrust)
    zx, zy, zz = -fn / norm, -fe / norm, -fd / norm
    # body x = y_C × z with y_C = (−sin ψ, cos ψ, 0); y = z × x
    s, c = sin(yaw_rad), cos(yaw_rad)
    xx = c * zz
    xy = s * zz
    xz = -s * zy - c * zx
    nrm = sqrt(xx * xx + xy * xy + xz * xz)
    xx, xy, xz = xx / nrm, xy / nrm, xz / nrm
    yx = zy * xz - zz * xy
    yy = zz * xx - zx * xz
    yz = zx * xy - zy * xx
    # rotation matrix columns x, y, z (FRD axes in NED) -> quaternion (Shepperd)
    trace = xx + yy + zz
    if trace > 0.0:
        r = 2.0 * sqrt(trace + 1.0)
        qw, qx, qy, qz = 0.25 * r, (yz - zy) / r, (zx - xz) / r, (xy - yx) / r
    elif xx > yy and xx > zz:
        r = 2.0 * sqrt(1.0 + xx - yy - zz)
        qw, qx, qy, qz = (yz - zy) / r, 0.25 * r, (yx + xy) / r, (zx + xz) / r
    elif yy > zz:
        r = 2.0 * sqrt(1.0 + yy - xx - zz)
        qw, qx, qy, qz = (zx - xz) / r, (yx + xy) / r, 0.25 * r, (zy + yz) / r
    else:
        r = 2.0 * sqrt(1.0 + zz - xx - yy)
        qw, qx, qy, qz = (xy - yx) / r, (zx + xz) / r, (zy + yz) / r, 0.25 * r
    n = sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    if qw < 0.0:
        n = -n
    q = (qw / n, qx / n, qy / n, qz / n)
    return AttitudeSetpoint(q, thrust), (fn, fe, fd + g), acos(zz if zz < 1.0 else 1.0), saturated


def acceleration_bounds(
    hover_thrust_normalized: float,
    limits: AttitudeLimits,
    motion: MotionLimits | None = None,
    disturbance_ned_m_s2: Sequence[float] | None = None,
) -> tuple[Vec3, Vec3]:
    """Per-axis box on the commanded NED acceleration that the map realises without clipping.

    Vertical: up to the maximum thrust at full tilt, down to the minimum thrust, each capped by
    the motion limits (PX4 MPC_ACC_UP_MAX, MPC_ACC_DOWN_MAX). Horizontal: a rectangle inscribed
    in the tilt cone's circle at the weakest vertical thrust of the box, radius
    c = (g − a_down) tan(tilt), each half-width capped by MPC_ACC_HOR_MAX — so every point of the
    box is realisable. ``limits.horizontal_box`` "square" (or no disturbance given) is the
    inscribed square, c / √2 per axis; "disturbance" is the rectangle that leaves equal room beyond
    the estimated disturbance |ŵ| on both axes (:func:`disturbance_rectangle`): the square holds a
    steady push of at most c / √2 (7.4 m/s² at 55° with 2.5 m/s² down), the rectangle up to c
    along one axis, which seed 003's 3.5 m/s wind plus its periodic force term needs (8.2 m/s²).
    """
    g = GRAVITY_M_S2
    m = motion if motion is not None else MotionLimits(*(math.inf,) * 7)
    hover = usable_hover_thrust(hover_thrust_normalized)
    up = max(
        min(g * limits.thrust_max / hover * math.cos(math.radians(limits.max_tilt_deg)) - g, m.max_accel_up_m_s2), 0.0
    )
    down = max(min(g * (1.0 - limits.thrust_min / hover), m.max_accel_down_m_s2), 0.0)
    radius = (g - down) * limits.tan_max_tilt
    if limits.horizontal_box == "disturbance" and disturbance_ned_m_s2 is not None:
        h_n, h_e = disturbance_rectangle(radius, abs(disturbance_ned_m_s2[0]), abs(disturbance_ned_m_s2[1]))
    else:
        h_n = h_e = radius / math.sqrt(2.0)
    cap = m.max_accel_horizontal_m_s2
    h_n, h_e = min(h_n, cap), min(h_e, cap)
    return (-h_n, -h_e, -up), (h_n, h_e, down)


def disturbance_rectangle(radius: float, need_n: float, need_e: float) -> tuple[float, float]:
    """Half-widths (h_n, h_e) of the rectangle inscribed in a circle of ``radius`` with equal margins.

    Maximises the smaller margin h − need over the rectangles with h_n² + h_e² = radius²: the margins
    are equal, (need_n + s)² + (need_e + s)² = radius². No need gives the square; a need outside the
    circle (the thrust cannot hold it) gives the rectangle pointing along the need, with no margin.
    Non-finite needs give the square.
    """
    if not (isfinite(need_n) and isfinite(need_e)) or radius <= 0.0:
        return radius / sqrt(2.0), radius / sqrt(2.0)
    total = need_n + need_e
    disc = total * total - 2.0 * (need_n * need_n + need_e * need_e - radius * radius)
    if disc >= 0.0:
        s = 0.5 * (sqrt(disc) - total)
        if s >= 0.0:
            return need_n + s, need_e + s
    norm = sqrt(need_n * need_n + need_e * need_e)
    return radius * need_n / norm, radius * need_e / norm


__all__ = [
    "DEFAULT_HOVER_THRUST",
    "HORIZONTAL_BOXES",
    "AttitudeCommand",
    "AttitudeLimits",
    "MotionLimits",
    "acceleration_bounds",
    "acceleration_to_attitude",
    "disturbance_rectangle",
    "level_hover",
    "map_acceleration",
    "usable_hover_thrust",
]
