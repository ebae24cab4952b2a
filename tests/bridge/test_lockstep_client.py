from __future__ import annotations

from fake_px4 import FakeClock, FakePx4, make_pair

from mavlink_bridge import lockstep
from mavlink_bridge.link import MemoryLink
from mavlink_bridge.lockstep_client import LockstepClient
from mavlink_bridge.mavlink import mavlink2
from mavlink_bridge.telemetry import Telemetry
from mavlink_bridge.types import Address, AttitudeSetpoint
from mavlink_bridge.vehicle_link import VehicleLink

M = mavlink2
HOVER = AttitudeSetpoint(attitude_wxyz=(1.0, 0.0, 0.0, 0.0), thrust_normalized=0.5)


def rig() -> tuple[LockstepClient, FakePx4, MemoryLink]:
    ours, theirs = make_pair()
    vehicle = FakePx4(theirs, FakeClock())
    vehicle.heartbeat_period_s = None
    return LockstepClient(ours, Address(1, 1)), vehicle, ours


def drain(client: LockstepClient, link: MemoryLink) -> None:
    for msg in link.recv_all():
        client.handle(msg)


def test_request_then_grant_round_trip() -> None:
    client, vehicle, link = rig()
    assert client.pending_request is None
    vehicle.request_step(0.26)
    drain(client, link)
    assert client.pending_request is not None and client.pending_request.time_s == 0.26
    assert client.grant(0.28)
    vehicle.step()
    assert vehicle.grants_ns == [280_000_000] and vehicle.pending_request_ns is None
    assert client.pending_request is None and client.grants == 1


def test_a_re_sent_copy_of_a_granted_request_is_stale_not_a_second_tick() -> None:
    client, vehicle, _ = rig()
    for _ in range(3):  # the vehicle re-sends its first request while the companion starts up
        vehicle.request_step(0.0)
    assert client.wait_for_request(1.0) is not None and client.pending_request.time_s == 0.0
    assert client.grant(0.02)
    vehicle.step()
    vehicle.request_step(0.02)
    request = client.wait_for_request(1.0)  # two queued copies of t = 0 come first: answered, not ticked
    assert request is not None and request.time_s == 0.02
    assert client.regrants == 2 and client.stale_requests == 0 and client.refused_grants == 0
    assert client.grant(0.04) and client.grants == 2
    vehicle.request_step(0.0)  # a copy older than the last granted request: stale, ignored
    vehicle.step()
    vehicle.request_step(0.04)
    request = client.wait_for_request(1.0)
    assert request is not None and request.time_s == 0.04
    assert client.stale_requests == 1 and client.grants == 2


def test_setpoint_reaches_the_vehicle_before_the_grant() -> None:
    ours, theirs = make_pair()
    clock = FakeClock()
    vehicle = FakePx4(theirs, clock)
    vehicle.heartbeat_period_s = None
    vl = VehicleLink(ours, clock=clock, lockstep=True)
    streamer = vl.make_streamer()
    t = 0.0
    for _ in range(5):
        vehicle.request_step(t)
        request = vl.wait_for_step(timeout_s=1.0)
        assert request is not None and request.time_s == t
        streamer.publish(HOVER, vl.time_boot_ms())
        assert vl.lockstep.grant(t + 0.02)
        vehicle.step()
        t = round(t + 0.02, 6)
    assert vehicle.grants_ns == [20_000_000 * (i + 1) for i in range(5)]
    assert vehicle.log == ["setpoint", "grant"] * 5


def test_lockstep_mode_does_not_answer_step_requests_as_timesync() -> None:
    ours, theirs = make_pair()
    clock = FakeClock(5.0)
    vehicle = FakePx4(theirs, clock)
    vehicle.heartbeat_period_s = None
    vl = VehicleLink(ours, clock=clock, lockstep=True)
    vehicle.request_step(1.0)
    vl.poll()
    vehicle.step()
    assert vehicle.of_type("TIMESYNC") == []  # neither a reply nor our own requests
    assert vl.lockstep.pending_request is not None and vl.lockstep.pending_request.time_s == 1.0


def test_bad_grants_are_refused_or_clamped() -> None:
    client, vehicle, link = rig()
    assert not client.grant(1.0) and client.refused_grants == 1  # nothing pending
    vehicle.request_step(2.0)
    drain(client, link)
    assert not client.grant(2.0) and not client.grant(1.5) and client.refused_grants == 3
    assert client.pending_request is not None
    assert client.grant(10.0) and client.clamped_grants == 1
    vehicle.step()
    assert vehicle.grants_ns == [2_000_000_000 + lockstep.MAX_GRANT_NS]


def test_only_the_vehicles_requests_count() -> None:
    client, _, link = rig()
    other, _ = MemoryLink.pair((2, 1), (9, 9))
    other.peer = link
    other.send(lockstep.step_request(3.0))
    ours, _ = MemoryLink.pair((1, 191), (9, 9))
    ours.peer = link
    ours.send(lockstep.step_request(3.0))
    drain(client, link)
    assert client.pending_request is None and client.requests == 0


def test_wait_for_request_feeds_telemetry_and_stops_at_the_request() -> None:
    client, vehicle, link = rig()
    telemetry = Telemetry()
    vehicle.state((1.0, 2.0, -3.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))
    vehicle.request_step(0.5)
    vehicle.heartbeat()  # after the request: left for the next read
    request = client.wait_for_request(1.0, on_message=lambda m: telemetry.handle(m, 0.0), clock=FakeClock())
    assert request is not None and request.time_s == 0.5
    assert telemetry.state is not None and telemetry.state.position_ned_m == (1.0, 2.0, -3.0)
    assert telemetry.count("HEARTBEAT") == 0
    assert link.recv() is not None  # the heartbeat is still queued


def test_wait_for_request_is_bounded_on_a_dry_link() -> None:
    client, _, _ = rig()
    assert client.wait_for_request(5.0, clock=FakeClock()) is None  # a frozen clock cannot hang it


def test_a_re_sent_request_whose_grant_was_lost_gets_the_same_grant_at_once() -> None:
    client, vehicle, link = rig()
    vehicle.request_step(0.26)
    drain(client, link)
    assert client.grant(0.28)
    vehicle.link.recv_all()  # the grant is lost (a flooded socket buffer)
    vehicle.request_step(0.26)  # the vehicle re-sends the same request
    drain(client, link)
    assert client.pending_request is None  # no second controller tick for the same time
    assert client.regrants == 1 and client.grants == 1
    vehicle.step()
    assert vehicle.grants_ns == [280_000_000] and vehicle.pending_request_ns is None
    vehicle.request_step(0.28)  # the next request is a new one again
    drain(client, link)
    assert client.pending_request is not None and client.pending_request.time_s == 0.28
