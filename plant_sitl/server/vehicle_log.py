"""What the vehicle writes to its flight log every ``log_rate_hz``: truth, estimate and the inner-loop command.

The MCAP topics ``/vehicle/truth``, ``/vehicle/estimate``, ``/vehicle/inner_loop_command`` and
``/vehicle/inner_loop_effort`` (:mod:`mavlink_bridge.flight_log`); the companion's reports and the HIL tests read
them back.
"""

from __future__ import annotations

from mavlink_bridge.flight_log import FlightLog
from mavlink_bridge.types import FlightMode
from plant_sitl.onboard.flight_control import ControlOutput
from plant_sitl.physics.kernel import InnerLoopStatus, PlantState


def log_chunk(
    flight_log: FlightLog, truth: PlantState, estimate: PlantState, output: ControlOutput | None, mode: FlightMode,
    effort: InnerLoopStatus | None = None, torque_per_unit: tuple[float, float, float] = (1.0, 1.0, 1.0),
    max_collective_n: float = 1.0,
) -> None:  # fmt: skip
    """Write one sample of the truth, the estimate (with sensor noise) and the command the inner loop flew.

    ``effort``: the attitude law's output before the mixer (``/vehicle/inner_loop_effort``: normalized torques and
    collective, and the same in N m and N with the airframe's mixer scale ``torque_per_unit`` and
    ``max_collective_n``), what seed 000's effort signals U1..U4 are read from (companion/experiments/tcmpc_000).
    """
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
            "position_ned_m": estimate.position_ned_m,
            "velocity_ned_m_s": estimate.velocity_ned_m_s,
            "attitude_wxyz": estimate.attitude_wxyz,
        },
    )
    if output is not None:
        flight_log.write(
            "/vehicle/inner_loop_command",
            truth.time_s,
            {
                "kind": int(output.command.kind),
                "attitude_wxyz": output.command.attitude_wxyz,
                "body_rates_frd_rad_s": output.command.body_rates_frd_rad_s,
                "thrust_normalized": output.command.thrust_normalized,
                "armed": output.command.armed,
                "mode": mode.value,
                "landed_state": int(output.landed_state),
            },
        )
    if effort is not None:
        flight_log.write(
            "/vehicle/inner_loop_effort",
            truth.time_s,
            {
                "torque_normalized": effort.torque_setpoint_normalized,
                "thrust_normalized": effort.thrust_setpoint_normalized,
                "torque_n_m": [t * k for t, k in zip(effort.torque_setpoint_normalized, torque_per_unit, strict=True)],
                "collective_n": effort.thrust_setpoint_normalized * max_collective_n,
            },
        )


__all__ = ["log_chunk"]
