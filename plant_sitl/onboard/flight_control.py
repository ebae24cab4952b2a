"""The onboard chain above the inner loop: mode -> navigator -> position control -> inner loop.

PX4's split (commander picks the mode; navigator makes trajectory setpoints in AUTO modes;
``mc_pos_control`` turns them into attitude + thrust; offboard setpoints bypass the navigator,
and attitude/rate setpoints bypass the position controller too, ``mavlink_receiver.cpp``).
Stabilized / Acro sticks (:mod:`.manual_attitude`) bypass both, as attitude setpoints do. The land detector
runs on the same tick. Nothing here raises: a missing setpoint in OFFBOARD
holds position (the commander's failsafe takes over after COM_OF_LOSS_T).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from mavlink_bridge.types import AttitudeSetpoint, FlightMode, LandedState, PositionTarget, Quat, Setpoint, Vec3
from plant_sitl.onboard.land_detector import LandDetector, LandDetectorParams
from plant_sitl.onboard.manual_attitude import STICK_ATTITUDE_MODES, StickAttitude
from plant_sitl.onboard.manual_control import MANUAL_MODES, ManualControlInput, ManualFlight
from plant_sitl.onboard.navigator import (
    Hold,
    Land,
    MissionEvent,
    MissionExecutor,
    MissionItem,
    NavigatorParams,
    NavMode,
    ReturnToLaunch,
    Takeoff,
)
from plant_sitl.onboard.position_control import NavState, PositionControlGains, PositionController, TrajectorySetpoint
from plant_sitl.physics.kernel import InnerLoopCommand, SetpointKind

NAN = math.nan
NAN3: Vec3 = (NAN, NAN, NAN)
_IDLE = InnerLoopCommand(armed=False)


@dataclass(frozen=True, slots=True)
class ControlOutput:
    """One tick of onboard control, with what telemetry reports about it."""

    command: InnerLoopCommand
    attitude_target_wxyz: Quat
    thrust_target: float
    rates_target_frd_rad_s: Vec3
    position_target_ned_m: Vec3
    velocity_target_ned_m_s: Vec3
    landed_state: LandedState
    mode_done: bool


class FlightControl:
    """Mode-dependent setpoint generation for the simulated vehicle.

    Args:
        param: Reads a parameter by PX4 name.
    """

    def __init__(self, param: Callable[[str], float]) -> None:
        self._param = param
        self.position_control = PositionController(PositionControlGains.from_params(param))
        self.land_detector = LandDetector(LandDetectorParams.from_params(param))
        self._nav_params = NavigatorParams.from_params(param)
        self._hover_thrust = float(param("MPC_THR_HOVER"))  # the land detector's, read again by reload_params
        self._mode: FlightMode | None = None
        self._armed = False
        self._nav: NavMode | None = None
        self.home_ned_m: Vec3 = (0.0, 0.0, 0.0)
        self.takeoff_altitude_m = NAN
        self.mission_items: tuple[MissionItem, ...] = ()
        self.mission_start_index = 0
        self.mission_events: list[MissionEvent] = []
        self.manual: ManualControlInput | None = None  # sticks of the manual modes (set by the vehicle)
        self._stick_attitude: StickAttitude | None = None  # STABILIZED / MANUAL / ACRO
        # The last offboard attitude setpoint and its output: a setpoint held over several chunks is one
        # command object, which the kernel then does not copy in again (frozen dataclasses: sharing is safe).
        self._offboard_cache: tuple[AttitudeSetpoint, bool, ControlOutput] | None = None

    def reload_params(self) -> None:
        """Re-read gains and limits after a parameter change."""
        self.position_control.set_gains(PositionControlGains.from_params(self._param))
        self.land_detector.set_params(LandDetectorParams.from_params(self._param))
        self._nav_params = NavigatorParams.from_params(self._param)
        self._hover_thrust = float(self._param("MPC_THR_HOVER"))

    @property
    def landed(self) -> bool:
        """Land detector verdict."""
        return self.land_detector.landed

    def restart_mode(self) -> None:
        """Re-enter the current mode at the next update (takeoff altitude or mission changed)."""
        self._mode = None

    def reposition(self, state: NavState, time_s: float, point_ned_m: Vec3, yaw_rad: float) -> bool:
        """DO_REPOSITION while holding; False if the vehicle is not in a hold-like mode."""
        if isinstance(self._nav, Hold):
            self._nav.reposition(state, time_s, point_ned_m, yaw_rad)
            return True
        return False

    def _enter(self, mode: FlightMode, state: NavState, time_s: float) -> None:
        p = self._nav_params
        nav: NavMode | None
        if mode == FlightMode.TAKEOFF:
            nav = Takeoff(p, altitude_m=self.takeoff_altitude_m, home_ned_m=self.home_ned_m)
        elif mode == FlightMode.LAND:
            nav = Land(p, ground_z_ned_m=0.0)
        elif mode == FlightMode.RTL:
            nav = ReturnToLaunch(p, home_ned_m=self.home_ned_m)
        elif mode == FlightMode.MISSION:
            executor = MissionExecutor(p, self.mission_items, home_ned_m=self.home_ned_m)
            nav = executor
        elif mode in MANUAL_MODES and self.manual is not None:
            nav = ManualFlight(self.manual, position=mode == FlightMode.POSCTL)
        elif isinstance(self._nav, Takeoff) and self._nav.done and all(map(math.isfinite, self._nav.target_ned_m)):
            # PX4 loiters at the takeoff waypoint once the takeoff is accepted as reached.
            nav = Hold(p, point_ned_m=self._nav.target_ned_m)
        else:
            nav = Hold(p)
        nav.start(state, time_s)
        self._stick_attitude = None
        if mode in STICK_ATTITUDE_MODES and self.manual is not None:
            self._stick_attitude = StickAttitude(self.manual, self._param)
            self._stick_attitude.start(state.yaw_rad, time_s)
        if isinstance(nav, MissionExecutor) and self.mission_start_index:
            nav.set_current(self.mission_start_index, state, time_s)
        self._nav = nav
        self._mode = mode
        self.position_control.reset()

    def update(
        self,
        *,
        mode: FlightMode,
        armed: bool,
        state: NavState,
        body_rates_frd_rad_s: Vec3,
        ground_contact: bool,
        offboard: Setpoint | None,
        time_s: float,
        dt_s: float,
    ) -> ControlOutput:
        """Compute the inner-loop command for the next dt_s."""
        if armed != self._armed:
            self._armed = armed
            self._mode = None
        if mode != self._mode:
            self._enter(mode, state, time_s)
        mode_done = False
        pos_sp: TrajectorySetpoint | None = None
        if mode == FlightMode.OFFBOARD and isinstance(offboard, AttitudeSetpoint):
            out = self._attitude_offboard(offboard, armed)
        elif self._stick_attitude is not None:
            stick_sp = self._stick_attitude.update(mode, time_s, state.yaw_rad, landed=self.landed)
            out = self._attitude_offboard(stick_sp, armed)
        else:
            nav_state = NavState(state.time_s, state.position_ned_m, state.velocity_ned_m_s, state.yaw_rad,
                                 self.landed)
            if mode == FlightMode.OFFBOARD and isinstance(offboard, PositionTarget):
                pos_sp = TrajectorySetpoint.from_position_target(offboard)
            else:
                assert self._nav is not None
                pos_sp = self._nav.update(nav_state, time_s)
                mode_done = self._nav.done
                if isinstance(self._nav, MissionExecutor):
                    self.mission_events.extend(self._nav.pop_events())
            pc = self.position_control.update(pos_sp, nav_state, dt_s, armed=armed, ground_contact=ground_contact)
            sp = pc.attitude_setpoint
            q = sp.attitude_wxyz if sp.attitude_wxyz is not None else (1.0, 0.0, 0.0, 0.0)
            out = ControlOutput(
                command=InnerLoopCommand(
                    kind=SetpointKind.ATTITUDE,
                    attitude_wxyz=q,
                    yaw_rate_ff_rad_s=pc.yaw_rate_ff_rad_s,
                    thrust_normalized=sp.thrust_normalized,
                    armed=armed,
                ),
                attitude_target_wxyz=q,
                thrust_target=sp.thrust_normalized,
                rates_target_frd_rad_s=(0.0, 0.0, pc.yaw_rate_ff_rad_s if math.isfinite(pc.yaw_rate_ff_rad_s) else 0.0),
                position_target_ned_m=pos_sp.position_ned_m,
                velocity_target_ned_m_s=pc.velocity_setpoint_ned_m_s,
                landed_state=LandedState.UNDEFINED,
                mode_done=mode_done,
            )
        landed_state = self.land_detector.update(
            time_s,
            state.velocity_ned_m_s,
            out.thrust_target if armed else 0.0,
            armed=armed,
            ground_contact_sensor=ground_contact,
            climb_rate_control=pos_sp is not None,
            velocity_setpoint_down_m_s=pos_sp.velocity_ned_m_s[2] if pos_sp is not None else NAN,
            body_rates_frd_rad_s=body_rates_frd_rad_s,
            hover_thrust=self._hover_thrust,
        )
        if landed_state == LandedState.IN_AIR and self._nav is not None and mode != FlightMode.OFFBOARD:
            hint = self._nav.landed_state_hint
            if hint in (LandedState.TAKEOFF, LandedState.LANDING):
                landed_state = hint
        return ControlOutput(
            out.command,
            out.attitude_target_wxyz,
            out.thrust_target,
            out.rates_target_frd_rad_s,
            out.position_target_ned_m,
            out.velocity_target_ned_m_s,
            landed_state,
            mode_done,
        )

    def _attitude_offboard(self, sp: AttitudeSetpoint, armed: bool) -> ControlOutput:
        cache = self._offboard_cache
        if cache is not None and cache[0] is sp and cache[1] == armed:
            return cache[2]
        out = self._attitude_command(sp, armed)
        self._offboard_cache = (sp, armed, out)
        return out

    @staticmethod
    def _attitude_command(sp: AttitudeSetpoint, armed: bool) -> ControlOutput:
        rates = sp.body_rates_frd_rad_s
        if sp.attitude_wxyz is not None:
            q = sp.attitude_wxyz
            cmd = InnerLoopCommand(
                kind=SetpointKind.ATTITUDE,
                attitude_wxyz=q,
                yaw_rate_ff_rad_s=rates[2] if rates is not None else NAN,
                thrust_normalized=sp.thrust_normalized,
                armed=armed,
            )
        else:
            q = (1.0, 0.0, 0.0, 0.0)
            cmd = InnerLoopCommand(
                kind=SetpointKind.BODY_RATES,
                body_rates_frd_rad_s=rates if rates is not None else (0.0, 0.0, 0.0),
                thrust_normalized=sp.thrust_normalized,
                armed=armed,
            )
        return ControlOutput(
            cmd, q, sp.thrust_normalized, rates or (0.0, 0.0, 0.0), NAN3, NAN3, LandedState.UNDEFINED, False
        )

    def set_mission(self, items: Sequence[MissionItem], start_index: int = 0) -> None:
        """Mission items in local NED for AUTO_MISSION."""
        self.mission_items = tuple(items)
        self.mission_start_index = start_index
        if self._mode == FlightMode.MISSION:
            self._mode = None


__all__ = ["ControlOutput", "FlightControl"]
