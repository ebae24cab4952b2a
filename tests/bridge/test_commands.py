from __future__ import annotations

import math
from collections import deque

import pytest
from fake_px4 import LOST, SILENT, FakeClock, FakePx4, make_pair

from mavlink_bridge import commands
from mavlink_bridge.commands import CommandClient, FailureType, FailureUnit, PendingCommand
from mavlink_bridge.link import MemoryLink
from mavlink_bridge.mavlink import mavlink2
from mavlink_bridge.px4_mode import main_sub_of
from mavlink_bridge.types import Address, FlightMode

M = mavlink2
ARM = M.MAV_CMD_COMPONENT_ARM_DISARM


DT = 1 / 64  # exact in binary, so fake-time deadlines land on steps


class Rig:
    def __init__(self) -> None:
        self.clock = FakeClock(100.0)
        ours, theirs = make_pair()
        self.link = ours
        self.vehicle = FakePx4(theirs, self.clock)
        self.vehicle.heartbeat_period_s = None
        self.client = CommandClient(ours, Address(1, 1), own=Address(1, 191))

    def run(self, duration_s: float, dt: float = DT) -> None:
        """Let the vehicle answer and the client poll for duration_s of fake time."""
        end = self.clock() + duration_s - 1e-9
        while True:
            self.vehicle.step()
            self.pump()
            if self.clock() >= end:
                return
            self.clock.advance(dt)

    def pump(self) -> None:
        for msg in self.link.recv_all():
            self.client.handle(msg, self.clock())
        self.client.poll(self.clock())


def until_done(rig: Rig, pending: PendingCommand, limit_s: float = 10.0) -> None:
    end = rig.clock() + limit_s
    while not pending.done and rig.clock() < end:
        rig.run(DT)


def test_unset_params_go_out_as_nan_to_the_autopilot() -> None:
    rig = Rig()
    rig.client.send(M.MAV_CMD_NAV_TAKEOFF, [None, 1.0], now_s=rig.clock())
    rig.vehicle.step()
    (msg,) = rig.vehicle.of_type("COMMAND_LONG")
    assert (msg.target_system, msg.target_component, msg.confirmation) == (1, 1, 0)
    assert math.isnan(msg.param1) and msg.param2 == 1.0
    assert all(math.isnan(getattr(msg, f"param{i}")) for i in range(3, 8))


def test_ack_accepted_completes_after_one_transmission() -> None:
    rig = Rig()
    pending = rig.client.send(ARM, [1.0], now_s=rig.clock())
    rig.run(0.02)
    assert pending.done and pending.accepted and pending.result == 0 and not pending.timed_out
    assert pending.attempts == 1 and rig.vehicle.executions == [ARM]
    rig.run(2.0)
    assert len(rig.vehicle.of_type("COMMAND_LONG")) == 1  # nothing retransmitted after the ACK


def test_lost_command_is_retransmitted_with_confirmation_incremented() -> None:
    rig = Rig()
    rig.vehicle.ack_plan[ARM] = deque([LOST, LOST])
    pending = rig.client.send(ARM, [1.0], now_s=rig.clock())
    t0 = rig.clock()
    until_done(rig, pending)
    assert pending.accepted and pending.attempts == 3
    assert rig.vehicle.commands == [(ARM, 2)]
    assert rig.clock() - t0 == pytest.approx(1.0, abs=DT)  # two 0.5 s ACK timeouts
    assert rig.vehicle.executions == [ARM]


def test_retransmission_after_lost_ack_executes_once() -> None:
    rig = Rig()
    rig.vehicle.ack_plan[ARM] = deque([SILENT])  # executed, but the ACK never comes
    pending = rig.client.send(ARM, [1.0], now_s=rig.clock())
    until_done(rig, pending)
    assert pending.accepted and pending.attempts == 2
    assert rig.vehicle.commands == [(ARM, 0), (ARM, 1)]
    assert rig.vehicle.executions == [ARM]  # the retransmission is recognised, not run twice


def test_timeout_after_all_retries() -> None:
    rig = Rig()
    rig.vehicle.ack_plan[ARM] = deque([LOST] * 10)
    pending = rig.client.send(ARM, [1.0], now_s=rig.clock(), timeout_s=0.5, retries=3)
    t0 = rig.clock()
    until_done(rig, pending)
    assert pending.done and pending.timed_out and not pending.accepted and pending.result is None
    assert pending.attempts == 4 and pending.confirmation == 3
    assert rig.clock() - t0 == pytest.approx(2.0, abs=DT)
    assert rig.client.timeouts == 1 and rig.client.retransmitted == 3
    assert "timed out" in pending.describe()


def test_in_progress_extends_the_wait_and_stops_retransmission() -> None:
    rig = Rig()
    cmd = M.MAV_CMD_PREFLIGHT_CALIBRATION
    rig.vehicle.ack_plan[cmd] = deque([SILENT])
    pending = rig.client.send(cmd, [1.0], now_s=rig.clock())
    rig.vehicle.step()
    for progress in (10, 50, 90):
        rig.vehicle.ack(cmd, M.MAV_RESULT_IN_PROGRESS, progress)
        rig.run(2.0)  # longer than the ACK timeout, shorter than in_progress_timeout_s
        assert pending.in_progress and not pending.done and pending.progress == progress
    assert len(rig.vehicle.of_type("COMMAND_LONG")) == 1
    rig.vehicle.ack(cmd, M.MAV_RESULT_ACCEPTED, 100)
    rig.run(0.02)
    assert pending.accepted and not pending.in_progress


def test_in_progress_that_goes_silent_times_out() -> None:
    rig = Rig()
    cmd = M.MAV_CMD_PREFLIGHT_CALIBRATION
    rig.vehicle.ack_plan[cmd] = deque([SILENT])
    pending = rig.client.send(cmd, [1.0], now_s=rig.clock())
    rig.vehicle.step()
    rig.vehicle.ack(cmd, M.MAV_RESULT_IN_PROGRESS, 5)
    rig.run(0.02)
    until_done(rig, pending)
    assert pending.timed_out and pending.result == M.MAV_RESULT_IN_PROGRESS and not pending.accepted
    assert len(rig.vehicle.of_type("COMMAND_LONG")) == 1


def test_duplicate_ack_is_ignored() -> None:
    rig = Rig()
    pending = rig.client.send(ARM, [1.0], now_s=rig.clock())
    rig.run(0.02)
    rig.vehicle.ack(ARM, M.MAV_RESULT_DENIED)
    rig.run(0.02)
    assert pending.result == M.MAV_RESULT_ACCEPTED and rig.client.ignored_acks == 1


def test_same_command_id_is_queued_and_each_ack_completes_one() -> None:
    rig = Rig()
    first = rig.client.send(ARM, [1.0], now_s=rig.clock())
    second = rig.client.send(ARM, [0.0], now_s=rig.clock())
    assert len(rig.client.pending) == 2
    rig.vehicle.step()
    assert len(rig.vehicle.of_type("COMMAND_LONG")) == 1  # the second waits for the first's ACK
    rig.pump()
    assert first.accepted and not second.done
    rig.run(0.05)
    assert second.accepted and rig.vehicle.executions == [ARM, ARM] and not rig.vehicle.armed
    assert rig.client.pending == []


def test_acks_from_elsewhere_or_for_someone_else_are_ignored() -> None:
    rig = Rig()
    rig.vehicle.ack_plan[ARM] = deque([SILENT])
    pending = rig.client.send(ARM, [1.0], now_s=rig.clock())
    rig.vehicle.step()
    rig.vehicle.ack(ARM, M.MAV_RESULT_ACCEPTED, target=(255, 190))  # the GCS's arm command
    rig.pump()
    assert not pending.done
    stranger, _ = MemoryLink.pair((1, 5), (9, 9))  # another component of the vehicle system
    stranger.peer = rig.link
    stranger.send(M.MAVLink_command_ack_message(ARM, 0, 0, 0, 1, 191))
    rig.pump()
    assert not pending.done
    rig.vehicle.ack(ARM, M.MAV_RESULT_ACCEPTED)
    rig.pump()
    assert pending.accepted


def test_rejection_is_final_and_carries_the_statustext() -> None:
    rig = Rig()
    rig.vehicle.ack_plan[ARM] = deque([SILENT])
    pending = rig.client.send(ARM, [1.0], now_s=rig.clock())
    rig.vehicle.step()
    rig.vehicle.statustext(M.MAV_SEVERITY_CRITICAL, "Arming denied: no offboard signal")
    rig.vehicle.ack(ARM, M.MAV_RESULT_TEMPORARILY_REJECTED)
    rig.run(2.0)
    assert pending.done and not pending.accepted and pending.result == 1 and not pending.timed_out
    assert pending.text == "Arming denied: no offboard signal"
    assert len(rig.vehicle.of_type("COMMAND_LONG")) == 1
    assert "MAV_RESULT_TEMPORARILY_REJECTED" in pending.describe()


def test_statustext_just_after_the_ack_is_attached() -> None:
    rig = Rig()
    pending = rig.client.send(ARM, [1.0], now_s=rig.clock())
    rig.run(0.02)
    rig.vehicle.statustext(6, "Armed by external command")
    rig.run(0.1)
    assert pending.text == "Armed by external command"
    rig.run(1.0)
    rig.vehicle.statustext(6, "unrelated later text")
    rig.run(0.02)
    assert pending.text == "Armed by external command"


def test_timer_starts_at_next_poll_when_no_time_given() -> None:
    rig = Rig()
    rig.vehicle.ack_plan[ARM] = deque([LOST] * 10)
    pending = rig.client.send(ARM, [1.0])
    rig.clock.advance(5.0)  # the loop was busy; the command went out but the timer starts now
    rig.client.poll(rig.clock())
    assert pending.sent_at_s == rig.clock() and pending.attempts == 1


def test_command_int_encoding() -> None:
    rig = Rig()
    rig.client.send(M.MAV_CMD_DO_REPOSITION, [-1.0, 1.0, None, 0.5, 473977420, 85455940, 500.0],
                    use_int=True, frame=M.MAV_FRAME_GLOBAL_INT, now_s=rig.clock())  # fmt: skip
    rig.vehicle.step()
    (msg,) = rig.vehicle.of_type("COMMAND_INT")
    assert (msg.frame, msg.x, msg.y, msg.z) == (M.MAV_FRAME_GLOBAL_INT, 473977420, 85455940, 500.0)
    assert math.isnan(msg.param3) and msg.param4 == 0.5


@pytest.mark.parametrize("mode", [m for m in FlightMode if m is not FlightMode.UNKNOWN])
@pytest.mark.parametrize("armed", [False, True])
def test_set_mode_builder(mode: FlightMode, armed: bool) -> None:
    cmd = commands.set_mode(mode, armed=armed)
    main, sub = main_sub_of(mode)
    assert cmd.command == M.MAV_CMD_DO_SET_MODE
    assert cmd.params[:3] == (1.0 + (128.0 if armed else 0.0), float(main), float(sub))
    assert all(math.isnan(p) for p in cmd.params[3:])


def test_command_builders() -> None:
    assert commands.arm().params[:2] == (1.0, 0.0)
    assert commands.disarm().params[:2] == (0.0, 0.0)
    assert commands.disarm(force=True).params[:2] == (0.0, 21196.0)
    assert commands.arm(force=True).params[:2] == (1.0, 21196.0)  # not MAVSDK's arm_force bug
    takeoff = commands.takeoff()
    assert takeoff.command == 22 and all(math.isnan(p) for p in takeoff.params)
    assert commands.takeoff(520.0).params[6] == 520.0
    assert commands.land().command == 21 and all(math.isnan(p) for p in commands.land().params)
    rtl = commands.rtl(armed=True)
    assert rtl.command == 176 and rtl.params[:3] == (129.0, 4.0, 5.0)
    assert commands.hold(armed=False).params[:3] == (1.0, 4.0, 3.0)
    assert commands.request_message(148).params[0] == 148.0 and commands.request_message(148).command == 512
    assert commands.set_message_interval(32, 50.0).params[:2] == (32.0, 20000.0)
    assert commands.set_message_interval(32, 0.0).params[1] == -1.0
    assert commands.set_message_interval(32, None).params[1] == 0.0
    failure = commands.inject_failure(FailureUnit.SYSTEM_MOTOR, FailureType.OFF, 2)
    assert failure.command == 420 and failure.params[:3] == (101.0, 1.0, 2.0)
    with pytest.raises(ValueError, match="at most 7"):
        commands.make_command(400, [0.0] * 8)


def test_names() -> None:
    assert commands.command_name(400) == "MAV_CMD_COMPONENT_ARM_DISARM"
    assert commands.result_name(6) == "MAV_RESULT_CANCELLED"
    assert commands.result_name(9) == "MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME"
    assert commands.result_name(77) == "MAV_RESULT 77"
    assert commands.result_name(None) == "NO_RESULT"
