"""Lockstep over TIMESYNC: step requests, grants and the vehicle's acceptance rules."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mavlink_bridge.lockstep import (
    MAX_GRANT_NS,
    NS_PER_S,
    StepRequest,
    as_step_request,
    grant,
    granted_until_ns,
    step_request,
    time_to_ns,
)
from mavlink_bridge.mavlink import mavlink2 as M
from mavlink_bridge.mavlink import new_codec


def wire(msg: object) -> object:
    out = new_codec(255, 190).parse_buffer(msg.pack(new_codec(1, 1)))  # type: ignore[attr-defined]
    assert out is not None
    return out[0]


@pytest.mark.parametrize(
    ("time_s", "ns"),
    [
        (0.0, 0),
        (0.004, 4_000_000),
        (0.02, 20_000_000),
        (1.0, NS_PER_S),
        (12.345678, 12_345_678_000),
        (3600.000001, 3_600_000_001_000),
    ],
)
def test_time_to_ns_is_exact_for_whole_microseconds(time_s: float, ns: int) -> None:
    assert time_to_ns(time_s) == ns


def test_step_request_is_a_timesync_request() -> None:
    msg = wire(step_request(1.5))
    assert msg.get_type() == "TIMESYNC"  # type: ignore[attr-defined]
    assert msg.tc1 == 0 and msg.ts1 == 1_500_000_000  # type: ignore[attr-defined]
    req = as_step_request(msg)
    assert req == StepRequest(1_500_000_000)
    assert req is not None and req.time_s == 1.5


def test_a_timesync_reply_is_not_a_request() -> None:
    assert as_step_request(M.MAVLink_timesync_message(5, 7)) is None
    assert as_step_request(M.MAVLink_heartbeat_message(2, 12, 0, 0, 0, 3)) is None


def test_grant_advances_from_the_request() -> None:
    req = as_step_request(wire(step_request(2.0)))
    assert req is not None
    g = wire(grant(req.time_ns, 2.02))
    assert g.tc1 == 2_020_000_000 and g.ts1 == 2_000_000_000  # type: ignore[attr-defined]
    assert granted_until_ns(g, req.time_ns) == 2_020_000_000


def test_grant_with_the_wrong_ts1_is_ignored() -> None:
    pending = time_to_ns(2.0)
    assert granted_until_ns(grant(pending - 4_000_000, 2.02), pending) is None
    assert granted_until_ns(grant(pending + 1, 2.02), pending) is None


def test_grant_step_must_be_positive() -> None:
    pending = time_to_ns(2.0)
    assert granted_until_ns(M.MAVLink_timesync_message(pending, pending), pending) is None
    assert granted_until_ns(M.MAVLink_timesync_message(pending - 1, pending), pending) is None
    assert granted_until_ns(M.MAVLink_timesync_message(pending + 1, pending), pending) == pending + 1


def test_grant_step_is_at_most_max_grant() -> None:
    pending = time_to_ns(2.0)
    assert granted_until_ns(M.MAVLink_timesync_message(pending + MAX_GRANT_NS, pending), pending) == (
        pending + MAX_GRANT_NS
    )
    assert granted_until_ns(M.MAVLink_timesync_message(pending + MAX_GRANT_NS + 1, pending), pending) is None


def test_a_request_is_never_a_grant_of_itself() -> None:
    pending = time_to_ns(3.0)
    assert granted_until_ns(step_request(3.0), pending) is None


def test_other_clients_real_timesync_replies_are_ignored() -> None:
    # A GCS answering our request with its own wall clock (ns since its boot, far away).
    pending = time_to_ns(3.0)
    assert granted_until_ns(M.MAVLink_timesync_message(987_654_321_000_000, pending), pending) is None
    assert granted_until_ns(M.MAVLink_heartbeat_message(2, 12, 0, 0, 0, 3), pending) is None


@given(st.integers(0, 10**7), st.integers(1, 1_000_000))
def test_request_grant_protocol_round_trip(request_us: int, step_us: int) -> None:
    t = request_us / 1e6
    req = as_step_request(wire(step_request(t)))
    assert req is not None and req.time_ns == request_us * 1000
    until = granted_until_ns(wire(grant(req.time_ns, (request_us + step_us) / 1e6)), req.time_ns)
    assert until == (request_us + step_us) * 1000
