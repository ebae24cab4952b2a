"""The one place that imports pymavlink: the MAVLink 2 ``common`` dialect and its constants.

Everything else in the project uses ``mavlink_bridge.mavlink.mavlink2`` (the generated dialect
module, for message classes and MAV_* constants) and :func:`new_codec`. Importing the v20
dialect module directly (not ``mavutil``) gives MAVLink 2 framing with no global state.
"""

from __future__ import annotations

from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

MAVLinkMessage = mavlink2.MAVLink_message
MAVLinkCodec = mavlink2.MAVLink
BAD_DATA_TYPE = "BAD_DATA"

# Values of MAV_RESULT that the ArduPilot-forked common.xml in pymavlink 2.4.50 lacks.
MAV_RESULT_CANCELLED = 6
MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME = 9
# SET_ATTITUDE_TARGET type_mask bit missing from pymavlink 2.4.50 (MAVLink common.xml has it).
ATTITUDE_TARGET_TYPEMASK_THRUST_BODY_SET = 32
# MAV_CMD_REQUEST_PROTOCOL_VERSION (519) as QGC sends it.
MAV_CMD_REQUEST_PROTOCOL_VERSION = 519
# SYS_STATUS sensor bit PX4 uses for "can arm" (MAVSDK's is_armable).
MAV_SYS_STATUS_PREARM_CHECK = 268435456


def new_codec(system_id: int, component_id: int) -> Any:
    """A fresh MAVLink 2 encoder/decoder with robust parsing (bad frames become BAD_DATA)."""
    codec = mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
    codec.robust_parsing = True
    return codec


def message_id(name: str) -> int:
    """MAVLink message id of a message name (e.g. ``"LOCAL_POSITION_NED"`` -> 32)."""
    value = getattr(mavlink2, f"MAVLINK_MSG_ID_{name}", None)
    if value is None:
        raise KeyError(f"unknown MAVLink message {name!r}")
    return int(value)


def message_name(msg_id: int) -> str:
    """Name of a message id in the dialect, or ``"UNKNOWN_<id>"``."""
    cls = mavlink2.mavlink_map.get(msg_id)
    return cls.msgname if cls is not None else f"UNKNOWN_{msg_id}"


__all__ = [
    "ATTITUDE_TARGET_TYPEMASK_THRUST_BODY_SET",
    "BAD_DATA_TYPE",
    "MAV_CMD_REQUEST_PROTOCOL_VERSION",
    "MAV_RESULT_CANCELLED",
    "MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME",
    "MAV_SYS_STATUS_PREARM_CHECK",
    "MAVLinkCodec",
    "MAVLinkMessage",
    "mavlink2",
    "message_id",
    "message_name",
    "new_codec",
]
