"""AUTO modes flown closed loop: navigator -> PositionController -> point mass with a ground (model written here)."""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass, field

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mavlink_bridge.frames import quat_rotate, yaw_of
from mavlink_bridge.types import LandedState, Vec3
from plant_sitl.onboard.land_detector import LandDetector
from plant_sitl.onboard.nav_trajectory import _Line
from plant_sitl.onboard.navigator import (
    Hold,
    Land,
    MissionEventKind,
    MissionExecutor,
    MissionItem,
    NavCommand,
    NavigatorParams,
    NavMode,
    ReturnToLaunch,
    RtlPhase,
    Takeoff,
)
from plant_sitl.onboard.position_control import GRAVITY_M_S2, NavState, PositionController

DT = 0.02
NAN = math.nan
HOME: Vec3 = (0.0, 0.0, 0.0)


@dataclass
class Sample:
    t: float
    p: Vec3
    v: Vec3
    yaw: float
    landed: bool
    hint: LandedState


@dataclass
class Vehicle:
    """Point mass, first-order attitude/thrust lag, SIH linear drag, flat ground at z = 0, and the onboard stack."""

    p: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    v: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    bz: list[float] = field(default_factory=lambda: [0.0, 0.0, 1.0])
    thrust: float = 0.0
    yaw: float = 0.0
    t: float = 0.0
    pc: PositionController = field(default_factory=PositionController)
    det: LandDetector = field(default_factory=LandDetector)
    log: list[Sample] = field(default_factory=list)

    @classmethod
    def airborne(cls, pos: Vec3, yaw: float = 0.0) -> Vehicle:
        veh = cls(p=list(pos), thrust=0.5, yaw=yaw)
        veh.det.reset(landed=False)
        return veh

    def state(self) -> NavState:
        return NavState(self.t, (self.p[0], self.p[1], self.p[2]), (self.v[0], self.v[1], self.v[2]), self.yaw,
                        self.det.landed)

    def fly(self, mode: NavMode, seconds: float, *, start: bool = True, until_done: bool = False) -> None:
        if start:
            mode.start(self.state(), self.t)
        for _ in range(round(seconds / DT)):
            nav = self.state()
            sp = mode.update(nav, self.t)
            out = self.pc.update(sp, nav, DT, ground_contact=self.det.ground_contact)
            self.det.update(self.t, nav.velocity_ned_m_s, out.thrust_normalized,
                            velocity_setpoint_down_m_s=sp.velocity_ned_m_s[2])
            q = out.attitude_setpoint.attitude_wxyz
            assert q is not None
            bzd = quat_rotate(q, (0.0, 0.0, 1.0))
            bz = [self.bz[i] + DT / 0.1 * (bzd[i] - self.bz[i]) for i in range(3)]
            n = math.sqrt(sum(c * c for c in bz))
            self.bz = [c / n for c in bz]
            self.thrust += DT / 0.03 * (out.thrust_normalized - self.thrust)
            self.yaw += DT / 0.1 * math.remainder(yaw_of(q) - self.yaw, 2 * math.pi) + out.yaw_rate_ff_rad_s * DT
            acc = [-self.bz[i] * self.thrust / 0.5 * GRAVITY_M_S2 - 1.0 * self.v[i] for i in range(3)]
            acc[2] += GRAVITY_M_S2
            self.v = [self.v[i] + acc[i] * DT for i in range(3)]
            self.p = [self.p[i] + self.v[i] * DT for i in range(3)]
            if self.p[2] >= 0.0:  # ground: stops, with friction
                self.p[2], self.v = 0.0, [0.0, 0.0, min(self.v[2], 0.0)]
            self.t += DT
            self.log.append(Sample(self.t, (self.p[0], self.p[1], self.p[2]), (self.v[0], self.v[1], self.v[2]),
                                   self.yaw, self.det.landed, mode.landed_state_hint))
            if until_done and mode.done:
                return
        assert self.pc.fault_count == 0 and mode.fault_count == 0


def alt(s: Sample) -> float:
    return -s.p[2]


def test_takeoff_climbs_at_takeoff_speed_to_the_altitude_and_reports_done() -> None:
    veh, tko = Vehicle(), Takeoff(altitude_m=5.0, home_ned_m=HOME)
    veh.fly(tko, 20.0, until_done=True)
    assert tko.done and abs(veh.p[2] + 5.0) <= 0.8  # NAV_MC_ALT_RAD
    assert tko.landed_state_hint is LandedState.IN_AIR
    assert veh.log[0].hint is LandedState.TAKEOFF and veh.log[0].landed
    assert max(-s.v[2] for s in veh.log) < 1.5 * 1.25  # MPC_TKO_SPEED (+ loop overshoot)
    assert max(math.hypot(s.p[0], s.p[1]) for s in veh.log) < 0.05  # vertical
    hold = Hold(point_ned_m=tko.target_ned_m)  # what the vehicle does next (COM_TAKEOFF_ACT = Hold)
    veh.fly(hold, 8.0)
    assert veh.p == pytest.approx([0.0, 0.0, -5.0], abs=0.1)
    assert max(alt(s) for s in veh.log) < 5.0 * 1.05


def test_takeoff_never_goes_below_the_current_altitude() -> None:
    veh, tko = Vehicle.airborne((3.0, 4.0, -10.0)), Takeoff(altitude_m=5.0)
    veh.fly(tko, 0.1)
    assert tko.done and tko.target_ned_m == pytest.approx((3.0, 4.0, -10.0))


def test_hold_brakes_to_the_stopping_point_and_stays() -> None:
    veh = Vehicle.airborne((0.0, 0.0, -10.0))
    veh.v = [3.0, 0.0, 0.0]
    hold = Hold()
    veh.fly(hold, 10.0)
    assert hold.hold_point_ned_m == pytest.approx((3.0**2 / (2 * 3.0), 0.0, -10.0))  # v^2 / (2 MPC_ACC_HOR)
    assert veh.p == pytest.approx([1.5, 0.0, -10.0], abs=0.15)
    assert math.hypot(*veh.v) < 0.05


def test_reposition_moves_the_hold_point_smoothly() -> None:
    veh, hold = Vehicle.airborne((0.0, 0.0, -10.0)), Hold()
    veh.fly(hold, 1.0)
    hold.reposition(veh.state(), veh.t, (20.0, NAN, -15.0), yaw_rad=1.0)  # NaN east: keep the hold point's
    veh.fly(hold, 16.0, start=False)
    assert veh.p == pytest.approx([20.0, 0.0, -15.0], abs=0.2)
    assert math.remainder(veh.yaw - 1.0, 2 * math.pi) == pytest.approx(0.0, abs=0.02)
    assert max(math.hypot(s.v[0], s.v[1]) for s in veh.log) < 5.0 * 1.3  # MPC_XY_CRUISE (+ tracking)


def test_land_descends_at_the_land_speed_and_finishes_with_the_land_detector() -> None:
    veh, land = Vehicle.airborne((2.0, -1.0, -15.0)), Land(ground_z_ned_m=0.0)
    veh.fly(land, 40.0, until_done=True)
    assert land.done and veh.det.landed and veh.p[2] == 0.0
    above_alt1 = [s.v[2] for s in veh.log if 11.0 < alt(s) < 13.0]
    below_alt2 = [s.v[2] for s in veh.log if 0.5 < alt(s) < 4.0]
    assert sum(above_alt1) / len(above_alt1) == pytest.approx(1.5, abs=0.1)  # MPC_Z_V_AUTO_DN above ALT1
    assert sum(below_alt2) / len(below_alt2) == pytest.approx(0.7, abs=0.05)  # MPC_LAND_SPEED below ALT2
    assert max(math.dist(s.p[:2], (2.0, -1.0)) for s in veh.log) < 0.2  # x/y held
    assert all(s.hint is LandedState.LANDING for s in veh.log)
    touchdown = next(s.t for s in veh.log if s.p[2] == 0.0)
    assert veh.t - touchdown < 4.0


def test_return_to_launch_climbs_returns_and_lands_at_home() -> None:
    params = dataclasses.replace(NavigatorParams(), rtl_return_alt_m=8.0, rtl_descend_alt_m=4.0)
    veh, rtl = Vehicle.airborne((20.0, -10.0, -5.0)), ReturnToLaunch(params, home_ned_m=HOME)
    phases: list[RtlPhase] = []
    veh.fly(rtl, 0.02)
    for _ in range(3000):
        veh.fly(rtl, DT, start=False)
        if not phases or phases[-1] != rtl.phase:
            phases.append(rtl.phase)
        if rtl.done:
            break
    assert rtl.done and veh.det.landed
    assert phases == [RtlPhase.CLIMB, RtlPhase.RETURN, RtlPhase.DESCEND, RtlPhase.LOITER, RtlPhase.LAND]
    assert math.hypot(veh.p[0], veh.p[1]) < 0.5
    first_moved = next(s for s in veh.log if math.dist(s.p[:2], (20.0, -10.0)) > 0.5)
    assert alt(first_moved) > 8.0 - 0.8  # climbed before flying home
    assert max(alt(s) for s in veh.log) < 8.0 + 0.5
    assert veh.log[-1].hint is LandedState.LANDING


def test_return_above_the_return_altitude_keeps_its_altitude() -> None:
    params = dataclasses.replace(NavigatorParams(), rtl_return_alt_m=8.0)
    veh, rtl = Vehicle.airborne((15.0, 0.0, -12.0)), ReturnToLaunch(params)
    veh.fly(rtl, 10.0)
    assert max(alt(s) for s in veh.log) < 12.3 and rtl.phase in (RtlPhase.DESCEND, RtlPhase.LOITER, RtlPhase.LAND)


def test_return_on_the_ground_does_not_take_off() -> None:
    veh, rtl = Vehicle(), ReturnToLaunch()
    veh.fly(rtl, 5.0)
    assert rtl.done and rtl.phase is RtlPhase.LAND and veh.p[2] == 0.0 and veh.det.landed


def test_mission_flies_three_waypoints_and_reports_events_in_order() -> None:
    reached: list[tuple[int, Vec3]] = []
    veh = Vehicle()
    wps: list[Vec3] = [(10.0, 0.0, -5.0), (10.0, 10.0, -8.0), (0.0, 10.0, -5.0)]
    items = [MissionItem(0, NavCommand.NAV_TAKEOFF, (NAN, NAN, -5.0)),
             MissionItem(1, NavCommand.NAV_WAYPOINT, wps[0]),
             MissionItem(2, NavCommand.NAV_WAYPOINT, wps[1], param1=2.0),  # hold 2 s
             MissionItem(3, NavCommand.NAV_WAYPOINT, wps[2]),
             MissionItem(4, 178),  # DO_CHANGE_SPEED without a speed: executed at once, reached (PX4)
             MissionItem(5, NavCommand.NAV_LAND, (0.0, 0.0, NAN))]
    current: list[int] = []
    mission = MissionExecutor(NavigatorParams(), items, HOME,
                              on_item_reached=lambda seq: reached.append((seq, (veh.p[0], veh.p[1], veh.p[2]))),
                              on_current_changed=current.append)
    veh.fly(mission, 90.0, until_done=True)
    assert mission.done and veh.det.landed
    assert [seq for seq, _ in reached] == [0, 1, 2, 3, 4, 5] and current == [0, 1, 2, 3, 4, 5]
    for (seq, p), wp in zip(reached[1:4], wps, strict=True):
        assert math.dist(p[:2], wp[:2]) <= 2.0 + 1e-9 and abs(p[2] - wp[2]) <= 0.8, seq  # NAV_ACC_RAD, NAV_MC_ALT_RAD
    events = mission.pop_events()
    assert [e.seq for e in events if e.kind is MissionEventKind.ITEM_REACHED] == [0, 1, 2, 3, 4, 5]
    assert events[-1].kind is MissionEventKind.FINISHED and mission.pop_events() == []
    assert math.hypot(veh.p[0], veh.p[1]) < 0.5
    near_wp2 = [s.t for s in veh.log if math.dist(s.p, wps[1]) < 2.0]
    assert near_wp2[-1] - near_wp2[0] >= 2.0  # param1 hold time
    hints = {s.hint for s in veh.log}
    assert {LandedState.TAKEOFF, LandedState.IN_AIR, LandedState.LANDING} <= hints


def test_mission_started_on_the_ground_takes_off_first_then_loiters_at_the_end() -> None:
    veh = Vehicle()
    items = [MissionItem(7, NavCommand.NAV_WAYPOINT, (5.0, 5.0, -6.0)),
             MissionItem(8, NavCommand.NAV_LOITER_TIME, (5.0, 0.0, -6.0), param1=3.0)]
    mission = MissionExecutor(items=items)
    veh.fly(mission, 40.0, until_done=True)
    assert mission.done and [e.seq for e in mission.pop_events() if e.kind is MissionEventKind.ITEM_REACHED] == [7, 8]
    first_moved = next(s for s in veh.log if math.hypot(s.p[0], s.p[1]) > 0.3)
    assert alt(first_moved) > 2.5 - 0.8  # vertical takeoff first
    veh.fly(mission, 8.0, start=False)  # finished: holds at the last waypoint
    assert veh.p == pytest.approx([5.0, 0.0, -6.0], abs=0.3)


def test_straight_line_respects_speed_and_acceleration_limits_and_ends_at_rest() -> None:
    p = NavigatorParams()
    line = _Line((0.0, 0.0, 0.0), (30.0, 40.0, -10.0), 2.0, p, p.cruise_speed_m_s, (1.0, 1.0, 0.0))
    samples = [line.sample(2.0 + k * 0.01) for k in range(3000)]
    assert samples[0][0] == (0.0, 0.0, 0.0) and samples[0][1][0] > 0.0  # starts with the projected speed
    for _, vel, acc in samples:
        assert math.hypot(vel[0], vel[1]) <= 5.0 + 1e-9 and -vel[2] <= 3.0 + 1e-9
        assert math.hypot(acc[0], acc[1]) <= 3.0 + 1e-9 and abs(acc[2]) <= 4.0 + 1e-9
    for (p0, v0, _), (p1, _, _) in itertools.pairwise(samples):
        assert math.dist(p0, p1) <= 0.01 * math.sqrt(sum(c * c for c in v0)) + 1e-3  # continuous
    assert line.done(40.0) and line.sample(40.0) == ((30.0, 40.0, -10.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def test_navigator_params_from_px4_names() -> None:
    p = NavigatorParams.from_params(lambda name: {"MPC_XY_CRUISE": 8.0, "MPC_YAWRAUTO_MAX": 90.0}[name])
    assert p.cruise_speed_m_s == 8.0 and p.yaw_rate_max_rad_s == pytest.approx(math.pi / 2)
    assert p.acceptance_radius_m == 2.0 and NavigatorParams.px4_defaults()["RTL_RETURN_ALT"] == 30.0
    with pytest.raises(ValueError, match="MPC_TKO_SPEED"):
        NavigatorParams(takeoff_speed_m_s=0.0)


any_float = st.floats(allow_nan=True, allow_infinity=True)
vec = st.tuples(any_float, any_float, any_float)


@settings(max_examples=150, deadline=None)
@given(vec, vec, any_float, st.booleans(), any_float, vec)
def test_nan_and_infinite_inputs_never_raise(pos: Vec3, vel: Vec3, yaw: float, landed: bool, t: float,
                                             point: Vec3) -> None:
    bad = NavState(t, pos, vel, yaw, landed)
    good = NavState(0.0, (0.0, 0.0, -5.0), (0.0, 0.0, 0.0), 0.0)
    items = [MissionItem(0, NavCommand.NAV_WAYPOINT, point), MissionItem(1, NavCommand.NAV_LAND, point)]
    modes: list[NavMode] = [Takeoff(altitude_m=point[2]), Hold(point_ned_m=point), Land(), ReturnToLaunch(),
                            MissionExecutor(items=items)]
    for mode in modes:
        for first, second in ((bad, bad), (good, bad), (bad, good)):
            mode.start(first, 0.0)
            sp = mode.update(second, t)
            for i in range(3):  # every axis controlled somehow, x/y in pairs
                assert any(math.isfinite(vec3[i]) for vec3 in (sp.position_ned_m, sp.velocity_ned_m_s,
                                                               sp.acceleration_ned_m_s2))
        if isinstance(mode, Hold):
            mode.reposition(bad, t, point, yaw, yaw)
            mode.update(bad, t)


def test_mission_do_change_speed_sets_the_speed_of_the_following_legs_and_is_reached() -> None:
    veh = Vehicle.airborne((0.0, 0.0, -5.0))
    items = [MissionItem(0, 178, param1=1.0, param2=2.0),  # DO_CHANGE_SPEED ground speed 2 m/s (MAVSDK's form)
             MissionItem(1, NavCommand.NAV_WAYPOINT, (30.0, 0.0, -5.0)),
             MissionItem(2, 178, param1=1.0, param2=-2.0),  # -2: back to MPC_XY_CRUISE
             MissionItem(3, NavCommand.NAV_WAYPOINT, (0.0, 0.0, -5.0))]
    reached: list[tuple[int, float]] = []
    mission = MissionExecutor(NavigatorParams(), items, HOME, on_item_reached=lambda s: reached.append((s, veh.t)))
    veh.fly(mission, 60.0, until_done=True)
    assert mission.done and [s for s, _ in reached] == [0, 1, 2, 3]
    t1 = next(t for s, t in reached if s == 1)
    out = [math.hypot(s.v[0], s.v[1]) for s in veh.log if s.t <= t1]
    back = [math.hypot(s.v[0], s.v[1]) for s in veh.log if s.t > t1]
    assert 1.8 < max(out) < 2.3 and max(back) > 4.0, (max(out), max(back))
