"""Values that cross the kernel boundary (frozen dataclasses; :mod:`plant_sitl.physics.kernel` fills them).

Inner-loop selection and command, environment inputs, ground truth and inner-loop status.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from typing import Protocol

Vec3 = tuple[float, float, float]
Vec4 = tuple[float, float, float, float]


class InnerLoop(IntEnum):
    """Onboard attitude law (values of the SIM_INNER_LOOP parameter)."""

    PX4 = 0
    """PX4 cascade: attitude P -> rate PID (mc_att_control, mc_rate_control)."""
    CFO_MCC = 1
    """Seed 003 section 3.3: HOD + compensation function observer + model compensation control per Euler angle."""


class SetpointKind(IntEnum):
    """What the inner loop tracks: an attitude (SET_ATTITUDE_TARGET q) or body rates (its body_*_rate)."""

    ATTITUDE = 0
    BODY_RATES = 1


@dataclass(frozen=True, slots=True)
class InnerLoopCommand:
    """Setpoint for the onboard inner loop; disarmed means motors at 0."""

    kind: SetpointKind = SetpointKind.ATTITUDE
    attitude_wxyz: Vec4 = (1.0, 0.0, 0.0, 0.0)
    body_rates_frd_rad_s: Vec3 = (0.0, 0.0, 0.0)
    yaw_rate_ff_rad_s: float = math.nan
    thrust_normalized: float = 0.0
    armed: bool = False


@dataclass(frozen=True, slots=True)
class EnvironmentInputs:
    """What the environment applies to the vehicle over the next steps."""

    wind_ned_m_s: Vec3 = (0.0, 0.0, 0.0)
    force_disturbance_ned_n: Vec3 = (0.0, 0.0, 0.0)
    torque_disturbance_frd_n_m: Vec3 = (0.0, 0.0, 0.0)


CALM = EnvironmentInputs()


@dataclass(frozen=True, slots=True)
class PlantState:
    """Ground truth of the simulated vehicle after the last step.

    ``specific_force_frd_m_s2`` is what an ideal accelerometer reads, ``R^T (dv/dt - g e_z)`` averaged over the
    last step: (0, 0, -g) at rest, 0 in free fall, and a large spike in the step that touches down.
    ``rotor_speeds_rad_s`` include the loss of effectiveness (a failed rotor stops); ``motor_commands`` are the
    mixer outputs u_i in [0, 1] before it.
    """

    time_s: float
    position_ned_m: Vec3
    velocity_ned_m_s: Vec3
    attitude_wxyz: Vec4
    body_rates_frd_rad_s: Vec3
    rotor_speeds_rad_s: Vec4
    motor_commands: Vec4
    specific_force_frd_m_s2: Vec3
    on_ground: bool


@dataclass(frozen=True, slots=True)
class ExternalLoopOutput:
    """What a plug-in inner loop outside the kernel commands until its next update.

    Either ``torque_normalized`` (roll, pitch, yaw in the mixer's normalized units, see
    :func:`plant_sitl.physics.kernel.mixer_torque_per_unit`) with ``thrust_normalized`` through the kernel's
    mixer, or ``motor_commands`` (u_i in [0, 1], PX4 numbering) straight to the motors.
    """

    torque_normalized: Vec3 = (0.0, 0.0, 0.0)
    thrust_normalized: float = 0.0
    motor_commands: Vec4 | None = None


class ExternalInnerLoop(Protocol):
    """An onboard inner loop that runs outside the C kernel (a Python plug-in), at its own rate.

    :class:`plant_sitl.physics.kernel.Quadrotor` calls :meth:`update` every ``round(1 / (rate_hz dt))`` physics
    steps while an armed attitude setpoint is flown, holds the output in between, and calls :meth:`reset` on
    disarm, reset and selection. Body-rate setpoints keep the kernel's PX4 rate loop.
    """

    @property
    def rate_hz(self) -> float:
        """How often :meth:`update` runs."""
        ...

    def reset(self) -> None:
        """Forget the loop's memory (integrators, previous errors)."""
        ...

    def update(self, truth: PlantState, command: InnerLoopCommand, dt_s: float) -> ExternalLoopOutput:
        """One update: the attitude/thrust setpoint and the vehicle's state -> the loop's output."""
        ...


@dataclass(frozen=True, slots=True)
class InnerLoopStatus:
    """What the inner loop produced at its last update (ATTITUDE_TARGET, actuator telemetry)."""

    rates_setpoint_frd_rad_s: Vec3
    torque_setpoint_normalized: Vec3
    thrust_setpoint_normalized: float
    rate_integrator: Vec3
    setpoint_faults: int


@dataclass(frozen=True, slots=True)
class CfoMccStatus:
    """CFO-MCC memory after its last update, channels (roll, pitch, yaw) = ZYX Euler angles.

    ``disturbance_estimate_rad_s2`` is the CFO's ``f^``: everything but ``b u`` in ``angle'' = f + u / J``
    (coupling, drag, unmodelled motor lag, disturbance torque / J); ``setpoint_*`` are the HOD's smoothed
    setpoint and its derivatives; ``torque_n_m`` is the body torque the mixer allocated. ``valid`` is False until
    the first CFO-MCC update after a reset, disarm or switch (the observers then start from the measured state).
    """

    valid: bool
    setpoint_rad: Vec3
    setpoint_rate_rad_s: Vec3
    setpoint_accel_rad_s2: Vec3
    angle_estimate_rad: Vec3
    rate_estimate_rad_s: Vec3
    disturbance_estimate_rad_s2: Vec3
    torque_n_m: Vec3


__all__ = [
    "CALM",
    "CfoMccStatus",
    "EnvironmentInputs",
    "ExternalInnerLoop",
    "ExternalLoopOutput",
    "InnerLoop",
    "InnerLoopCommand",
    "InnerLoopStatus",
    "PlantState",
    "SetpointKind",
]
