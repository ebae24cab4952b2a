"""MAVLink layer shared by the companion and the SITL plant: types, frames, codec, links.

It knows MAVLink and PX4's conventions and nothing about control. ``companion`` and
``plant_sitl`` both import it and never each other.
"""

from mavlink_bridge.errors import (
    BridgeError,
    CommandError,
    CommandRejected,
    CommandTimeout,
    LinkError,
    LinkLost,
    ParameterError,
    UrlError,
)
from mavlink_bridge.link import Link, LinkStats, MemoryLink, PeerPolicy, UdpLink, open_link
from mavlink_bridge.types import (
    Address,
    AttitudeSetpoint,
    BatteryState,
    FlightMode,
    GeoPoint,
    LandedState,
    PositionTarget,
    Setpoint,
    VehicleState,
    VehicleStatus,
)
from mavlink_bridge.url import Endpoint, Scheme, parse_url

__all__ = [
    "Address",
    "AttitudeSetpoint",
    "BatteryState",
    "BridgeError",
    "CommandError",
    "CommandRejected",
    "CommandTimeout",
    "Endpoint",
    "FlightMode",
    "GeoPoint",
    "LandedState",
    "Link",
    "LinkError",
    "LinkLost",
    "LinkStats",
    "MemoryLink",
    "ParameterError",
    "PeerPolicy",
    "PositionTarget",
    "Scheme",
    "Setpoint",
    "UdpLink",
    "UrlError",
    "VehicleState",
    "VehicleStatus",
    "open_link",
    "parse_url",
]
