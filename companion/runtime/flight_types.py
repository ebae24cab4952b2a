"""The vocabulary of the mission state machine (:mod:`companion.runtime.flight`).

Phases, their timeouts, a tick's record, and the two small computations the state machine needs outside its class:
the realised acceleration of a thrust along the measured attitude, and a segment's trajectory placed where the
vehicle is.

The estimator's "applied input" is the controller's commanded acceleration by default. With
``applied_input = "attitude"`` in the estimator table it is the acceleration the vehicle realises
with the commanded collective thrust along its *measured* body -z axis (seed 003 eq. Pi_1:
``a = g e_z - (T / m) R e_z``, ``T / m = g thrust / MPC_THR_HOVER``), so a slow attitude loop
does not leave the tilt lag inside the disturbance estimate.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum, auto

from companion.controllers.base import ControlOutput
from companion.ftc.flatness_reference import FTC_TRAJECTORIES
from companion.physics import GRAVITY_M_S2
from companion.references import Trajectory, from_config
from companion.runtime.mission_config import Segment
from mavlink_bridge.frames import quat_rotate
from mavlink_bridge.types import Quat, Setpoint, Vec3


class Phase(Enum):
    """Where the mission is."""

    WAIT_VEHICLE = auto()
    SET_PARAMS = auto()
    ARM = auto()
    TAKEOFF = auto()
    PRIME = auto()
    ENTER_OFFBOARD = auto()
    TRACK = auto()
    HOLD = auto()
    LAND = auto()
    DONE = auto()
    ABORT = auto()


PHASE_TIMEOUT_S = {
    Phase.WAIT_VEHICLE: 15.0,
    Phase.SET_PARAMS: 10.0,
    Phase.ARM: 5.0,
    Phase.TAKEOFF: 30.0,
    Phase.ENTER_OFFBOARD: 5.0,
    Phase.LAND: 60.0,
}


APPLIED_INPUTS = ("commanded", "attitude")
"""Estimator ``applied_input`` choices (see the module docstring)."""


def realised_acceleration_ned(thrust_normalized: float, hover_thrust_normalized: float, attitude_wxyz: Quat) -> Vec3:
    """NED acceleration of ``thrust_normalized`` along the body -z of ``attitude_wxyz``, plus gravity.

    The same quantity as ``ControlOutput.acceleration_ned_m_s2`` (zero at hover; drag not included).

    Thrust is linear in the normalized command (PX4 ``THR_MDL_FAC = 0``), so ``T / m = g thrust / hover``.
    """
    specific_n = GRAVITY_M_S2 * thrust_normalized / hover_thrust_normalized
    fx, fy, fz = quat_rotate(attitude_wxyz, (0.0, 0.0, -specific_n))
    return (fx, fy, fz + GRAVITY_M_S2)


@dataclass(frozen=True, slots=True)
class TickInfo:
    """What one tick did (for logs and the progress bar)."""

    phase: Phase
    setpoint: Setpoint | None
    output: ControlOutput | None
    reference_ned_m: Vec3 | None


def place_trajectory(seg: Segment, start_ned_m: Vec3) -> Trajectory:
    """Build the segment's trajectory; origin 'start' puts its first point where the vehicle is."""
    cfg = dict(seg.trajectory)
    if seg.origin == "home" or "origin_ned_m" in cfg:
        return from_config(cfg, FTC_TRAJECTORIES)
    first = from_config({**cfg, "origin_ned_m": [0.0, 0.0, 0.0]}, FTC_TRAJECTORIES).sample(0.0).position_ned_m
    origin = [start_ned_m[i] - first[i] for i in range(3)]
    return from_config({**cfg, "origin_ned_m": origin}, FTC_TRAJECTORIES)


__all__ = ["APPLIED_INPUTS", "PHASE_TIMEOUT_S", "Phase", "TickInfo", "place_trajectory", "realised_acceleration_ned"]
