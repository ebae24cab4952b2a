"""MAVLink links: the smallest I/O surface shared by the companion and the plant.

A :class:`Link` sends and receives whole MAVLink 2 messages. Every implementation goes through
pymavlink's ``pack()`` / ``parse_buffer()``, so framing and CRCs are exercised even by the
in-memory :class:`MemoryLink` used in unit tests. Bad frames (CRC, truncation, unknown ids,
bad signatures) are dropped and counted in :class:`LinkStats`, never raised.

``open_link(url)`` takes MAVSDK-style URLs (:mod:`mavlink_bridge.url`). UDP peers follow
PX4 (``mavlink_main.cpp``): a bound socket answers the first sender it hears from
(``PeerPolicy.FIRST_SENDER``), or a fixed remote until then.
"""

from __future__ import annotations

import contextlib
import hashlib
import hmac
import os
import select
import socket
import struct
import termios
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Protocol

from mavlink_bridge.errors import LinkError
from mavlink_bridge.mavlink import BAD_DATA_TYPE, MAVLinkMessage, new_codec
from mavlink_bridge.url import Endpoint, Scheme, parse_url

_MAX_DATAGRAM = 65535
# Bytes per batched datagram: under a 1500-byte Ethernet MTU with IP/UDP headers.
MAX_BATCH_BYTES = 1400
# Seconds between 1970 and the MAVLink signing epoch (2015-01-01 00:00:00 UTC).
_SIGNING_EPOCH_S = 1420070400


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

    def fileno(self) -> int:
        """A selectable file descriptor (-1 if none)."""

    def close(self) -> None:
        """Release the transport."""


class PeerPolicy(Enum):
    """Whom a bound UDP socket sends to."""

    FIXED = "fixed"
    FIRST_SENDER = "first_sender"
    LAST_SENDER = "last_sender"


class _CodecLink:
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
            self.stats.bad_reasons[f"tx:{type(exc).__name__}"] = self.stats.bad_reasons.get(
                f"tx:{type(exc).__name__}", 0
            ) + 1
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
        """MAVLink 2 signing: sign what we send, reject unsigned or badly signed input.

        Args:
            secret_key: 32-byte shared key (SETUP_SIGNING).
            link_id: Our signing link id.
            allow_unsigned: Message ids accepted unsigned (e.g. RADIO_STATUS); default none.
            initial_timestamp: 10 us units since 2015-01-01; default now.
        """
        if len(secret_key) != 32:
            raise ValueError(f"MAVLink signing key must be 32 bytes, got {len(secret_key)}")
        signing = self.codec.signing
        signing.secret_key = bytes(secret_key)
        signing.sign_outgoing = True
        signing.link_id = link_id
        signing.timestamp = (
            initial_timestamp
            if initial_timestamp is not None
            else int((time.time() - _SIGNING_EPOCH_S) * 100_000)
        )
        self.codec.check_signature = _signature_first(self.codec)
        if allow_unsigned is None:
            signing.allow_unsigned_callback = lambda _mav, _msg_id: False
        else:
            signing.allow_unsigned_callback = lambda _mav, msg_id: bool(allow_unsigned(msg_id))

    def close(self) -> None:
        """Nothing to release by default."""

    def __enter__(self) -> _CodecLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _signature_first(codec: Any) -> Callable[[bytearray, int, int], bool]:
    """MAVLink 2 signature check that verifies the signature before touching stream state.

    pymavlink 2.4.50 records a stream's timestamp before it verifies the signature, so one forged
    frame with a future timestamp locks the genuine sender out ("old timestamp"). The MAVLink
    signing spec (and the C library) only accepts a timestamp from a correctly signed frame.
    """
    signing = codec.signing

    def check(msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        tlow, thigh = struct.unpack("<IH", bytes(msgbuf[-12:-6]))
        timestamp = tlow + (thigh << 32)
        digest = hashlib.sha256(bytes(signing.secret_key) + bytes(msgbuf[:-6])).digest()[:6]
        if not hmac.compare_digest(digest, bytes(msgbuf[-6:])):
            return False
        stream = (msgbuf[-13], src_system, src_component)
        last = signing.stream_timestamps.get(stream)
        if last is not None and timestamp <= last:
            return False  # replay
        if last is None and timestamp + 6_000_000 < signing.timestamp:
            return False  # a new stream more than a minute in the past
        signing.stream_timestamps[stream] = timestamp
        signing.timestamp = max(signing.timestamp, timestamp)
        return True

    return check


class UdpLink(_CodecLink):
    """MAVLink over one UDP socket.

    Args:
        bind: Local (host, port) to bind, or None for an ephemeral port.
        remote: Initial peer, or None to wait for the first datagram.
        peer_policy: Whom to send to once datagrams arrive.
    """

    def __init__(
        self,
        *,
        system_id: int,
        component_id: int,
        bind: tuple[str, int] | None = None,
        remote: tuple[str, int] | None = None,
        peer_policy: PeerPolicy = PeerPolicy.LAST_SENDER,
    ) -> None:
        super().__init__(system_id, component_id)
        family = socket.AF_INET6 if (bind and ":" in bind[0]) or (remote and ":" in remote[0]) else socket.AF_INET
        self._sock = socket.socket(family, socket.SOCK_DGRAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        try:
            self._sock.bind(bind if bind is not None else (("::" if family == socket.AF_INET6 else "0.0.0.0"), 0))
        except OSError as exc:
            self._sock.close()
            raise LinkError(f"cannot bind UDP {bind}: {exc.strerror or exc}") from exc
        self._sock.setblocking(False)
        self.remote = remote
        self._policy = peer_policy
        self._locked = remote is not None and peer_policy is PeerPolicy.FIXED
        self._heard = False

    @property
    def local_port(self) -> int:
        """The bound local port."""
        return int(self._sock.getsockname()[1])

    def fileno(self) -> int:
        """Socket descriptor."""
        return self._sock.fileno()

    def _write(self, data: bytes) -> None:
        if self.remote is None:
            return
        self._sock.sendto(data, self.remote)

    def _read(self, timeout_s: float) -> bytes | None:
        try:
            data, addr = self._sock.recvfrom(_MAX_DATAGRAM)
        except BlockingIOError:
            if timeout_s <= 0.0:
                return None
            ready, _, _ = select.select([self._sock], [], [], timeout_s)
            if not ready:
                return None
            try:
                data, addr = self._sock.recvfrom(_MAX_DATAGRAM)
            except (BlockingIOError, ConnectionRefusedError):
                return None
        except ConnectionRefusedError:
            return None
        if self._policy is PeerPolicy.LAST_SENDER or (self._policy is PeerPolicy.FIRST_SENDER and not self._heard):
            self.remote = (addr[0], addr[1])
        self._heard = True
        return data

    def close(self) -> None:
        """Close the socket."""
        self._sock.close()


class TcpLink(_CodecLink):
    """MAVLink over TCP: ``tcpout`` connects, ``tcpin`` accepts one client at a time."""

    def __init__(self, endpoint: Endpoint, *, system_id: int, component_id: int, timeout_s: float = 3.0) -> None:
        super().__init__(system_id, component_id)
        self._listener: socket.socket | None = None
        self._conn: socket.socket | None = None
        try:
            if endpoint.scheme is Scheme.TCPIN:
                self._listener = socket.create_server((endpoint.host, endpoint.port), reuse_port=False)
                self._listener.setblocking(False)
            else:
                self._conn = socket.create_connection((endpoint.host, endpoint.port), timeout=timeout_s)
                self._conn.setblocking(False)
                self._conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        except OSError as exc:
            raise LinkError(f"cannot open {endpoint.url}: {exc.strerror or exc}") from exc

    def fileno(self) -> int:
        """Descriptor of the connection (or the listener while waiting)."""
        sock = self._conn or self._listener
        return sock.fileno() if sock is not None else -1

    def _accept(self) -> None:
        if self._conn is None and self._listener is not None:
            try:
                conn, _ = self._listener.accept()
            except BlockingIOError:
                return
            conn.setblocking(False)
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._conn = conn

    def _write(self, data: bytes) -> None:
        self._accept()
        if self._conn is not None:
            self._conn.sendall(data)

    def _read(self, timeout_s: float) -> bytes | None:
        deadline = time.monotonic() + max(0.0, timeout_s)
        self._accept()
        if self._conn is None:
            if self._listener is None:
                return None
            ready, _, _ = select.select([self._listener], [], [], max(0.0, timeout_s))
            if not ready:
                return None
            self._accept()
            if self._conn is None:
                return None
        # A client that connected during the wait still gets the rest of it to send something.
        ready, _, _ = select.select([self._conn], [], [], max(0.0, deadline - time.monotonic()))
        if not ready:
            return None
        try:
            data = self._conn.recv(_MAX_DATAGRAM)
        except BlockingIOError:
            return None
        except OSError:
            data = b""
        if not data:
            self._conn.close()
            self._conn = None
            return None
        return data

    def close(self) -> None:
        """Close connection and listener."""
        for sock in (self._conn, self._listener):
            if sock is not None:
                sock.close()


class SerialLink(_CodecLink):
    """MAVLink over a serial device (raw termios; no extra dependency)."""

    def __init__(self, endpoint: Endpoint, *, system_id: int, component_id: int) -> None:
        super().__init__(system_id, component_id)
        speed = getattr(termios, f"B{endpoint.baud}", None)
        if speed is None:
            raise LinkError(f"{endpoint.url}: baud rate {endpoint.baud} is not supported by this system")
        try:
            self._fd = os.open(endpoint.device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError as exc:
            raise LinkError(f"cannot open serial device {endpoint.device}: {exc.strerror or exc}") from exc
        try:
            attrs = termios.tcgetattr(self._fd)
            attrs[0] = 0  # iflag: raw
            attrs[1] = 0  # oflag
            attrs[2] = termios.CS8 | termios.CREAD | termios.CLOCAL
            attrs[3] = 0  # lflag: no echo, no canonical mode
            attrs[4] = attrs[5] = speed
            termios.tcsetattr(self._fd, termios.TCSANOW, attrs)
        except termios.error as exc:
            os.close(self._fd)
            raise LinkError(f"{endpoint.device} is not a serial port: {exc}") from exc

    def fileno(self) -> int:
        """Device descriptor."""
        return self._fd

    def _write(self, data: bytes) -> None:
        os.write(self._fd, data)

    def _read(self, timeout_s: float) -> bytes | None:
        ready, _, _ = select.select([self._fd], [], [], max(0.0, timeout_s))
        if not ready:
            return None
        try:
            return os.read(self._fd, 4096) or None
        except BlockingIOError:
            return None

    def close(self) -> None:
        """Close the device."""
        with contextlib.suppress(OSError):
            os.close(self._fd)


class MemoryLink(_CodecLink):
    """One end of an in-process link pair; bytes still go through pack/parse."""

    def __init__(self, system_id: int, component_id: int) -> None:
        super().__init__(system_id, component_id)
        self._inbox: deque[bytes] = deque()
        self.peer: MemoryLink | None = None

    @classmethod
    def pair(cls, a: tuple[int, int], b: tuple[int, int]) -> tuple[MemoryLink, MemoryLink]:
        """Two joined ends with identities a and b, given as (system_id, component_id)."""
        left, right = cls(*a), cls(*b)
        left.peer, right.peer = right, left
        return left, right

    def _write(self, data: bytes) -> None:
        if self.peer is not None:
            self.peer._inbox.append(data)

    def _read(self, timeout_s: float) -> bytes | None:
        return self._inbox.popleft() if self._inbox else None


def open_link(
    url: str,
    *,
    system_id: int,
    component_id: int,
    remote: tuple[str, int] | None = None,
) -> UdpLink | TcpLink | SerialLink:
    """Open a link from a MAVSDK-style URL (see :mod:`mavlink_bridge.url`).

    Args:
        url: e.g. ``udpin://0.0.0.0:14540``, ``udpout://127.0.0.1:14580``,
            ``tcpout://127.0.0.1:5760``, ``serial:///dev/ttyACM0:921600``.
        system_id: Our MAVLink system id.
        component_id: Our MAVLink component id.
        remote: For ``udpin``: a peer to talk to before anyone has talked to us.
    """
    endpoint = parse_url(url)
    if endpoint.scheme is Scheme.UDPIN:
        return UdpLink(
            system_id=system_id,
            component_id=component_id,
            bind=(endpoint.host, endpoint.port),
            remote=remote,
            peer_policy=PeerPolicy.LAST_SENDER,
        )
    if endpoint.scheme is Scheme.UDPOUT:
        return UdpLink(
            system_id=system_id,
            component_id=component_id,
            remote=(endpoint.host, endpoint.port),
            peer_policy=PeerPolicy.FIXED,
        )
    if endpoint.scheme in (Scheme.TCPIN, Scheme.TCPOUT):
        return TcpLink(endpoint, system_id=system_id, component_id=component_id)
    return SerialLink(endpoint, system_id=system_id, component_id=component_id)


def wait_any(links: Iterable[Link], timeout_s: float, *, spin_s: float = 0.0) -> None:
    """Block until one of the links is readable or timeout_s passes (select on their fds).

    ``spin_s`` > 0 first polls without sleeping (``sched_yield`` between polls, so another
    runnable process on this core still gets it) for up to that long, then sleeps in select
    for the rest: spin-then-block, as adaptive mutexes do. Lockstep uses it because each side
    answers the other within a few hundred microseconds, and a process woken from select by
    the datagram pays the wake-up — measured on this 2-core VM: the 70 s demo mission took
    3.5 s wall sleeping and 2.2 s spinning.
    """
    fds = [fd for fd in (link.fileno() for link in links) if fd >= 0]
    if not fds or timeout_s <= 0.0:
        return
    if spin_s > 0.0:
        end = time.perf_counter() + min(spin_s, timeout_s)
        while True:
            if select.select(fds, [], [], 0.0)[0]:
                return
            now = time.perf_counter()
            if now >= end:
                break
            os.sched_yield()
        timeout_s -= min(spin_s, timeout_s)
        if timeout_s <= 0.0:
            return
    select.select(fds, [], [], timeout_s)


__all__ = [
    "Link",
    "LinkStats",
    "MemoryLink",
    "PeerPolicy",
    "SerialLink",
    "TcpLink",
    "UdpLink",
    "open_link",
    "wait_any",
]
