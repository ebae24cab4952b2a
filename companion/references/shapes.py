"""Generic reference shapes: hover, waypoints, circle, helix, figure-eight.

Every shape is placed by ``origin_ned_m`` (its centre or first point, NED) so a mission can put
it anywhere; offsets in the parameters are NED too, except the explicit ``climb_rate_m_s``
(positive up). Waypoints fly straight lines as minimum-jerk rest-to-rest moves timed to respect
the speed and acceleration limits; the periodic shapes can start from rest with ``ramp_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.references.base import (
    TrajectoryConfigError,
    VectorTrajectory,
    init_vector_trajectory,
    require_non_negative,
    require_positive,
)
from companion.references.segments import Harmonic, Piecewise, Quintic, hold, min_jerk_duration_s, rest_to_rest
from mavlink_bridge.types import ZERO3, Vec3

_HALF_PI = 0.5 * math.pi


@dataclass(frozen=True)
class Hover(VectorTrajectory):
    """Stay at ``origin_ned_m`` with a fixed yaw."""

    origin_ned_m: Vec3 = ZERO3
    yaw_rad: float = 0.0
    hold_s: float = 10.0

    def __post_init__(self) -> None:
        require_non_negative("hold_s", self.hold_s)
        init_vector_trajectory(self, hold((0.0, 0.0, 0.0), self.yaw_rad), self.origin_ned_m, self.hold_s)


@dataclass(frozen=True)
class Waypoints(VectorTrajectory):
    """Straight lines through NED points (relative to the origin), stopping at each one.

    Each leg is a minimum-jerk move whose duration respects ``max_speed_m_s``,
    ``max_accel_m_s2`` and, for yaw changes, ``max_yaw_rate_rad_s``; the vehicle then dwells
    ``dwell_s`` at the waypoint. The first point is the start.
    """

    points_ned_m: tuple[Vec3, ...] = (ZERO3,)
    yaws_rad: tuple[float, ...] | None = None
    max_speed_m_s: float = 1.0
    max_accel_m_s2: float = 1.0
    max_yaw_rate_rad_s: float = 1.0
    dwell_s: float = 0.0
    origin_ned_m: Vec3 = ZERO3

    def __post_init__(self) -> None:
        if len(self.points_ned_m) < 1:
            raise TrajectoryConfigError("points_ned_m needs at least one point")
        if self.yaws_rad is not None and len(self.yaws_rad) != len(self.points_ned_m):
            raise TrajectoryConfigError(
                f"yaws_rad has {len(self.yaws_rad)} entries for {len(self.points_ned_m)} points_ned_m"
            )
        require_positive("max_speed_m_s", self.max_speed_m_s)
        require_positive("max_accel_m_s2", self.max_accel_m_s2)
        require_positive("max_yaw_rate_rad_s", self.max_yaw_rate_rad_s)
        require_non_negative("dwell_s", self.dwell_s)
        pts = np.asarray(self.points_ned_m, dtype=float).reshape(-1, 3)
        yaws = [0.0] * len(pts) if self.yaws_rad is None else [float(y) for y in self.yaws_rad]
        segments: list[Quintic | Harmonic] = []
        junctions: list[float] = []
        t = 0.0
        for i in range(len(pts) - 1):
            dist = float(np.linalg.norm(pts[i + 1] - pts[i]))
            move_s = max(
                min_jerk_duration_s(dist, self.max_speed_m_s, self.max_accel_m_s2),
                1.875 * abs(yaws[i + 1] - yaws[i]) / self.max_yaw_rate_rad_s,
            )
            if move_s + self.dwell_s <= 0.0:
                continue  # a repeated waypoint without dwell adds nothing
            segments.append(rest_to_rest(pts[i], pts[i + 1], t, t + move_s, yaws[i], yaws[i + 1]))
            t += move_s + self.dwell_s
            junctions.append(t)
        if not segments:
            segments.append(hold(pts[0], yaws[0]))
        else:
            junctions.pop()
        init_vector_trajectory(self, Piecewise(segments, junctions), self.origin_ned_m, t)


@dataclass(frozen=True)
class Circle(VectorTrajectory):
    """Horizontal circle around ``origin_ned_m``, starting at its north point.

    ``angular_speed_rad_s`` > 0 turns clockwise seen from above (positive about NED z).
    ``duration_s`` is ``laps`` laps (plus half the ramp, the phase the ramp costs).
    """

    radius_m: float = 1.0
    angular_speed_rad_s: float = 0.5
    origin_ned_m: Vec3 = ZERO3
    yaw_rad: float = 0.0
    ramp_s: float = 0.0
    laps: float = 1.0

    def __post_init__(self) -> None:
        require_positive("radius_m", self.radius_m)
        require_positive("laps", self.laps)
        if not (math.isfinite(self.angular_speed_rad_s) and self.angular_speed_rad_s != 0.0):
            raise TrajectoryConfigError("angular_speed_rad_s must be a non-zero number")
        require_non_negative("ramp_s", self.ramp_s)
        w = self.angular_speed_rad_s
        impl = Harmonic(
            center=np.zeros(3),
            amplitude=np.array([self.radius_m, self.radius_m, 0.0]),
            omega_rad_s=np.array([w, w, 0.0]),
            phase_rad=np.array([0.0, -_HALF_PI, 0.0]),
            ramp_s=self.ramp_s,
            yaw_rad=self.yaw_rad,
        )
        init_vector_trajectory(self, impl, self.origin_ned_m, self.laps * 2.0 * math.pi / abs(w) + 0.5 * self.ramp_s)


@dataclass(frozen=True)
class Helix(VectorTrajectory):
    """A :class:`Circle` that climbs at ``climb_rate_m_s`` (positive up, i.e. NED down decreases)."""

    radius_m: float = 1.0
    angular_speed_rad_s: float = 0.5
    climb_rate_m_s: float = 0.1
    turns: float = 2.0
    origin_ned_m: Vec3 = ZERO3
    yaw_rad: float = 0.0
    ramp_s: float = 0.0

    def __post_init__(self) -> None:
        require_positive("radius_m", self.radius_m)
        require_positive("turns", self.turns)
        require_non_negative("ramp_s", self.ramp_s)
        if not (math.isfinite(self.angular_speed_rad_s) and self.angular_speed_rad_s != 0.0):
            raise TrajectoryConfigError("angular_speed_rad_s must be a non-zero number")
        w = self.angular_speed_rad_s
        impl = Harmonic(
            center=np.zeros(3),
            amplitude=np.array([self.radius_m, self.radius_m, 0.0]),
            omega_rad_s=np.array([w, w, 0.0]),
            phase_rad=np.array([0.0, -_HALF_PI, 0.0]),
            rate=np.array([0.0, 0.0, -self.climb_rate_m_s]),
            ramp_s=self.ramp_s,
            yaw_rad=self.yaw_rad,
        )
        init_vector_trajectory(self, impl, self.origin_ned_m, self.turns * 2.0 * math.pi / abs(w) + 0.5 * self.ramp_s)


@dataclass(frozen=True)
class FigureEight(VectorTrajectory):
    """Lissajous 1:2 figure-eight: N = a sin(ωt), E = b sin(2ωt), ω = 2π / period.

    Crosses ``origin_ned_m`` at t = 0 heading north-east; ``duration_s`` is ``periods`` periods.
    """

    amplitude_north_m: float = 2.0
    amplitude_east_m: float = 1.0
    period_s: float = 8.0
    origin_ned_m: Vec3 = ZERO3
    yaw_rad: float = 0.0
    ramp_s: float = 0.0
    periods: float = 1.0

    def __post_init__(self) -> None:
        require_positive("amplitude_north_m", self.amplitude_north_m)
        require_positive("periods", self.periods)
        require_positive("amplitude_east_m", self.amplitude_east_m)
        require_positive("period_s", self.period_s)
        require_non_negative("ramp_s", self.ramp_s)
        w = 2.0 * math.pi / self.period_s
        impl = Harmonic(
            center=np.zeros(3),
            amplitude=np.array([self.amplitude_north_m, self.amplitude_east_m, 0.0]),
            omega_rad_s=np.array([w, 2.0 * w, 0.0]),
            phase_rad=np.array([-_HALF_PI, -_HALF_PI, 0.0]),
            ramp_s=self.ramp_s,
            yaw_rad=self.yaw_rad,
        )
        init_vector_trajectory(self, impl, self.origin_ned_m, self.periods * self.period_s + 0.5 * self.ramp_s)


__all__ = ["Circle", "FigureEight", "Helix", "Hover", "Waypoints"]
