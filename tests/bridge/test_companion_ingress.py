"""Companion ingress over real loopback UDP (issue 12 hole 7): peer lock-on and peer-text sanitising.

The attack run sent 200 junk datagrams/s from another port to the companion's ``udpin`` socket, and the
companion (last-sender policy) sent 56 datagrams to the attacker. Now the first valid HEARTBEAT of the
expected vehicle pins the link (MAVSDK ``udpin`` semantics): later datagrams from other addresses are
dropped and counted, never answered. Spoofed STATUSTEXT control bytes (ESC sequences, CR/LF log forging)
are escaped before they reach a log. Nothing here sleeps: junk is sent from the link's idle function.
"""

from __future__ import annotations

import logging
import math
import os
import socket
import time
from collections.abc import Iterator

import pytest
from conftest import free_udp_port, start_sitl
from hypothesis import given
from hypothesis import strategies as st

from mavlink_bridge import commands
from mavlink_bridge.link import PeerPolicy, UdpLink, open_link, wait_any
from mavlink_bridge.mavlink import mavlink2 as M
from mavlink_bridge.mavlink import new_codec
from mavlink_bridge.peer_text import printable
from mavlink_bridge.types import Address, FlightMode, PositionTarget
from mavlink_bridge.vehicle_link import VehicleLink

pytestmark = pytest.mark.sitl
LOOPBACK = "127.0.0.1"
EVIL = "\x1b[2J\x1b[31mFAKE\r\nERROR forged\x07"


class JunkSender:
    """An attacker on its own port: random bytes and spoofed system-1 frames at rate_hz; counts replies."""

    def __init__(self, target_port: int, rate_hz: float = 200.0) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((LOOPBACK, 0))
        self.sock.setblocking(False)
        self.target = (LOOPBACK, target_port)
        self.rate_hz = rate_hz
        self.sent = 0
        self.received = 0
        self._start: float | None = None
        spoof = new_codec(1, 1)  # claims to be the autopilot
        self._frames = [
            M.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3).pack(spoof),  # PX4, disarmed
            M.MAVLink_statustext_message(M.MAV_SEVERITY_EMERGENCY, b"SPOOF crash now", 0, 0).pack(spoof),
            M.MAVLink_local_position_ned_message(10**9, 50.0, 50.0, 50.0, 0.0, 0.0, 0.0).pack(spoof),
        ]

    def tick(self) -> None:
        """Send what is due at rate_hz since the first tick; drain (and count) anything sent to us."""
        now = time.monotonic()
        if self._start is None:
            self._start = now
        due = int((now - self._start) * self.rate_hz) - self.sent
        for _ in range(max(0, min(due, 50))):
            kind = self.sent % 4
            data = os.urandom(1 + self.sent % 280) if kind == 3 else self._frames[kind]
            self.sock.sendto(data, self.target)
            self.sent += 1
        while True:
            try:
                self.sock.recvfrom(65535)
            except BlockingIOError:
                break
            self.received += 1

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def junk_flight() -> Iterator[tuple[VehicleLink, JunkSender, int]]:
    """plant-sitl sending to a companion ``udpin`` port, the companion link, and a JunkSender aimed at it."""
    port = free_udp_port()
    with start_sitl("--seed", "1", "--no-gcs", api_remote_port=port) as sitl:
        link = open_link(f"udpin://{LOOPBACK}:{port}", system_id=1, component_id=191)
        junk = JunkSender(port)
        junk_on = [False]

        def idle(dt_s: float) -> None:
            if junk_on[0]:
                junk.tick()
            wait_any([link], min(dt_s, 0.005))

        api = VehicleLink(link, vehicle=Address(1, 1), own=Address(1, 191), url=f"udpin://{LOOPBACK}:{port}", idle=idle)
        try:
            api.wait_for_vehicle(timeout_s=10.0)
            junk_on[0] = True
            yield api, junk, sitl.api_port
        finally:
            api.close()
            junk.close()


def test_junk_sender_gets_nothing_after_lock_on_and_the_flight_is_unaffected(
    junk_flight: tuple[VehicleLink, JunkSender, int],
) -> None:
    api, junk, vehicle_port = junk_flight
    streamer = api.make_streamer()
    hover = PositionTarget(position_ned_m=(0.0, 0.0, -2.5), yaw_rad=0.0)
    aside = PositionTarget(position_ned_m=(2.0, 0.0, -2.5), yaw_rad=0.0)
    target = [hover]

    def fly(predicate: object, timeout_s: float) -> bool:
        """Stream the current target at ~50 Hz (the loop's idle sends the junk) until predicate()."""

        def step() -> bool:
            streamer.publish(target[0], api.time_boot_ms())
            return bool(predicate())  # type: ignore[operator]

        return api.wait_until(step, timeout_s)

    start = time.monotonic()
    assert fly(lambda: time.monotonic() - start > 0.5, 1.5)  # the offboard stream must exist first
    api.run_command(commands.set_mode(FlightMode.OFFBOARD, armed=False))
    api.run_command(commands.arm())

    def near(north_m: float) -> bool:
        s = api.state
        return s is not None and math.dist(s.position_ned_m, (north_m, 0.0, -2.5)) < 0.3

    assert fly(lambda: near(0.0), 15.0), f"no climb to 2.5 m under junk: {api.state}"
    target[0] = aside
    assert fly(lambda: near(2.0), 10.0), f"did not reach the side point under junk: {api.state}"
    assert api.status is not None and api.status.armed and api.status.mode == FlightMode.OFFBOARD
    junk.tick()
    assert junk.sent > 200, "the junk sender did not run long enough to mean anything"
    assert junk.received == 0, f"the companion sent {junk.received} datagrams to the junk sender"
    assert api.foreign_dropped >= junk.sent // 2  # the rest may still be in flight
    assert not any("SPOOF" in t.text for t in api.telemetry.status_texts)
    assert isinstance(api.link, UdpLink) and api.link.peer_lock == api.link.remote == (LOOPBACK, vehicle_port)


# Lock-on and filtering at the UdpLink level --------------------------------------------------------------
def test_locked_udp_link_drops_and_counts_foreign_datagrams_even_past_one_reads_budget() -> None:
    ours = UdpLink(system_id=1, component_id=191, bind=(LOOPBACK, 0), peer_policy=PeerPolicy.LAST_SENDER)
    vehicle = UdpLink(system_id=1, component_id=1, bind=(LOOPBACK, 0), remote=(LOOPBACK, ours.local_port))
    attacker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        attacker.bind((LOOPBACK, 0))
        attacker.setblocking(False)
        vehicle.send(M.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3))
        first = ours.recv(2.0)
        assert first is not None and ours.last_sender == (LOOPBACK, vehicle.local_port)
        ours.lock_peer(ours.last_sender)
        spoof = M.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3).pack(new_codec(1, 1))
        for _ in range(600):  # more than two _reads skip (256 each)
            attacker.sendto(spoof, (LOOPBACK, ours.local_port))
        vehicle.send(M.MAVLink_statustext_message(6, b"genuine", 0, 0))
        got = None
        deadline = time.monotonic() + 3.0
        while got is None and time.monotonic() < deadline:
            got = ours.recv(0.2)
        assert got is not None and got.get_type() == "STATUSTEXT" and ours.foreign_dropped == 600
        ours.send(M.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
        assert vehicle.recv(2.0) is not None  # still talking to the vehicle ...
        with pytest.raises(BlockingIOError):
            attacker.recvfrom(65535)  # ... and never to the attacker
    finally:
        for closer in (ours.close, vehicle.close, attacker.close):
            closer()


# Sanitising ---------------------------------------------------------------------------------------------
def test_spoofed_statustext_and_param_id_control_bytes_land_escaped_in_the_log(
    caplog: pytest.LogCaptureFixture,
) -> None:
    fake = UdpLink(system_id=1, component_id=1, bind=(LOOPBACK, 0))
    port = free_udp_port()
    fake.remote = (LOOPBACK, port)
    api = VehicleLink.connect(f"udpin://{LOOPBACK}:{port}")
    try:
        caplog.set_level(logging.INFO, logger="mavlink_bridge.vehicle_link")
        fake.send(M.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3))
        api.wait_for_vehicle(timeout_s=5.0)
        fake.send(M.MAVLink_statustext_message(M.MAV_SEVERITY_CRITICAL, EVIL.encode(), 0, 0))
        fake.send(M.MAVLink_param_value_message(b"BAD\x1b[2J\n", 1.0, 9, 1, 0))
        assert api.wait_until(lambda: bool(api.telemetry.status_texts) and bool(api.params.cache), 3.0)
        records = [r.getMessage() for r in caplog.records if "FAKE" in r.getMessage()]
        assert records == ["vehicle 1: \\x1b[2J\\x1b[31mFAKE\\x0d\\x0aERROR forged\\x07"]
        assert api.telemetry.status_texts[-1].text == printable(EVIL)
        assert list(api.params.cache) == ["BAD\\x1b[2J\\x0a"]
    finally:
        api.close()
        fake.close()


@given(st.text())
def test_printable_output_is_always_printable_and_keeps_printable_text(text: str) -> None:
    out = printable(text, max_len=10_000)
    assert out.isprintable()
    if text.rstrip("\x00").isprintable():
        assert out == text.rstrip("\x00")


def test_printable_strips_nul_padding_decodes_bytes_and_bounds_the_length() -> None:
    assert printable(b"PX4 ok\x00\x00\x00") == "PX4 ok"
    assert printable("a\u202eb\tc") == "a\\u202eb\\x09c"
    assert printable("x" * 500, max_len=8) == "xxxxxxxx..."
