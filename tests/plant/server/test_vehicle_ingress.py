"""The vehicle under hostile ingress, through real UDP on 127.0.0.1 (issue 12, holes 2, 3 and 4).

* hole 2: a flooder process sending as fast as it can at one port; physics stays at real time and
  ATTITUDE keeps flowing on both links (it fell to 0 Hz on both before the ingress budget);
* hole 3: 30 000 bad setpoints produce at most one STATUSTEXT per second per category, and the
  counters are keyed by category (they were keyed by texts with values: 39 242 texts for 30 k);
* hole 4: with a ``FD FF 00`` datagram stream running, signed commands are ACKed and an offboard
  stream holds OFFBOARD (the parser used to carry the junk's 255-byte length into the next datagram).

Rates are behaviour checks with generous margins (PX4's ONBOARD profile sends ATTITUDE at 100 Hz,
NORMAL at 50 Hz); every wait is bounded. The measurement is ``companion.benches.flood``.
"""

from __future__ import annotations

import itertools
import math
import socket
import time
from typing import Any

import pytest
from conftest import free_udp_port, start_sitl

from companion.benches.flood import run_flood
from mavlink_bridge import commands
from mavlink_bridge.codec import SetpointFault
from mavlink_bridge.ingress import IngressBudget, IngressScheduler
from mavlink_bridge.link import PeerPolicy, UdpLink, wait_any
from mavlink_bridge.mavlink import mavlink2 as M
from mavlink_bridge.types import FlightMode, PositionTarget
from plant_sitl.server.streams import Profile
from plant_sitl.server.vehicle import SitlVehicle, VehicleConfig

pytestmark = pytest.mark.sitl
KEY = bytes(range(7, 39))


# Hole 2: floods ----------------------------------------------------------------------------------
@pytest.mark.parametrize("port", ["gcs", "api"])
def test_a_full_speed_flood_on_one_port_leaves_physics_and_telemetry_running(port: str) -> None:
    result = run_flood(port, seconds=3.0, rate_hz=0.0, payload="heartbeat", warmup_s=1.0)
    t0, t1 = result.t0, result.t1
    print(f"\n{result.line()}")
    assert result.flood_rate_hz > 20_000  # it was a flood (a Python flooder reaches 150-300 k/s here)
    nominal = {"api": 100.0, "gcs": 50.0}
    for name, rate in result.rates.items():
        assert rate.mean_hz(t0, t1) > 0.6 * nominal[name], (name, rate.mean_hz(t0, t1))
        assert rate.max_gap_s(t0, t1) < 0.5, (name, rate.max_gap_s(t0, t1))  # never frozen
        assert rate.real_time_factor(t0, t1) > 0.8, (name, rate.real_time_factor(t0, t1))


@pytest.mark.slow
def test_a_companion_flight_over_the_api_link_completes_during_a_gcs_flood() -> None:
    result = run_flood("gcs", seconds=20.0, rate_hz=50_000.0, payload="heartbeat", warmup_s=0.5, fly=True)
    print(f"\n{result.line()}")
    assert result.fly_exit == 0
    gcs = result.rates["gcs"]
    assert gcs.mean_hz(result.t0, result.t1) > 30.0 and gcs.real_time_factor(result.t0, result.t1) > 0.8


# Hole 3: bad setpoints ---------------------------------------------------------------------------
def bad_setpoints(n: int) -> list[Any]:
    """n bad SET_ATTITUDE_TARGET, each with a different bad value, cycling through three categories."""
    out = []
    for i in range(n):
        if i % 3 == 0:
            out.append(M.MAVLink_set_attitude_target_message(0, 1, 1, 0, [1, 0, 0, 0], 0, 0, 0, 1.01 + i * 1e-4))
        elif i % 3 == 1:
            out.append(M.MAVLink_set_attitude_target_message(0, 1, 1, 0, [1.2 + i * 1e-5, 0, 0, 0], 0, 0, 0, 0.5))
        else:
            out.append(M.MAVLink_set_attitude_target_message(0, 1, 1, 0, [1, 0, 0, 0], i * 1e-3 + 50, 0, 0, 0.5))
    return out


def test_30k_bad_setpoints_over_udp_give_at_most_one_statustext_per_second_per_category() -> None:
    port = free_udp_port()
    link = UdpLink(system_id=1, component_id=1, bind=("127.0.0.1", port), peer_policy=PeerPolicy.FIRST_SENDER)
    vehicle = SitlVehicle(VehicleConfig(), [(link, Profile.ONBOARD)])
    # Simulated time runs faster than the wall here: a budget for the whole batch of each step.
    vehicle.ingress = IngressScheduler(vehicle.links, IngressBudget(reads_per_tick=10_000, bytes_per_tick=1 << 24))
    client = UdpLink(system_id=1, component_id=191, remote=("127.0.0.1", port), peer_policy=PeerPolicy.FIXED)
    texts: list[tuple[float, str]] = []
    try:
        msgs = bad_setpoints(30_000)
        per_step = 24  # 30 000 in 1250 control periods: 5 s of simulated time
        for k in range(0, len(msgs), per_step):
            for msg in msgs[k : k + per_step]:
                client.send(msg)
            wait_any([link], 1.0)
            vehicle.poll()
            vehicle.advance_to(vehicle.time_s + 0.004)
            texts += [(vehicle.time_s, str(m.text)) for m in client.recv_all() if m.get_type() == "STATUSTEXT"]
        c = vehicle.counters
        assert c.setpoints_rejected == 30_000 and c.setpoints_accepted == 0
        assert set(c.rejection_reasons) == {SetpointFault.THRUST_RANGE, SetpointFault.QUATERNION,
                                            SetpointFault.BODY_RATES}
        rejected = [(t, s) for t, s in texts if "setpoint rejected" in s]
        seconds = math.ceil(vehicle.time_s)
        print(f"\n{c.setpoints_rejected} bad setpoints in {vehicle.time_s:.2f} s simulated: {len(rejected)} STATUSTEXT")
        assert 3 <= len(rejected) <= 3 * seconds
        for fault in ("thrust", "quaternion", "body rate"):
            times = [t for t, s in rejected if fault in s]
            assert times and all(b - a >= 1.0 - 1e-9 for a, b in itertools.pairwise(times)), (fault, times)
    finally:
        vehicle.close()
        client.close()


# Hole 4: the FD FF 00 stream ---------------------------------------------------------------------
def test_signed_commands_and_offboard_get_through_a_fd_ff_00_stream() -> None:
    junk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    with start_sitl("--signing-key", KEY.hex(), "--no-gcs") as sitl:
        api = sitl.api_link(liveness_timeout_s=3.0)
        api.link.enable_signing(KEY, link_id=1)
        target = ("127.0.0.1", sitl.api_port)
        sent = [0]
        t_start = time.monotonic()

        def junk_then_wait(dt_s: float) -> None:
            # 200 junk datagrams per second of wall time, between everything the client does.
            due = int((time.monotonic() - t_start) * 200.0)
            while sent[0] < due:
                junk.sendto(b"\xfd\xff\x00", target)
                sent[0] += 1
            wait_any([api.link], min(dt_s, 0.005))

        api._idle = junk_then_wait
        try:
            api.wait_for_vehicle(timeout_s=15.0)  # the vehicle answers us: we spoke first
            for _ in range(5):  # single attempts: a command lost to the junk is a failure
                assert api.run_command(commands.request_message(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION),
                                       retries=0, ack_timeout_s=1.0).accepted
            streamer = api.make_streamer()
            hover = PositionTarget(position_ned_m=(0.0, 0.0, -2.0), yaw_rad=0.0)

            def stream_for(seconds: float, until: Any = None) -> bool:
                end = time.monotonic() + seconds
                while time.monotonic() < end:
                    streamer.publish(hover, int((time.monotonic() - t_start) * 1000))
                    api.poll()
                    if until is not None and until():
                        return True
                    junk_then_wait(0.02)
                return until is None

            stream_for(1.0)
            assert api.send_command(commands.set_mode(FlightMode.OFFBOARD, armed=False), retries=0) is not None
            assert stream_for(3.0, lambda: api.status is not None and api.status.mode == FlightMode.OFFBOARD)
            arm = api.send_command(commands.arm(), retries=0, timeout_s=1.0)
            assert stream_for(3.0, lambda: arm.done) and arm.accepted, arm.describe()
            modes = []
            end = time.monotonic() + 3.0
            while time.monotonic() < end:  # 3 s of offboard flight under the junk stream
                stream_for(0.1)
                modes.append(api.status.mode if api.status is not None else None)
            assert set(modes) == {FlightMode.OFFBOARD}, modes
            assert sent[0] > 200 * 5  # the junk really ran, at >= 50/s
            print(f"\n{sent[0]} FD FF 00 datagrams over {time.monotonic() - t_start:.1f} s; OFFBOARD held")
        finally:
            api.close()
            junk.close()
