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
