"""``plant-sitl --lockstep --airframe qball_x4`` on loopback UDP: hover, then a pymavlink INJECT_FAILURE motor off.

A lockstep client written against mavlink_bridge grants 20 ms at a time and flies a fixed script (OFFBOARD
position hold at 2 m, PX4's default inner loop at the airframe's 200 Hz); the faulty run sends a raw pymavlink
COMMAND_LONG MAV_CMD_INJECT_FAILURE (FAILURE_UNIT_SYSTEM_MOTOR, FAILURE_TYPE_OFF, instance 1) at 14 s. Both runs
are compared: the fault-free one holds 2 m, the faulty one falls and the vehicle answers with an ACK and the
onset STATUSTEXT, and keeps stepping.
"""

from __future__ import annotations

import time
from typing import Any

import pytest
from conftest import free_udp_port, start_sitl, udp_vehicle_link

from mavlink_bridge.mavlink import mavlink2 as M
from mavlink_bridge.types import AttitudeSetpoint, FlightMode, PositionTarget

pytestmark = pytest.mark.sitl
PERIOD_S = 0.02
INJECT_AT_S = 14.0
END_S = 16.0


def _fly(inject: bool) -> dict[str, Any]:
    client_port = free_udp_port()
    with start_sitl("--lockstep", "--airframe", "qball_x4", "--seed", "3", "--no-gcs", "--grant-timeout", "3",
                    "--param", "SYS_FAILURE_EN=1", "--param", "SIM_NOISE_EN=0",
                    api_remote_port=client_port) as sitl:  # fmt: skip
        clock = [0.0]
        api = udp_vehicle_link(client_port, sitl.api_port, lockstep=True, clock=lambda: clock[0])
        seen: dict[str, Any] = {"z": [], "acks": [], "texts": []}
        original = api._dispatch

        def dispatch(msg: Any, now_s: float) -> None:
            kind = msg.get_type()
            if kind == "LOCAL_POSITION_NED":
                seen["z"].append((msg.time_boot_ms / 1000.0, msg.z))
            elif kind == "COMMAND_ACK" and msg.command == M.MAV_CMD_INJECT_FAILURE:
                seen["acks"].append(int(msg.result))
            elif kind == "STATUSTEXT":
                seen["texts"].append(str(msg.text))
            original(msg, now_s)

        api._dispatch = dispatch  # type: ignore[method-assign]
        streamer = api.make_streamer()
        idle = AttitudeSetpoint((1.0, 0.0, 0.0, 0.0), 0.0)
        hold = PositionTarget(position_ned_m=(0.0, 0.0, -2.0), yaw_rad=0.0)
        done: set[str] = set()
        last_ns = -1
        deadline = time.monotonic() + 90.0
        try:
            while clock[0] < END_S:
                assert time.monotonic() < deadline, "lockstep flight took too long"
                request = api.wait_for_step(timeout_s=5.0)
                assert request is not None, "no step request from the vehicle"
                if request.time_ns <= last_ns:  # a resend of a request already granted
                    api.lockstep.pending_request = None
                    continue
                last_ns = request.time_ns
                t = clock[0] = request.time_s
                if t >= 0.5 and "offboard" not in done:
                    done.add("offboard")
                    api.set_mode(FlightMode.OFFBOARD)
                if t >= 0.7 and "arm" not in done:
                    done.add("arm")
                    api.arm()
                if inject and t >= INJECT_AT_S and "inject" not in done:
                    done.add("inject")
                    api.link.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_INJECT_FAILURE, 0,
                                                                 M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_TYPE_OFF,
                                                                 1, 0, 0, 0, 0))  # fmt: skip
                streamer.publish(hold if t >= 0.7 else idle, int(t * 1000))
                api.lockstep.grant(t + PERIOD_S)
            assert sitl.alive()
        finally:
            api.close()
    return seen


def _altitude_at(z: list[tuple[float, float]], t0: float, t1: float) -> list[float]:
    return [-zz for t, zz in z if t0 <= t <= t1]


def test_qball_hovers_in_lockstep_then_a_pymavlink_motor_failure_brings_it_down() -> None:
    calm, hit = _fly(inject=False), _fly(inject=True)
    before = _altitude_at(calm["z"], 12.0, INJECT_AT_S)
    assert len(before) > 40 and all(abs(a - 2.0) < 0.1 for a in before), before[:5]  # a Qball hover at 2 m
    calm_after, hit_after = _altitude_at(calm["z"], INJECT_AT_S, END_S), _altitude_at(hit["z"], INJECT_AT_S, END_S)
    print(f"\nlockstep Qball: fault-free min altitude {min(calm_after):.2f} m after 14 s, with motor 0 off "
          f"{min(hit_after):.2f} m")
    assert min(calm_after) > 1.9
    assert min(hit_after) < 1.0  # a + quad cannot hold on three rotors
    assert hit["acks"] == [M.MAV_RESULT_ACCEPTED]
    assert any(t.startswith("Motor 0 failure at t=14.0") for t in hit["texts"]), hit["texts"]
