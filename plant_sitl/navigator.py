"""AUTO flight modes of the SITL vehicle: Takeoff, Hold, Land, Return and Mission (PX4 navigator + FlightTaskAuto).

Each mode turns the current :class:`NavState` and a time into a :class:`TrajectorySetpoint` for
:class:`plant_sitl.position_control.PositionController`. Motion between points is a straight line with a
trapezoidal speed profile (position + velocity + acceleration feed-forward), speed- and acceleration-limited
per direction (``MPC_XY_CRUISE`` / ``MPC_Z_V_AUTO_UP/DN``, ``MPC_ACC_HOR`` / ``MPC_ACC_UP_MAX`` / ``_DOWN_MAX``),
so the position loop never sees a step. PX4 uses a jerk-limited generator instead; the speeds, limits and
the behaviour it produces are the same:

* Takeoff (``takeoff.cpp``): climb at ``MPC_TKO_SPEED`` to the resolved altitude at the current position, never
  below the current altitude; done within ``NAV_MC_ALT_RAD``. While landed it commands a plain climb rate
  (what triggers the position controller's takeoff ramp).
* Hold (``loiter.cpp``): brake to the stopping point, or go to a given point; ``reposition`` is DO_REPOSITION.
* Land (``FlightTaskAuto::_prepareLandSetpoints``): hold x/y, descend at ``MPC_Z_V_AUTO_DN`` above
  ``MPC_LAND_ALT1``, at ``MPC_LAND_SPEED`` below ``MPC_LAND_ALT2``, linearly in between; done when landed.
* Return (``rtl_direct_land``): climb to ``RTL_RETURN_ALT`` if lower, fly home at ``MPC_XY_CRUISE``, descend to
  ``RTL_DESCEND_ALT``, wait ``RTL_LAND_DELAY`` (< 0: forever), land.
* Mission (``mission_block.cpp``): NAV_WAYPOINT / NAV_LOITER_TIME (param1 hold s, param2 acceptance radius,
  param4 yaw deg), NAV_TAKEOFF, NAV_LAND, NAV_RETURN_TO_LAUNCH; reached within the acceptance radius and
  ``NAV_MC_ALT_RAD``; other commands are skipped. Started on the ground it takes off first.

Heights are above ``home_ned_m`` (NED z = home z - altitude).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields
from enum import Enum, IntEnum

from mavlink_bridge.types import LandedState, Vec3
from plant_sitl.position_control import NAN3, NavState, TrajectorySetpoint

NAN = math.nan
_D2R = math.pi / 180.0

_NAV_PARAMS: Mapping[str, tuple[str, float, float]] = {
    "takeoff_speed_m_s": ("MPC_TKO_SPEED", 1.5, 1.0),
    "land_speed_m_s": ("MPC_LAND_SPEED", 0.7, 1.0),
    "land_alt1_m": ("MPC_LAND_ALT1", 10.0, 1.0),
    "land_alt2_m": ("MPC_LAND_ALT2", 5.0, 1.0),
    "cruise_speed_m_s": ("MPC_XY_CRUISE", 5.0, 1.0),
    "up_speed_m_s": ("MPC_Z_V_AUTO_UP", 3.0, 1.0),
    "down_speed_m_s": ("MPC_Z_V_AUTO_DN", 1.5, 1.0),
    "acc_hor_m_s2": ("MPC_ACC_HOR", 3.0, 1.0),
    "acc_up_m_s2": ("MPC_ACC_UP_MAX", 4.0, 1.0),
    "acc_down_m_s2": ("MPC_ACC_DOWN_MAX", 3.0, 1.0),
    "yaw_rate_max_rad_s": ("MPC_YAWRAUTO_MAX", 60.0, _D2R),
    "acceptance_radius_m": ("NAV_ACC_RAD", 2.0, 1.0),
    "altitude_acceptance_m": ("NAV_MC_ALT_RAD", 0.8, 1.0),
    "takeoff_alt_m": ("MIS_TAKEOFF_ALT", 2.5, 1.0),
    "rtl_return_alt_m": ("RTL_RETURN_ALT", 30.0, 1.0),
    "rtl_descend_alt_m": ("RTL_DESCEND_ALT", 10.0, 1.0),
    "rtl_land_delay_s": ("RTL_LAND_DELAY", 0.0, 1.0),
}


@dataclass(frozen=True, slots=True)
class NavigatorParams:
    """Speeds, limits and altitudes of the AUTO modes, named after PX4 parameters (see ``_NAV_PARAMS``)."""

    takeoff_speed_m_s: float = 1.5
    land_speed_m_s: float = 0.7
    land_alt1_m: float = 10.0
    land_alt2_m: float = 5.0
    cruise_speed_m_s: float = 5.0
    up_speed_m_s: float = 3.0
    down_speed_m_s: float = 1.5
    acc_hor_m_s2: float = 3.0
    acc_up_m_s2: float = 4.0
    acc_down_m_s2: float = 3.0
    yaw_rate_max_rad_s: float = 60.0 * _D2R
    acceptance_radius_m: float = 2.0
    altitude_acceptance_m: float = 0.8
    takeoff_alt_m: float = 2.5
    rtl_return_alt_m: float = 30.0
    rtl_descend_alt_m: float = 10.0
    rtl_land_delay_s: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            positive = f.name.endswith(("_m_s", "_m_s2", "_rad_s")) or f.name == "acceptance_radius_m"
            if not math.isfinite(value) or (value <= 0.0 if positive else value < 0.0 and f.name != "rtl_land_delay_s"):
                raise ValueError(f"{_NAV_PARAMS[f.name][0]} ({f.name}) = {value} is out of range")

    @classmethod
    def from_params(cls, get: Callable[[str], float]) -> NavigatorParams:
        """Read from a parameter table by PX4 name; unknown names (LookupError/ValueError) keep PX4 defaults."""
        values: dict[str, float] = {}
        for name, (param, default, scale) in _NAV_PARAMS.items():
            try:
                raw = float(get(param))
            except (LookupError, ValueError):
                raw = default
            values[name] = raw * scale
        return cls(**values)

    @staticmethod
    def px4_defaults() -> Mapping[str, float]:
        """PX4 parameter name -> default for every parameter read here."""
        return {param: default for param, default, _ in _NAV_PARAMS.values()}


def _fin(x: float) -> bool:
    return math.isfinite(x)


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


def _valid(sp: TrajectorySetpoint) -> TrajectorySetpoint:
    """Make every axis controlled (x/y in pairs) so the position controller never falls into its failsafe."""
    p, v, a = list(sp.position_ned_m), list(sp.velocity_ned_m_s), list(sp.acceleration_ned_m_s2)
    for vec in (p, v, a):
        if not (_fin(vec[0]) and _fin(vec[1])):
            vec[0] = vec[1] = NAN
    for i in range(3):
        if not (_fin(p[i]) or _fin(v[i]) or _fin(a[i])):
            v[i] = 0.0
    if not (_fin(v[0]) and _fin(v[1])) and not (_fin(p[0]) and _fin(p[1])) and not (_fin(a[0]) and _fin(a[1])):
        v[0] = v[1] = 0.0
    return TrajectorySetpoint((p[0], p[1], p[2]), (v[0], v[1], v[2]), (a[0], a[1], a[2]), sp.yaw_rad,
                              sp.yaw_rate_rad_s)


class NavMode:
    """Common behaviour: guarded ``start`` / ``update`` (never raise), ``done`` and ``landed_state_hint``."""

    def __init__(self, params: NavigatorParams | None = None) -> None:
        self.params = params or NavigatorParams()
        self.done = False
        self.fault_count = 0
        self.landed_state_hint = LandedState.IN_AIR
        self._fallback = TrajectorySetpoint(velocity_ned_m_s=(0.0, 0.0, 0.0))

    def start(self, state: NavState, time_s: float) -> None:
        """Enter the mode."""
        try:
            self._start(state, time_s)
        except Exception:  # in-flight code must not raise
            self.fault_count += 1

    def update(self, state: NavState, time_s: float) -> TrajectorySetpoint:
        """The setpoint for this step."""
        try:
            return _valid(self._update(state, time_s))
        except Exception:  # in-flight code must not raise
            self.fault_count += 1
            return self._fallback

    def _start(self, state: NavState, time_s: float) -> None:
        raise NotImplementedError

    def _update(self, state: NavState, time_s: float) -> TrajectorySetpoint:
        raise NotImplementedError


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


class Hold(NavMode):
    """AUTO_LOITER: hold the stopping point (or a given point); ``reposition`` implements DO_REPOSITION."""

    def __init__(self, params: NavigatorParams | None = None, point_ned_m: Vec3 | None = None,
                 yaw_rad: float = NAN) -> None:
        super().__init__(params)
        self._point, self._yaw_rad = point_ned_m, yaw_rad
        self._goto: _Goto | None = None

    @property
    def hold_point_ned_m(self) -> Vec3 | None:
        """Where the vehicle is held (None before start)."""
        return self._goto.line.end if self._goto else None

    def _start(self, state: NavState, time_s: float) -> None:
        yaw = self._yaw_rad if _fin(self._yaw_rad) else state.yaw_rad
        end = self._point if self._point is not None else _braking_point(state, self.params)
        self._goto = _Goto(state, time_s, end, self.params, yaw=yaw)

    def reposition(self, state: NavState, time_s: float, point_ned_m: Vec3, yaw_rad: float = NAN,
                   speed_m_s: float = NAN) -> None:
        """Move the hold point (NaN components keep the current hold point's); speed <= 0/NaN: MPC_XY_CRUISE."""
        try:
            old = self.hold_point_ned_m or state.position_ned_m
            point = _fill(point_ned_m, old)
            yaw = yaw_rad if _fin(yaw_rad) else (self._goto.yaw.target if self._goto else state.yaw_rad)
            self._goto = _Goto(state, time_s, point, self.params, speed=speed_m_s, yaw=yaw)
        except Exception:  # in-flight code must not raise
            self.fault_count += 1

    def _update(self, state: NavState, time_s: float) -> TrajectorySetpoint:
        if self._goto is None:
            self._start(state, time_s)
        assert self._goto is not None
        return self._goto.setpoint(time_s)


class Takeoff(NavMode):
    """AUTO_TAKEOFF: vertical climb at MPC_TKO_SPEED to ``altitude_m`` above home; then ``done``."""

    def __init__(self, params: NavigatorParams | None = None, altitude_m: float = NAN,
                 home_ned_m: Vec3 = (0.0, 0.0, 0.0), yaw_rad: float = NAN) -> None:
        super().__init__(params)
        alt = altitude_m if _fin(altitude_m) else self.params.takeoff_alt_m
        self._target_z, self._yaw_rad = home_ned_m[2] - alt, yaw_rad
        self.target_ned_m: Vec3 = NAN3
        self._goto: _Goto | None = None
        self.landed_state_hint = LandedState.TAKEOFF

    def _start(self, state: NavState, time_s: float) -> None:
        x, y, z = state.position_ned_m
        self.target_ned_m = (x, y, min(self._target_z, z) if _fin(z) else self._target_z)
        self._yaw = _Yaw(self._yaw_rad if _fin(self._yaw_rad) else state.yaw_rad, time_s)
        self._goto, self.done = None, False
        self.landed_state_hint = LandedState.TAKEOFF
        self._update_done(state)

    def _update_done(self, state: NavState) -> None:
        if not self.done and abs(state.position_ned_m[2] - self.target_ned_m[2]) <= self.params.altitude_acceptance_m:
            self.done, self.landed_state_hint = True, LandedState.IN_AIR

    def _update(self, state: NavState, time_s: float) -> TrajectorySetpoint:
        p, (x, y, z) = self.params, self.target_ned_m
        if not _fin(x):
            self._start(state, time_s)
            x, y, z = self.target_ned_m
        self._update_done(state)
        if self._goto is None:
            climbing = -state.velocity_ned_m_s[2] > 0.5 * p.takeoff_speed_m_s
            if state.landed or (not climbing and not self.done):
                yaw, _ = self._yaw.step(time_s, p.yaw_rate_max_rad_s)
                return TrajectorySetpoint((x, y, NAN), (0.0, 0.0, -p.takeoff_speed_m_s), NAN3, yaw, 0.0)
            self._goto = _Goto(state, time_s, (x, y, z), p, yaw=self._yaw.target, v_up=p.takeoff_speed_m_s)
        return self._goto.setpoint(time_s)


class Land(NavMode):
    """AUTO_LAND: hold x/y (stopping point or ``xy_ned_m``) and descend by MPC_LAND_* ; ``done`` when landed."""

    def __init__(self, params: NavigatorParams | None = None, ground_z_ned_m: float = 0.0,
                 xy_ned_m: tuple[float, float] | None = None) -> None:
        super().__init__(params)
        self._ground_z, self._xy = ground_z_ned_m, xy_ned_m
        self._goto: _Goto | None = None
        self.landed_state_hint = LandedState.LANDING

    def _start(self, state: NavState, time_s: float) -> None:
        stop = _braking_point(state, self.params)
        end = (self._xy[0], self._xy[1], stop[2]) if self._xy else stop
        self._goto = _Goto(state, time_s, end, self.params, yaw=state.yaw_rad)
        vz = state.velocity_ned_m_s[2]
        self._vz_sp, self._t = (vz if _fin(vz) else 0.0), time_s
        self.done = False

    def descent_speed_m_s(self, z_ned_m: float) -> float:
        """PX4 math::gradual(height, LAND_ALT2, LAND_ALT1, LAND_SPEED, Z_V_AUTO_DN)."""
        p, h = self.params, self._ground_z - z_ned_m
        if not _fin(h) or h <= p.land_alt2_m:
            return p.land_speed_m_s
        if h >= p.land_alt1_m:
            return max(p.down_speed_m_s, p.land_speed_m_s)
        k = (h - p.land_alt2_m) / (p.land_alt1_m - p.land_alt2_m)
        return p.land_speed_m_s + k * (max(p.down_speed_m_s, p.land_speed_m_s) - p.land_speed_m_s)

    def _update(self, state: NavState, time_s: float) -> TrajectorySetpoint:
        if self._goto is None:
            self._start(state, time_s)
        assert self._goto is not None
        p, dt = self.params, max(time_s - self._t, 0.0) if _fin(time_s - self._t) else 0.0
        self._t = time_s
        target = self.descent_speed_m_s(state.position_ned_m[2])
        dv = target - self._vz_sp
        self._vz_sp += max(min(dv, p.acc_down_m_s2 * dt), -p.acc_up_m_s2 * dt)
        if state.landed:
            self.done = True
        sp = self._goto.setpoint(time_s)
        pos, vel, acc = sp.position_ned_m, sp.velocity_ned_m_s, sp.acceleration_ned_m_s2
        return TrajectorySetpoint((pos[0], pos[1], NAN), (vel[0], vel[1], self._vz_sp), (acc[0], acc[1], NAN),
                                  sp.yaw_rad, sp.yaw_rate_rad_s)


class RtlPhase(Enum):
    """Phases of :class:`ReturnToLaunch`."""

    CLIMB = "climb"
    RETURN = "return"
    DESCEND = "descend"
    LOITER = "loiter"
    LAND = "land"


class ReturnToLaunch(NavMode):
    """AUTO_RTL: climb to RTL_RETURN_ALT if lower, fly home, descend to RTL_DESCEND_ALT, land."""

    def __init__(self, params: NavigatorParams | None = None, home_ned_m: Vec3 = (0.0, 0.0, 0.0)) -> None:
        super().__init__(params)
        self.home_ned_m = home_ned_m
        self.phase = RtlPhase.CLIMB
        self._goto: _Goto | None = None
        self._land: Land | None = None

    def _start(self, state: NavState, time_s: float) -> None:
        p, home = self.params, self.home_ned_m
        self.done, self._land, self.landed_state_hint = state.landed, None, LandedState.IN_AIR
        self._return_z = min(home[2] - p.rtl_return_alt_m, state.position_ned_m[2])
        self._descend_z = home[2] - min(p.rtl_descend_alt_m, p.rtl_return_alt_m)
        x, y, _ = state.position_ned_m
        self._enter(RtlPhase.CLIMB, state, time_s, (x, y, self._return_z))
        if state.landed:  # PX4: "Already landed, not executing RTL"
            self.phase, self.landed_state_hint = RtlPhase.LAND, LandedState.LANDING
            self._land = Land(p, home[2])
            self._land.start(state, time_s)

    def _enter(self, phase: RtlPhase, st: NavState, t: float, end: Vec3) -> None:
        self.phase, self._phase_t = phase, t
        yaw = _heading_to(st.position_ned_m, end, st.yaw_rad)
        self._goto = _Goto(st, t, end, self.params, yaw=yaw)

    def _update(self, state: NavState, time_s: float) -> TrajectorySetpoint:
        if self._goto is None:
            self._start(state, time_s)
        assert self._goto is not None
        p, home, ph = self.params, self.home_ned_m, self.phase
        if ph != RtlPhase.LAND and self._goto.reached(state, time_s, wait_line=True):
            if ph == RtlPhase.CLIMB:
                self._enter(RtlPhase.RETURN, state, time_s, (home[0], home[1], self._return_z))
            elif ph == RtlPhase.RETURN:
                self._enter(RtlPhase.DESCEND, state, time_s, (home[0], home[1], max(self._descend_z, self._return_z)))
            elif ph == RtlPhase.DESCEND:
                self.phase, self._phase_t = RtlPhase.LOITER, time_s
            elif ph == RtlPhase.LOITER and 0.0 <= p.rtl_land_delay_s <= time_s - self._phase_t:
                self.phase, self.landed_state_hint = RtlPhase.LAND, LandedState.LANDING
                self._land = Land(p, home[2], (home[0], home[1]))
                self._land.start(state, time_s)
        if self._land is not None:
            sp = self._land.update(state, time_s)
            self.done = self._land.done
            return sp
        return self._goto.setpoint(time_s)


class NavCommand(IntEnum):
    """MAV_CMD values the mission executor flies."""

    NAV_WAYPOINT = 16
    NAV_LOITER_TIME = 19
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21
    NAV_TAKEOFF = 22


@dataclass(frozen=True, slots=True)
class MissionItem:
    """A mission item already in local NED (NaN components: keep the previous target's / current position)."""

    seq: int
    command: int
    position_ned_m: Vec3 = NAN3
    param1: float = NAN
    param2: float = NAN
    param3: float = NAN
    param4: float = NAN
    autocontinue: bool = True


class MissionEventKind(Enum):
    """What :class:`MissionExecutor` reports."""

    CURRENT_CHANGED = "current_changed"  # MISSION_CURRENT
    ITEM_REACHED = "item_reached"  # MISSION_ITEM_REACHED
    FINISHED = "finished"


@dataclass(frozen=True, slots=True)
class MissionEvent:
    """One mission event with the item's ``seq``."""

    kind: MissionEventKind
    seq: int


class MissionExecutor(NavMode):
    """AUTO_MISSION over local-NED items; reports events by callback and in :meth:`pop_events`."""

    def __init__(self, params: NavigatorParams | None = None, items: Sequence[MissionItem] = (),
                 home_ned_m: Vec3 = (0.0, 0.0, 0.0), on_item_reached: Callable[[int], None] | None = None,
                 on_current_changed: Callable[[int], None] | None = None) -> None:
        super().__init__(params)
        self.items, self.home_ned_m = tuple(items), home_ned_m
        self._on_reached, self._on_current = on_item_reached, on_current_changed
        self._events: list[MissionEvent] = []
        self.current_index = 0
        self._sub: NavMode | None = None
        self._goto: _Goto | None = None
        self._target: Vec3 = NAN3
        self._land_xy: tuple[float, float] = (NAN, NAN)
        self._hold_since = NAN

    @property
    def current_seq(self) -> int:
        """The ``seq`` of the current item (-1 for an empty mission)."""
        return self.items[min(self.current_index, len(self.items) - 1)].seq if self.items else -1

    def pop_events(self) -> list[MissionEvent]:
        """Events since the last call, oldest first."""
        events, self._events = self._events, []
        return events

    def set_current(self, index: int, state: NavState, time_s: float) -> None:
        """Jump to item ``index`` (MISSION_SET_CURRENT)."""
        try:
            self.done = False
            self._begin(max(0, min(int(index), len(self.items) - 1)), state, time_s)
        except Exception:  # in-flight code must not raise
            self.fault_count += 1

    def _start(self, state: NavState, time_s: float) -> None:
        self._target = state.position_ned_m
        self.done = False
        self._begin(0, state, time_s)

    def _emit(self, kind: MissionEventKind, seq: int) -> None:
        self._events.append(MissionEvent(kind, seq))
        callback = {MissionEventKind.ITEM_REACHED: self._on_reached,
                    MissionEventKind.CURRENT_CHANGED: self._on_current}.get(kind)
        if callback is not None:
            try:
                callback(seq)
            except Exception:  # a failing observer must not stop the mission
                self.fault_count += 1

    def _begin(self, index: int, st: NavState, t: float) -> None:
        if index >= len(self.items):
            self._finish(st, t)
            return
        self.current_index, item = index, self.items[index]
        self._emit(MissionEventKind.CURRENT_CHANGED, item.seq)
        self._sub, self._goto, self._hold_since = None, None, NAN
        self.landed_state_hint = LandedState.IN_AIR
        p, cmd = self.params, item.command
        pos = _fill(item.position_ned_m, self._target)
        if cmd == NavCommand.NAV_TAKEOFF:
            alt = self.home_ned_m[2] - pos[2] if _fin(item.position_ned_m[2]) else p.takeoff_alt_m
            self._sub = Takeoff(p, alt, self.home_ned_m)
        elif cmd == NavCommand.NAV_LAND:  # no position: land where the vehicle is
            x, y = item.position_ned_m[0], item.position_ned_m[1]
            self._land_xy = (x, y) if _fin(x) and _fin(y) else (st.position_ned_m[0], st.position_ned_m[1])
            self._goto = _Goto(st, t, (self._land_xy[0], self._land_xy[1], st.position_ned_m[2]), p)
        elif cmd == NavCommand.NAV_RETURN_TO_LAUNCH:
            self._sub = ReturnToLaunch(p, self.home_ned_m)
        elif cmd in (NavCommand.NAV_WAYPOINT, NavCommand.NAV_LOITER_TIME):
            self._target = pos
            if st.landed:  # PX4 takes off first when a mission starts on the ground
                alt = max(self.home_ned_m[2] - pos[2], p.takeoff_alt_m)
                self._sub = Takeoff(p, alt, self.home_ned_m)
            else:
                self._new_waypoint_goto(st, t)
        else:
            self._begin(index + 1, st, t)  # not a navigation command: skipped without ITEM_REACHED
            return
        if self._sub is not None:
            self._sub.start(st, t)
            self.landed_state_hint = self._sub.landed_state_hint

    def _new_waypoint_goto(self, st: NavState, t: float) -> None:
        item = self.items[self.current_index]
        yaw = _wrap_pi(item.param4 * _D2R) if _fin(item.param4) else NAN
        self._goto = _Goto(st, t, self._target, self.params, yaw=yaw)

    def _finish(self, st: NavState, t: float) -> None:
        if not self.done:
            self.done = True
            self._emit(MissionEventKind.FINISHED, self.current_seq)
        if not isinstance(self._sub, Land | ReturnToLaunch):  # PX4 loiters at the last waypoint
            last = self._target if all(_fin(c) for c in self._target) and not st.landed else None
            self._sub = Hold(self.params, point_ned_m=last)
            self._sub.start(st, t)

    def _reached(self, st: NavState, t: float) -> None:
        item = self.items[self.current_index]
        self._emit(MissionEventKind.ITEM_REACHED, item.seq)
        if item.command in (NavCommand.NAV_LAND, NavCommand.NAV_RETURN_TO_LAUNCH):
            self._finish(st, t)  # PX4 ends the mission on the ground
        elif item.autocontinue:
            self._begin(self.current_index + 1, st, t)
        else:
            self._finish(st, t)

    def _update(self, state: NavState, time_s: float) -> TrajectorySetpoint:
        if not self.items:
            self.done = True
            return TrajectorySetpoint(state.position_ned_m, (0.0, 0.0, 0.0), NAN3, state.yaw_rad, 0.0)
        if self.done:
            return self._sub.update(state, time_s) if self._sub else self._fallback
        item, p = self.items[self.current_index], self.params
        cmd = item.command
        if self._sub is not None:  # takeoff, land, RTL, or the implicit takeoff before a waypoint
            sp = self._sub.update(state, time_s)
            self.landed_state_hint = self._sub.landed_state_hint
            if self._sub.done:
                if isinstance(self._sub, Takeoff) and cmd != NavCommand.NAV_TAKEOFF:
                    self._sub = None
                    self._new_waypoint_goto(state, time_s)
                else:
                    self._reached(state, time_s)
            return sp
        assert self._goto is not None
        if cmd == NavCommand.NAV_LAND:
            if self._goto.reached(state, time_s, wait_line=True):
                self._sub = Land(p, self.home_ned_m[2], self._land_xy)
                self._sub.start(state, time_s)
                self.landed_state_hint = LandedState.LANDING
            return self._goto.setpoint(time_s)
        sp = self._goto.setpoint(time_s)
        if not _fin(self._hold_since):
            radius = item.param2 if cmd == NavCommand.NAV_WAYPOINT else NAN
            if self._goto.reached(state, time_s, radius):
                self._hold_since = time_s
        hold_s = item.param1 if _fin(item.param1) and item.param1 > 0.0 else 0.0
        if _fin(self._hold_since) and time_s - self._hold_since >= hold_s:
            self._reached(state, time_s)
        return sp


__all__ = [
    "Hold",
    "Land",
    "MissionEvent",
    "MissionEventKind",
    "MissionExecutor",
    "MissionItem",
    "NavCommand",
    "NavMode",
    "NavState",
    "NavigatorParams",
    "ReturnToLaunch",
    "RtlPhase",
    "Takeoff",
]
