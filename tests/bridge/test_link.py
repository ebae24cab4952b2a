"""Links: framing round trips, UDP peer policies, TCP, serial errors, bad input, signing.

Everything runs on 127.0.0.1 with ephemeral ports. Waits are bounded by small recv timeouts;
the only time checks are generous upper bounds that catch a hang, not speed.
"""

from __future__ import annotations

import math
import socket
import time
from collections.abc import Iterator
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mavlink_bridge.errors import LinkError
from mavlink_bridge.link import AdaptiveSpin, MemoryLink, PeerPolicy, TcpLink, UdpLink, open_link, wait_any
from mavlink_bridge.mavlink import mavlink2 as M
from mavlink_bridge.mavlink import new_codec

KEY = bytes(range(32))
WAIT_S = 1.0  # upper bound for a datagram on loopback; recv returns as soon as it arrives
FLUSH = bytes(300)  # longer than any MAVLink 2 frame: completes a frame a corrupt length left open


def heartbeat() -> Any:
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 29, 50593792, 3, 3)


def sample_messages() -> list[Any]:
    return [
        heartbeat(),
        M.MAVLink_set_attitude_target_message(1234, 1, 1, 7, [0.9, 0.1, -0.2, 0.3], 0.0, 0.0, 0.0, 0.55),
        M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 21196, math.nan, 0, 0, 0, 0),
        M.MAVLink_timesync_message(0, 123_456_789_000),
        M.MAVLink_param_value_message(b"COM_OF_LOSS_T", 1.0, M.MAV_PARAM_TYPE_REAL32, 400, 17),
        M.MAVLink_statustext_message(M.MAV_SEVERITY_INFO, b"Armed by external command"),
        M.MAVLink_local_position_ned_message(5000, 1.0, -2.0, -3.5, 0.1, 0.2, -0.3),
    ]


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def udp_links() -> Iterator[list[UdpLink]]:
    opened: list[UdpLink] = []
    yield opened
    for link in opened:
        link.close()


def udp(opened: list[UdpLink], **kwargs: Any) -> UdpLink:
    kwargs.setdefault("system_id", 1)
    kwargs.setdefault("component_id", 1)
    kwargs.setdefault("bind", ("127.0.0.1", 0))
    link = UdpLink(**kwargs)
    opened.append(link)
    return link


# MemoryLink -----------------------------------------------------------------------------------


def test_memory_link_round_trip_of_several_message_types() -> None:
    a, b = MemoryLink.pair((1, 1), (255, 190))
    sent = sample_messages()
    for msg in sent:
        a.send(msg)
    got = [b.recv() for _ in sent]
    assert [m.get_type() for m in got if m is not None] == [m.get_type() for m in sent]
    for m in got:
        assert m is not None
        assert (m.get_srcSystem(), m.get_srcComponent()) == (1, 1)
    att = got[1]
    assert att is not None
    assert att.type_mask == 7 and math.isclose(att.thrust, 0.55, rel_tol=1e-6)
    assert [round(v, 6) for v in att.q] == [0.9, 0.1, -0.2, 0.3]
    cmd = got[2]
    assert cmd is not None and cmd.param2 == 21196 and math.isnan(cmd.param3)
    assert got[3] is not None and got[3].ts1 == 123_456_789_000
    assert got[4] is not None and got[4].param_id == "COM_OF_LOSS_T"
    assert a.stats.tx_messages == len(sent)
    assert b.stats.rx_messages == len(sent) and b.stats.rx_bad == 0
    assert b.recv() is None


def test_memory_link_is_bidirectional_and_recv_all_drains() -> None:
    a, b = MemoryLink.pair((1, 1), (255, 190))
    for _ in range(3):
        b.send(heartbeat())
    got = a.recv_all()
    assert len(got) == 3 and all(m.get_srcSystem() == 255 for m in got)
    assert a.recv_all() == []


def test_memory_link_recv_with_timeout_on_empty_returns_none() -> None:
    a, _ = MemoryLink.pair((1, 1), (2, 1))
    assert a.recv(0.01) is None


def test_unpackable_message_is_counted_not_raised() -> None:
    a, b = MemoryLink.pair((1, 1), (2, 1))
    # custom_mode is a uint32: an out-of-range value makes pymavlink raise struct.error in pack()
    bad = M.MAVLink_heartbeat_message(2, 12, 29, 2**40, 3, 3)
    a.send(bad)
    assert a.stats.tx_errors == 1 and a.stats.tx_messages == 0
    assert b.recv() is None


# Bad input --------------------------------------------------------------------------------------


def _assert_recovers(a: MemoryLink, b: MemoryLink) -> None:
    a.send_bytes(FLUSH)
    a.send(heartbeat())
    got = b.recv_all()
    assert [m.get_type() for m in got][-1:] == ["HEARTBEAT"]


@settings(max_examples=200, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.binary(min_size=1, max_size=300), min_size=1, max_size=5))
def test_garbage_is_counted_never_raised(chunks: list[bytes]) -> None:
    a, b = MemoryLink.pair((1, 1), (2, 1))
    for chunk in chunks:
        a.send_bytes(chunk)
    b.recv_all()  # must not raise
    _assert_recovers(a, b)
    assert b.stats.rx_bytes == sum(map(len, chunks)) + len(FLUSH) + len(heartbeat().pack(new_codec(1, 1)))


def test_all_garbage_counts_as_bad() -> None:
    a, b = MemoryLink.pair((1, 1), (2, 1))
    a.send_bytes(b"\x00\x01\x02 not mavlink at all \xfe\x05garbage")
    a.send_bytes(FLUSH)
    assert b.recv_all() == []
    assert b.stats.rx_bad >= 1 and b.stats.rx_messages == 0


def test_every_single_bit_flip_is_dropped_and_counted() -> None:
    # Bounded exhaustive loop: every bit of several frames. A flipped message id outside the dialect
    # (whose CRC pymavlink cannot check) must be dropped too.
    encoder = new_codec(1, 1)
    for msg in sample_messages()[:4]:
        frame = msg.pack(encoder)
        for bit in range(len(frame) * 8):
            a, b = MemoryLink.pair((1, 1), (2, 1))
            flipped = bytearray(frame)
            flipped[bit // 8] ^= 1 << (bit % 8)
            a.send_bytes(bytes(flipped))
            a.send_bytes(FLUSH)
            assert b.recv_all() == [], f"{msg.get_type()} bit {bit} produced a message"
            assert b.stats.rx_bad >= 1 and b.stats.rx_messages == 0
            _assert_recovers(a, b)


@settings(max_examples=150)
@given(st.data())
def test_random_bit_flips_of_a_setpoint_frame(data: st.DataObject) -> None:
    frame = bytearray(sample_messages()[1].pack(new_codec(1, 1)))
    positions = data.draw(st.lists(st.integers(0, len(frame) * 8 - 1), min_size=1, max_size=8, unique=True))
    for bit in positions:
        frame[bit // 8] ^= 1 << (bit % 8)
    a, b = MemoryLink.pair((1, 1), (2, 1))
    a.send_bytes(bytes(frame))
    a.send_bytes(FLUSH)
    got = b.recv_all()  # never raises; a multi-bit flip can (very rarely) pass a 16-bit CRC
    assert len(got) + b.stats.rx_bad >= 1
    _assert_recovers(a, b)


def test_unknown_message_id_is_dropped_and_counted() -> None:
    codec = new_codec(1, 1)
    frame = bytearray(heartbeat().pack(codec))
    frame[7:10] = (60000).to_bytes(3, "little")  # an id not in the dialect; CRC cannot be checked
    a, b = MemoryLink.pair((1, 1), (2, 1))
    a.send_bytes(bytes(frame))
    assert b.recv_all() == []
    assert b.stats.bad_reasons.get("unknown message id") == 1


# UDP ------------------------------------------------------------------------------------------


def test_udpin_learns_the_last_sender(udp_links: list[UdpLink]) -> None:
    server = udp(udp_links, peer_policy=PeerPolicy.LAST_SENDER)
    c1 = udp(udp_links, system_id=2, remote=("127.0.0.1", server.local_port), peer_policy=PeerPolicy.FIXED)
    c2 = udp(udp_links, system_id=3, remote=("127.0.0.1", server.local_port), peer_policy=PeerPolicy.FIXED)
    assert server.remote is None
    server.send(heartbeat())  # nobody to send to yet: silently nothing
    c1.send(heartbeat())
    msg = server.recv(WAIT_S)
    assert msg is not None and msg.get_srcSystem() == 2
    assert server.remote == ("127.0.0.1", c1.local_port)
    server.send(heartbeat())
    assert c1.recv(WAIT_S) is not None
    c2.send(heartbeat())
    assert server.recv(WAIT_S) is not None
    assert server.remote == ("127.0.0.1", c2.local_port)
    server.send(heartbeat())
    assert c2.recv(WAIT_S) is not None


def test_first_sender_locks_onto_the_first_peer(udp_links: list[UdpLink]) -> None:
    server = udp(udp_links, peer_policy=PeerPolicy.FIRST_SENDER)
    c1 = udp(udp_links, system_id=2, remote=("127.0.0.1", server.local_port), peer_policy=PeerPolicy.FIXED)
    c2 = udp(udp_links, system_id=3, remote=("127.0.0.1", server.local_port), peer_policy=PeerPolicy.FIXED)
    c1.send(heartbeat())
    assert server.recv(WAIT_S) is not None
    c2.send(heartbeat())
    msg = server.recv(WAIT_S)
    assert msg is not None and msg.get_srcSystem() == 3  # still heard...
    assert server.remote == ("127.0.0.1", c1.local_port)  # ...but not answered
    server.send(heartbeat())
    assert c1.recv(WAIT_S) is not None
    assert c2.recv(0.05) is None


def test_first_sender_replaces_an_initial_remote(udp_links: list[UdpLink]) -> None:
    # PX4: send to the configured remote until someone talks to us, then lock onto them.
    server = udp(udp_links, remote=("127.0.0.1", 9), peer_policy=PeerPolicy.FIRST_SENDER)
    c1 = udp(udp_links, system_id=2, remote=("127.0.0.1", server.local_port), peer_policy=PeerPolicy.FIXED)
    c1.send(heartbeat())
    assert server.recv(WAIT_S) is not None
    assert server.remote == ("127.0.0.1", c1.local_port)


def test_fixed_remote_never_changes(udp_links: list[UdpLink]) -> None:
    target = udp(udp_links, system_id=5)
    fixed = udp(udp_links, remote=("127.0.0.1", target.local_port), peer_policy=PeerPolicy.FIXED)
    other = udp(udp_links, system_id=7, remote=("127.0.0.1", fixed.local_port), peer_policy=PeerPolicy.FIXED)
    other.send(heartbeat())
    assert fixed.recv(WAIT_S) is not None
    assert fixed.remote == ("127.0.0.1", target.local_port)
    fixed.send(heartbeat())
    assert target.recv(WAIT_S) is not None
    assert other.recv(0.05) is None


def test_open_link_udpout_and_udpin_round_trip(udp_links: list[UdpLink]) -> None:
    server = udp(udp_links, system_id=1)
    client = open_link(f"udpout://127.0.0.1:{server.local_port}", system_id=255, component_id=190)
    assert isinstance(client, UdpLink)
    udp_links.append(client)
    client.send(heartbeat())
    msg = server.recv(WAIT_S)
    assert msg is not None and (msg.get_srcSystem(), msg.get_srcComponent()) == (255, 190)
    server.send(M.MAVLink_timesync_message(0, 42))
    reply = client.recv(WAIT_S)
    assert reply is not None and reply.ts1 == 42


def test_recv_timeout_returns_none_within_a_bounded_time(udp_links: list[UdpLink]) -> None:
    link = udp(udp_links)
    start = time.monotonic()
    assert link.recv(0.05) is None
    assert link.recv(0.0) is None
    assert time.monotonic() - start < 5.0  # a hang guard, not a speed check


def test_udp_garbage_is_counted(udp_links: list[UdpLink]) -> None:
    server = udp(udp_links)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
        for chunk in (b"\xfd\xff\x00garbage", b"hello", bytes(range(256))):
            raw.sendto(chunk, ("127.0.0.1", server.local_port))
        raw.sendto(FLUSH, ("127.0.0.1", server.local_port))
        raw.sendto(heartbeat().pack(new_codec(9, 1)), ("127.0.0.1", server.local_port))
        msg = server.recv(WAIT_S)  # skips the bad datagrams, returns the first valid message
    assert msg is not None and msg.get_srcSystem() == 9
    assert server.stats.rx_bad >= 3


def test_open_link_on_a_bound_port_raises_link_error(udp_links: list[UdpLink]) -> None:
    server = udp(udp_links)
    with pytest.raises(LinkError, match=str(server.local_port)):
        open_link(f"udpin://127.0.0.1:{server.local_port}", system_id=1, component_id=1)


def test_open_link_on_a_listening_tcp_port_raises_link_error() -> None:
    port = free_port()
    first = open_link(f"tcpin://127.0.0.1:{port}", system_id=1, component_id=1)
    try:
        with pytest.raises(LinkError, match=str(port)):
            open_link(f"tcpin://127.0.0.1:{port}", system_id=1, component_id=1)
    finally:
        first.close()


def test_wait_any_returns_when_a_link_is_readable(udp_links: list[UdpLink]) -> None:
    server = udp(udp_links)
    client = udp(udp_links, remote=("127.0.0.1", server.local_port), peer_policy=PeerPolicy.FIXED)
    client.send(heartbeat())
    wait_any([server, client], WAIT_S)
    assert server.recv(0.0) is not None
    wait_any([], 0.01)  # no descriptors: returns at once


def test_wait_any_spinning_sees_data_and_falls_back_to_sleeping(udp_links: list[UdpLink]) -> None:
    server = udp(udp_links)
    client = udp(udp_links, remote=("127.0.0.1", server.local_port), peer_policy=PeerPolicy.FIXED)
    client.send(heartbeat())
    wait_any([server], WAIT_S, spin_s=WAIT_S)  # data already there: the first poll sees it
    assert server.recv(0.0) is not None
    # Nothing arrives: the spin budget and the sleep both end; the wait returns without data.
    wait_any([server], 0.02, spin_s=0.005)
    assert server.recv(0.0) is None
    wait_any([server], 0.0, spin_s=0.005)  # no time: returns at once


def test_adaptive_spin_backs_off_when_the_peer_is_slower_than_the_budget(udp_links: list[UdpLink]) -> None:
    server = udp(udp_links)
    client = udp(udp_links, remote=("127.0.0.1", server.local_port), peer_policy=PeerPolicy.FIXED)
    spin = AdaptiveSpin(0.001, misses_to_back_off=3, back_off_waits=2)
    client.send(heartbeat())
    spin.wait([server], WAIT_S)  # data within the budget: a hit
    assert (spin.hits, spin.misses) == (1, 0)
    assert server.recv(0.0) is not None
    for _ in range(3):  # nothing comes: three misses in a row back off
        spin.wait([server], 0.002)
    assert (spin.misses, spin.back_offs) == (3, 1)
    for _ in range(2):  # the back-off waits sleep without spinning (no hit or miss counted)
        spin.wait([server], 0.002)
    assert (spin.hits, spin.misses) == (1, 3)
    client.send(heartbeat())
    spin.wait([server], WAIT_S)  # spinning again afterwards
    assert spin.hits == 2
    with pytest.raises(ValueError, match="spin budget"):
        AdaptiveSpin(-1.0)


# TCP --------------------------------------------------------------------------------------------


def test_tcpin_tcpout_round_trip_on_loopback() -> None:
    port = free_port()
    server = open_link(f"tcpin://127.0.0.1:{port}", system_id=1, component_id=1)
    client = open_link(f"tcpout://127.0.0.1:{port}", system_id=255, component_id=190)
    assert isinstance(server, TcpLink) and isinstance(client, TcpLink)
    try:
        for msg in sample_messages():
            client.send(msg)
        got = []
        for _ in sample_messages():
            m = server.recv(WAIT_S)
            assert m is not None
            got.append(m.get_type())
        assert got == [m.get_type() for m in sample_messages()]
        server.send(heartbeat())
        back = client.recv(WAIT_S)
        assert back is not None and back.get_srcSystem() == 1
    finally:
        client.close()
        server.close()


def test_tcp_peer_close_is_not_an_exception() -> None:
    port = free_port()
    server = open_link(f"tcpin://127.0.0.1:{port}", system_id=1, component_id=1)
    client = open_link(f"tcpout://127.0.0.1:{port}", system_id=2, component_id=1)
    try:
        client.send(heartbeat())
        assert server.recv(WAIT_S) is not None
        client.close()
        assert server.recv(0.05) is None
        server.send(heartbeat())  # no client: nothing to send to, counted or dropped, never raised
    finally:
        server.close()


def test_tcpout_to_a_closed_port_raises_link_error() -> None:
    port = free_port()
    with pytest.raises(LinkError, match=f"tcpout://127.0.0.1:{port}"):
        open_link(f"tcpout://127.0.0.1:{port}", system_id=1, component_id=1)


# Serial -----------------------------------------------------------------------------------------


def test_missing_serial_device_raises_link_error_naming_it() -> None:
    with pytest.raises(LinkError, match="/dev/ttyDOES_NOT_EXIST0"):
        open_link("serial:///dev/ttyDOES_NOT_EXIST0:921600", system_id=1, component_id=1)


def test_non_tty_serial_device_raises_link_error() -> None:
    with pytest.raises(LinkError, match="/dev/null"):
        open_link("serial:///dev/null:57600", system_id=1, component_id=1)


def test_unsupported_baud_raises_link_error() -> None:
    with pytest.raises(LinkError, match="12345"):
        open_link("serial:///dev/null:12345", system_id=1, component_id=1)


# Signing ----------------------------------------------------------------------------------------


def test_signed_messages_pass_between_signing_ends() -> None:
    a, b = MemoryLink.pair((1, 1), (255, 190))
    a.enable_signing(KEY)
    b.enable_signing(KEY)
    for msg in sample_messages():
        a.send(msg)
    got = b.recv_all()
    assert len(got) == len(sample_messages()) and b.stats.rx_bad == 0
    b.send(heartbeat())
    assert a.recv() is not None


def test_signed_messages_pass_over_udp(udp_links: list[UdpLink]) -> None:
    server = udp(udp_links)
    client = udp(udp_links, system_id=2, remote=("127.0.0.1", server.local_port), peer_policy=PeerPolicy.FIXED)
    server.enable_signing(KEY)
    client.enable_signing(KEY)
    client.send(heartbeat())
    assert server.recv(WAIT_S) is not None
    assert server.stats.rx_bad == 0


def test_unsigned_sender_to_signing_receiver_is_dropped_and_counted() -> None:
    a, b = MemoryLink.pair((1, 1), (255, 190))
    b.enable_signing(KEY)
    a.send(heartbeat())
    assert b.recv() is None
    assert b.stats.rx_bad == 1 and b.stats.rx_messages == 0


def test_wrong_key_is_dropped_and_counted() -> None:
    a, b = MemoryLink.pair((1, 1), (255, 190))
    a.enable_signing(bytes(32 * [7]))
    b.enable_signing(KEY)
    a.send(heartbeat())
    assert b.recv() is None
    assert b.stats.rx_bad == 1


def test_replayed_signed_frame_is_dropped() -> None:
    a, b = MemoryLink.pair((1, 1), (255, 190))
    a.enable_signing(KEY)
    b.enable_signing(KEY)
    frame = heartbeat().pack(a.codec)
    a.send_bytes(frame)
    a.send_bytes(frame)
    assert len(b.recv_all()) == 1
    assert b.stats.rx_bad == 1


def test_allow_unsigned_lets_listed_ids_through() -> None:
    a, b = MemoryLink.pair((1, 1), (255, 190))
    b.enable_signing(KEY, allow_unsigned=lambda msg_id: msg_id == M.MAVLINK_MSG_ID_RADIO_STATUS)
    a.send(M.MAVLink_radio_status_message(200, 190, 100, 50, 40, 0, 0))
    a.send(heartbeat())
    got = b.recv_all()
    assert [m.get_type() for m in got] == ["RADIO_STATUS"]
    assert b.stats.rx_bad == 1


def test_signing_key_must_be_32_bytes() -> None:
    a, _ = MemoryLink.pair((1, 1), (2, 1))
    with pytest.raises(ValueError, match="32 bytes"):
        a.enable_signing(b"short")
