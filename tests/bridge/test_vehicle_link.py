from __future__ import annotations

import socket
import time
from collections import deque

import pytest
from fake_px4 import LOST, FakeClock, FakePx4, make_pair

from mavlink_bridge import commands
from mavlink_bridge.errors import CommandRejected, CommandTimeout, LinkError, LinkLost, ParameterError
from mavlink_bridge.link import UdpLink
from mavlink_bridge.mavlink import mavlink2
from mavlink_bridge.timesync import Timesync
from mavlink_bridge.types import Address, AttitudeSetpoint, FlightMode
from mavlink_bridge.vehicle_link import VehicleLink

M = mavlink2
DT = 1 / 64


def make_rig(**options: object) -> tuple[VehicleLink, FakePx4, FakeClock]:
    clock = FakeClock(50.0)
    ours, theirs = make_pair()
    vehicle = FakePx4(theirs, clock)

    def idle(dt: float) -> None:
        clock.advance(dt)
        vehicle.step()

    vl = VehicleLink(ours, url="memory://test", clock=clock, idle=idle, **options)  # type: ignore[arg-type]
    return vl, vehicle, clock


def test_identity_defaults_to_the_onboard_computer_of_the_vehicle_system() -> None:
    vl, vehicle, _ = make_rig()
    assert vl.own == Address(1, 191) and vl.vehicle == Address(1, 1)
    vl.poll()
    vehicle.step()
    (hb,) = vehicle.of_type("HEARTBEAT")
    assert (hb.type, hb.autopilot, hb.get_srcSystem(), hb.get_srcComponent()) == (
        M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 1, 191,
    )  # fmt: skip


def test_heartbeat_is_sent_at_1hz_from_poll_only() -> None:
    vl, vehicle, clock = make_rig()
    for _ in range(int(3.5 / DT)):
        vl.poll()
        clock.advance(DT)
    vehicle.step()
    assert len(vehicle.of_type("HEARTBEAT")) == 4  # t = 0, 1, 2, 3
    clock.advance(10.0)  # no poll, no heartbeat: nothing runs behind the caller's back
    vehicle.step()
    assert len(vehicle.of_type("HEARTBEAT")) == 4


def test_wait_for_vehicle_finds_px4() -> None:
    vl, _, _ = make_rig()
    hb = vl.wait_for_vehicle(timeout_s=3.0)
    assert hb.autopilot == M.MAV_AUTOPILOT_PX4
    assert vl.status is not None and vl.status.mode is FlightMode.HOLD and not vl.status.armed


def test_wait_for_vehicle_timeout_names_the_url_and_what_was_heard() -> None:
    vl, vehicle, _ = make_rig(vehicle=Address(2, 1))
    with pytest.raises(LinkError, match=r"system 2 component 1 on memory://test.*heard heartbeats from 1/1"):
        vl.wait_for_vehicle(timeout_s=2.0)
    vl, vehicle, _ = make_rig()
    vehicle.silent = True
    with pytest.raises(LinkError, match="heard no heartbeat at all"):
        vl.wait_for_vehicle(timeout_s=1.0)


def test_liveness_reports_silence_with_the_last_mode() -> None:
    vl, vehicle, _ = make_rig()
    vehicle.mode, vehicle.armed = FlightMode.OFFBOARD, True
    assert vl.link_lost_reason() == "no message yet from vehicle 1/1 on memory://test"
    vl.wait_for_vehicle(1.0)
    assert vl.vehicle_alive() and vl.link_lost_reason() is None
    vehicle.silent = True
    vl.wait_until(lambda: False, 0.9)
    assert vl.vehicle_alive()
    vl.wait_until(lambda: False, 0.3)
    assert not vl.vehicle_alive()
    reason = vl.link_lost_reason()
    assert reason is not None and "silent for 1.2" in reason and "OFFBOARD" in reason and "armed" in reason
    with pytest.raises(LinkLost, match="silent"):
        vl.raise_if_lost()


def test_run_command_accepted_rejected_and_timeout() -> None:
    vl, vehicle, _ = make_rig()
    vl.wait_for_vehicle(2.0)
    pending = vl.run_command(commands.arm())
    assert pending.accepted and vehicle.armed
    vehicle.ack_plan[M.MAV_CMD_NAV_TAKEOFF] = deque([M.MAV_RESULT_DENIED])
    with pytest.raises(CommandRejected, match="rejected with MAV_RESULT 2") as info:
        vl.run_command(commands.takeoff())
    assert info.value.command == M.MAV_CMD_NAV_TAKEOFF and info.value.result == 2
    vehicle.ack_plan[M.MAV_CMD_NAV_LAND] = deque([LOST] * 4)
    with pytest.raises(CommandTimeout, match="MAV_CMD_NAV_LAND: timed out after 4 transmission"):
        vl.run_command(commands.land())


def test_set_mode_uses_the_armed_flag_from_telemetry() -> None:
    vl, vehicle, _ = make_rig()
    vl.wait_for_vehicle(2.0)
    vl.run_command(commands.arm())
    vl.wait_until(lambda: vl.status is not None and vl.status.armed, 2.0)
    pending = vl.set_mode(FlightMode.OFFBOARD)
    vl.wait_until(lambda: pending.done, 2.0)
    assert pending.accepted and vehicle.mode is FlightMode.OFFBOARD
    assert vehicle.of_type("COMMAND_LONG")[-1].param1 == 129.0
    vl.wait_until(lambda: vl.status is not None and vl.status.mode is FlightMode.OFFBOARD, 2.0)


def test_blocking_params() -> None:
    vl, _, _ = make_rig()
    assert vl.run_get_param("MIS_TAKEOFF_ALT") == 2.5
    assert vl.run_set_param("COM_OBL_RC_ACT", 4) == 4
    with pytest.raises(ParameterError, match="wrong_type"):
        vl.run_set_param("COM_OBL_RC_ACT", 1.0)
    with pytest.raises(ParameterError, match="NO_SUCH: timeout"):
        vl.run_get_param("NO_SUCH")


def test_streamer_from_vehicle_link_targets_the_autopilot() -> None:
    vl, vehicle, clock = make_rig()
    streamer = vl.make_streamer(max_consecutive_failures=2)
    clock.advance(1.5)
    streamer.publish(AttitudeSetpoint(attitude_wxyz=(1.0, 0.0, 0.0, 0.0), thrust_normalized=0.5), vl.time_boot_ms())
    vehicle.step()
    (sp,) = vehicle.of_type("SET_ATTITUDE_TARGET")
    assert (sp.target_system, sp.target_component, sp.time_boot_ms) == (1, 1, 1500)


def test_answers_px4_timesync_requests_with_our_clock() -> None:
    vl, vehicle, clock = make_rig()
    vehicle.timesync_request()
    vl.poll()
    vehicle.step()
    replies = [m for m in vehicle.of_type("TIMESYNC") if m.tc1 != 0]
    assert len(replies) == 1 and replies[0].tc1 == round(clock() * 1e9) and replies[0].ts1 == round(50.0 * 1e9)


def test_timesync_estimates_the_vehicle_clock_offset() -> None:
    vl, vehicle, clock = make_rig()
    vehicle.boot_offset_s = -42.0  # the vehicle booted 8 s into our monotonic 50 s
    for _ in range(200):
        vl.poll()
        clock.advance(0.002)  # 2 ms each way: a 4 ms round trip
        vehicle.step()
        clock.advance(0.002)
        vl.poll()
        clock.advance(0.1)
    ts = vl.timesync
    assert ts.synced and ts.samples > 100 and ts.rejected_rtt == 0
    assert ts.offset_s == pytest.approx(-42.0, abs=1e-6)
    assert ts.vehicle_time_s(60.0) == pytest.approx(18.0, abs=1e-6)
    assert ts.local_time_s(18.0) == pytest.approx(60.0, abs=1e-6)


def test_timesync_rejects_slow_round_trips_and_foreign_replies() -> None:
    ours, theirs = make_pair()
    ts = Timesync(ours, Address(1, 1), max_rtt_s=0.01)
    clock = FakeClock(1.0)
    vehicle = FakePx4(theirs, clock)
    vehicle.heartbeat_period_s = None
    ts.request(clock())
    clock.advance(0.05)  # a 50 ms round trip: PX4 rejects those samples too
    vehicle.step()
    for msg in ours.recv_all():
        ts.handle(msg, clock())
    assert not ts.synced and ts.rejected_rtt == 1 and ts.offset_s is None
    vehicle.send(M.MAVLink_timesync_message(123, 456))  # a reply to a request that was not ours
    for msg in ours.recv_all():
        ts.handle(msg, clock())
    assert ts.samples == 0


def test_timesync_resets_after_a_clock_jump() -> None:
    ours, theirs = make_pair()
    ts = Timesync(ours, Address(1, 1))
    clock = FakeClock(1.0)
    vehicle = FakePx4(theirs, clock)
    vehicle.heartbeat_period_s = None

    def exchange() -> None:
        ts.request(clock())
        vehicle.step()
        for msg in ours.recv_all():
            ts.handle(msg, clock())
        clock.advance(0.1)

    for _ in range(510):
        exchange()
    assert ts.converged and ts.offset_s == pytest.approx(0.0, abs=1e-9)
    vehicle.boot_offset_s = -30.0  # the vehicle rebooted
    for _ in range(11):
        exchange()
    assert ts.rejected_deviation == 11 and ts.resets == 1
    exchange()
    assert ts.offset_s == pytest.approx(-30.0, abs=1e-9)


def test_connect_over_udp_loopback() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    vl = VehicleLink.connect(f"udpin://127.0.0.1:{port}", timesync=False)
    vehicle = UdpLink(system_id=1, component_id=1, remote=("127.0.0.1", port))
    try:
        deadline = time.monotonic() + 5.0
        hb = M.MAVLink_heartbeat_message(2, M.MAV_AUTOPILOT_PX4, 1, 393216, 3, 3)
        while vl.telemetry.heartbeat is None and time.monotonic() < deadline:
            vehicle.send(hb)
            vl.wait_until(lambda: vl.telemetry.heartbeat is not None, 0.05)
        assert vl.status is not None and vl.status.mode is FlightMode.OFFBOARD
        got = vehicle.recv(2.0)  # our heartbeat goes back to the sender we heard
        while got is not None and got.get_type() != "HEARTBEAT":
            got = vehicle.recv(2.0)
        assert got is not None and got.get_srcComponent() == 191
    finally:
        vl.close()
        vehicle.close()
