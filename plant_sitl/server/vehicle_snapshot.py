"""The vehicle's state as telemetry reports it (:class:`~plant_sitl.server.telemetry_messages.VehicleSnapshot`).

PX4's streams read uORB topics (``vehicle_local_position``, ``vehicle_attitude``, ``vehicle_status``,
``battery_status``, ``vehicle_attitude_setpoint``, ...); here one snapshot per control chunk gathers the same
views: the estimate (with sensor noise), commander state, the battery, the last control output and the mission
position, so every stream of a chunk reports one consistent instant.
"""

from __future__ import annotations

import math

from mavlink_bridge.mavlink import mavlink2
from mavlink_bridge.types import AttitudeSetpoint, LandedState, Setpoint
from plant_sitl.onboard.commander import Commander
from plant_sitl.onboard.flight_control import ControlOutput
from plant_sitl.onboard.sensor_failures import GpsFailure
from plant_sitl.physics.battery import BatteryStatus
from plant_sitl.physics.kernel import PlantState
from plant_sitl.server.mission_protocol import MissionServer
from plant_sitl.server.telemetry_messages import VehicleSnapshot
from plant_sitl.server.vehicle_config import VehicleConfig

M = mavlink2


def system_status(commander: Commander) -> int:
    """HEARTBEAT system_status as PX4 reports it: termination, critical in a failsafe, active, standby."""
    if commander.terminated:
        return int(M.MAV_STATE_FLIGHT_TERMINATION)
    if commander.armed:
        return int(M.MAV_STATE_CRITICAL if commander.failsafe.value != "none" else M.MAV_STATE_ACTIVE)
    return int(M.MAV_STATE_STANDBY)


def build_snapshot(
    time_s: float,
    est: PlantState,
    out: ControlOutput | None,
    commander: Commander,
    battery: BatteryStatus,
    config: VehicleConfig,
    mission_server: MissionServer,
    offboard: Setpoint | None,
    gps_failure: GpsFailure,
) -> VehicleSnapshot:
    """One consistent telemetry view of the vehicle at ``time_s``."""
    c = commander
    landed_state = out.landed_state if out is not None else LandedState.ON_GROUND
    return VehicleSnapshot(
        time_s=time_s,
        position_ned_m=est.position_ned_m,
        velocity_ned_m_s=est.velocity_ned_m_s,
        attitude_wxyz=est.attitude_wxyz,
        body_rates_frd_rad_s=est.body_rates_frd_rad_s,
        specific_force_frd_m_s2=est.specific_force_frd_m_s2,
        armed=c.armed,
        mode=c.mode,
        landed_state=landed_state if c.armed else LandedState.ON_GROUND,
        system_status=system_status(c),
        can_arm=c.preflight_ok and not c.terminated,
        battery_voltage_v=battery.voltage_v,
        battery_remaining=battery.remaining_fraction,
        battery_current_a=battery.current_a,
        home=config.home,
        attitude_target_wxyz=out.attitude_target_wxyz if out else (1.0, 0.0, 0.0, 0.0),
        attitude_target_rates=out.rates_target_frd_rad_s if out else (0.0, 0.0, 0.0),
        thrust_target=out.thrust_target if out else 0.0,
        position_target_ned_m=out.position_target_ned_m if out else (math.nan,) * 3,
        velocity_target_ned_m_s=out.velocity_target_ned_m_s if out else (math.nan,) * 3,
        mission_seq=max(0, mission_server.current_seq),
        mission_total=mission_server.count(),
        uid=config.instance + 1,
        offboard_rates_only=isinstance(offboard, AttitudeSetpoint) and offboard.attitude_wxyz is None,
        gps_ok=gps_failure.receiving,
        position_ok=gps_failure.position_valid(time_s),
        motor_commands=est.motor_commands,
    )


__all__ = ["build_snapshot", "system_status"]
