"""Stored mission, fence and rally plan items and their MISSION_ITEM / MISSION_ITEM_INT codec.

Items are kept in the MISSION_ITEM_INT encoding, as PX4's ``mavlink_mission.cpp`` stores them: x/y =
degrees*1e7 in global frames, metres*1e4 in local frames, and a raw integer in MAV_FRAME_MISSION. The legacy
float MISSION_ITEM is converted on the way in and out. Decoding never raises: a bad frame or an x/y that does not
fit an int32 comes back as the MAV_MISSION_RESULT error PX4 answers with.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mavlink_bridge.mavlink import MAVLinkMessage, mavlink2
from mavlink_bridge.types import Address

_M = mavlink2
MISSION, FENCE, RALLY, ALL = 0, 1, 2, 255
PLAN_TYPES = (MISSION, FENCE, RALLY)
_GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})
_LOCAL_FRAMES = frozenset({1, 4, 7, 8, 9, 12, 20, 21})
_KNOWN_FRAMES = frozenset(range(13)) | {20, 21}
_INT32 = (-(2**31), 2**31 - 1)


def _scale(frame: int) -> float:
    return 1e7 if frame in _GLOBAL_FRAMES else 1e4 if frame in _LOCAL_FRAMES else 1.0


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One stored plan item, in the MISSION_ITEM_INT encoding (see the module docstring)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = MISSION

    @property
    def coordinates(self) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, z) in global frames, (x_m, y_m, z) in local ones, (x, y, z) otherwise."""
        s = _scale(self.frame)
        return (self.x / s, self.y / s, self.z)


def item_from_message(msg: object, int_form: bool) -> MissionItem | int:
    """Decode MISSION_ITEM_INT (int_form) or legacy MISSION_ITEM; returns the item or a MAV_MISSION_RESULT error."""
    frame = int(msg.frame)  # type: ignore[attr-defined]
    if frame not in _KNOWN_FRAMES:
        return _M.MAV_MISSION_UNSUPPORTED_FRAME
    coords: list[int] = []
    for raw, error in ((msg.x, _M.MAV_MISSION_INVALID_PARAM5_X), (msg.y, _M.MAV_MISSION_INVALID_PARAM6_Y)):  # type: ignore[attr-defined]
        value = float(raw) if int_form else float(raw) * _scale(frame)
        if not math.isfinite(value) or not _INT32[0] <= round(value) <= _INT32[1]:
            return error
        coords.append(int(raw) if int_form else round(value))
    return MissionItem(
        seq=int(msg.seq),  # type: ignore[attr-defined]
        frame=frame,
        command=int(msg.command),  # type: ignore[attr-defined]
        current=int(msg.current),  # type: ignore[attr-defined]
        autocontinue=int(msg.autocontinue),  # type: ignore[attr-defined]
        param1=float(msg.param1),  # type: ignore[attr-defined]
        param2=float(msg.param2),  # type: ignore[attr-defined]
        param3=float(msg.param3),  # type: ignore[attr-defined]
        param4=float(msg.param4),  # type: ignore[attr-defined]
        x=coords[0],
        y=coords[1],
        z=float(msg.z),  # type: ignore[attr-defined]
        mission_type=int(getattr(msg, "mission_type", MISSION)),
    )


def item_to_message(item: MissionItem, to: Address, current: int, int_form: bool) -> MAVLinkMessage:
    """Encode an item as MISSION_ITEM_INT (int_form) or legacy MISSION_ITEM addressed to ``to``."""
    s = _scale(item.frame)
    x, y = (item.x, item.y) if int_form else (item.x / s, item.y / s)
    cls = _M.MAVLink_mission_item_int_message if int_form else _M.MAVLink_mission_item_message
    return cls(
        to.system_id,
        to.component_id,
        item.seq,
        item.frame,
        item.command,
        current,
        item.autocontinue,
        item.param1,
        item.param2,
        item.param3,
        item.param4,
        x,
        y,
        item.z,
        item.mission_type,
    )


__all__ = [
    "ALL",
    "FENCE",
    "MISSION",
    "PLAN_TYPES",
    "RALLY",
    "MissionItem",
    "item_from_message",
    "item_to_message",
]
