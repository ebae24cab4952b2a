from __future__ import annotations

import logging
from typing import Any

import pytest
from fake_px4 import FakeClock, FakePx4, make_pair

from mavlink_bridge.codec import decode_attitude_target, decode_position_target
from mavlink_bridge.streamer import SetpointStreamer
from mavlink_bridge.types import Address, AttitudeSetpoint, PositionTarget

HOVER = AttitudeSetpoint(attitude_wxyz=(1.0, 0.0, 0.0, 0.0), thrust_normalized=0.5)


class Rig:
    def __init__(self, k: int = 3) -> None:
        self.clock = FakeClock(0.0)
        ours, theirs = make_pair()
        self.vehicle = FakePx4(theirs, self.clock)
        self.vehicle.heartbeat_period_s = None
        self.streamer = SetpointStreamer(ours, Address(1, 1), self.clock, max_consecutive_failures=k)

    def setpoints(self) -> list[Any]:
        self.vehicle.step()
        return self.vehicle.of_type("SET_ATTITUDE_TARGET") + self.vehicle.of_type("SET_POSITION_TARGET_LOCAL_NED")


def test_publish_sends_one_setpoint_at_once() -> None:
    rig = Rig()
    assert rig.streamer.publish(HOVER, 1234)
    (msg,) = rig.setpoints()
    assert (msg.target_system, msg.target_component, msg.time_boot_ms) == (1, 1, 1234)
    assert decode_attitude_target(msg) == HOVER
    assert rig.streamer.sent == 1 and rig.streamer.last_sent_s == 0.0


def test_position_target_publish() -> None:
    rig = Rig()
    target = PositionTarget(position_ned_m=(1.0, 2.0, -3.0), yaw_rad=0.5)
    rig.streamer.publish(target, 0)
    (msg,) = rig.setpoints()
    assert decode_position_target(msg) == target


def test_no_autonomous_resend() -> None:
    """Decision 4: a silent controller means a silent stream, however long we wait."""
    rig = Rig()
    for tick in range(10):
        rig.streamer.publish(HOVER, tick * 20)
        rig.clock.advance(0.02)
    assert len(rig.setpoints()) == 10
    for _ in range(500):  # 10 s of a loop that no longer produces setpoints
        rig.clock.advance(0.02)
        rig.streamer.tick_ok()
    assert len(rig.setpoints()) == 10
    assert not any(name.startswith(("poll", "resend", "set_rate")) for name in dir(rig.streamer))


def test_raising_controller_stops_the_stream_after_k_ticks(caplog: pytest.LogCaptureFixture) -> None:
    rig = Rig(k=3)
    calls = 0

    def controller() -> AttitudeSetpoint:
        nonlocal calls
        calls += 1
        if calls > 5:
            raise RuntimeError("QP infeasible")
        return HOVER

    with caplog.at_level(logging.WARNING, logger="mavlink_bridge.streamer"):
        sent = [rig.streamer.run_tick(controller, i * 20) for i in range(20)]
    assert sent == [True] * 5 + [False] * 15
    assert len(rig.setpoints()) == 5  # nothing after the controller broke
    assert rig.streamer.stopped and rig.streamer.failed_ticks == 15
    assert rig.streamer.stop_reason is not None and "RuntimeError: QP infeasible" in rig.streamer.stop_reason
    assert "STOPPED" in caplog.text and "failsafe" in caplog.text
    # Stays stopped even if the controller recovers, until an explicit rearm.
    assert not rig.streamer.publish(HOVER, 999) and rig.streamer.refused == 1
    rig.streamer.rearm()
    assert rig.streamer.publish(HOVER, 1000) and len(rig.setpoints()) == 6


def test_missed_deadlines_latch_the_stop() -> None:
    rig = Rig(k=3)
    compute_s = [0.005, 0.05, 0.05, 0.05, 0.005]

    def slow_controller() -> AttitudeSetpoint:
        rig.clock.advance(compute_s.pop(0))
        return HOVER

    results = [rig.streamer.run_tick(slow_controller, i, deadline_s=0.02) for i in range(5)]
    # Late setpoints are fresh and still go out until the k-th miss latches the stop.
    assert results == [True, True, True, False, False]
    assert rig.streamer.stopped and "deadline missed" in (rig.streamer.stop_reason or "")
    assert len(rig.setpoints()) == 3


def test_a_good_tick_resets_the_failure_run() -> None:
    rig = Rig(k=3)
    for outcome in ["fail", "fail", "ok", "fail", "fail", "ok", "fail"]:
        if outcome == "ok":
            rig.streamer.tick_ok()
        else:
            rig.streamer.tick_failed("late")
    assert not rig.streamer.stopped and rig.streamer.failed_ticks == 5 and rig.streamer.consecutive_failures == 1


def test_k_of_one_and_none_setpoint() -> None:
    rig = Rig(k=1)
    assert not rig.streamer.run_tick(lambda: None, 0)  # nothing to send is not a failure
    assert not rig.streamer.stopped
    rig.streamer.tick_failed("watchdog")
    assert rig.streamer.stopped and rig.streamer.stopped_at_s == 0.0
    with pytest.raises(ValueError, match=">= 1"):
        SetpointStreamer(rig.streamer.link, Address(1, 1), rig.clock, max_consecutive_failures=0)
