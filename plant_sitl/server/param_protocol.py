"""MAVLink parameter protocol server, as PX4's ``mavlink_parameters.cpp`` answers it.

* PARAM_REQUEST_LIST (21), for ``target_system == own`` and ``target_component`` own or 0: starts a dump that
  :meth:`ParamServer.poll` paces. It sends ``_HASH_CHECK`` first (type UINT32, index 65535, the hash bytes copied
  into the float), then every parameter in index order. A new request restarts the dump at the hash.
* PARAM_REQUEST_READ (20): ``param_index >= 0`` looks up by index, a negative index looks up by name.
  ``_HASH_CHECK`` by name gives the hash. PX4 main answers an unknown parameter with PARAM_ERROR. That message is not
  in pymavlink 2.4.50, so nothing is sent and the miss is counted.
* PARAM_SET (23): ``target_system`` must be exactly ours (0 is refused), ``target_component`` ours or 0. The
  type must match (INT32 6, REAL32 9) and the value must be in range. A change is echoed as PARAM_VALUE with
  the new value. A refused set of a known parameter echoes the current value, so clients can see that it did
  not change. Setting ``_HASH_CHECK`` stops a running dump, as PX4 does.
* INT32 values go bytewise into the float field (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE): struct
  ``'<i'`` -> ``'<f'``. They are decoded the same way.

Nothing here raises on input: a malformed or unexpected message is refused and counted in
:class:`ParamServerStats`.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass, field

from mavlink_bridge.mavlink import MAVLinkMessage, mavlink2
from mavlink_bridge.types import Address
from plant_sitl.parameters.params import ParamError, ParameterTable, ParamType, ParamValue, value_bytes

HASH_CHECK_NAME = "_HASH_CHECK"
HASH_CHECK_INDEX = 65535
PARAM_ID_LEN = 16

_ID_REQUEST_READ = mavlink2.MAVLINK_MSG_ID_PARAM_REQUEST_READ
_ID_REQUEST_LIST = mavlink2.MAVLINK_MSG_ID_PARAM_REQUEST_LIST
_ID_SET = mavlink2.MAVLINK_MSG_ID_PARAM_SET


def encode_param_value(param_type: ParamType, value: ParamValue) -> float:
    """The float that goes into PARAM_VALUE.param_value (INT32 bytewise, REAL32 as is)."""
    return float(struct.unpack("<f", value_bytes(param_type, value))[0])


def decode_param_value(param_type: ParamType, raw: float) -> ParamValue:
    """Inverse of :func:`encode_param_value`. Raises OverflowError, TypeError or ValueError on garbage."""
    number = float(raw)
    if param_type is ParamType.INT32:
        return int(struct.unpack("<i", struct.pack("<f", number))[0])
    return number


def decode_param_id(raw: object) -> str | None:
    """A param_id as text: str or bytes, cut at the first NUL, at most 16 chars. None if unusable."""
    if isinstance(raw, (bytes, bytearray)):
        raw = bytes(raw).split(b"\x00", 1)[0].decode("ascii", errors="replace")
    if not isinstance(raw, str):
        return None
    text = raw.split("\x00", 1)[0]
    return text if 0 < len(text) <= PARAM_ID_LEN else None


@dataclass(slots=True)
class ParamServerStats:
    """What the parameter server answered and refused."""

    list_requests: int = 0
    reads: int = 0
    sets_accepted: int = 0
    sets_refused: int = 0
    unknown: int = 0
    not_for_us: int = 0
    malformed: int = 0
    sent: int = 0
    refusals: dict[str, int] = field(default_factory=dict)


class ParamServer:
    """Answers the parameter protocol for one component.

    Args:
        table: The vehicle's parameters (changed in place by PARAM_SET).
        own: Our system/component id.
    """

    def __init__(self, table: ParameterTable, own: Address) -> None:
        self.table = table
        self.own = own
        self.stats = ParamServerStats()
        self.last_refusal: str | None = None
        self.on_refused: Callable[[str, str], None] | None = None
        """Called with (parameter name, reason) for a refused PARAM_SET of a known parameter."""
        self._dump_next: int | None = None

    @property
    def dump_active(self) -> bool:
        """True while a PARAM_REQUEST_LIST dump still has messages to send."""
        return self._dump_next is not None

    # Messages ----------------------------------------------------------------------------------
    def hash_message(self) -> MAVLinkMessage:
        """PARAM_VALUE ``_HASH_CHECK``: type UINT32, index 65535, the hash's bytes in the float."""
        raw = float(struct.unpack("<f", struct.pack("<I", self.table.hash_check()))[0])
        return mavlink2.MAVLink_param_value_message(
            HASH_CHECK_NAME.encode("ascii"), raw, mavlink2.MAV_PARAM_TYPE_UINT32, len(self.table), HASH_CHECK_INDEX
        )

    def value_message(self, key: int | str) -> MAVLinkMessage | None:
        """PARAM_VALUE of one parameter by index or name, e.g. to announce a change made by the vehicle."""
        try:
            spec = self.table.spec(key)
        except ParamError:
            return None
        index = self.table.index_of(spec.name)
        return mavlink2.MAVLink_param_value_message(
            spec.name.encode("ascii"),
            encode_param_value(spec.type, self.table.value_at(index)),
            int(spec.type),
            len(self.table),
            index,
        )

    # Protocol ----------------------------------------------------------------------------------
    def handle(self, msg: object) -> list[MAVLinkMessage]:
        """Process one received message; returns the replies to send now (often none)."""
        try:
            msg_id = msg.get_msgId()  # type: ignore[attr-defined]
            if msg_id not in (_ID_REQUEST_READ, _ID_REQUEST_LIST, _ID_SET):
                return []
            if not self._for_us(msg):
                self.stats.not_for_us += 1
                return []
            if msg_id == _ID_REQUEST_LIST:
                self.stats.list_requests += 1
                self._dump_next = -1
                return []
            if msg_id == _ID_REQUEST_READ:
                return self._count_sent(self._read(msg))
            return self._count_sent(self._set(msg))
        except Exception:  # any attribute/type error from a malformed message object
            self.stats.malformed += 1
            return []

    def poll(self, max_messages: int = 1) -> list[MAVLinkMessage]:
        """Up to ``max_messages`` messages of a running dump (call once per tick)."""
        out: list[MAVLinkMessage] = []
        try:
            budget = int(max_messages)
        except (TypeError, ValueError, OverflowError):
            return out
        while self._dump_next is not None and len(out) < budget:
            if self._dump_next < 0:
                out.append(self.hash_message())
            else:
                value = self.value_message(self._dump_next)
                if value is not None:
                    out.append(value)
            self._dump_next += 1
            if self._dump_next >= len(self.table):
                self._dump_next = None
        return self._count_sent(out)

    def _for_us(self, msg: object) -> bool:
        system = int(msg.target_system)  # type: ignore[attr-defined]
        component = int(msg.target_component)  # type: ignore[attr-defined]
        return system == self.own.system_id and component in (0, self.own.component_id)

    def _read(self, msg: object) -> list[MAVLinkMessage]:
        self.stats.reads += 1
        index = int(msg.param_index)  # type: ignore[attr-defined]
        if index >= 0:
            reply = self.value_message(index) if index < len(self.table) else None
        else:
            name = decode_param_id(msg.param_id)  # type: ignore[attr-defined]
            reply = self.hash_message() if name == HASH_CHECK_NAME else (self.value_message(name) if name else None)
        if reply is None:
            self.stats.unknown += 1
            return []
        return [reply]

    def _set(self, msg: object) -> list[MAVLinkMessage]:
        name = decode_param_id(msg.param_id)  # type: ignore[attr-defined]
        if name is None:
            return self._refuse("malformed", f"PARAM_SET with unusable param_id {msg.param_id!r}")  # type: ignore[attr-defined]
        if name == HASH_CHECK_NAME:
            self._dump_next = None
            return self._refuse("read_only", "_HASH_CHECK is read-only (parameter dump stopped)")
        if name not in self.table:
            self.stats.unknown += 1
            return self._refuse("unknown", f"PARAM_SET of unknown parameter {name!r}")
        spec = self.table.spec(name)
        current = self.value_message(name)
        echo = [current] if current is not None else []
        param_type = msg.param_type  # type: ignore[attr-defined]
        if isinstance(param_type, bool) or not isinstance(param_type, int) or param_type != spec.type:
            reason = f"PARAM_SET {name}: type {param_type!r} does not match {spec.type.name} ({int(spec.type)})"
            return self._refuse("type_mismatch", reason, name) + echo
        try:
            value = decode_param_value(spec.type, msg.param_value)  # type: ignore[attr-defined]
        except (OverflowError, TypeError, ValueError):
            return self._refuse("bad_value", f"PARAM_SET {name}: undecodable value {msg.param_value!r}", name) + echo  # type: ignore[attr-defined]
        if isinstance(value, float) and not math.isfinite(value):
            return self._refuse("bad_value", f"PARAM_SET {name} = {value}: not a finite number", name) + echo
        try:
            self.table.set(name, value)
        except ParamError as exc:
            return self._refuse("refused", f"PARAM_SET {exc}", name) + echo
        self.stats.sets_accepted += 1
        changed = self.value_message(name)
        return [changed] if changed is not None else []

    def _refuse(self, category: str, reason: str, name: str = "") -> list[MAVLinkMessage]:
        if name and self.on_refused is not None:
            self.on_refused(name, reason)  # the vehicle may tell the GCS why (fault parameters: a STATUSTEXT)
        self.stats.sets_refused += 1
        self.stats.refusals[category] = self.stats.refusals.get(category, 0) + 1
        self.last_refusal = reason
        return []

    def _count_sent(self, out: list[MAVLinkMessage]) -> list[MAVLinkMessage]:
        self.stats.sent += len(out)
        return out


__all__ = [
    "HASH_CHECK_INDEX",
    "HASH_CHECK_NAME",
    "ParamServer",
    "ParamServerStats",
    "decode_param_id",
    "decode_param_value",
    "encode_param_value",
]
