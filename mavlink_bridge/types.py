"""Wire-level value types shared by the companion and the plant.

Conventions (once, for the whole project):

* Local frame **NED** (x north, y east, z down), body frame **FRD** (forward, right, down),
  as MAVLink and PX4 use them. ENU/FLU appear only in :mod:`mavlink_bridge.frames`.
* Quaternions are Hamilton, scalar first ``(w, x, y, z)``, rotating FRD into NED:
  ``R(q) @ v_frd = v_ned`` (MAVLink ``ATTITUDE_QUATERNION.q1..q4``, ``SET_ATTITUDE_TARGET.q``).
* SI units and radians; the unit is in the name (``_m``, ``_m_s``, ``_rad_s``, ``_s``).
* Thrust sent to the vehicle is ``thrust_normalized`` in ``[0, 1]`` (PX4 multicopter
  convention; offboard thrust is not rescaled by ``MPC_THR_HOVER``).

All types are frozen, slotted dataclasses of floats and tuples: hashable, comparable with
``==``, and JSON-able with :func:`dataclasses.asdict`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum, IntEnum

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

IDENTITY_WXYZ: Quat = (1.0, 0.0, 0.0, 0.0)
ZERO3: Vec3 = (0.0, 0.0, 0.0)


class FlightMode(Enum):
    """PX4 flight modes a multicopter reports in HEARTBEAT.custom_mode (px4_custom_mode.h)."""

    MANUAL = "manual"
    ALTCTL = "altctl"
    POSCTL = "posctl"
    STABILIZED = "stabilized"
    ACRO = "acro"
    OFFBOARD = "offboard"
    HOLD = "hold"
    TAKEOFF = "takeoff"
    LAND = "land"
    RTL = "rtl"
    MISSION = "mission"
    READY = "ready"
    UNKNOWN = "unknown"


class LandedState(IntEnum):
    """MAV_LANDED_STATE as sent in EXTENDED_SYS_STATE."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


@dataclass(frozen=True, slots=True)
class Address:
    """A MAVLink system/component pair."""

    system_id: int
    component_id: int

    def __post_init__(self) -> None:
        if not 0 <= self.system_id <= 255 or not 0 <= self.component_id <= 255:
            raise ValueError(f"MAVLink address out of range: {self.system_id}/{self.component_id}")


@dataclass(frozen=True, slots=True)
class VehicleState:
    """Kinematic state of the vehicle as reported over MAVLink (or estimated)."""

    time_s: float
    position_ned_m: Vec3
    velocity_ned_m_s: Vec3
    attitude_wxyz: Quat
    body_rates_frd_rad_s: Vec3 = ZERO3


@dataclass(frozen=True, slots=True)
class AttitudeSetpoint:
    """Attitude (or body rates) plus collective thrust: SET_ATTITUDE_TARGET.

    Args:
        attitude_wxyz: Desired attitude, FRD -> NED. ``None`` with body rates means a
            rates-only setpoint (type_mask ATTITUDE_IGNORE).
        thrust_normalized: Collective thrust in [0, 1] along body -z.
        body_rates_frd_rad_s: Optional body-rate setpoint / feed-forward.
    """

    attitude_wxyz: Quat | None
    thrust_normalized: float
    body_rates_frd_rad_s: Vec3 | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.thrust_normalized) and 0.0 <= self.thrust_normalized <= 1.0):
            raise ValueError(f"thrust_normalized={self.thrust_normalized} not in [0, 1]")
        if self.attitude_wxyz is None and self.body_rates_frd_rad_s is None:
            raise ValueError("an attitude setpoint needs an attitude or body rates")


@dataclass(frozen=True, slots=True)
class PositionTarget:
    """SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_LOCAL_NED; ``None`` fields and NaN axes are ignored.

    This covers PX4's position, velocity and acceleration offboard setpoints and their
    combinations (MAVSDK masks 2552, 2503, 2496, 2048, 3135).
    """

    position_ned_m: Vec3 | None = None
    velocity_ned_m_s: Vec3 | None = None
    acceleration_ned_m_s2: Vec3 | None = None
    yaw_rad: float | None = None
    yaw_rate_rad_s: float | None = None

    def __post_init__(self) -> None:
        if self.position_ned_m is None and self.velocity_ned_m_s is None and self.acceleration_ned_m_s2 is None:
            raise ValueError("a position target needs a position, velocity or acceleration")


Setpoint = AttitudeSetpoint | PositionTarget


@dataclass(frozen=True, slots=True)
class VehicleStatus:
    """Arming state, flight mode and landed state (HEARTBEAT + EXTENDED_SYS_STATE)."""

    time_s: float
    armed: bool
    mode: FlightMode
    landed_state: LandedState = LandedState.UNDEFINED

    @property
    def in_air(self) -> bool:
        """True in the air, taking off or landing (MAVSDK's ``in_air``)."""
        return self.landed_state in (LandedState.IN_AIR, LandedState.TAKEOFF, LandedState.LANDING)


@dataclass(frozen=True, slots=True)
class BatteryState:
    """BATTERY_STATUS subset."""

    voltage_v: float
    remaining_fraction: float
    current_a: float = math.nan


@dataclass(frozen=True, slots=True)
class GeoPoint:
    """WGS-84 position: degrees and metres above mean sea level."""

    latitude_deg: float
    longitude_deg: float
    altitude_amsl_m: float


__all__ = [
    "IDENTITY_WXYZ",
    "ZERO3",
    "Address",
    "AttitudeSetpoint",
    "BatteryState",
    "FlightMode",
    "GeoPoint",
    "LandedState",
    "PositionTarget",
    "Quat",
    "Setpoint",
    "Vec3",
    "VehicleState",
    "VehicleStatus",
]
