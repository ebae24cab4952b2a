"""PX4 flight-mode encoding in HEARTBEAT.custom_mode and DO_SET_MODE.

``custom_mode = (main_mode << 16) | (sub_mode << 24)`` (PX4 ``commander/px4_custom_mode.h``:
a little-endian union of ``uint16 reserved; uint8 main_mode; uint8 sub_mode``). The base_mode
flags per mode follow PX4 ``streams/HEARTBEAT.hpp`` with ``ModeUtil/control_mode.cpp``.
"""

from __future__ import annotations

from mavlink_bridge.mavlink import mavlink2
from mavlink_bridge.types import FlightMode

MAIN_MANUAL = 1
MAIN_ALTCTL = 2
MAIN_POSCTL = 3
MAIN_AUTO = 4
MAIN_ACRO = 5
MAIN_OFFBOARD = 6
MAIN_STABILIZED = 7

SUB_AUTO_READY = 1
SUB_AUTO_TAKEOFF = 2
SUB_AUTO_LOITER = 3
SUB_AUTO_MISSION = 4
SUB_AUTO_RTL = 5
SUB_AUTO_LAND = 6

_MODE_TO_MAIN_SUB: dict[FlightMode, tuple[int, int]] = {
    FlightMode.MANUAL: (MAIN_MANUAL, 0),
    FlightMode.ALTCTL: (MAIN_ALTCTL, 0),
    FlightMode.POSCTL: (MAIN_POSCTL, 0),
    FlightMode.ACRO: (MAIN_ACRO, 0),
    FlightMode.OFFBOARD: (MAIN_OFFBOARD, 0),
    FlightMode.STABILIZED: (MAIN_STABILIZED, 0),
    FlightMode.READY: (MAIN_AUTO, SUB_AUTO_READY),
    FlightMode.TAKEOFF: (MAIN_AUTO, SUB_AUTO_TAKEOFF),
    FlightMode.HOLD: (MAIN_AUTO, SUB_AUTO_LOITER),
    FlightMode.MISSION: (MAIN_AUTO, SUB_AUTO_MISSION),
    FlightMode.RTL: (MAIN_AUTO, SUB_AUTO_RTL),
    FlightMode.LAND: (MAIN_AUTO, SUB_AUTO_LAND),
}
_MAIN_SUB_TO_MODE = {v: k for k, v in _MODE_TO_MAIN_SUB.items()}

_F = mavlink2
_AUTO_FLAGS = _F.MAV_MODE_FLAG_AUTO_ENABLED | _F.MAV_MODE_FLAG_STABILIZE_ENABLED | _F.MAV_MODE_FLAG_GUIDED_ENABLED
_MANUAL_FLAGS = _F.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | _F.MAV_MODE_FLAG_STABILIZE_ENABLED
_BASE_FLAGS: dict[FlightMode, int] = {
    FlightMode.MANUAL: _MANUAL_FLAGS,
    FlightMode.ALTCTL: _MANUAL_FLAGS,
    FlightMode.POSCTL: _MANUAL_FLAGS,
    FlightMode.STABILIZED: _MANUAL_FLAGS,
    FlightMode.ACRO: _F.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED,
    FlightMode.OFFBOARD: _F.MAV_MODE_FLAG_STABILIZE_ENABLED,
}


def custom_mode_of(mode: FlightMode) -> int:
    """HEARTBEAT.custom_mode for a flight mode (e.g. OFFBOARD -> 393216, HOLD -> 50593792)."""
    main, sub = _MODE_TO_MAIN_SUB[mode]
    return (main << 16) | (sub << 24)


def main_sub_of(mode: FlightMode) -> tuple[int, int]:
    """(main_mode, sub_mode) as DO_SET_MODE param2/param3 expect them."""
    return _MODE_TO_MAIN_SUB[mode]


def mode_from_main_sub(main_mode: int, sub_mode: int) -> FlightMode:
    """Flight mode of a (main, sub) pair; AUTO with sub 0 means MISSION (PX4 commander)."""
    if main_mode == MAIN_AUTO and sub_mode == 0:
        return FlightMode.MISSION
    if main_mode != MAIN_AUTO:
        sub_mode = 0
    return _MAIN_SUB_TO_MODE.get((main_mode, sub_mode), FlightMode.UNKNOWN)


def mode_from_custom_mode(custom_mode: int) -> FlightMode:
    """Decode HEARTBEAT.custom_mode as pymavlink's ``interpret_px4_mode`` does."""
    return mode_from_main_sub((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)


def base_mode_of(mode: FlightMode, armed: bool, *, rates_only: bool = False) -> int:
    """HEARTBEAT.base_mode: CUSTOM_MODE_ENABLED, control flags of the mode, SAFETY_ARMED.

    OFFBOARD reports STABILIZE only while attitude (or a higher level) is controlled; with body
    rates only PX4's control mode has no attitude flag, so the heartbeat is 1 / 129.
    """
    if mode is FlightMode.OFFBOARD and rates_only:
        flags = _F.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    else:
        flags = _F.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | _BASE_FLAGS.get(mode, _AUTO_FLAGS)
    if armed:
        flags |= _F.MAV_MODE_FLAG_SAFETY_ARMED
    return flags


__all__ = [
    "MAIN_AUTO",
    "MAIN_OFFBOARD",
    "base_mode_of",
    "custom_mode_of",
    "main_sub_of",
    "mode_from_custom_mode",
    "mode_from_main_sub",
]
