"""The vehicle's answers to MAVLink commands (the VehicleActions of command_handler).

A mixin of :class:`plant_sitl.server.vehicle.SitlVehicle`, kept apart so each module holds one
concept: PX4 ``Commander::handle_command`` and navigator semantics for arm/disarm, modes,
takeoff (NaN altitude -> MIS_TAKEOFF_ALT), land, RTL, reposition, mission start, termination,
failure injection behind SYS_FAILURE_EN, and the message-interval / request-message services.
Uploaded missions pass PX4's feasibility checks (:mod:`plant_sitl.server.mission_feasibility`: lat/lon range,
MIS_DIST_1WP, MIS_DIST_WPS) before they replace the stored one; a refusal is also a critical STATUSTEXT.
"""

from __future__ import annotations

import math
import re
from typing import TYPE_CHECKING

from mavlink_bridge import lockstep
from mavlink_bridge.frames import yaw_of
from mavlink_bridge.geo import geo_to_ned
from mavlink_bridge.mavlink import mavlink2
from mavlink_bridge.types import FlightMode, GeoPoint
from plant_sitl.onboard.commander import ACCEPTED, DENIED, TEMPORARILY_REJECTED, Decision
from plant_sitl.onboard.manual_control import NEEDS_MANUAL_CONTROL
from plant_sitl.onboard.position_control import NavState
from plant_sitl.onboard.takeoff_altitude import resolve_takeoff_altitude
from plant_sitl.server.mission_feasibility import FeasibilityLimits, MissionRefusal, check_plan
from plant_sitl.server.streams import message_name_of
from plant_sitl.server.telemetry_messages import autopilot_version, build
from plant_sitl.server.vehicle_missions import local_mission

if TYPE_CHECKING:
    from collections.abc import Sequence

    from mavlink_bridge.link import Link
    from plant_sitl.onboard.commander import Commander
    from plant_sitl.onboard.flight_control import FlightControl
    from plant_sitl.onboard.manual_control import ManualControlInput
    from plant_sitl.onboard.sensor_failures import SensorFailures
    from plant_sitl.parameters.params import ParameterTable
    from plant_sitl.physics.kernel import PlantState
    from plant_sitl.server.mission_items import MissionItem
    from plant_sitl.server.mission_protocol import MissionServer
    from plant_sitl.server.mission_result import MissionResult
    from plant_sitl.server.streams import StreamScheduler
    from plant_sitl.server.telemetry_messages import VehicleSnapshot
    from plant_sitl.server.vehicle_config import VehicleConfig
    from plant_sitl.server.vehicle_faults import VehicleFaults

M = mavlink2
MAV_RESULT_CANCELLED = 6  # common.xml MAV_RESULT; not in pymavlink 2.4.50's dialect
_VALUE = re.compile(r"[-+]?(?:\d[\d.]*(?:e[-+]?\d+)?|nan|inf)", re.IGNORECASE)


def _refusal_kind(text: str) -> str:
    """A mission refusal's rate-limit key: its text with every value replaced (the checks' fixed templates)."""
    return "mission: " + _VALUE.sub("#", text)


_MODE_NAMES = {FlightMode.POSCTL: "Position", FlightMode.ALTCTL: "Altitude", FlightMode.STABILIZED: "Stabilized",
               FlightMode.MANUAL: "Manual", FlightMode.ACRO: "Acro"}


class VehicleCommands:
    """Command implementations; mixed into SitlVehicle, which provides these members."""

    commander: Commander
    control: FlightControl
    config: VehicleConfig
    params: ParameterTable
    mission_server: MissionServer
    mission_result: MissionResult
    manual_input: ManualControlInput
    sensor_failures: SensorFailures
    faults: VehicleFaults
    links: list[Link]
    _schedulers: list[StreamScheduler]
    _estimate: PlantState

    @property
    def time_s(self) -> float:
        """Simulated time (SitlVehicle)."""
        raise NotImplementedError

    def _param(self, name: str) -> float:
        raise NotImplementedError

    def snapshot(self) -> VehicleSnapshot:
        """Telemetry snapshot (SitlVehicle)."""
        raise NotImplementedError

    def announce(self, severity: int, text: str) -> None:
        """STATUSTEXT (SitlVehicle)."""
        raise NotImplementedError

    def _announce_limited(self, key: str, text: str, severity: int = M.MAV_SEVERITY_WARNING) -> None:
        """STATUSTEXT at most once per second per closed category (SitlVehicle)."""
        raise NotImplementedError

    def cmd_arm(self, arm: bool, forced: bool) -> Decision:
        """Arm or disarm."""
        landed = self.control.landed
        if arm:
            return self.commander.arm(self.time_s, landed)
        return self.commander.disarm(self.time_s, landed, forced=forced)

    def cmd_set_mode(self, mode: FlightMode) -> Decision:
        """Switch mode; Mission (MAVSDK's start_mission) flies the uploaded mission from its current item."""
        entering_mission = mode == FlightMode.MISSION and self.commander.mode != FlightMode.MISSION
        if entering_mission and self.mission_server.count() == 0:
            # PX4 mode_req_mission / auto_mission_missing.
            return Decision(TEMPORARILY_REJECTED, "Switching to Mission is not possible: No valid mission")
        entering_takeoff = mode == FlightMode.TAKEOFF and self.commander.mode != FlightMode.TAKEOFF
        if mode in NEEDS_MANUAL_CONTROL and not self.manual_input.alive(self.time_s):  # PX4 mode_req_manual_control
            name = _MODE_NAMES.get(mode, mode.value)
            return Decision(TEMPORARILY_REJECTED,
                            f"Switching to {name} is currently not possible: No manual control input")
        decision = self.commander.request_mode(mode, self.time_s)
        if decision.accepted and entering_mission:
            self._load_mission(max(0, self.mission_server.current_seq))
        if decision.accepted and entering_takeoff:  # no takeoff command: MIS_TAKEOFF_ALT, never an old altitude
            self._set_takeoff_altitude(math.nan)
            self.control.restart_mode()
        return decision

    def cmd_takeoff(self, altitude_amsl_m: float) -> Decision:
        """NAV_TAKEOFF: param7 AMSL altitude, never below current + MIS_TAKEOFF_ALT; NaN -> that minimum."""
        if not self.commander.armed:
            return Decision(TEMPORARILY_REJECTED, "Takeoff denied: disarmed")
        decision = self.commander.request_mode(FlightMode.TAKEOFF, self.time_s)
        if decision.accepted:
            self._set_takeoff_altitude(altitude_amsl_m)
            self.control.restart_mode()
        return decision

    def _set_takeoff_altitude(self, altitude_amsl_m: float) -> None:
        """PX4's takeoff altitude (:mod:`plant_sitl.onboard.takeoff_altitude`), with its STATUSTEXTs."""
        resolved = resolve_takeoff_altitude(altitude_amsl_m, self.config.home.altitude_amsl_m,
                                            -self._estimate.position_ned_m[2], self._param("MIS_TAKEOFF_ALT"))
        self.control.takeoff_altitude_m = resolved.altitude_m
        for severity, text in resolved.texts:
            self.announce(severity, text)

    def cmd_land(self) -> Decision:
        """NAV_LAND at the current position."""
        return self.commander.request_mode(FlightMode.LAND, self.time_s)

    def cmd_rtl(self) -> Decision:
        """NAV_RETURN_TO_LAUNCH."""
        return self.commander.request_mode(FlightMode.RTL, self.time_s)

    def cmd_reposition(
        self, latitude_deg: float, longitude_deg: float, altitude_amsl_m: float, yaw_rad: float
    ) -> Decision:
        """DO_REPOSITION: switch to HOLD and move the hold point."""
        if not self.commander.armed:
            return Decision(TEMPORARILY_REJECTED, "Reposition denied: disarmed")
        here = self._estimate.position_ned_m
        if math.isfinite(latitude_deg) and math.isfinite(longitude_deg):
            alt = altitude_amsl_m if math.isfinite(altitude_amsl_m) else self.config.home.altitude_amsl_m - here[2]
            target = geo_to_ned(GeoPoint(latitude_deg, longitude_deg, alt), self.config.home)
        elif math.isfinite(altitude_amsl_m):
            target = (math.nan, math.nan, self.config.home.altitude_amsl_m - altitude_amsl_m)
        else:
            target = (math.nan, math.nan, math.nan)
        decision = self.commander.request_mode(FlightMode.HOLD, self.time_s)
        if decision.accepted:
            est = self._estimate
            nav = NavState(self.time_s, est.position_ned_m, est.velocity_ned_m_s, yaw_of(est.attitude_wxyz))
            if not self.control.reposition(nav, self.time_s, target, yaw_rad):
                self.control.restart_mode()
        return decision

    def cmd_mission_start(self, first_item: int) -> Decision:
        """MISSION_START from item first_item."""
        if self.mission_server.count() == 0:
            return Decision(DENIED, "Mission start denied: no mission")
        self._load_mission(first_item)
        return self.commander.request_mode(FlightMode.MISSION, self.time_s)

    def cmd_land_start(self) -> Decision:
        """DO_LAND_START (PX4 navigator): MISSION_START from the mission's DO_LAND_START item, else CANCELLED."""
        starts = [i for i, item in enumerate(self.mission_server.items(0)) if item.command == M.MAV_CMD_DO_LAND_START]
        if not starts:  # PX4: "planned mission landing not available" (console only)
            return Decision(MAV_RESULT_CANCELLED)
        return self.cmd_mission_start(starts[0])

    def cmd_terminate(self) -> Decision:
        """DO_FLIGHTTERMINATION."""
        return self.commander.terminate()

    def cmd_inject_failure(self, unit: int, failure_type: int, instance: int) -> Decision:
        """INJECT_FAILURE for motors and the sensors (PX4 failure_injector), behind SYS_FAILURE_EN."""
        if int(self._param("SYS_FAILURE_EN")) != 1:
            return Decision(DENIED, "Failure injection disabled (SYS_FAILURE_EN = 0)")
        if unit == M.FAILURE_UNIT_SYSTEM_MOTOR:
            return self.faults.inject_motor(failure_type, instance)
        return self.sensor_failures.inject(unit, failure_type, instance, self.time_s)

    def cmd_set_message_interval(self, link_index: int, msg_id: int, interval_us: float) -> Decision:
        """SET_MESSAGE_INTERVAL on the link the command came from."""
        name = message_name_of(msg_id)
        if name is None or not self._schedulers[link_index].set_interval(name, interval_us, self.time_s):
            return Decision(M.MAV_RESULT_FAILED)
        return Decision(ACCEPTED)

    def cmd_request_message(self, link_index: int, msg_id: int) -> Decision:
        """REQUEST_MESSAGE: send the message on the requesting link, then ACK."""
        name = message_name_of(msg_id)
        if name is None:
            return Decision(DENIED)
        snap = self.snapshot()
        if name == "AUTOPILOT_VERSION":
            msg = autopilot_version(snap)
        elif name == "MISSION_CURRENT":
            msg = self.mission_server.mission_current_message()
        elif name == "TIMESYNC":
            msg = lockstep.step_request(self.time_s)
        else:
            msg = build(name, snap)
        if msg is None:
            return Decision(DENIED)
        self.links[link_index].send(msg)
        return Decision(ACCEPTED)

    def cmd_set_home(self, use_current: bool, latitude_deg: float, longitude_deg: float, altitude_m: float) -> Decision:
        """DO_SET_HOME is refused: the SITL's home is its local origin (set with --home)."""
        return Decision(DENIED, "Set home is not supported in this SITL (use --home)")

    # Missions --------------------------------------------------------------------------------
    def _check_mission_plan(self, mission_type: int, items: Sequence[MissionItem]) -> MissionRefusal | None:
        """MissionServer plan_checker: PX4 feasibility checks against home; a refusal is announced."""
        limits = FeasibilityLimits(self._param("MIS_DIST_1WP"), self._param("MIS_DIST_WPS"))
        refusal = check_plan(items, mission_type, self.config.home, limits)
        if refusal is not None:  # 1/s per kind of refusal: a stream of bad uploads is not a text flood
            self._announce_limited(_refusal_kind(refusal.text), refusal.text, M.MAV_SEVERITY_CRITICAL)
        return refusal

    def _mission_changed(self, mission_type: int) -> None:
        if mission_type == 0:
            self.mission_result.reset()  # navigator mission.cpp: a new plan is neither started nor finished
        if mission_type == 0 and self.commander.mode == FlightMode.MISSION:
            self._load_mission(0)

    def _load_mission(self, first_item: int) -> None:
        items = local_mission(self.mission_server.items(0), self.config.home)
        self.control.set_mission(items, start_index=max(0, min(first_item, len(items) - 1)) if items else 0)
