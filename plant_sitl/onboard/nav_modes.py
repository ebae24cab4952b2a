"""The single-goal AUTO modes: Takeoff, Hold, Land and Return (PX4 navigator + FlightTaskAuto).

Each mode turns the current :class:`NavState` and a time into a :class:`TrajectorySetpoint` for
:class:`plant_sitl.onboard.position_control.PositionController`, never raising (a failing step counts a fault and
commands zero velocity). Behaviour as summarised in :mod:`plant_sitl.onboard.navigator`; motion is built from the
primitives of :mod:`plant_sitl.onboard.nav_trajectory`. Heights are above home (NED z = home z - altitude).
"""

from __future__ import annotations

import math
from enum import Enum

from mavlink_bridge.types import LandedState, Vec3
from plant_sitl.onboard.nav_trajectory import NAN, _braking_point, _fill, _fin, _Goto, _heading_to, _Yaw
from plant_sitl.onboard.position_control import NAN3, NavState, TrajectorySetpoint
from plant_sitl.onboard.rtl_altitude import rtl_return_altitude_m
from plant_sitl.parameters.px4_groups import NavigatorParams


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
    """AUTO_RTL: climb to the return altitude (RTL_RETURN_ALT, cone RTL_CONE_ANG), fly home, descend, land."""

    def __init__(self, params: NavigatorParams | None = None, home_ned_m: Vec3 = (0.0, 0.0, 0.0)) -> None:
        super().__init__(params)
        self.home_ned_m = home_ned_m
        self.phase = RtlPhase.CLIMB
        self._goto: _Goto | None = None
        self._land: Land | None = None

    def _start(self, state: NavState, time_s: float) -> None:
        p, home = self.params, self.home_ned_m
        self.done, self._land, self.landed_state_hint = state.landed, None, LandedState.IN_AIR
        x, y, z = state.position_ned_m
        return_alt = rtl_return_altitude_m(math.hypot(x - home[0], y - home[1]), home[2] - z, p.rtl_return_alt_m,
                                           p.rtl_cone_half_angle_deg, p.rtl_min_dist_m, p.acceptance_radius_m)
        self._return_z = home[2] - return_alt  # PX4's cone (plant_sitl.onboard.rtl_altitude)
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


__all__ = ["Hold", "Land", "NavMode", "ReturnToLaunch", "RtlPhase", "Takeoff"]
