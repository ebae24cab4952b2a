"""mavlink_bridge.zenoh_bridge: payload codec, loopback-only endpoints, pub/sub round trip, faults never raised.

Every session here listens or connects on 127.0.0.1 only, on a port picked free for the test.
"""

from __future__ import annotations

import logging
import math
import socket
from collections.abc import Iterator

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mavlink_bridge.zenoh_bridge import (
    PAYLOAD,
    MocapPublisher,
    MocapSample,
    MocapSubscriber,
    ZenohBridgeError,
    ZenohEndpoints,
    decode_sample,
    encode_sample,
    open_publisher_or_none,
    position_key,
)

KEY = position_key("ball")
WAIT_S = 5.0  # bound on any single wait for a sample (loopback delivery takes well under 10 ms)


def free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def pair() -> Iterator[tuple[MocapSubscriber, MocapPublisher]]:
    port = free_tcp_port()
    sub = MocapSubscriber(ZenohEndpoints.listen_on(port), [KEY, position_key("ball", truth=True)])
    pub = MocapPublisher(ZenohEndpoints.connect_to(port))
    try:
        yield sub, pub
    finally:
        pub.close()
        sub.close()


def connected(sub: MocapSubscriber, pub: MocapPublisher) -> None:
    """Publish probe samples (time -1) until one arrives: the connect completes in the background."""
    for i in range(50):
        pub.publish(KEY, MocapSample(-1.0, (0.0, 0.0, 0.0), 10_000 + i))
        if sub.wait_for_time(KEY, -1.0, 0.1):
            sub.take(KEY, -0.5)
            return
    raise AssertionError("publisher never reached the subscriber on loopback")


# Codec -------------------------------------------------------------------------------------------
finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@given(finite, finite, finite, finite, st.integers(0, 2**32 - 1))
def test_payload_round_trip(t: float, n: float, e: float, d: float, seq: int) -> None:
    sample = MocapSample(t, (n, e, d), seq)
    data = encode_sample(sample)
    assert len(data) == PAYLOAD.size == 36
    assert decode_sample(data) == sample


@pytest.mark.parametrize("data", [b"", b"\x00" * 35, b"\x00" * 37, PAYLOAD.pack(math.nan, 0, 0, 0, 1),
                                  PAYLOAD.pack(0.0, math.inf, 0, 0, 1)])
def test_bad_payload_is_refused(data: bytes) -> None:
    with pytest.raises(ValueError):
        decode_sample(data)


def test_key_expressions() -> None:
    assert position_key("ball") == "mocap/ball/position_ned"
    assert position_key("ball", truth=True) == "sim_truth/ball/position_ned"
    for bad in ("", "Ball", "a/b", "b*", "x" * 33):
        with pytest.raises(ZenohBridgeError):
            position_key(bad)


def test_endpoints_are_loopback_only_unless_allowed() -> None:
    assert ZenohEndpoints.listen_on(7447).listen == ("tcp/127.0.0.1:7447",)
    assert ZenohEndpoints.connect_to(7447).connect == ("tcp/127.0.0.1:7447",)
    for bad in ("tcp/0.0.0.0:7447", "tcp/10.0.0.1:7447", "udp/127.0.0.1:7447", "tcp/127.0.0.1", "tcp/[::]:7447",
                "tcp/127.0.0.1:70000"):
        with pytest.raises(ZenohBridgeError):
            ZenohEndpoints(listen=(bad,))
    with pytest.raises(ZenohBridgeError):
        ZenohEndpoints()
    assert ZenohEndpoints(connect=("tcp/10.0.0.1:7447",), allow_remote=True).connect == ("tcp/10.0.0.1:7447",)


# Round trip ----------------------------------------------------------------------------------------
def test_loopback_round_trip_in_time_order(pair: tuple[MocapSubscriber, MocapPublisher]) -> None:
    sub, pub = pair
    connected(sub, pub)
    for seq in (3, 1, 2):  # out of order on the wire; handed out by time stamp
        assert pub.publish(KEY, MocapSample(seq / 120.0, (seq, -seq, -0.5), seq))
    pub.publish(KEY, MocapSample(1.0, (0.0, 0.0, 0.0), 120))  # one publisher keeps its order: the last to arrive
    assert sub.wait_for_time(KEY, 1.0, WAIT_S)
    assert sub.counters.received == 5  # with the probe
    got = sub.take(KEY, 2.5 / 120.0)
    assert [s.sequence for s in got] == [1, 2]
    assert got[0] == MocapSample(1 / 120.0, (1.0, -1.0, -0.5), 1)
    assert sub.take(KEY, 2.5 / 120.0) == []  # taken once
    assert sub.latest(KEY, 0.5).sequence == 3  # type: ignore[union-attr]
    assert sub.latest(KEY, 2.9 / 120.0).sequence == 2  # type: ignore[union-attr]
    assert [s.sequence for s in sub.take(KEY, 0.5)] == [3]
    # the truth key is separate
    assert pub.publish(position_key("ball", truth=True), MocapSample(2.0, (0.0, 0.0, -1.0), 240))
    assert sub.wait_for_time(position_key("ball", truth=True), 2.0, WAIT_S)
    assert [s.sequence for s in sub.take(KEY)] == [120]
    assert sub.take(KEY) == []


def test_late_and_duplicate_samples_are_counted(pair: tuple[MocapSubscriber, MocapPublisher]) -> None:
    sub, pub = pair
    connected(sub, pub)
    pub.publish(KEY, MocapSample(2.0, (0.0, 0.0, 0.0), 240))
    assert sub.wait_for_time(KEY, 2.0, WAIT_S)
    assert len(sub.take(KEY, 2.0)) == 1
    pub.publish(KEY, MocapSample(1.0, (0.0, 0.0, 0.0), 120))  # stamped before what the loop already used
    pub.publish(KEY, MocapSample(2.0, (0.0, 0.0, 0.0), 240))  # same sequence again
    pub.publish(KEY, MocapSample(3.0, (0.0, 0.0, 0.0), 360))
    assert sub.wait_for_time(KEY, 3.0, WAIT_S)
    assert sub.counters.late == 1 and sub.counters.duplicates == 1
    assert [s.sequence for s in sub.take(KEY)] == [360]  # the late one is never handed out


def test_bad_payload_is_counted_not_raised(pair: tuple[MocapSubscriber, MocapPublisher]) -> None:
    sub, pub = pair
    connected(sub, pub)
    assert pub.publish_payload(KEY, b"not a mocap sample")
    pub.publish(KEY, MocapSample(5.0, (1.0, 2.0, 3.0), 600))
    assert sub.wait_for_time(KEY, 5.0, WAIT_S)
    assert sub.counters.decode_errors == 1
    assert [s.sequence for s in sub.take(KEY)] == [600]


def test_wait_is_bounded_and_unknown_keys_are_empty(pair: tuple[MocapSubscriber, MocapPublisher]) -> None:
    sub, _ = pair
    assert not sub.wait_for_time(KEY, 100.0, 0.01)
    assert sub.take("mocap/other/position_ned") == [] and sub.latest("mocap/other/position_ned") is None
    assert sub.newest_time_s(KEY) == -math.inf


# Session failures ------------------------------------------------------------------------------------
def test_session_failure_does_not_raise_into_the_vehicle(caplog: pytest.LogCaptureFixture) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = int(busy.getsockname()[1])
        with caplog.at_level(logging.WARNING):
            assert open_publisher_or_none(ZenohEndpoints.listen_on(port)) is None
        assert "motion-capture feed disabled" in caplog.text
        with pytest.raises(ZenohBridgeError, match="could not be opened"):  # set-up time: a clear error
            MocapSubscriber(ZenohEndpoints.listen_on(port), [KEY])


def test_publish_on_a_closed_session_returns_false() -> None:
    pub = MocapPublisher(ZenohEndpoints.listen_on(free_tcp_port()))
    pub.close()
    assert not pub.publish(KEY, MocapSample(0.0, (0.0, 0.0, 0.0), 0))
    assert pub.errors == 1 and pub.published == 0
    pub.close()  # idempotent
