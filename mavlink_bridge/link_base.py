"""The link core: one MAVLink 2 codec per link, batching, signing, counted drops.

:class:`Link` is the protocol everything else talks to; :class:`CodecLink` implements it on
top of a byte transport (``_write`` / ``_read``, in :mod:`mavlink_bridge.link_transports`).
Every link goes through pymavlink's ``pack()`` / ``parse_buffer()``, so framing and CRCs are
exercised even in memory. Bad frames (CRC, truncation, unknown ids, bad signatures) are
dropped and counted in :class:`LinkStats`, never raised. The façade is :mod:`mavlink_bridge.link`.
"""

from __future__ import annotations

import contextlib
import struct
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Protocol

from mavlink_bridge.mavlink import BAD_DATA_TYPE, MAVLinkMessage, new_codec
from mavlink_bridge.signing import LinkSigning, SigningState

MAX_DATAGRAM = 65535
# Bytes per batched datagram: under a 1500-byte Ethernet MTU with IP/UDP headers.
MAX_BATCH_BYTES = 1400


@dataclass(slots=True)
class LinkStats:
    """Counters of what a link moved and dropped."""

    rx_messages: int = 0
    rx_bytes: int = 0
    rx_bad: int = 0
    tx_messages: int = 0
    tx_errors: int = 0
    bad_reasons: dict[str, int] = field(default_factory=dict)


class Link(Protocol):
    """A bidirectional MAVLink connection."""

    stats: LinkStats

    def send(self, msg: MAVLinkMessage) -> None:
        """Pack and send one message; transport errors are counted, not raised."""

    def recv(self, timeout_s: float = 0.0) -> MAVLinkMessage | None:
        """Next valid message, or None if none arrived within timeout_s."""

    def recv_all(self) -> list[MAVLinkMessage]:
        """Every valid message available now, without waiting."""

    def batched(self) -> contextlib.AbstractContextManager[None]:
        """Queue sends inside the block and send them as few datagrams."""

    def flush(self) -> None:
        """Send what is queued."""

    def enable_signing(
        self,
        secret_key: bytes,
        *,
        link_id: int = 0,
        allow_unsigned: Callable[[int], bool] | None = None,
        initial_timestamp: int | None = None,
    ) -> None:
        """Sign outgoing messages and reject unsigned input (MAVLink 2 signing)."""

    def attach_signing(
        self, state: SigningState, *, link_id: int = 0, allow_unsigned: Callable[[int], bool] | None = None
    ) -> None:
        """Sign and check with a signing state shared by all links of the system."""

    def fileno(self) -> int:
        """A selectable file descriptor (-1 if none)."""

    def close(self) -> None:
        """Release the transport."""


class PeerPolicy(Enum):
    """Whom a bound UDP socket sends to."""

    FIXED = "fixed"
    FIRST_SENDER = "first_sender"
    LAST_SENDER = "last_sender"


class CodecLink:
    """Shared framing, parsing, statistics and signing of all links."""

    def __init__(self, system_id: int, component_id: int) -> None:
        self.codec: Any = new_codec(system_id, component_id)
        self.stats = LinkStats()
        self._rx: deque[MAVLinkMessage] = deque()
        self._batch: bytearray | None = None

    # Transport hooks -------------------------------------------------------------------------
    def _write(self, data: bytes) -> None:
        raise NotImplementedError

    def _read(self, timeout_s: float) -> bytes | None:
        raise NotImplementedError

    def fileno(self) -> int:
        """Selectable descriptor of the transport."""
        return -1

    # Public API ------------------------------------------------------------------------------
    def send(self, msg: MAVLinkMessage) -> None:
        """Pack (sign if enabled) and send one message (or queue it while batching)."""
        try:
            data = msg.pack(self.codec)
            if self._batch is None:
                self._write(data)
            else:
                if len(self._batch) + len(data) > MAX_BATCH_BYTES:
                    self.flush()
                self._batch.extend(data)
        except (OSError, ValueError, TypeError, OverflowError, struct.error) as exc:  # struct: field out of range
            self.stats.tx_errors += 1
            self.stats.bad_reasons[f"tx:{type(exc).__name__}"] = (
                self.stats.bad_reasons.get(f"tx:{type(exc).__name__}", 0) + 1
            )
            return
        self.stats.tx_messages += 1

    @contextlib.contextmanager
    def batched(self) -> Iterator[None]:
        """Send everything queued inside the block as few datagrams as possible.

        PX4 fills one UDP datagram with several MAVLink frames per loop iteration
        (``mavlink_main.cpp``); every MAVLink parser (pymavlink, MAVSDK, QGC) reads a byte
        stream, so this is transparent to peers and saves a wake-up per message.
        """
        outer = self._batch is not None
        if not outer:
            self._batch = bytearray()
        try:
            yield
        finally:
            if not outer:
                self.flush()
                self._batch = None

    def flush(self) -> None:
        """Send what is queued (one datagram)."""
        if self._batch:
            data = bytes(self._batch)
            self._batch.clear()
            try:
                self._write(data)
            except OSError as exc:
                self.stats.tx_errors += 1
                key = f"tx:{type(exc).__name__}"
                self.stats.bad_reasons[key] = self.stats.bad_reasons.get(key, 0) + 1

    def send_bytes(self, data: bytes) -> None:
        """Send raw bytes (fuzz tests and forwarding)."""
        try:
            self._write(data)
        except OSError:
            self.stats.tx_errors += 1

    def recv(self, timeout_s: float = 0.0) -> MAVLinkMessage | None:
        """Next valid message within timeout_s (0: only what is already here)."""
        if self._rx:
            return self._rx.popleft()
        deadline = time.monotonic() + max(0.0, timeout_s)
        while True:
            remaining = deadline - time.monotonic()
            data = self._read(max(0.0, remaining))
            if data:
                self._ingest(data)
                if self._rx:
                    return self._rx.popleft()
            if remaining <= 0.0:
                return None
            if data is None:
                # Nothing arrived within the remaining time.
                return None

    def recv_all(self) -> list[MAVLinkMessage]:
        """Every valid message available now, without waiting."""
        out = list(self._rx)
        self._rx.clear()
        while True:
            data = self._read(0.0)
            if not data:
                break
            self._ingest(data)
            out.extend(self._rx)
            self._rx.clear()
        return out

    def _ingest(self, data: bytes) -> None:
        self.stats.rx_bytes += len(data)
        try:
            msgs = self.codec.parse_buffer(data)
        except Exception as exc:  # pymavlink raises many types on garbage; never let one escape
            self._bad(type(exc).__name__)
            return
        for msg in msgs or ():
            if msg.get_type() == BAD_DATA_TYPE:
                self._bad(str(getattr(msg, "reason", "bad data"))[:40])
                continue
            if msg.get_type().startswith("UNKNOWN_"):
                # pymavlink cannot check the CRC of an id outside the dialect: a corrupted id lands here.
                self._bad("unknown message id")
                continue
            self.stats.rx_messages += 1
            self._rx.append(msg)

    def _bad(self, reason: str) -> None:
        self.stats.rx_bad += 1
        self.stats.bad_reasons[reason] = self.stats.bad_reasons.get(reason, 0) + 1

    # Signing ---------------------------------------------------------------------------------
    def enable_signing(
        self,
        secret_key: bytes,
        *,
        link_id: int = 0,
        allow_unsigned: Callable[[int], bool] | None = None,
        initial_timestamp: int | None = None,
    ) -> None:
        """MAVLink 2 signing with a state of this link alone (see :meth:`attach_signing` to share one).

        Args:
            secret_key: 32-byte shared key (SETUP_SIGNING).
            link_id: Our signing link id.
            allow_unsigned: Message ids accepted unsigned (e.g. RADIO_STATUS); default none.
            initial_timestamp: 10 us units since 2015-01-01; the local timestamp is never behind now.
        """
        if len(secret_key) != 32:
            raise ValueError(f"MAVLink signing key must be 32 bytes, got {len(secret_key)}")
        if not any(secret_key):
            raise ValueError("an all-zero MAVLink signing key means signing off (SETUP_SIGNING)")
        state = SigningState(bytes(secret_key), initial_timestamp=initial_timestamp or 0)
        self.attach_signing(state, link_id=link_id, allow_unsigned=allow_unsigned)

    def attach_signing(
        self, state: SigningState, *, link_id: int = 0, allow_unsigned: Callable[[int], bool] | None = None
    ) -> None:
        """Sign and check with a :class:`SigningState` shared by every link of this system.

        While the state has a key, what we send is signed and input without a valid signature is
        dropped (``allow_unsigned`` ids excepted); with no key, nothing is signed or checked. The
        stream record and local timestamp are the state's, so a frame accepted on one link is a
        replay on every other (mavlink.io message_signing; :mod:`mavlink_bridge.signing`).
        """
        signing = LinkSigning(state, link_id, allow_unsigned)
        self.codec.signing = signing
        self.codec.check_signature = signing.check_signature

    @property
    def signing(self) -> SigningState | None:
        """The attached signing state, if any."""
        signing = getattr(self.codec, "signing", None)
        return signing.state if isinstance(signing, LinkSigning) else None

    def close(self) -> None:
        """Nothing to release by default."""

    def __enter__(self) -> CodecLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = ["MAX_BATCH_BYTES", "MAX_DATAGRAM", "CodecLink", "Link", "LinkStats", "PeerPolicy"]
