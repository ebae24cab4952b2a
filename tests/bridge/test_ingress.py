"""The receive path under hostile input, through real UDP on 127.0.0.1 (issue 12, holes 2-4).

* budgets: one poll reads at most a link's per-tick budget, links take turns, a flooded link never
  starves a quiet one, and a cut-off is counted once per tick; the next tick reads on;
* the kernel's own drop counter (SO_RXQ_OVFL) reaches LinkStats;
* a UDP datagram is parsed on its own: a 3-byte ``FD FF 00`` cannot swallow the next datagram's frames;
  a datagram without a start byte is rejected before the parser;
* every drop counter is keyed by a closed Enum: 100 000 distinct bad frames leave the dicts bounded.

The tick clock is injected (a list the test moves), so nothing here depends on how fast it runs.
"""

from __future__ import annotations

import socket
import sys
from collections.abc import Iterator
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.benches.flood import distinct_bad_frames, rss_kb
from mavlink_bridge.ingress import IngressBudget, IngressScheduler
from mavlink_bridge.link import MemoryLink, PeerPolicy, UdpLink, wait_any
from mavlink_bridge.link_base import RECENT_BAD_KEPT, RxReason, TxReason
from mavlink_bridge.mavlink import mavlink2 as M
from mavlink_bridge.mavlink import new_codec

WAIT_S = 2.0
SENDER = new_codec(1, 191)


def frame(seq: int = 0) -> bytes:
    """A valid PING frame from the companion."""
    return bytes(M.MAVLink_ping_message(seq, seq & 0xFFFFFFFF, 0, 0).pack(SENDER))


@pytest.fixture
def sockets() -> Iterator[list[Any]]:
    opened: list[Any] = []
    yield opened
    for s in opened:
        s.close()


def receiver(opened: list[Any]) -> UdpLink:
    link = UdpLink(system_id=1, component_id=1, bind=("127.0.0.1", 0), peer_policy=PeerPolicy.FIRST_SENDER)
    opened.append(link)
    return link


def sender(opened: list[Any]) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    opened.append(s)
    return s


def send(s: socket.socket, link: UdpLink, datagrams: list[bytes]) -> None:
    for d in datagrams:
        s.sendto(d, ("127.0.0.1", link.local_port))
    wait_any([link], WAIT_S)


def drain(scheduler: IngressScheduler) -> dict[int, int]:
    got: dict[int, int] = {}
    for index, _link, msgs in scheduler.poll():
        got[index] = got.get(index, 0) + len(msgs)
    return got


# Budgets and fairness ----------------------------------------------------------------------------
def test_a_flooded_link_gets_its_budget_and_the_quiet_one_everything(sockets: list[Any]) -> None:
    flooded, quiet = receiver(sockets), receiver(sockets)
    flooder, genuine = sender(sockets), sender(sockets)
    send(flooder, flooded, [frame(i) for i in range(400)])
    send(genuine, quiet, [frame(i) for i in range(5)])
    clock = [0.0]
    budget = IngressBudget(reads_per_tick=32, bytes_per_tick=1 << 20, tick_s=0.004, quantum=4, spare_share=0.0)
    scheduler = IngressScheduler([flooded, quiet], budget, clock=lambda: clock[0])

    assert drain(scheduler) == {0: 32, 1: 5}
    assert flooded.stats.rx_budget_cutoffs == 1 and quiet.stats.rx_budget_cutoffs == 0
    assert drain(scheduler) == {}  # same tick: the flooded link is spent, nothing more is read
    assert flooded.stats.rx_budget_cutoffs == 1  # one cut-off per tick, not per poll
    assert scheduler.waitable() == [quiet]  # the spent link's fd must not end the runner's wait

    clock[0] += budget.tick_s  # next tick: the flood is read on, 32 at a time
    assert drain(scheduler) == {0: 32}
    assert flooded.stats.rx_budget_cutoffs == 2
    send(genuine, quiet, [frame(99)])
    assert drain(scheduler) == {1: 1}  # the quiet link is served even while the flooded one is spent


def test_links_take_turns_in_quanta_starting_from_a_different_link(sockets: list[Any]) -> None:
    a, b = receiver(sockets), receiver(sockets)
    s = sender(sockets)
    send(s, a, [frame(i) for i in range(20)])
    send(s, b, [frame(i) for i in range(20)])
    clock = [0.0]
    budget = IngressBudget(reads_per_tick=8, quantum=2, spare_share=0.0)
    scheduler = IngressScheduler([a, b], budget, clock=lambda: clock[0])
    order = [index for index, _link, msgs in scheduler.poll() for _ in msgs]
    assert order == [0, 0, 1, 1] * 4  # round-robin in quanta of 2 until both budgets (8) are spent
    clock[0] += 1.0
    order = [index for index, _link, msgs in scheduler.poll() for _ in msgs]
    assert order[:2] == [1, 1]  # the next poll starts with the other link


def test_the_byte_budget_stops_a_link_of_big_datagrams(sockets: list[Any]) -> None:
    link = receiver(sockets)
    batch = b"".join(frame(i) for i in range(20))  # one datagram of 20 frames
    send(sender(sockets), link, [batch] * 10)
    budget = IngressBudget(reads_per_tick=100, bytes_per_tick=2 * len(batch), spare_share=0.0)
    scheduler = IngressScheduler([link], budget, clock=lambda: 0.0)
    assert drain(scheduler) == {0: 40}  # two datagrams, whole (a datagram is never split)
    assert link.stats.rx_budget_cutoffs == 1


def test_spare_time_goes_to_the_links_still_behind(sockets: list[Any]) -> None:
    flooded, quiet = receiver(sockets), receiver(sockets)
    send(sender(sockets), flooded, [frame(i) for i in range(400)])
    clock, timer = [0.0], [0.0]

    def tick_timer() -> float:
        timer[0] += 2.0**-6  # each reading of the timer: 1/64 s later (binary-exact sums)
        return timer[0]

    budget = IngressBudget(reads_per_tick=32, tick_s=0.5, quantum=4, spare_share=0.25)  # 1/8 s spare per tick
    scheduler = IngressScheduler([flooded, quiet], budget, clock=lambda: clock[0], timer=tick_timer)
    assert drain(scheduler) == {0: 32 + 8 * 4}  # the share, then 8 spare quanta of 1/64 s each
    assert scheduler.spare_reads == 32 and flooded.stats.rx_budget_cutoffs == 1
    assert drain(scheduler) == {}  # this tick's spare time is used up
    clock[0] += budget.tick_s
    assert drain(scheduler) == {0: 64}


class PeerOnlyLink(UdpLink):
    """A UdpLink with a sender filter in its hook, as a locked peer would have (issue 12, hole 7)."""

    peer: tuple[str, int] = ("", 0)

    def _accept_sender(self, addr: tuple[str, int]) -> bool:
        return (addr[0], addr[1]) == self.peer


@pytest.mark.parametrize("filtered", [True, False])
def test_refused_senders_cost_the_budget_a_fraction_of_a_read(sockets: list[Any], filtered: bool) -> None:
    link = PeerOnlyLink(system_id=1, component_id=1, bind=("127.0.0.1", 0))
    sockets.append(link)
    flooder, genuine = sender(sockets), sender(sockets)
    genuine.bind(("127.0.0.1", 0))
    flooder.bind(("127.0.0.1", 0))
    link.peer = genuine.getsockname() if filtered else flooder.getsockname()
    for i in range(10):  # 10 genuine datagrams, each behind 10 of the flood
        send(flooder, link, [frame(1000 + k) for k in range(10)])
        send(genuine, link, [frame(i)])
    budget = IngressBudget(reads_per_tick=32, quantum=4, spare_share=0.0)
    scheduler = IngressScheduler([link], budget, clock=lambda: 0.0)
    got = [int(m.seq) for _i, _link, msgs in scheduler.poll() for m in msgs]
    if filtered:  # 100 refused = 12.5 reads' worth, 10 parsed: all of it within one tick's 32
        assert got == list(range(10)) and link.stats.rx_filtered == 100
    else:  # the filter refuses the genuine sender: the flood is parsed, about 32 reads' worth
        assert 28 <= len(got) <= 32 and all(seq >= 1000 for seq in got) and link.stats.rx_filtered <= 10


def test_a_flood_of_refused_senders_alone_still_ends_the_poll(sockets: list[Any]) -> None:
    link = PeerOnlyLink(system_id=1, component_id=1, bind=("127.0.0.1", 0))
    sockets.append(link)
    send(sender(sockets), link, [frame(k) for k in range(1000)])
    scheduler = IngressScheduler([link], IngressBudget(reads_per_tick=32, spare_share=0.0), clock=lambda: 0.0)
    assert drain(scheduler) == {}
    assert link.stats.rx_filtered == 32 * 8 and link.stats.rx_budget_cutoffs == 1


def test_memory_links_are_read_in_full() -> None:
    a, b = MemoryLink.pair((1, 1), (1, 191))
    for i in range(500):
        b.send(M.MAVLink_ping_message(i, i, 0, 0))
    scheduler = IngressScheduler([a], IngressBudget(reads_per_tick=4), clock=lambda: 0.0)
    assert drain(scheduler) == {0: 500}


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="SO_RXQ_OVFL is Linux's")
def test_the_kernels_drop_count_reaches_the_stats(sockets: list[Any]) -> None:
    link = receiver(sockets)
    link._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # a buffer that holds a few datagrams
    s = sender(sockets)
    send(s, link, [frame(i) for i in range(2000)])
    queued = len(link.recv_all())
    assert 0 < queued < 1000
    # Each datagram carries the count as it was when it was queued: the next one tells of the drops.
    send(s, link, [frame(2000)])
    assert len(link.recv_all()) == 1
    assert link.stats.rx_kernel_drops == 2000 - queued  # what the kernel could not queue, counted by it


# One datagram, whole frames ----------------------------------------------------------------------
def test_fd_ff_00_does_not_swallow_the_next_datagram(sockets: list[Any]) -> None:
    link = receiver(sockets)
    s = sender(sockets)
    got = []
    for i in range(50):
        send(s, link, [b"\xfd\xff\x00", frame(i)])
        got += [m for m in link.recv_all() if m.get_type() == "PING"]
    assert [int(m.seq) for m in got] == list(range(50))
    assert link.stats.bad_reasons == {RxReason.TRUNCATED: 50}


@settings(max_examples=300, deadline=None)
@given(junk=st.binary(min_size=1, max_size=300))
def test_whatever_one_datagram_holds_the_next_one_parses_on_its_own(junk: bytes) -> None:
    link = UdpLink(system_id=1, component_id=1, bind=("127.0.0.1", 0))
    try:
        link._ingest(junk)  # the bytes of one datagram: never raises, at most a few frames
        before = link.stats.rx_messages
        link._ingest(frame(42))
        assert link.stats.rx_messages == before + 1 and link.codec.buf_len() == 0
    finally:
        link.close()


def test_a_datagram_without_a_start_byte_is_rejected_before_the_parser(sockets: list[Any]) -> None:
    link = receiver(sockets)
    send(sender(sockets), link, [b"\x00junk" * 4, frame(1)[1:], b"\x55" + frame(2)])
    assert link.recv_all() == []
    assert link.stats.bad_reasons == {RxReason.BAD_PREFIX: 3} and link.stats.rx_datagrams == 3


def test_a_stream_link_still_joins_frames_across_reads() -> None:
    a, b = MemoryLink.pair((1, 1), (1, 191))
    data = frame(7)
    b.send_bytes(data[:5])
    b.send_bytes(data[5:])
    msgs = a.recv_all()
    assert [m.get_type() for m in msgs] == ["PING"] and a.stats.rx_bad == 0


# Bounded counters --------------------------------------------------------------------------------


def test_100k_distinct_bad_frames_leave_the_counters_bounded() -> None:
    link = UdpLink(system_id=1, component_id=1, bind=("127.0.0.1", 0))
    try:
        texts: set[str] = set()
        frames = distinct_bad_frames(100_000)
        for data in frames:  # the bytes of 100 000 datagrams, straight into the ingest path
            link._ingest(data)
            if len(texts) < 50:
                texts.add(link.stats.recent_bad[-1])
        stats = link.stats
        # An empty payload can be valid in MAVLink 2: a few of the guessed CRCs are right by chance.
        assert stats.rx_bad + stats.rx_messages == 100_000 and stats.rx_messages < 10
        assert len(texts) == 50  # pymavlink's texts really are distinct...
        assert set(stats.bad_reasons) <= set(RxReason) and sum(stats.bad_reasons.values()) == stats.rx_bad
        assert len(stats.recent_bad) == RECENT_BAD_KEPT  # ...but only a few are kept
    finally:
        link.close()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/statm")
def test_rss_stays_flat_over_200k_distinct_bad_frames() -> None:
    link = UdpLink(system_id=1, component_id=1, bind=("127.0.0.1", 0))
    try:
        for data in distinct_bad_frames(20_000):  # warm up allocator pools and caches
            link._ingest(data)
        before = rss_kb()
        for data in distinct_bad_frames(200_000):
            link._ingest(data)
        growth_kb = rss_kb() - before
        print(f"\nRSS growth over 200 000 distinct bad frames: {growth_kb} KiB")
        assert growth_kb < 4096  # text-keyed counters grew ~24 MB here (122 B per frame)
    finally:
        link.close()


def test_send_failures_are_counted_by_category() -> None:
    link = UdpLink(system_id=1, component_id=1, bind=("127.0.0.1", 0), remote=("127.0.0.1", 9),
                   peer_policy=PeerPolicy.FIXED)
    try:
        link.send(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
        link.send(M.MAVLink_heartbeat_message(999, 8, 0, 0, 0, 3))  # type out of uint8 range
        link.send_bytes(b"\x00" * 70_000)  # larger than a UDP datagram can be
        assert link.stats.tx_reasons == {TxReason.ENCODE_ERROR: 1, TxReason.OS_ERROR: 1}
        assert link.stats.tx_errors == 2
    finally:
        link.close()
