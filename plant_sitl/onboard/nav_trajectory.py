"""Motion primitives of the AUTO modes: straight lines with a trapezoidal speed profile, yaw slew, stopping point.

:class:`_Line` moves a reference from start to end with position, velocity and acceleration feed-forward,
speed- and acceleration-limited per direction (``MPC_XY_CRUISE`` / ``MPC_Z_V_AUTO_UP/DN``, ``MPC_ACC_HOR`` /
``MPC_ACC_UP_MAX`` / ``_DOWN_MAX``), starting from the vehicle's speed along the line and ending at rest, so the
position loop never sees a step. PX4's FlightTaskAuto uses a jerk-limited generator with the same limits.
:class:`_Yaw` slews the heading at ``MPC_YAWRAUTO_MAX``; :func:`_braking_point` is PX4's stopping point;
:class:`_Goto` combines a line and a yaw slew with the ``NAV_ACC_RAD`` / ``NAV_MC_ALT_RAD`` acceptance test.
"""

from __future__ import annotations

import math

from mavlink_bridge.types import Vec3
from plant_sitl.onboard.position_control import NAN3, NavState, TrajectorySetpoint
from plant_sitl.parameters.px4_groups import NavigatorParams

NAN = math.nan


_fin = math.isfinite  # an alias, not a wrapper: one call less on the 4 ms control path


def _wrap_pi(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _dir_limit(u: Vec3, xy: float, up: float, down: float) -> float:
    """Largest speed (or acceleration) along unit vector u within the horizontal and vertical limits."""
    h, lim = math.hypot(u[0], u[1]), math.inf
    if h > 1e-9:
        lim = xy / h
    if abs(u[2]) > 1e-9:
        lim = min(lim, (down if u[2] > 0.0 else up) / abs(u[2]))
    return lim if _fin(lim) else xy


class _Line:
    """Straight line start -> end, trapezoidal speed profile from speed v0 (along the line) to rest."""

    __slots__ = ("_a", "_a_dec", "_d", "_t0", "_t1", "_t2", "_t3", "_u", "_v0", "_vp", "end", "start")

    def __init__(self, start: Vec3, end: Vec3, t0: float, p: NavigatorParams, v_xy: float, v0_ned: Vec3 = NAN3,
                 v_up: float = NAN, v_down: float = NAN) -> None:
        self.start, self.end, self._t0 = start, end, t0
        d = (end[0] - start[0], end[1] - start[1], end[2] - start[2])
        self._d = math.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
        if not (self._d > 1e-6 and _fin(self._d)):
            self._d, self._u, self._a, self._a_dec, self._v0, self._vp = 0.0, (0.0, 0.0, 0.0), 1.0, 1.0, 0.0, 0.0
            self._t1 = self._t2 = self._t3 = 0.0
            return
        u = self._u = (d[0] / self._d, d[1] / self._d, d[2] / self._d)
        vmax = _dir_limit(u, v_xy, v_up if _fin(v_up) else p.up_speed_m_s, v_down if _fin(v_down) else p.down_speed_m_s)
        a = self._a = _dir_limit(u, p.acc_hor_m_s2, p.acc_up_m_s2, p.acc_down_m_s2)
        v0 = u[0] * v0_ned[0] + u[1] * v0_ned[1] + u[2] * v0_ned[2]
        v0 = self._v0 = min(max(v0, 0.0), vmax) if _fin(v0) else 0.0
        if v0 * v0 / (2.0 * a) >= self._d:  # cannot stop in time at a: brake harder, reach the end at rest
            self._vp, self._a_dec, self._t1, self._t2 = v0, v0 * v0 / (2.0 * self._d), 0.0, 0.0
        else:
            vp = self._vp = min(vmax, math.sqrt((2.0 * a * self._d + v0 * v0) / 2.0))
            self._a_dec = a
            self._t1 = (vp - v0) / a
            cruise = self._d - (vp * vp - v0 * v0) / (2.0 * a) - vp * vp / (2.0 * a)
            self._t2 = self._t1 + max(cruise, 0.0) / vp
        self._t3 = self._t2 + self._vp / self._a_dec

    def done(self, t: float) -> bool:
        """The reference has reached the end."""
        return t - self._t0 >= self._t3

    def sample(self, t: float) -> tuple[Vec3, Vec3, Vec3]:
        """Position, velocity and acceleration of the reference at time t."""
        tau = max(t - self._t0, 0.0)
        if tau >= self._t3:
            return self.end, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        if tau < self._t1:
            acc, v = self._a, self._v0 + self._a * tau
            s = self._v0 * tau + 0.5 * self._a * tau * tau
        else:
            s1 = self._v0 * self._t1 + 0.5 * self._a * self._t1 ** 2
            if tau < self._t2:
                acc, v, s = 0.0, self._vp, s1 + self._vp * (tau - self._t1)
            else:
                td = tau - self._t2
                acc, v = -self._a_dec, self._vp - self._a_dec * td
                s = s1 + self._vp * (self._t2 - self._t1) + self._vp * td - 0.5 * self._a_dec * td * td
        u, p0 = self._u, self.start
        return ((p0[0] + u[0] * s, p0[1] + u[1] * s, p0[2] + u[2] * s), (u[0] * v, u[1] * v, u[2] * v),
                (u[0] * acc, u[1] * acc, u[2] * acc))


def _braking_point(st: NavState, p: NavigatorParams) -> Vec3:
    """Where the vehicle stops from its current velocity at the AUTO acceleration limits (PX4 stop point)."""
    pos, v = st.position_ned_m, st.velocity_ned_m_s
    speed = math.sqrt(sum(c * c for c in v))
    if not (_fin(speed) and speed > 1e-3):
        return pos
    u = (v[0] / speed, v[1] / speed, v[2] / speed)
    dist = speed * speed / (2.0 * _dir_limit(u, p.acc_hor_m_s2, p.acc_up_m_s2, p.acc_down_m_s2))
    return (pos[0] + u[0] * dist, pos[1] + u[1] * dist, pos[2] + u[2] * dist)


class _Yaw:
    """Yaw setpoint slewed towards a target at MPC_YAWRAUTO_MAX."""

    __slots__ = ("_last_t", "target", "yaw")

    def __init__(self, yaw: float, t: float) -> None:
        self.yaw = self.target = yaw if _fin(yaw) else 0.0
        self._last_t = t

    def step(self, t: float, rate_max: float) -> tuple[float, float]:
        dt = t - self._last_t if _fin(t - self._last_t) else 0.0
        self._last_t = t
        err = _wrap_pi(self.target - self.yaw)
        step = max(min(err, rate_max * max(dt, 0.0)), -rate_max * max(dt, 0.0))
        self.yaw = _wrap_pi(self.yaw + step)
        rate = 0.0 if abs(err) <= abs(step) + 1e-9 else math.copysign(rate_max, err)
        return self.yaw, rate


def _fill(v: Vec3, default: Vec3) -> Vec3:
    """The vector with its non-finite components taken from ``default``."""
    return (v[0] if _fin(v[0]) else default[0], v[1] if _fin(v[1]) else default[1], v[2] if _fin(v[2]) else default[2])


def _heading_to(a: Vec3, b: Vec3, fallback: float) -> float:
    dx, dy = b[0] - a[0], b[1] - a[1]
    return math.atan2(dy, dx) if math.hypot(dx, dy) > 1.0 else fallback


class _Goto:
    """A line plus a yaw slew: the motion primitive of Hold, Return and Mission."""

    def __init__(self, st: NavState, t: float, end: Vec3, p: NavigatorParams, *, speed: float = NAN,
                 yaw: float = NAN, v_up: float = NAN, v_down: float = NAN) -> None:
        pos = st.position_ned_m
        end = _fill(end, pos)
        self.p = p
        self.line = _Line(pos, end, t, p, speed if _fin(speed) and speed > 0 else p.cruise_speed_m_s,
                          st.velocity_ned_m_s, v_up, v_down)
        self.yaw = _Yaw(st.yaw_rad, t)
        self.yaw.target = yaw if _fin(yaw) else _heading_to(pos, end, self.yaw.yaw)

    def setpoint(self, t: float) -> TrajectorySetpoint:
        pos, vel, acc = self.line.sample(t)
        yaw, rate = self.yaw.step(t, self.p.yaw_rate_max_rad_s)
        return TrajectorySetpoint(pos, vel, acc, yaw, rate)

    def reached(self, st: NavState, t: float, radius: float = NAN, *, wait_line: bool = False) -> bool:
        e, pos = self.line.end, st.position_ned_m
        r = radius if _fin(radius) and radius > 0 else self.p.acceptance_radius_m
        close = math.hypot(pos[0] - e[0], pos[1] - e[1]) <= r and abs(pos[2] - e[2]) <= self.p.altitude_acceptance_m
        return close and (self.line.done(t) or not wait_line)


__all__: list[str] = []  # package-internal helpers of nav_modes and nav_mission
