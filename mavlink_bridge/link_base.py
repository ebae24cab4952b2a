"""The link core: one MAVLink 2 codec per link, batching, signing, counted drops.

:class:`Link` is the protocol everything else talks to; :class:`CodecLink` implements it on
top of a byte transport (``_write`` / ``_read``, in :mod:`mavlink_bridge.link_transports`).
Every link goes through pymavlink's ``pack()`` / ``parse_buffer()``, so framing and CRCs are
exercised even in memory. Bad frames (CRC, truncation, unknown ids, bad signatures) are
dropped and counted in :class:`LinkStats`, never raised. The façade is :mod:`mavlink_bridge.link`.
"""

from __future__ import annotations

import contextlib
import select
import struct
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Protocol

from mavlink_bridge.link_reasons import RxReason, TxReason, classify_bad_data, tx_reason
from mavlink_bridge.mavlink import BAD_DATA_TYPE, MAVLinkMessage, mavlink2, new_codec
from mavlink_bridge.signing import LinkSigning, SigningState

MAX_DATAGRAM = 65535
# Bytes per batched datagram: under a 1500-byte Ethernet MTU with IP/UDP headers.
MAX_BATCH_BYTES = 1400
# Raw texts of the latest drops kept for debugging (the counters are by category).
RECENT_BAD_KEPT = 8
_MAGIC = (0xFD, 0xFE)
# Reads refused by a sender filter (``b""`` from ``_read``) allowed per budgeted read in recv_some.
FILTERED_READS_PER_READ = 8  # MAVLink 2 / MAVLink 1 start-of-frame


@dataclass(slots=True)
class LinkStats:
    """Counters of what a link moved and dropped; every dict is keyed by a closed Enum (bounded).

    ``rx_budget_cutoffs`` counts reads stopped by an ingress budget while more was waiting
    (:mod:`mavlink_bridge.ingress`); ``rx_kernel_drops`` is the kernel's count of datagrams
    dropped for a full socket buffer (Linux ``SO_RXQ_OVFL``; stays 0 where unavailable);
    ``rx_filtered`` datagrams a transport's sender filter refused before parsing.
    """

    rx_messages: int = 0
    rx_bytes: int = 0
    rx_bad: int = 0
    rx_datagrams: int = 0
    rx_budget_cutoffs: int = 0
    rx_kernel_drops: int = 0
    rx_filtered: int = 0
    tx_messages: int = 0
    tx_errors: int = 0
    # In-process seconds in pymavlink's pack() / parse_buffer() (a share of a loop's compute floor).
    encode_s: float = 0.0
    decode_s: float = 0.0
    bad_reasons: dict[RxReason, int] = field(default_factory=dict)
    tx_reasons: dict[TxReason, int] = field(default_factory=dict)
    recent_bad: deque[str] = field(default_factory=lambda: deque(maxlen=RECENT_BAD_KEPT))


class Link(Protocol):
    """A bidirectional MAVLink connection."""

    stats: LinkStats

    def send(self, msg: MAVLinkMessage) -> None:
        """Pack and send one message; transport errors are counted, not raised."""

    def recv(self, timeout_s: float = 0.0) -> MAVLinkMessage | None:
        """Next valid message, or None if none arrived within timeout_s."""

    def recv_all(self) -> list[MAVLinkMessage]:
        """Every valid message available now, without waiting."""

    def recv_some(self, max_reads: int, max_bytes: int) -> tuple[list[MAVLinkMessage], int, int, bool]:
        """Valid messages from at most max_reads reads / about max_bytes bytes, without waiting.

        Returns (messages, reads done, bytes read, whether more input is waiting).
        """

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

    # True where one read is one datagram holding whole frames (UDP): the parser restarts at each.
    datagrams = False
    # Reads are budgeted per tick (mavlink_bridge.ingress); False only for in-process queues that the
    # reading thread fills itself, which cannot outrun their reader.
    rx_budgeted = True

    def __init__(self, system_id: int, component_id: int) -> None:
        self.codec: Any = new_codec(system_id, component_id)
        self.stats = LinkStats()
        self._rx: deque[MAVLinkMessage] = deque()
        self._batch: bytearray | None = None
        self._batch_depth = 0
        self._batch_block = _BatchBlock(self)

    # Transport hooks -------------------------------------------------------------------------
    def _write(self, data: bytes) -> None:
        raise NotImplementedError

    def _read(self, timeout_s: float) -> bytes | None:
        """One read: bytes, ``b""`` for a read with nothing to parse, None when nothing is there."""
        raise NotImplementedError

    def fileno(self) -> int:
        """Selectable descriptor of the transport."""
        return -1

    def _readable(self) -> bool:
        """More input is waiting now (used to tell a budget cut-off from an empty queue)."""
        fd = self.fileno()
        return fd >= 0 and bool(select.select([fd], [], [], 0.0)[0])

    # Public API ------------------------------------------------------------------------------
    def send(self, msg: MAVLinkMessage) -> None:
        """Pack (sign if enabled) and send one message (or queue it while batching)."""
        try:
            started = time.perf_counter()
            data = msg.pack(self.codec)
            self.stats.encode_s += time.perf_counter() - started
            if self._batch is None:
                self._write(data)
            else:
                if len(self._batch) + len(data) > MAX_BATCH_BYTES:
                    self.flush()
                self._batch.extend(data)
        except (OSError, ValueError, TypeError, OverflowError, struct.error) as exc:  # struct: field out of range
            self._tx_failed(exc)
            return
        self.stats.tx_messages += 1

    def batched(self) -> contextlib.AbstractContextManager[None]:
        """Send everything queued inside the block as few datagrams as possible.

        PX4 fills one UDP datagram with several MAVLink frames per loop iteration
        (``mavlink_main.cpp``); every MAVLink parser (pymavlink, MAVSDK, QGC) reads a byte
        stream, so this is transparent to peers and saves a wake-up per message. Nested blocks
        join the outer one; the block is one reusable object (a lockstep step opens several).
        """
        return self._batch_block

    def flush(self) -> None:
        """Send what is queued (one datagram)."""
        if self._batch:
            data = bytes(self._batch)
            self._batch.clear()
            try:
                self._write(data)
            except OSError as exc:
                self._tx_failed(exc)

    def send_bytes(self, data: bytes) -> None:
        """Send raw bytes (fuzz tests and forwarding)."""
        try:
            self._write(data)
        except OSError as exc:
            self._tx_failed(exc)

    def _tx_failed(self, exc: BaseException) -> None:
        reason = tx_reason(exc)
        self.stats.tx_errors += 1
        self.stats.tx_reasons[reason] = self.stats.tx_reasons.get(reason, 0) + 1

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
        """Every valid message available now, without waiting (no budget: see :meth:`recv_some`)."""
        out = list(self._rx)
        self._rx.clear()
        while True:
            data = self._read(0.0)
            if data is None:
                break
            if data:  # b"": a read that brought nothing to parse (a filtered sender)
                self._ingest(data)
                out.extend(self._rx)
                self._rx.clear()
        return out

    def recv_some(self, max_reads: int, max_bytes: int) -> tuple[list[MAVLinkMessage], int, int, bool]:
        """Valid messages from at most ``max_reads`` reads and about ``max_bytes`` bytes, without waiting.

        The read that crosses ``max_bytes`` is still parsed (a datagram is never split). A read
        that a sender filter refused costs 1/``FILTERED_READS_PER_READ`` of a read (a syscall, no
        parse); reads done are reported rounded up, so a call that leaves input waiting reports at
        least one. Returns
        (messages, reads done, bytes read, whether input was left waiting). What is left stays in
        the kernel's queue for the next call; what overflows that queue is the kernel's drop
        (``rx_kernel_drops`` where the OS tells). Budgets per tick: :mod:`mavlink_bridge.ingress`.
        """
        out = list(self._rx)
        self._rx.clear()
        # Cost in eighths of a read: a read a sender filter refused (b"" from _read, no parse) costs one.
        cost = size = 0
        limit = FILTERED_READS_PER_READ * max_reads
        while cost < limit and size < max_bytes:
            data = self._read(0.0)
            if data is None:
                return out, -(-cost // FILTERED_READS_PER_READ), size, False
            if not data:
                cost += 1
                continue
            cost += FILTERED_READS_PER_READ
            size += len(data)
            self._ingest(data)
            out.extend(self._rx)
            self._rx.clear()
        return out, -(-cost // FILTERED_READS_PER_READ), size, self._readable()

    def _ingest(self, data: bytes) -> None:
        stats = self.stats
        stats.rx_bytes += len(data)
        if self.datagrams:
            stats.rx_datagrams += 1
            if not data or data[0] not in _MAGIC:
                # A UDP datagram starts with a frame; anything else is rejected before the parser.
                self._bad(RxReason.BAD_PREFIX, "datagram without a MAVLink start byte")
                return
        codec = self.codec
        started = time.perf_counter()
        try:
            msgs = codec.parse_buffer(data)
        except Exception as exc:  # pymavlink raises many types on garbage; never let one escape
            self._bad(RxReason.PARSER_ERROR, type(exc).__name__)
            msgs = None
            if self.datagrams:
                _reset_parser(codec)
        stats.decode_s += time.perf_counter() - started
        for msg in msgs or ():
            kind = msg.get_type()
            if kind == BAD_DATA_TYPE:
                text = str(getattr(msg, "reason", "bad data"))
                self._bad(classify_bad_data(text), text)
                continue
            if kind.startswith("UNKNOWN_"):
                # pymavlink cannot check the CRC of an id outside the dialect: a corrupted id lands here.
                self._bad(RxReason.UNKNOWN_ID, kind)
                continue
            stats.rx_messages += 1
            self._rx.append(msg)
        if self.datagrams and codec.buf_len() > 0:
            # The datagram ended inside a frame: on UDP the rest never comes, so the parser must not
            # wait for it (issue 12: a 3-byte "FD FF 00" would swallow the next 264 bytes of real frames).
            self._bad(RxReason.TRUNCATED, f"{codec.buf_len()} bytes of an incomplete frame")
            _reset_parser(codec)

    def _bad(self, reason: RxReason, detail: str = "") -> None:
        stats = self.stats
        stats.rx_bad += 1
        stats.bad_reasons[reason] = stats.bad_reasons.get(reason, 0) + 1
        stats.recent_bad.append(detail[:80] if detail else reason.value)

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


def _reset_parser(codec: Any) -> None:
    """Drop pymavlink's partial frame: the state a fresh codec starts with."""
    codec.buf = bytearray()
    codec.buf_index = 0
    codec.expected_length = mavlink2.HEADER_LEN_V1 + 2
    codec.have_prefix_error = False



class _BatchBlock:
    """``CodecLink.batched``: a depth count, so only the outermost block opens and sends the batch."""

    __slots__ = ("_link",)

    def __init__(self, link: CodecLink) -> None:
        self._link = link

    def __enter__(self) -> None:
        link = self._link
        if link._batch_depth == 0:
            link._batch = bytearray()
        link._batch_depth += 1

    def __exit__(self, *exc: object) -> None:
        link = self._link
        link._batch_depth -= 1
        if link._batch_depth == 0:
            try:
                link.flush()
            finally:
                link._batch = None

__all__ = [
    "FILTERED_READS_PER_READ",
    "MAX_BATCH_BYTES",
    "MAX_DATAGRAM",
    "RECENT_BAD_KEPT",
    "CodecLink",
    "Link",
    "LinkStats",
    "PeerPolicy",
    "RxReason",
    "TxReason",
]
