"""Command retransmissions against ``plant-sitl`` over real loopback UDP (issue 12 hole 5).

MAVLink command protocol (https://mavlink.io/en/services/command.html): a sender that got no
COMMAND_ACK resends the same command with ``confirmation`` incremented, and the vehicle must not
execute it twice. Anything else is a new command: HOLD (DO_SET_MODE, confirmation 0), RTL
(NAV_RETURN_TO_LAUNCH), HOLD (confirmation 1) must end in HOLD; before the fix the second HOLD was
ACKed ACCEPTED as a "retransmission" and the vehicle stayed in RTL. Commands are sent raw
(COMMAND_LONG with a chosen confirmation), as an attacker or a buggy client would; the mode and
arming state are read from the vehicle's HEARTBEAT.
"""

from __future__ import annotations

import math
import time
from typing import Any

import pytest
from conftest import SitlProcess

from mavlink_bridge import commands
from mavlink_bridge.commands import Command
from mavlink_bridge.mavlink import mavlink2 as M
from mavlink_bridge.types import FlightMode
from mavlink_bridge.vehicle_link import VehicleLink

pytestmark = pytest.mark.sitl
ACCEPTED = M.MAV_RESULT_ACCEPTED


class AckRecorder:
    """Records every COMMAND_ACK a VehicleLink reads (the command client only sees its own)."""

    def __init__(self, link: VehicleLink) -> None:
        self.acks: list[tuple[int, int]] = []
        original = link._dispatch

        def dispatch(msg: Any, now_s: float) -> None:
            if msg.get_type() == "COMMAND_ACK":
                self.acks.append((int(msg.command), int(msg.result)))
            original(msg, now_s)

        link._dispatch = dispatch  # type: ignore[method-assign]


def send_raw(link: VehicleLink, cmd: Command, confirmation: int) -> None:
    """One COMMAND_LONG with the given confirmation, no retries."""
    params = [0.0 if math.isnan(p) else p for p in cmd.params]
    link.link.send(M.MAVLink_command_long_message(1, 1, cmd.command, confirmation, *params))


def send_and_wait_ack(link: VehicleLink, recorder: AckRecorder, cmd: Command, confirmation: int) -> int:
    """Send raw and wait (bounded) for its ACK; returns the result."""
    before = len(recorder.acks)
    send_raw(link, cmd, confirmation)
    assert link.wait_until(lambda: len(recorder.acks) > before, 3.0), f"no ACK for {cmd.command}/{confirmation}"
    command, result = recorder.acks[before]
    assert command == cmd.command
    return result


def wait_mode(link: VehicleLink, mode: FlightMode, timeout_s: float = 3.0) -> bool:
    return link.wait_until(lambda: link.status is not None and link.status.mode == mode, timeout_s)


def settle(link: VehicleLink, duration_s: float) -> None:
    """Keep polling for duration_s (bounded) so late effects of a command would show."""
    end = time.monotonic() + duration_s
    link.wait_until(lambda: time.monotonic() >= end, duration_s + 1.0)


def test_hold_rtl_hold_with_confirmation_ends_in_hold(sitl_process: SitlProcess) -> None:
    api = sitl_process.api_link(liveness_timeout_s=2.0)
    recorder = AckRecorder(api)
    try:
        api.wait_for_vehicle(timeout_s=10.0)
        # RTL as its own command (NAV_RETURN_TO_LAUNCH, as MAVSDK's return_to_launch sends it): the
        # old handler keyed its history by command id, so it still saw the first HOLD as "the last DO_SET_MODE".
        hold = commands.hold(armed=False)
        rtl = commands.make_command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH)
        assert send_and_wait_ack(api, recorder, hold, 0) == ACCEPTED
        assert wait_mode(api, FlightMode.HOLD)
        assert send_and_wait_ack(api, recorder, rtl, 0) == ACCEPTED
        assert wait_mode(api, FlightMode.RTL)
        # Same id and params as the first HOLD and a higher confirmation, but RTL came in between:
        # a new command, which must be executed.
        assert send_and_wait_ack(api, recorder, hold, 1) == ACCEPTED
        assert wait_mode(api, FlightMode.HOLD), f"vehicle stayed in {api.status}"
        settle(api, 0.3)
        assert api.status is not None and api.status.mode == FlightMode.HOLD
    finally:
        api.close()


def test_a_genuine_arm_retransmission_is_acked_again_but_not_run_twice(sitl_process: SitlProcess) -> None:
    api = sitl_process.api_link(liveness_timeout_s=2.0)
    gcs = sitl_process.gcs_link(liveness_timeout_s=2.0)
    api_acks, gcs_acks = AckRecorder(api), AckRecorder(gcs)
    try:
        gcs.poll()  # the GCS talks first, so the vehicle's GCS link answers it
        api.wait_for_vehicle(timeout_s=10.0)
        gcs.wait_for_vehicle(timeout_s=10.0)
        assert send_and_wait_ack(api, api_acks, commands.arm(), 0) == ACCEPTED
        assert api.wait_until(lambda: api.status is not None and api.status.armed, 3.0)
        # Another sender (the GCS, another link) disarms: that is not a command *from the API
        # sender* in between, so the API's confirmation-1 ARM is still a retransmission of its
        # last command. Running it again would re-arm the vehicle.
        assert send_and_wait_ack(gcs, gcs_acks, commands.disarm(), 0) == ACCEPTED
        assert api.wait_until(lambda: api.status is not None and not api.status.armed, 3.0)
        assert send_and_wait_ack(api, api_acks, commands.arm(), 1) == ACCEPTED  # the first ACK again
        settle(api, 0.5)
        assert api.status is not None and not api.status.armed, "the retransmitted ARM was executed again"
        # A new ARM (confirmation 0) is a new command and arms.
        assert send_and_wait_ack(api, api_acks, commands.arm(), 0) == ACCEPTED
        assert api.wait_until(lambda: api.status is not None and api.status.armed, 3.0)
    finally:
        api.close()
        gcs.close()
