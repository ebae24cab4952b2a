"""The vehicle's per-chunk flight-log records: truth, estimate and the inner-loop command.

PX4 logs ``vehicle_local_position`` (estimate), the simulator's ground truth (SIH
``vehicle_local_position_groundtruth``) and the rate/attitude setpoints in ulog; this writes the same
three views to the MCAP flight log (:mod:`mavlink_bridge.flight_log`) at ``log_rate_hz``.
"""

from __future__ import annotations

from mavlink_bridge.flight_log import FlightLog
from plant_sitl.onboard.flight_control import ControlOutput
from plant_sitl.physics.kernel import PlantState


def log_chunk(
    flight_log: FlightLog, truth: PlantState, est: PlantState, out: ControlOutput | None, mode: str
) -> None:
    """Write one chunk's truth, estimate and (if any) inner-loop command at the truth's time."""
    flight_log.write(
        "/vehicle/truth",
        truth.time_s,
        {
            "position_ned_m": truth.position_ned_m,
            "velocity_ned_m_s": truth.velocity_ned_m_s,
            "attitude_wxyz": truth.attitude_wxyz,
            "body_rates_frd_rad_s": truth.body_rates_frd_rad_s,
            "rotor_speeds_rad_s": truth.rotor_speeds_rad_s,
            "motor_commands": truth.motor_commands,
            "on_ground": truth.on_ground,
        },
    )
    flight_log.write(
        "/vehicle/estimate",
        truth.time_s,
        {
            "position_ned_m": est.position_ned_m,
            "velocity_ned_m_s": est.velocity_ned_m_s,
            "attitude_wxyz": est.attitude_wxyz,
        },
    )
    if out is not None:
        flight_log.write(
            "/vehicle/inner_loop_command",
            truth.time_s,
            {
                "kind": int(out.command.kind),
                "attitude_wxyz": out.command.attitude_wxyz,
                "body_rates_frd_rad_s": out.command.body_rates_frd_rad_s,
                "thrust_normalized": out.command.thrust_normalized,
                "armed": out.command.armed,
                "mode": mode,
                "landed_state": int(out.landed_state),
            },
        )


__all__ = ["log_chunk"]
