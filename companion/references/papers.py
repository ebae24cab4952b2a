"""The reference trajectories of the seed papers, in NED.

Both papers write positions as (x, y, z) with z the altitude (up); here x → north, y → east,
z → −down, relative to ``origin_ned_m``.

* :class:`TubeMpcPaperTrajectory` — "Robust Trajectory Tracking Control for UAVs Based on
  Invariant Sets" (seed 003), §4.2: vertical take-off (0,0,0) → (0,0,0.5) m in 0–5 s;
  point-to-point to (2,0,0.5) in 5–10 s; x = 2cos(0.1π(t−10)), y = 2sin(0.2π(t−10)),
  z = 0.5 + 0.05(t−10) for 10–50 s; linear motion at 0.2 m/s after 50 s. The paper's last
  segment names (0,0,2.5) while its 50-s point is (2,0,2.5); we fly from there to (0,0,2.5) at
  0.2 m/s (arriving at 60 s) and hold, which also makes the paper's 60–70 s wind test a hover.
  The take-off and point-to-point legs are minimum-jerk moves; the velocity jumps the paper's
  definition has at 10, 50 and 60 s are replaced by C² quintic transitions over a window of
  ``blend_s`` centred on each jump (0 = the paper's exact piecewise definition, continuous in
  position only).
* :class:`PiLambdaDSquare` — "Improved Performance in Quadrotor Trajectory Tracking Using MIMO
  PI^λ-D Control" (seed 001), eq. 38: waypoints (0,0,1) → (1,0,1) → (1,1,1) → (0,1,1) →
  (0,0,1) m commanded at t = 0, 5, 10, 15, 20 s, a yaw command at 25 s, 30 s total. The paper
  steps the setpoint; here each step becomes a minimum-jerk move starting at the step time
  and timed to the speed/acceleration limits. The paper does not give the yaw value; the
  default ``yaw_final_rad`` = π/2 is our assumption.
* :class:`PiLambdaDHelix` — same paper, eq. 39: x = sin(ωt), y = cos(ωt), z = −t/40 + 1.25,
  ψ = 0, ω = 3π/20, 35 s (a descending helix).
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
from companion.references.segments import (
    Harmonic,
    Piecewise,
    Quintic,
    hold,
    min_jerk_duration_s,
    rest_to_rest,
    transition,
)
from mavlink_bridge.types import ZERO3, Vec3


def _ned(x: float, y: float, z_up: float) -> np.ndarray:
    return np.array([x, y, -z_up])


@dataclass(frozen=True)
class TubeMpcPaperTrajectory(VectorTrajectory):
    """Seed 003 §4.2 reference (see the module docstring for the interpretation)."""

    origin_ned_m: Vec3 = ZERO3
    blend_s: float = 1.5
    final_speed_m_s: float = 0.2
    end_s: float = 70.0
    yaw_rad: float = 0.0

    def __post_init__(self) -> None:
        require_non_negative("blend_s", self.blend_s)
        require_positive("final_speed_m_s", self.final_speed_m_s)
        if self.blend_s > 4.0:
            raise TrajectoryConfigError(f"blend_s must be <= 4 s (segments are 5 s apart), got {self.blend_s}")
        psi = self.yaw_rad
        circle_end = _ned(2.0, 0.0, 2.5)
        final = _ned(0.0, 0.0, 2.5)
        leg = final - circle_end
        arrive_s = 50.0 + float(np.linalg.norm(leg)) / self.final_speed_m_s
        if self.end_s < arrive_s:
            raise TrajectoryConfigError(f"end_s={self.end_s} ends before the final point is reached ({arrive_s} s)")
        w = 0.1 * math.pi
        takeoff = rest_to_rest(_ned(0.0, 0.0, 0.0), _ned(0.0, 0.0, 0.5), 0.0, 5.0, psi, psi)
        point_to_point = rest_to_rest(_ned(0.0, 0.0, 0.5), _ned(2.0, 0.0, 0.5), 5.0, 10.0, psi, psi)
        lissajous = Harmonic(
            center=_ned(0.0, 0.0, 0.5),
            amplitude=np.array([2.0, 2.0, 0.0]),
            omega_rad_s=np.array([w, 2.0 * w, 0.0]),
            phase_rad=np.array([0.0, -0.5 * math.pi, 0.0]),
            rate=np.array([0.0, 0.0, -0.05]),
            t_ref_s=10.0,
            yaw_rad=psi,
        )
        line = Harmonic(
            center=circle_end, rate=leg / np.linalg.norm(leg) * self.final_speed_m_s, t_ref_s=50.0, yaw_rad=psi
        )
        pieces: list[Quintic | Harmonic] = [takeoff, point_to_point, lissajous, line, hold(final, psi)]
        junctions = [5.0, 10.0, 50.0, arrive_s]
        h = 0.5 * self.blend_s
        if h > 0.0:  # the paper's velocity jumps at 10 s, 50 s and on arrival → C² quintics
            segments: list[Quintic | Harmonic] = [takeoff]
            edges = [5.0]
            for k, t_jump in ((1, 10.0), (2, 50.0), (3, arrive_s)):
                segments += [pieces[k], transition(pieces[k], pieces[k + 1], t_jump - h, t_jump + h)]
                edges += [t_jump - h, t_jump + h]
            segments.append(pieces[4])
            pieces, junctions = segments, edges
        impl = Piecewise(pieces, junctions)
        init_vector_trajectory(self, impl, self.origin_ned_m, self.end_s)


@dataclass(frozen=True)
class PiLambdaDSquare(VectorTrajectory):
    """Seed 001 eq. 38: the 5-waypoint horizontal square at 1 m, smoothed; yaw step at 25 s."""

    origin_ned_m: Vec3 = ZERO3
    side_m: float = 1.0
    altitude_m: float = 1.0
    max_speed_m_s: float = 1.0
    max_accel_m_s2: float = 1.0
    max_yaw_rate_rad_s: float = 1.0
    yaw_final_rad: float = 0.5 * math.pi

    def __post_init__(self) -> None:
        require_positive("side_m", self.side_m)
        require_positive("max_speed_m_s", self.max_speed_m_s)
        require_positive("max_accel_m_s2", self.max_accel_m_s2)
        require_positive("max_yaw_rate_rad_s", self.max_yaw_rate_rad_s)
        s, h = self.side_m, self.altitude_m
        pts = [_ned(0, 0, h), _ned(s, 0, h), _ned(s, s, h), _ned(0, s, h), _ned(0, 0, h)]
        move_s = min_jerk_duration_s(s, self.max_speed_m_s, self.max_accel_m_s2)
        yaw_s = 1.875 * abs(self.yaw_final_rad) / self.max_yaw_rate_rad_s
        if move_s > 5.0 or yaw_s > 5.0:
            raise TrajectoryConfigError(
                f"limits too low: a leg needs {move_s:.2f} s and the yaw turn {yaw_s:.2f} s, the paper allows 5 s"
            )
        segments: list[Quintic | Harmonic] = [hold(pts[0])]
        for i in range(4):
            t0 = 5.0 * (i + 1)
            segments.append(rest_to_rest(pts[i], pts[i + 1], t0, t0 + move_s))
        segments.append(rest_to_rest(pts[4], pts[4], 25.0, 25.0 + yaw_s, 0.0, self.yaw_final_rad))
        init_vector_trajectory(self, Piecewise(segments, [5.0, 10.0, 15.0, 20.0, 25.0]), self.origin_ned_m, 30.0)


@dataclass(frozen=True)
class PiLambdaDHelix(VectorTrajectory):
    """Seed 001 eq. 39: x = sin ωt, y = cos ωt, z = −t/40 + 1.25 (altitude), ψ = 0, 35 s."""

    origin_ned_m: Vec3 = ZERO3
    omega_rad_s: float = 3.0 * math.pi / 20.0
    end_s: float = 35.0
    ramp_s: float = 0.0

    def __post_init__(self) -> None:
        require_positive("omega_rad_s", self.omega_rad_s)
        require_positive("end_s", self.end_s)
        require_non_negative("ramp_s", self.ramp_s)
        w = self.omega_rad_s
        impl = Harmonic(
            center=_ned(0.0, 0.0, 1.25),
            amplitude=np.array([1.0, 1.0, 0.0]),
            omega_rad_s=np.array([w, w, 0.0]),
            phase_rad=np.array([-0.5 * math.pi, 0.0, 0.0]),
            rate=np.array([0.0, 0.0, 1.0 / 40.0]),
            ramp_s=self.ramp_s,
        )
        init_vector_trajectory(self, impl, self.origin_ned_m, self.end_s)


__all__ = ["PiLambdaDHelix", "PiLambdaDSquare", "TubeMpcPaperTrajectory"]
