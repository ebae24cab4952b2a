"""Seeded MAVLink fuzz-frame generator over the whole dialect (the reliability bench's input).

Follows the practice in ecosystem_reliability.md §C.5: most inputs are *CRC-valid* frames with
hostile field values (Julian Oes, Auterion/mavlink-fuzz-testing issue #2: "make sure the fuzzer
still gets the correct CRC, otherwise chances that you hit anything are very slim"; PX4's
``PX4_FUZZ`` harness, PR #12896, does the same), plus the corruptions a parser must drop and
resynchronise after (§C.7: wrong CRC, truncation, garbage, bad signatures).

Categories (:data:`CATEGORIES`), each one datagram:

* ``valid_boundary`` — every message id of the dialect, fields drawn from type boundaries
  (0, min, max, -1) and NaN / ±Inf / ±3.4e38 / denormals for floats; parses back.
* ``valid_random`` — same, fields from random bit patterns; parses back.
* ``mavlink1`` — a MAVLink 1 (0xFE) frame of a message id < 256; parses back.
* ``bad_crc_extra`` — packed with a wrong CRC_EXTRA (a dialect mismatch); must be dropped.
* ``bit_flip`` — one bit flipped anywhere after the STX and length bytes (all CRC-covered, and
  CRC-16/MCRF4XX detects every single-bit error); must be dropped.
* ``truncated`` — a valid frame cut short; must yield nothing on its own.
* ``garbage`` — random bytes (often starting with a STX), or the 3-byte ``FD FF 00`` head
  that keeps a stream parser waiting; never raises, only meaningless by chance.
* ``bad_signature`` — signed with the wrong key, a corrupted or zeroed signature; dropped by a
  receiver that holds the key (MAVLink 2 signing). A receiver *without* a key accepts signed
  frames (pymavlink and the C library skip the check), so these are ``expect_valid`` False only
  for a keyed receiver.

Valid frames never carry a state-changing command for the vehicle under test: COMMAND_LONG /
COMMAND_INT with an id in :data:`PROTECTED_COMMANDS`, and SET_MODE / SETUP_SIGNING, are
addressed to :data:`FOREIGN_SYSTEM`, which MAVLink routing must ignore. That makes any mode or
arming change during a fuzz run an unauthorised one.
"""

from __future__ import annotations

import math
import random
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from mavlink_bridge.mavlink import mavlink2, new_codec

CATEGORIES: tuple[str, ...] = (
    "valid_boundary", "valid_random", "mavlink1", "bad_crc_extra", "bit_flip", "truncated", "garbage",
    "bad_signature",
)  # fmt: skip
VALID_CATEGORIES = frozenset({"valid_boundary", "valid_random", "mavlink1"})
DEFAULT_WEIGHTS: dict[str, float] = {
    "valid_boundary": 0.25, "valid_random": 0.2, "mavlink1": 0.1, "bad_crc_extra": 0.1, "bit_flip": 0.1,
    "truncated": 0.1, "garbage": 0.1, "bad_signature": 0.05,
}  # fmt: skip
FOREIGN_SYSTEM = 77
_M = mavlink2
PROTECTED_COMMANDS = frozenset(
    {
        _M.MAV_CMD_COMPONENT_ARM_DISARM, _M.MAV_CMD_DO_SET_MODE, _M.MAV_CMD_NAV_TAKEOFF, _M.MAV_CMD_NAV_LAND,
        _M.MAV_CMD_NAV_RETURN_TO_LAUNCH, _M.MAV_CMD_NAV_LOITER_UNLIM, _M.MAV_CMD_MISSION_START,
        _M.MAV_CMD_DO_REPOSITION, _M.MAV_CMD_DO_FLIGHTTERMINATION, _M.MAV_CMD_DO_PAUSE_CONTINUE,
        _M.MAV_CMD_DO_SET_HOME, _M.MAV_CMD_INJECT_FAILURE, _M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN,
        _M.MAV_CMD_SET_MESSAGE_INTERVAL, _M.MAV_CMD_NAV_VTOL_TAKEOFF, _M.MAV_CMD_NAV_VTOL_LAND,
        _M.MAV_CMD_DO_CHANGE_SPEED, _M.MAV_CMD_DO_MOTOR_TEST, _M.MAV_CMD_PREFLIGHT_CALIBRATION,
        _M.MAV_CMD_PREFLIGHT_STORAGE,
    }
)  # fmt: skip
_PROTECTED_MESSAGES = frozenset({_M.MAVLINK_MSG_ID_SET_MODE, _M.MAVLINK_MSG_ID_SETUP_SIGNING})
_COMMAND_MESSAGES = frozenset({_M.MAVLINK_MSG_ID_COMMAND_LONG, _M.MAVLINK_MSG_ID_COMMAND_INT})
KNOWN_COMMANDS: tuple[int, ...] = tuple(sorted(k for k in _M.enums["MAV_CMD"] if k < 65536))
SPECIAL_FLOATS = (math.nan, math.inf, -math.inf, 3.4028235e38, -3.4028235e38, 1.4e-45, -1.4e-45, 0.0, -0.0, 1.0,
                  -1.0, 1e9, -1e9, 0.5, 2.0)  # fmt: skip
_INT_RANGES = {
    "uint8_t": (0, 255), "int8_t": (-128, 127), "uint16_t": (0, 65535), "int16_t": (-32768, 32767),
    "uint32_t": (0, 2**32 - 1), "int32_t": (-(2**31), 2**31 - 1), "uint64_t": (0, 2**64 - 1),
    "int64_t": (-(2**63), 2**63 - 1), "uint8_t_mavlink_version": (0, 255),
}  # fmt: skip
STUCK_HEAD = b"\xfd\xff\x00"


@dataclass(frozen=True, slots=True)
class FuzzInput:
    """One datagram, the category it belongs to and what a correct receiver makes of it."""

    category: str
    data: bytes
    msg_id: int  # -1 for garbage
    expect_valid: bool  # True: a receiver (holding the key, for bad_signature) yields this message


def message_ids() -> list[int]:
    """Every message id of the dialect, ascending."""
    return sorted(_M.mavlink_map)


def _boundary_int(rng: random.Random, lo: int, hi: int) -> int:
    return rng.choice((lo, hi, 0 if lo <= 0 else lo, 1, hi // 2, lo + 1, hi - 1, -1 if lo < 0 else hi))


def _random_float(rng: random.Random, double: bool) -> float:
    if double:
        return float(struct.unpack("<d", rng.randbytes(8))[0])
    return float(struct.unpack("<f", rng.randbytes(4))[0])  # NaNs with payloads, denormals, everything


def _value(rng: random.Random, ftype: str, boundary: bool) -> Any:
    if ftype in ("float", "double"):
        return rng.choice(SPECIAL_FLOATS) if boundary else _random_float(rng, ftype == "double")
    lo, hi = _INT_RANGES[ftype]
    return _boundary_int(rng, lo, hi) if boundary else rng.randint(lo, hi)


class FuzzGenerator:
    """Deterministic stream of :class:`FuzzInput` for a seed.

    Args:
        seed: Seed of the whole stream.
        target: (system, component) of the vehicle under test; targets are mostly it or 0.
        source: (system, component) the valid frames claim to come from.
        signing_key: The vehicle's key, used to forge "right key, corrupted signature" frames;
            ``None`` uses a made-up key (then every bad_signature frame is a wrong-key one too).
        weights: Category -> relative weight (default :data:`DEFAULT_WEIGHTS`).
        msg_ids: Message ids to draw from (default every id of the dialect).
    """

    def __init__(
        self,
        seed: int,
        *,
        target: tuple[int, int] = (1, 1),
        source: tuple[int, int] = (1, 191),
        signing_key: bytes | None = None,
        weights: dict[str, float] | None = None,
        msg_ids: Sequence[int] | None = None,
    ) -> None:
        self.rng = random.Random(seed)
        self.target = target
        w = dict(DEFAULT_WEIGHTS if weights is None else weights)
        unknown = set(w) - set(CATEGORIES)
        if unknown:
            raise ValueError(f"unknown fuzz categories {sorted(unknown)}; known: {', '.join(CATEGORIES)}")
        if not any(v > 0 for v in w.values()):
            raise ValueError("fuzz weights must give at least one category a positive weight")
        self._categories = [c for c in CATEGORIES if w.get(c, 0.0) > 0]
        self._weights = [w[c] for c in self._categories]
        self.msg_ids = list(msg_ids) if msg_ids is not None else message_ids()
        bad_ids = [i for i in self.msg_ids if i not in _M.mavlink_map]
        if bad_ids:
            raise ValueError(f"message ids {bad_ids[:5]} are not in the dialect")
        self.v1_ids = [i for i in self.msg_ids if i < 256] or [0]
        self._codec = new_codec(*source)
        self._v1_codec = new_codec(*source)
        key = signing_key if signing_key is not None else bytes(range(32))
        self._right_key = bytes(key)
        self._signer = new_codec(*source)
        self._signer.signing.sign_outgoing = True
        self._signer.signing.link_id = 3
        self._signer.signing.timestamp = 1 << 40

    # Messages --------------------------------------------------------------------------------
    def message(self, msg_id: int, *, boundary: bool) -> Any:
        """An instance of message ``msg_id`` with hostile (but packable) field values."""
        rng = self.rng
        cls = _M.mavlink_map[msg_id]
        lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
        values: list[Any] = []
        for name, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
            alen = lengths[name]
            if ftype == "char":
                values.append(rng.choice((b"", rng.randbytes(alen or 1), b"\xff" * (alen or 1), b"ok\x1b[2J")))
                continue
            if alen:
                values.append([_value(rng, ftype, boundary) for _ in range(alen)])
            else:
                values.append(_value(rng, ftype, boundary))
            if name == "target_system":
                values[-1] = rng.choice((self.target[0], self.target[0], 0, rng.randint(0, 255)))
            elif name == "target_component":
                values[-1] = rng.choice((self.target[1], self.target[1], 0, rng.randint(0, 255)))
            elif name == "command" and not alen and rng.random() < 0.7:
                values[-1] = rng.choice(KNOWN_COMMANDS)
        msg = cls(*values)
        if msg_id in _PROTECTED_MESSAGES or (msg_id in _COMMAND_MESSAGES and int(msg.command) in PROTECTED_COMMANDS):
            msg.target_system = FOREIGN_SYSTEM
        return msg

    def _pack(self, msg: Any, *, mavlink1: bool = False, crc_extra: int | None = None) -> bytes:
        codec = self._v1_codec if mavlink1 else self._codec
        if crc_extra is not None:
            msg.crc_extra = crc_extra  # instance attribute shadows the class's: pack() uses it
        data: bytes = msg.pack(codec, force_mavlink1=mavlink1)
        codec.seq = (codec.seq + 1) % 256
        return data

    # Categories ------------------------------------------------------------------------------
    def make(self, category: str) -> FuzzInput:
        """One input of ``category``."""
        rng = self.rng
        if category == "garbage":
            return FuzzInput(category, self._garbage(), -1, False)
        if category == "mavlink1":
            msg_id = rng.choice(self.v1_ids)
            return FuzzInput(category, self._pack(self.message(msg_id, boundary=rng.random() < 0.5), mavlink1=True),
                             msg_id, True)
        msg_id = rng.choice(self.msg_ids)
        msg = self.message(msg_id, boundary=category != "valid_random")
        if category in ("valid_boundary", "valid_random"):
            return FuzzInput(category, self._pack(msg), msg_id, True)
        if category == "bad_crc_extra":
            wrong = (int(msg.crc_extra) + rng.randint(1, 255)) % 256
            return FuzzInput(category, self._pack(msg, crc_extra=wrong), msg_id, False)
        if category == "bit_flip":
            data = bytearray(self._pack(msg))
            bit = rng.randrange(16, 8 * len(data))  # after STX (byte 0) and length (byte 1)
            data[bit // 8] ^= 1 << (bit % 8)
            return FuzzInput(category, bytes(data), msg_id, False)
        if category == "truncated":
            whole = self._pack(msg)
            return FuzzInput(category, whole[: rng.randrange(1, len(whole))], msg_id, False)
        if category == "bad_signature":
            return FuzzInput(category, self._bad_signature(msg), msg_id, False)
        raise ValueError(f"unknown fuzz category {category!r}; known: {', '.join(CATEGORIES)}")

    def _garbage(self) -> bytes:
        rng = self.rng
        kind = rng.random()
        if kind < 0.15:
            return STUCK_HEAD
        data = bytearray(rng.randbytes(rng.randint(1, 300)))
        if kind < 0.7:
            data[0] = rng.choice((0xFD, 0xFE))
        return bytes(data)

    def _bad_signature(self, msg: Any) -> bytes:
        rng = self.rng
        signing = self._signer.signing
        how = rng.randrange(3)
        signing.secret_key = rng.randbytes(32) if how == 0 else self._right_key
        signing.timestamp += rng.randint(1, 1000)
        data = bytearray(msg.pack(self._signer))
        if how == 1:
            i = len(data) - 1 - rng.randrange(6)
            data[i] ^= 1 << rng.randrange(8)
        elif how == 2:
            data[-6:] = bytes(6)
        return bytes(data)

    def next(self) -> FuzzInput:
        """The next input (category drawn by weight)."""
        return self.make(self.rng.choices(self._categories, self._weights)[0])

    def batch(self, count: int) -> list[FuzzInput]:
        """``count`` next inputs."""
        return [self.next() for _ in range(count)]


__all__ = [
    "CATEGORIES",
    "DEFAULT_WEIGHTS",
    "FOREIGN_SYSTEM",
    "KNOWN_COMMANDS",
    "PROTECTED_COMMANDS",
    "STUCK_HEAD",
    "VALID_CATEGORIES",
    "FuzzGenerator",
    "FuzzInput",
    "message_ids",
]
