"""MAVLink links: the smallest I/O surface shared by the companion and the plant.

A :class:`Link` sends and receives whole MAVLink 2 messages. Every implementation goes through
pymavlink's ``pack()`` / ``parse_buffer()``, so framing and CRCs are exercised even by the
in-memory :class:`MemoryLink` used in unit tests. Bad frames (CRC, truncation, unknown ids,
bad signatures) are dropped and counted in :class:`LinkStats`, never raised.

``open_link(url)`` takes MAVSDK-style URLs (:mod:`mavlink_bridge.url`). UDP peers follow
PX4 (``mavlink_main.cpp``): a bound socket answers the first sender it hears from
(``PeerPolicy.FIRST_SENDER``), or a fixed remote until then. ``UdpLink.lock_peer`` pins the
peer afterwards (VehicleLink does it on the vehicle's first valid HEARTBEAT): datagrams from
other addresses are dropped, counted in ``foreign_dropped`` and never answered.
"""

from __future__ import annotations

import os
import select
import time
from collections.abc import Iterable

from mavlink_bridge.link_base import Link, LinkStats, PeerPolicy
from mavlink_bridge.link_transports import MemoryLink, SerialLink, TcpLink, UdpLink
from mavlink_bridge.url import Scheme, parse_url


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
    _wait_fds([fd for fd in (link.fileno() for link in links) if fd >= 0], timeout_s, spin_s)


def _wait_fds(fds: list[int], timeout_s: float, spin_s: float) -> bool:
    """Spin, then sleep; True when data came while spinning."""
    if not fds or timeout_s <= 0.0:
        return False
    if spin_s > 0.0:
        end = time.perf_counter() + min(spin_s, timeout_s)
        while True:
            if select.select(fds, [], [], 0.0)[0]:
                return True
            if time.perf_counter() >= end:
                break
            os.sched_yield()
        timeout_s -= min(spin_s, timeout_s)
        if timeout_s <= 0.0:
            return False
    select.select(fds, [], [], timeout_s)
    return False


class AdaptiveSpin:
    """A spin budget for :func:`wait_any` that backs off when spinning does not pay.

    Each wait spins up to ``max_spin_s``; data arriving during the spin is a hit. After
    ``misses_to_back_off`` misses in a row — the peer answers slower than the budget, which on
    a machine with more runnable processes than cores means the spinner is only taking CPU
    from the process it waits for — the next ``back_off_waits`` waits sleep at once, then
    spinning is tried again. ``max_spin_s`` = 0 always sleeps.
    """

    def __init__(self, max_spin_s: float, *, misses_to_back_off: int = 8, back_off_waits: int = 250) -> None:
        if not max_spin_s >= 0.0:
            raise ValueError(f"spin budget must be >= 0 s, got {max_spin_s}")
        self.max_spin_s = max_spin_s
        self.misses_to_back_off = misses_to_back_off
        self.back_off_waits = back_off_waits
        self.hits = 0
        self.misses = 0
        self.back_offs = 0
        self._misses_in_row = 0
        self._sleep_left = 0

    def wait(self, links: Iterable[Link], timeout_s: float) -> None:
        """Wait like :func:`wait_any`, spinning while that pays."""
        fds = [fd for fd in (link.fileno() for link in links) if fd >= 0]
        if self.max_spin_s <= 0.0 or self._sleep_left > 0:
            self._sleep_left = max(0, self._sleep_left - 1)
            _wait_fds(fds, timeout_s, 0.0)
            return
        if _wait_fds(fds, timeout_s, self.max_spin_s):
            self.hits += 1
            self._misses_in_row = 0
            return
        self.misses += 1
        self._misses_in_row += 1
        if self._misses_in_row >= self.misses_to_back_off:
            self.back_offs += 1
            self._misses_in_row = 0
            self._sleep_left = self.back_off_waits


__all__ = [
    "AdaptiveSpin",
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
