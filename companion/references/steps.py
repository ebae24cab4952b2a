"""Setpoint steps: piecewise-constant position and yaw, each commanded from its time on (no smoothing).

Seed 001 commands its step responses (Table 3) and its 5-waypoint square (eq. 38) as setpoint steps: the
reference jumps to the next point at its time and holds it. Velocity and acceleration feed-forward are zero
throughout (a hold). ``points_ned_m[i]`` and ``yaws_rad[i]`` hold from ``times_s[i]`` (the first time is 0) to
the next time, the last until ``end_s``; positions relative to ``origin_ned_m``.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

from companion.references.base import TrajectoryConfigError, VectorTrajectory, init_vector_trajectory
from companion.references.segments import Harmonic, Piecewise, hold
from mavlink_bridge.types import ZERO3, Vec3


@dataclass(frozen=True)
class SetpointSteps(VectorTrajectory):
    """Hold ``points_ned_m[i]`` at yaw ``yaws_rad[i]`` from ``times_s[i]`` on, until ``end_s``."""

    points_ned_m: tuple[Vec3, ...] = (ZERO3,)
    times_s: tuple[float, ...] = (0.0,)
    yaws_rad: tuple[float, ...] | None = None
    end_s: float = 10.0
    origin_ned_m: Vec3 = ZERO3

    def __post_init__(self) -> None:
        n = len(self.points_ned_m)
        if n < 1 or len(self.times_s) != n:
            raise TrajectoryConfigError(f"times_s needs one time per point ({n} points), got {len(self.times_s)}")
        yaws = (0.0,) * n if self.yaws_rad is None else self.yaws_rad
        if len(yaws) != n:
            raise TrajectoryConfigError(f"yaws_rad needs one yaw per point ({n} points), got {len(yaws)}")
        times = [float(t) for t in self.times_s]
        if times[0] != 0.0 or any(not (b > a) for a, b in itertools.pairwise(times)):
            raise TrajectoryConfigError(f"times_s must start at 0 and increase, got {self.times_s!r}")
        if not (math.isfinite(self.end_s) and self.end_s > times[-1]):
            raise TrajectoryConfigError(f"end_s must be after the last step time {times[-1]}, got {self.end_s!r}")
        if not all(math.isfinite(v) for p in self.points_ned_m for v in p) or not all(math.isfinite(y) for y in yaws):
            raise TrajectoryConfigError("points_ned_m and yaws_rad must be finite")
        segments: list[Harmonic] = [hold(p, float(y)) for p, y in zip(self.points_ned_m, yaws, strict=True)]
        init_vector_trajectory(self, Piecewise(segments, times[1:]), self.origin_ned_m, self.end_s)


__all__ = ["SetpointSteps"]
