"""Non-blocking parameter get/set against PX4, as MAVSDK's ``mavlink_parameter_client.cpp`` does it.

* get: PARAM_REQUEST_READ by name with ``param_index = -1`` to the autopilot (component 1); done
  at the first PARAM_VALUE with that name.
* set: PARAM_SET with the parameter's type; done when a PARAM_VALUE echo with the same name,
  the **same type** (else ``WRONG_TYPE``) and an equal value arrives. An echo with another value
  (e.g. PX4 clamped it, or a stale value from a list download) keeps waiting; if retries run out
  the result is ``VALUE_MISMATCH`` with the value the vehicle reported.
* Values are encoded **bytewise** (PX4, AUTOPILOT_VERSION capability PARAM_ENCODE_BYTEWISE): an
  INT32 is ``struct.pack('<i')`` reinterpreted as the float field. Both directions work on the
  raw four bytes, so integers whose bit pattern is a signalling NaN survive (Python floats
  would quiet them).
* No answer within ``timeout_s`` -> resend, ``retries`` times; PARAM_ERROR is not in the bundled
  dialect, so an unknown name ends as ``TIMEOUT``. ``_HASH_CHECK`` is ignored.

Facts file §5 (Parameters in MAVSDK) and §8 (PX4 mavlink_parameters.cpp).
"""

from __future__ import annotations

import math
import struct
from collections import deque
from dataclasses import dataclass
from enum import Enum, IntEnum
from typing import Any

from mavlink_bridge.errors import ParameterError
from mavlink_bridge.link import Link
from mavlink_bridge.mavlink import MAVLinkMessage, mavlink2
from mavlink_bridge.peer_text import printable
from mavlink_bridge.types import Address

_M = mavlink2
_HASH_CHECK = "_HASH_CHECK"
_MAX_NAME = 16


class ParamType(IntEnum):
    """MAV_PARAM_TYPE values that fit the 4-byte bytewise encoding (PX4 uses INT32 and REAL32)."""

    UINT8 = _M.MAV_PARAM_TYPE_UINT8
    INT8 = _M.MAV_PARAM_TYPE_INT8
    UINT16 = _M.MAV_PARAM_TYPE_UINT16
    INT16 = _M.MAV_PARAM_TYPE_INT16
    UINT32 = _M.MAV_PARAM_TYPE_UINT32
    INT32 = _M.MAV_PARAM_TYPE_INT32
    REAL32 = _M.MAV_PARAM_TYPE_REAL32


_FORMATS = {
    ParamType.UINT8: "<B",
    ParamType.INT8: "<b",
    ParamType.UINT16: "<H",
    ParamType.INT16: "<h",
    ParamType.UINT32: "<I",
    ParamType.INT32: "<i",
    ParamType.REAL32: "<f",
}


def encode_value(value: float, param_type: ParamType) -> bytes:
    """The four bytes of PARAM_VALUE/PARAM_SET.param_value for a value (bytewise encoding)."""
    fmt = _FORMATS[param_type]
    try:
        packed = struct.pack(fmt, float(value) if param_type is ParamType.REAL32 else _as_int(value))
    except (struct.error, OverflowError, ValueError) as exc:
        raise ParameterError(f"value {value!r} does not fit MAV_PARAM_TYPE {param_type.name}") from exc
    return packed.ljust(4, b"\x00")


def decode_value(raw: bytes, param_type: ParamType) -> int | float:
    """Inverse of :func:`encode_value`."""
    fmt = _FORMATS[param_type]
    value: int | float = struct.unpack(fmt, raw[: struct.calcsize(fmt)])[0]
    return value


def _as_int(value: float) -> int:
    if isinstance(value, int):
        return value
    if not float(value).is_integer():
        raise ValueError(f"{value!r} is not an integer")
    return int(value)


def _raw_value(msg: Any) -> bytes:
    """The four wire bytes of param_value (the first payload field); floats lose sNaN payloads."""
    buf = msg.get_msgbuf() if hasattr(msg, "get_msgbuf") else None
    if buf:
        header = 10 if buf[0] == 0xFD else 6
        payload = bytes(buf[header : header + buf[1]])
        return payload[:4].ljust(4, b"\x00")  # MAVLink 2 trims trailing zero bytes
    return struct.pack("<f", float(msg.param_value))


class _ParamSetRaw(mavlink2.MAVLink_param_set_message):  # type: ignore[misc]
    """PARAM_SET that packs ``param_value`` from raw bytes instead of a Python float."""

    def __init__(self, target: Address, name: bytes, raw: bytes, param_type: int) -> None:
        super().__init__(target.system_id, target.component_id, name, struct.unpack("<f", raw)[0], param_type)
        self._raw_value = raw

    def pack(self, mav: Any, force_mavlink1: bool = False) -> bytes:
        tail = struct.pack("<BB16sB", self.target_system, self.target_component, self._param_id_raw, self.param_type)
        data: bytes = self._pack(mav, self.crc_extra, self._raw_value + tail, force_mavlink1=force_mavlink1)
        return data


class ParamFailure(Enum):
    """Why a parameter operation did not succeed."""

    TIMEOUT = "timeout"
    WRONG_TYPE = "wrong_type"
    VALUE_MISMATCH = "value_mismatch"


@dataclass(frozen=True, slots=True)
class ParamValue:
    """A PARAM_VALUE as received; ``time_s`` is receive time."""

    name: str
    value: int | float
    param_type: ParamType
    index: int
    count: int
    time_s: float


class PendingParam:
    """Handle of one get or set; updated by :class:`ParamClient`.

    Attributes:
        done: Finished (answered, failed or timed out).
        value: The value the vehicle reported (None until one arrived).
        param_type: The type the vehicle reported.
        error: None on success, else a :class:`ParamFailure`.
    """

    __slots__ = (
        "attempts", "deadline_s", "done", "error", "name", "param_type", "raw", "requested_type",
        "retries", "seen_mismatch", "timeout_s", "value",
    )  # fmt: skip

    def __init__(
        self, name: str, raw: bytes | None, requested_type: ParamType | None, timeout_s: float, retries: int
    ) -> None:
        self.name = name
        self.raw = raw  # None for a get
        self.requested_type = requested_type
        self.timeout_s = timeout_s
        self.retries = retries
        self.attempts = 0
        self.deadline_s: float | None = None
        self.done = False
        self.value: int | float | None = None
        self.param_type: ParamType | None = None
        self.error: ParamFailure | None = None
        self.seen_mismatch = False

    @property
    def is_set(self) -> bool:
        """True for a PARAM_SET, False for a read."""
        return self.raw is not None

    @property
    def ok(self) -> bool:
        """Finished successfully."""
        return self.done and self.error is None

    @property
    def timed_out(self) -> bool:
        """Finished without an answer."""
        return self.error is ParamFailure.TIMEOUT

    def describe(self) -> str:
        """One line for logs and errors."""
        what = "set" if self.is_set else "get"
        state = "ok" if self.ok else self.error.value if self.error else "pending"
        got = f", vehicle has {self.value!r} ({self.param_type.name})" if self.param_type is not None else ""
        return f"param {what} {self.name}: {state} after {self.attempts} transmission(s){got}"


class ParamClient:
    """Reads and writes the vehicle's parameters without blocking; keeps a cache of seen values."""

    def __init__(self, link: Link, target: Address) -> None:
        self.link = link
        self.target = target
        self.sent = 0
        self._inflight: dict[str, PendingParam] = {}
        self._queue: deque[PendingParam] = deque()
        self._cache: dict[str, ParamValue] = {}

    def get(
        self,
        name: str,
        *,
        param_type: ParamType | None = None,
        timeout_s: float = 0.5,
        retries: int = 3,
        now_s: float | None = None,
    ) -> PendingParam:
        """Request one parameter by name; ``param_type`` (if given) must match the vehicle's."""
        pending = PendingParam(_check_name(name), None, param_type, timeout_s, max(0, retries))
        return self._submit(pending, now_s)

    def set(
        self,
        name: str,
        value: float,
        *,
        param_type: ParamType | None = None,
        timeout_s: float = 0.5,
        retries: int = 3,
        now_s: float | None = None,
    ) -> PendingParam:
        """Set a parameter; the type defaults to INT32 for ``int`` values and REAL32 otherwise.

        Raises:
            ParameterError: the name is invalid or the value does not fit the type.
        """
        if param_type is None:
            param_type = ParamType.INT32 if isinstance(value, int) and not isinstance(value, bool) else ParamType.REAL32
        raw = encode_value(value, param_type)
        pending = PendingParam(_check_name(name), raw, param_type, timeout_s, max(0, retries))
        return self._submit(pending, now_s)

    def cached(self, name: str) -> ParamValue | None:
        """The latest PARAM_VALUE seen for a name (from any get, set or list download)."""
        return self._cache.get(name)

    @property
    def cache(self) -> dict[str, ParamValue]:
        """A copy of every parameter value seen."""
        return dict(self._cache)

    def handle(self, msg: Any, now_s: float) -> bool:
        """Feed a received message; returns True if it was a PARAM_VALUE from the vehicle."""
        if msg.get_type() != "PARAM_VALUE":
            return False
        if msg.get_srcSystem() != self.target.system_id or msg.get_srcComponent() != self.target.component_id:
            return False
        name = printable(msg.param_id)  # peer text: never raw into a log or the terminal
        try:
            ptype = ParamType(int(msg.param_type))
        except ValueError:
            return False  # 64-bit types do not fit the float field; PX4 never sends them
        if name == _HASH_CHECK:
            return False
        raw = _raw_value(msg)
        value = decode_value(raw, ptype)
        self._cache[name] = ParamValue(name, value, ptype, int(msg.param_index), int(msg.param_count), now_s)
        self._start_timers(now_s)
        pending = self._inflight.get(name)
        if pending is None:
            return True
        pending.value, pending.param_type = value, ptype
        if pending.requested_type is not None and ptype is not pending.requested_type:
            self._finish(pending, now_s, ParamFailure.WRONG_TYPE)
        elif pending.raw is None or raw == pending.raw or _both_nan(raw, pending.raw, ptype):
            self._finish(pending, now_s, None)
        else:
            pending.seen_mismatch = True
        return True

    def poll(self, now_s: float) -> None:
        """Resend requests whose answer is late; expire those out of retries."""
        self._start_timers(now_s)
        for pending in list(self._inflight.values()):
            if pending.deadline_s is None or now_s < pending.deadline_s:
                continue
            if pending.attempts <= pending.retries:
                self._transmit(pending)
                pending.deadline_s = now_s + pending.timeout_s
            else:
                self._finish(
                    pending, now_s, ParamFailure.VALUE_MISMATCH if pending.seen_mismatch else ParamFailure.TIMEOUT
                )

    # Internals -------------------------------------------------------------------------------
    def _submit(self, pending: PendingParam, now_s: float | None) -> PendingParam:
        if pending.name in self._inflight:
            self._queue.append(pending)
        else:
            self._start(pending, now_s)
        return pending

    def _start(self, pending: PendingParam, now_s: float | None) -> None:
        self._inflight[pending.name] = pending
        self._transmit(pending)
        if now_s is not None:
            pending.deadline_s = now_s + pending.timeout_s

    def _start_timers(self, now_s: float) -> None:
        for pending in self._inflight.values():
            if pending.deadline_s is None:
                pending.deadline_s = now_s + pending.timeout_s

    def _finish(self, pending: PendingParam, now_s: float, error: ParamFailure | None) -> None:
        pending.done = True
        pending.error = error
        del self._inflight[pending.name]
        for queued in list(self._queue):
            if queued.name == pending.name:
                self._queue.remove(queued)
                self._start(queued, now_s)
                break

    def _transmit(self, pending: PendingParam) -> None:
        self.link.send(self._encode(pending))
        pending.attempts += 1
        self.sent += 1

    def _encode(self, pending: PendingParam) -> MAVLinkMessage:
        name = pending.name.encode("ascii")
        if pending.raw is None:
            return _M.MAVLink_param_request_read_message(self.target.system_id, self.target.component_id, name, -1)
        ptype = pending.requested_type if pending.requested_type is not None else ParamType.REAL32
        return _ParamSetRaw(self.target, name, pending.raw, int(ptype))


def _check_name(name: str) -> str:
    if not name or len(name) > _MAX_NAME or not name.isascii():
        raise ParameterError(f"parameter name {name!r} must be 1..16 ASCII characters")
    return name


def _both_nan(a: bytes, b: bytes, ptype: ParamType) -> bool:
    if ptype is not ParamType.REAL32:
        return False
    return math.isnan(struct.unpack("<f", a)[0]) and math.isnan(struct.unpack("<f", b)[0])


__all__ = [
    "ParamClient",
    "ParamFailure",
    "ParamType",
    "ParamValue",
    "PendingParam",
    "decode_value",
    "encode_value",
]
