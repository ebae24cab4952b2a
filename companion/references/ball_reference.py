"""A reference that moves to the latest predicted catch point within velocity and acceleration limits.

Seed 002 sets the reference command to x̂_c and keeps tracking its updates. A bare step would ask
the controller for an infinite acceleration at every update; :class:`InterceptReference` instead
re-plans, at each :meth:`InterceptReference.retarget`, a time-optimal rest-at-the-end move from its
own current reference state (position and velocity stay continuous): per NED axis accelerate at
the limit, coast at the speed limit if reached, brake at the limit to stop on the target
(bang-coast-bang). The horizontal limits are shared between north and east in proportion to the
distance each still has to go, so a move from rest follows a straight line and the total
acceleration stays within ``max_accel_m_s2``. The preview (position, velocity, acceleration
feed-forward) is exact for the planned move, which is what the MPC's horizon samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.references.base import TrajectoryPoint
from mavlink_bridge.types import Vec3


@dataclass(frozen=True, slots=True)
class ReferenceLimits:
    """Limits of the planned reference (horizontal: norm shared by north and east; vertical separate)."""

    max_speed_m_s: float = 3.0
    max_accel_m_s2: float = 4.0
    max_vertical_speed_m_s: float = 1.0
    max_vertical_accel_m_s2: float = 2.0
    retarget_threshold_m: float = 0.002

    def __post_init__(self) -> None:
        for name in ("max_speed_m_s", "max_accel_m_s2", "max_vertical_speed_m_s", "max_vertical_accel_m_s2"):
            value = getattr(self, name)
            if not value > 0:
                raise ValueError(f"reference {name} must be > 0 (inf: unlimited), got {value}")


def plan_axis(t0: float, p0: float, v0: float, target: float, v_max: float, a_max: float) -> np.ndarray:
    """Time-optimal move of one axis to rest at ``target``: pieces (k, 4) of (t_start, p, v, a)."""
    if not math.isfinite(a_max):
        return np.array([[t0, target, 0.0, 0.0]])
    v0 = max(-v_max, min(v_max, v0))
    d = target - p0
    stop = v0 * abs(v0) / (2.0 * a_max)
    if abs(d) < 1e-12 and abs(v0) < 1e-12:
        return np.array([[t0, target, 0.0, 0.0]])
    s = 1.0 if d - stop > 0.0 else -1.0
    u0, dist = s * v0, s * d  # aligned with the direction of the first acceleration
    peak = math.sqrt(max(0.0, a_max * dist + 0.5 * u0 * u0))
    if peak <= v_max:
        t1, t2, t3 = (peak - u0) / a_max, 0.0, peak / a_max
    else:
        peak = v_max
        t1 = (v_max - u0) / a_max
        t3 = v_max / a_max
        t2 = max(0.0, (dist - (v_max * v_max - u0 * u0) / (2.0 * a_max) - v_max * v_max / (2.0 * a_max)) / v_max)
    t1 = max(0.0, t1)
    p1 = p0 + v0 * t1 + 0.5 * s * a_max * t1 * t1
    p2 = p1 + s * peak * t2
    return np.array([
        [t0, p0, v0, s * a_max],
        [t0 + t1, p1, s * peak, 0.0],
        [t0 + t1 + t2, p2, s * peak, -s * a_max],
        [t0 + t1 + t2 + t3, target, 0.0, 0.0],
    ])


def _evaluate(pieces: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    i = np.clip(np.searchsorted(pieces[:, 0], t, side="right") - 1, 0, len(pieces) - 1)
    row = pieces[i]
    dt = t - row[:, 0]
    last = i == len(pieces) - 1
    dt = np.where(last, 0.0, dt)  # at rest on the target after the last switch
    p = row[:, 1] + row[:, 2] * dt + 0.5 * row[:, 3] * dt * dt
    v = row[:, 2] + row[:, 3] * dt
    a = np.where(last, 0.0, row[:, 3])
    return p, v, a


class InterceptReference:
    """A :class:`~companion.references.Trajectory` re-planned towards each new target.

    Times are the caller's trajectory times (the flight's segment time); re-planning at ``t_s``
    starts from the reference's own state at ``t_s``.

    Args:
        start_ned_m: Where the reference rests until the first target.
        limits: Speed and acceleration limits.
        yaw_rad: Constant yaw of the reference.
    """

    def __init__(self, start_ned_m: Vec3, limits: ReferenceLimits | None = None, *, yaw_rad: float = 0.0) -> None:
        self.limits = limits or ReferenceLimits()
        self.yaw_rad = float(yaw_rad)
        self._axes = [np.array([[-math.inf, float(x), 0.0, 0.0]]) for x in start_ned_m]
        self._target: Vec3 = (float(start_ned_m[0]), float(start_ned_m[1]), float(start_ned_m[2]))
        self.retargets = 0

    @property
    def duration_s(self) -> float:
        """Open-ended: the reference rests on its last target."""
        return math.inf

    @property
    def target_ned_m(self) -> Vec3:
        """The target being flown to."""
        return self._target

    def retarget(self, t_s: float, target_ned_m: Vec3) -> bool:
        """Plan from the reference state at ``t_s`` to ``target_ned_m``; False if it moved less than the threshold."""
        target = (float(target_ned_m[0]), float(target_ned_m[1]), float(target_ned_m[2]))
        if not all(math.isfinite(x) for x in target):
            return False
        if math.dist(target, self._target) < self.limits.retarget_threshold_m:
            return False
        lim = self.limits
        t = np.array([float(t_s)])
        state = [_evaluate(pieces, t) for pieces in self._axes]
        p = [float(s[0][0]) for s in state]
        v = [float(s[1][0]) for s in state]
        # share the horizontal limits by the distance each axis still has to go (stop included)
        go = []
        for i in range(2):
            stop = v[i] * abs(v[i]) / (2.0 * lim.max_accel_m_s2) if math.isfinite(lim.max_accel_m_s2) else 0.0
            go.append(abs(target[i] - p[i] - stop))
        norm = math.hypot(go[0], go[1])
        shares = [max(0.2, g / norm) if norm > 1e-9 else 1.0 / math.sqrt(2.0) for g in go]
        self._axes = [
            plan_axis(float(t_s), p[i], v[i], target[i], lim.max_speed_m_s * shares[i], lim.max_accel_m_s2 * shares[i])
            for i in range(2)
        ]
        self._axes.append(plan_axis(float(t_s), p[2], v[2], target[2], lim.max_vertical_speed_m_s,
                                    lim.max_vertical_accel_m_s2))
        self._target = target
        self.retargets += 1
        return True

    def evaluate_stack(self, t_s: np.ndarray) -> np.ndarray:
        """Stack (n, 3, 4): ``[:, d, :3]`` d-th derivative of the NED position, ``[:, 0, 3]`` yaw."""
        t = np.asarray(t_s, dtype=float)
        out = np.zeros((t.shape[0], 3, 4))
        for axis, pieces in enumerate(self._axes):
            p, v, a = _evaluate(pieces, t)
            out[:, 0, axis], out[:, 1, axis], out[:, 2, axis] = p, v, a
        out[:, 0, 3] = self.yaw_rad
        return out

    def sample(self, t_s: float) -> TrajectoryPoint:
        """Reference at one time."""
        p, v, a = self.evaluate_stack(np.array([float(t_s)]))[0, :, :3].tolist()
        return TrajectoryPoint((p[0], p[1], p[2]), (v[0], v[1], v[2]), (a[0], a[1], a[2]), self.yaw_rad)


__all__ = ["InterceptReference", "ReferenceLimits", "plan_axis"]
