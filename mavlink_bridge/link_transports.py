"""Byte transports under :class:`~mavlink_bridge.link_base.CodecLink`: UDP, TCP, serial, memory.

UDP peers follow PX4 (``mavlink_main.cpp``): a bound socket answers the first sender it hears
from (``PeerPolicy.FIRST_SENDER``), the last one (``LAST_SENDER``, MAVSDK's ``udpin``), or a
fixed remote. :meth:`UdpLink.lock_peer` then pins the peer (the companion calls it on the
vehicle's first valid HEARTBEAT): datagrams from any other address are dropped and counted in
``foreign_dropped``, and nothing is ever sent to them. Serial ports are opened raw with termios
(no pyserial dependency).
"""

from __future__ import annotations

import contextlib
import os
import select
import socket
import struct
import sys
import termios
import time
from collections import deque

from mavlink_bridge.errors import LinkError
from mavlink_bridge.link_base import MAX_DATAGRAM, CodecLink, PeerPolicy
from mavlink_bridge.url import Endpoint, Scheme

# Linux SO_RXQ_OVFL (asm-generic/socket.h; Python's socket module does not name it): with it set,
# every recvmsg carries the socket's cumulative count of datagrams dropped for a full buffer.
_SO_RXQ_OVFL = 40
_OVFL_CMSG_SPACE = socket.CMSG_SPACE(4)


class UdpLink(CodecLink):
    """MAVLink over one UDP socket.

    A datagram holds whole frames (``datagrams = True``: the parser restarts at each one). On
    Linux the kernel's drop counter (``SO_RXQ_OVFL``) arrives with each datagram and is kept in
    ``stats.rx_kernel_drops``. :meth:`_accept_sender` is the one place where a sender filter goes.

    Args:
        bind: Local (host, port) to bind, or None for an ephemeral port.
        remote: Initial peer, or None to wait for the first datagram.
        peer_policy: Whom to send to once datagrams arrive (until :meth:`lock_peer`).

    ``last_sender`` is the address of the datagram the latest received messages came from (all
    messages :meth:`recv` returns between two reads come from one datagram).
    """

    datagrams = True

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
        self.peer_lock: tuple[str, int] | None = None
        self.last_sender: tuple[str, int] | None = None
        self.foreign_dropped = 0
        self._ovfl = False
        if sys.platform.startswith("linux"):
            try:
                self._sock.setsockopt(socket.SOL_SOCKET, _SO_RXQ_OVFL, 1)
                self._ovfl = True
            except OSError:
                self._ovfl = False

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
            data, addr = self._receive()
        except BlockingIOError:
            if timeout_s <= 0.0:
                return None
            ready, _, _ = select.select([self._sock], [], [], timeout_s)
            if not ready:
                return None
            try:
                data, addr = self._receive()
            except (BlockingIOError, ConnectionRefusedError, InterruptedError):
                return None
        except (ConnectionRefusedError, InterruptedError):
            return None
        if not self._accept_sender(addr):
            self.stats.rx_filtered += 1
            return b""  # one read spent (budgets count it), nothing parsed, the peer not learnt
        sender = (str(addr[0]), int(addr[1]))
        first = self._policy is PeerPolicy.FIRST_SENDER
        if self.peer_lock is None and (self._policy is PeerPolicy.LAST_SENDER or (first and not self._heard)):
            self.remote = sender
        self._heard = True
        self.last_sender = sender
        return data

    def lock_peer(self, addr: tuple[str, int]) -> None:
        """Talk to ``addr`` only from now on: send there, drop (and count) datagrams from anyone else."""
        self.peer_lock = self.remote = (addr[0], addr[1])

    def _receive(self) -> tuple[bytes, tuple[str, int]]:
        """One datagram and its sender; the kernel's drop count comes with it where it can."""
        if not self._ovfl:
            data, addr = self._sock.recvfrom(MAX_DATAGRAM)
            return data, addr
        data, ancdata, _flags, addr = self._sock.recvmsg(MAX_DATAGRAM, _OVFL_CMSG_SPACE)
        for level, kind, payload in ancdata:
            if level == socket.SOL_SOCKET and kind == _SO_RXQ_OVFL and len(payload) >= 4:
                self.stats.rx_kernel_drops = struct.unpack("=I", payload[:4])[0]
        return data, addr

    def _accept_sender(self, addr: tuple[str, int]) -> bool:
        """Whether a datagram from addr is parsed and may become the peer (the sender-filter hook).

        Before :meth:`lock_peer` every sender is accepted; after it, only the locked peer. A refused
        datagram is counted in ``foreign_dropped`` and ``stats.rx_filtered`` and costs the ingress
        budget a fraction of a read (:data:`~mavlink_bridge.link_base.FILTERED_READS_PER_READ`).
        """
        if self.peer_lock is None or (str(addr[0]), int(addr[1])) == self.peer_lock:
            return True
        self.foreign_dropped += 1
        return False

    def close(self) -> None:
        """Close the socket."""
        self._sock.close()


class TcpLink(CodecLink):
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
            data = self._conn.recv(MAX_DATAGRAM)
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


class SerialLink(CodecLink):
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


class MemoryLink(CodecLink):
    """One end of an in-process link pair; bytes still go through pack/parse.

    Not budgeted by :mod:`mavlink_bridge.ingress` (``rx_budgeted = False``): its writer runs in the
    reader's thread, so it holds only what the program itself queued between two polls.
    """

    rx_budgeted = False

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

    def _readable(self) -> bool:
        return bool(self._inbox)


__all__ = ["MemoryLink", "SerialLink", "TcpLink", "UdpLink"]
