"""One MAVLink 2 signing state per system, shared by all its links (mavlink.io message_signing).

The spec's timestamp rules (mavlink.io/en/guide/message_signing.html, "Timestamp Handling"):

* a stream is (link id, system id, component id) of the *sender*; a frame whose timestamp is not
  above the last accepted one of its stream is a replay;
* a new stream is accepted only if its timestamp is at most one minute behind the local
  timestamp;
* the local timestamp moves forward: at least the wall clock (10 us units since 2015-01-01),
  the last accepted incoming timestamp, +1 per frame sent; it is saved to persistent storage
  regularly (at least once a minute) and starts at max(wall clock, stored value).

:class:`SigningState` keeps that record **once for the whole vehicle**, not per socket: a signed
frame recorded on the GCS link and replayed to the API port is the same stream with an old
timestamp (issue 12, hole 1). The local timestamp follows the wall clock (pymavlink only adds 1
per frame sent, so a link's timestamp fell behind real time and a 70 s old frame still looked
"within a minute"). One step stricter than the spec: the stored timestamp is also a floor for
every stream after a restart, so nothing signed before the restart (even within its last
minute) is accepted after it. The timestamp is saved every 10 s while frames flow, on a key change
and on close, so a crash (SIGKILL) leaves at most the last 10 s to the one-minute rule alone.

Key file: PX4's ``/mavlink/.secret`` layout, 32-byte key + 8-byte little-endian timestamp, mode
0600; an all-zero key means "no key" (SETUP_SIGNING with a zero key disables signing). The
signature is checked before any stream state is touched (a forged frame with a future
timestamp cannot lock a real sender out; pymavlink 2.4.50 records it first).

:class:`LinkSigning` is what a pymavlink codec sees as ``codec.signing``: the link's own link id
and unsigned allowlist, everything else delegated to the shared state.
"""

from __future__ import annotations

import contextlib
import hashlib
import hmac
import logging
import os
import secrets
import struct
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

KEY_BYTES = 32
KEY_FILE_BYTES = 40  # PX4 /mavlink/.secret: key + uint64 timestamp
SIGNING_EPOCH_S = 1_420_070_400  # 2015-01-01 00:00:00 UTC in Unix seconds
TICKS_PER_S = 100_000  # timestamp unit: 10 us
NEW_STREAM_WINDOW = 60 * TICKS_PER_S  # a new stream may be at most one minute behind
SAVE_PERIOD_S = 10.0  # the spec asks for at least once a minute
ZERO_KEY = bytes(KEY_BYTES)
# Accepted without a valid signature (PX4's allowlist without ADSB_VEHICLE / COLLISION): HEARTBEAT (0)
# for discovery, RADIO_STATUS (109) from SiK radios that cannot sign.
UNSIGNED_ALLOWLIST = frozenset({0, 109})


class SigningKeyError(ValueError):
    """A signing key or key file that cannot be used (the message names what is wrong)."""


def wall_clock_timestamp(now_s: float | None = None) -> int:
    """The signing timestamp of a Unix time (default: now), in 10 us units since 2015-01-01."""
    t = time.time() if now_s is None else now_s
    return max(0, int((t - SIGNING_EPOCH_S) * TICKS_PER_S))


def parse_key_hex(text: str, what: str = "signing key") -> bytes:
    """32 bytes from 64 hex digits; SigningKeyError naming `what` otherwise."""
    cleaned = "".join(text.split())
    try:
        key = bytes.fromhex(cleaned)
    except ValueError as exc:
        raise SigningKeyError(f"{what} is not hexadecimal: {exc}") from None
    if len(key) != KEY_BYTES:
        raise SigningKeyError(f"{what} must be 64 hex digits (32 bytes), got {len(cleaned)} digits")
    return key


def read_key_file(path: Path) -> tuple[bytes, int]:
    """(key, stored timestamp) of a key file; SigningKeyError naming the file if unusable.

    Accepted: PX4's 40-byte ``.secret`` (key + timestamp), a 32-byte raw key (timestamp 0), or a
    text file with the key as 64 hex digits.
    """
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise SigningKeyError(f"signing key file {path} does not exist") from None
    except OSError as exc:
        raise SigningKeyError(f"cannot read signing key file {path}: {exc.strerror or exc}") from None
    if len(data) == KEY_FILE_BYTES:
        return data[:KEY_BYTES], int(struct.unpack("<Q", data[KEY_BYTES:])[0])
    if len(data) == KEY_BYTES:
        return data, 0
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError:
        text = ""
    if text.strip() and all(c.isprintable() or c.isspace() for c in text):
        return parse_key_hex(text, f"signing key file {path}"), 0
    raise SigningKeyError(
        f"signing key file {path} has {len(data)} bytes: expected 40 (key + timestamp, PX4 .secret), "
        "32 (raw key) or 64 hex digits"
    )


def write_key_file(path: Path, key: bytes, timestamp: int) -> None:
    """Write key + timestamp atomically (temporary file, rename), mode 0600."""
    data = bytes(key) + struct.pack("<Q", max(0, int(timestamp)))
    fd, tmp = tempfile.mkstemp(prefix=".signing-", dir=str(path.parent))
    try:
        os.fchmod(fd, 0o600)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def generate_key() -> bytes:
    """A fresh random 32-byte key (``secrets``)."""
    return secrets.token_bytes(KEY_BYTES)


class SigningState:
    """The signing key, local timestamp and stream record of one MAVLink system (all its links).

    Args:
        key: 32-byte secret, or None (signing off: nothing signed, nothing checked).
        initial_timestamp: Stored timestamp (10 us units since 2015-01-01); the local timestamp
            starts at max(wall clock, this), and after a restart nothing at or below it is accepted.
        key_file: Where key + timestamp are saved (regularly and by :meth:`save`); None: not saved.
        clock: Unix time in seconds (tests may pass their own).
    """

    def __init__(
        self,
        key: bytes | None = None,
        *,
        initial_timestamp: int = 0,
        key_file: Path | None = None,
        clock: Callable[[], float] = time.time,
    ) -> None:
        self._lock = threading.RLock()
        self._clock = clock
        self.key: bytes | None = None
        self.key_file = key_file
        self._set_key(key)
        self._timestamp = max(int(initial_timestamp), 0)
        self.restart_floor = self._timestamp  # nothing signed before the restart is accepted
        self.streams: dict[tuple[int, int, int], int] = {}
        self.accepted = 0
        self.rejected: dict[str, int] = {"bad signature": 0, "replay": 0, "stale new stream": 0, "before restart": 0}
        self.save_errors = 0
        self._next_save_s = 0.0

    @classmethod
    def from_key_file(cls, path: Path, *, missing_ok: bool = False) -> SigningState:
        """Load (key, timestamp) from a key file; with missing_ok a missing file means no key yet."""
        if missing_ok and not path.exists():
            if not path.parent.is_dir():
                raise SigningKeyError(f"signing key file {path}: directory {path.parent} does not exist")
            return cls(None, key_file=path)
        key, timestamp = read_key_file(path)
        return cls(key, initial_timestamp=timestamp, key_file=path)

    # Key -------------------------------------------------------------------------------------
    def _set_key(self, key: bytes | None) -> None:
        if key is not None and len(key) != KEY_BYTES:
            raise SigningKeyError(f"MAVLink signing key must be {KEY_BYTES} bytes, got {len(key)}")
        self.key = None if key is None or bytes(key) == ZERO_KEY else bytes(key)

    @property
    def enabled(self) -> bool:
        """A key is set: everything sent is signed and everything received is checked."""
        return self.key is not None

    def set_key(self, key: bytes | None, initial_timestamp: int = 0) -> bool:
        """New key (None or all zero: signing off), local timestamp at least initial_timestamp.

        Returns whether it was saved to the key file (False without one, or on an I/O error).
        """
        with self._lock:
            self._set_key(key)
            self._timestamp = max(self._timestamp, int(initial_timestamp))
        return self.save()

    # Timestamps ------------------------------------------------------------------------------
    @property
    def timestamp(self) -> int:
        """The local timestamp: never behind the wall clock, never moving back (even if the clock does)."""
        with self._lock:
            self._timestamp = max(self._timestamp, wall_clock_timestamp(self._clock()))
            return self._timestamp

    def advance(self, timestamp: int) -> None:
        """Move the local timestamp forward to `timestamp` (never back); saves when due."""
        with self._lock:
            if timestamp > self._timestamp:
                self._timestamp = timestamp
        if self.key_file is not None and time.monotonic() >= self._next_save_s:
            self.save()

    def check(self, frame: bytes | bytearray, src_system: int, src_component: int) -> bool:
        """Verify a signed MAVLink 2 frame (13-byte trailer at the end) and record its stream.

        The signature is verified first; stream state changes only for a correctly signed frame.
        """
        key = self.key
        if key is None or len(frame) < 13:
            return False
        buf = bytes(frame)
        digest = hashlib.sha256(key + buf[:-6]).digest()[:6]
        if not hmac.compare_digest(digest, buf[-6:]):
            return self._refuse("bad signature")
        tlow, thigh = struct.unpack("<IH", buf[-12:-6])
        timestamp = tlow + (thigh << 32)
        stream = (buf[-13], src_system, src_component)
        with self._lock:
            last = self.streams.get(stream)
            if last is not None:
                if timestamp <= last:
                    return self._refuse("replay")
            elif timestamp <= self.restart_floor:
                return self._refuse("before restart")
            elif timestamp + NEW_STREAM_WINDOW < self.timestamp:
                return self._refuse("stale new stream")
            self.streams[stream] = timestamp
            self.accepted += 1
        self.advance(timestamp)
        return True

    def _refuse(self, reason: str) -> bool:
        self.rejected[reason] += 1
        return False

    # Persistence -----------------------------------------------------------------------------
    def save(self) -> bool:
        """Write key + local timestamp to the key file (if any); an I/O error is logged and counted."""
        self._next_save_s = time.monotonic() + SAVE_PERIOD_S
        if self.key_file is None or (self.key is None and not self.key_file.exists()):
            return False  # nothing to keep: no key was ever set here
        try:
            write_key_file(self.key_file, self.key or ZERO_KEY, self.timestamp)
        except OSError as exc:
            self.save_errors += 1
            log.warning("cannot save the signing timestamp to %s: %s", self.key_file, exc)
            return False
        return True


class LinkSigning:
    """``codec.signing`` of one link: its link id and allowlist; key, timestamp and streams shared.

    pymavlink reads ``secret_key`` / ``sign_outgoing`` to decide whether to sign and check, uses
    ``timestamp`` and ``link_id`` in ``sign_packet`` (then ``timestamp += 1``), and calls
    ``allow_unsigned_callback(codec, msg_id)`` for frames without a valid signature.
    """

    def __init__(
        self, state: SigningState, link_id: int, allow_unsigned: Callable[[int], bool] | None = None
    ) -> None:
        if not 0 <= link_id <= 255:
            raise SigningKeyError(f"signing link id must be 0..255, got {link_id}")
        self.state = state
        self.link_id = link_id
        self._allow = allow_unsigned or (lambda _msg_id: False)
        # Counters pymavlink increments.
        self.sig_count = self.badsig_count = self.goodsig_count = self.unsigned_count = self.reject_count = 0

    @property
    def secret_key(self) -> bytes | None:
        """The shared key (None: signing off on this link too)."""
        return self.state.key

    @property
    def sign_outgoing(self) -> bool:
        """Sign what we send whenever a key is set."""
        return self.state.key is not None

    @property
    def timestamp(self) -> int:
        """The shared local timestamp."""
        return self.state.timestamp

    @timestamp.setter
    def timestamp(self, value: int) -> None:
        self.state.advance(int(value))

    @property
    def stream_timestamps(self) -> dict[tuple[int, int, int], int]:
        """The shared stream record."""
        return self.state.streams

    @property
    def allow_unsigned_callback(self) -> Callable[[Any, int], bool]:
        """The pymavlink hook: may this message id pass without a valid signature?"""
        return lambda _codec, msg_id: bool(self._allow(int(msg_id)))

    def check_signature(self, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        """Replacement for the codec's ``check_signature``: the shared, signature-first check."""
        return self.state.check(msgbuf, src_system, src_component)


__all__ = [
    "KEY_BYTES",
    "KEY_FILE_BYTES",
    "NEW_STREAM_WINDOW",
    "UNSIGNED_ALLOWLIST",
    "LinkSigning",
    "SigningKeyError",
    "SigningState",
    "generate_key",
    "parse_key_hex",
    "read_key_file",
    "wall_clock_timestamp",
    "write_key_file",
]
