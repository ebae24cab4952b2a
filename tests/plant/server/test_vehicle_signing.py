"""MAVLink 2 signing on the SitlVehicle (ecosystem_reliability.md §C.4, §C.7).

With VehicleConfig(signing_key=...) (``plant-sitl --signing-key``), unsigned or wrongly signed
COMMAND_LONG and SET_ATTITUDE_TARGET are dropped at the link (no ACK, no effect, counted);
correctly signed ones work; a replayed signed frame is refused; unsigned HEARTBEAT (and
RADIO_STATUS) pass, as PX4's allowlist does; everything the vehicle sends is signed.
"""

from __future__ import annotations

import time
from typing import Any

import pytest
from conftest import SimRig, free_udp_port, start_sitl

from mavlink_bridge import commands
from mavlink_bridge.errors import CommandTimeout
from mavlink_bridge.mavlink import mavlink2 as M
from mavlink_bridge.mavlink import new_codec
from mavlink_bridge.types import FlightMode

KEY = bytes(range(1, 33))
WRONG_KEY = bytes(range(101, 133))
ARM = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)


_CODECS: dict[bytes | None, Any] = {}


def codec(key: bytes | None) -> Any:
    """One persistent sender per key (signing timestamps must grow per stream), as sysid 1 / compid 191."""
    if key not in _CODECS:
        c = new_codec(1, 191)
        if key is not None:
            c.signing.secret_key = key
            c.signing.sign_outgoing = True
            c.signing.link_id = 1 if key == KEY else 2  # a forger on its own stream
            c.signing.timestamp = int((time.time() - 1_420_070_400) * 100_000)  # 10 us since 2015-01-01
        _CODECS[key] = c
    return _CODECS[key]


def hover_setpoint() -> Any:
    return M.MAVLink_set_attitude_target_message(0, 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 0.5)


@pytest.fixture
def signed_rig(make_rig) -> SimRig:  # type: ignore[no-untyped-def]
    _CODECS.clear()
    rig: SimRig = make_rig(signing_key=KEY)
    rig.run(0.2)
    return rig


def streaming(key: bytes | None) -> Any:
    """A setpoint source for SimRig.run: one hover SET_ATTITUDE_TARGET signed with `key` per tick."""

    def send(rig: SimRig) -> None:
        inject(rig, hover_setpoint(), key)

    return send


def inject(rig: SimRig, msg: Any, key: bytes | None) -> bytes:
    data = bytes(msg.pack(codec(key)))
    rig.api_link.send_bytes(data)
    return data


@pytest.mark.parametrize("key", [None, WRONG_KEY], ids=["unsigned", "wrong-key"])
def test_unsigned_or_wrongly_signed_command_is_dropped(signed_rig: SimRig, key: bytes | None) -> None:
    rig = signed_rig
    vehicle_link = rig.vehicle_links[0]
    bad0 = vehicle_link.stats.rx_bad
    executed = rig.vehicle.commands.executed
    start = rig.now
    inject(rig, ARM, key)
    rig.run(0.5)
    assert not rig.vehicle.commander.armed
    assert rig.vehicle.commands.executed == executed  # never reached the command handler
    assert rig.api_messages("COMMAND_ACK", start) == []  # no ACK: the vehicle never saw it
    # Counted as a drop (with the VehicleLink's own unsigned heartbeats and TIMESYNCs).
    assert vehicle_link.stats.rx_bad > bad0 and "Invalid signature" in vehicle_link.stats.bad_reasons


@pytest.mark.parametrize("key", [None, WRONG_KEY], ids=["unsigned", "wrong-key"])
def test_unsigned_or_wrongly_signed_setpoints_are_not_proof_of_life(signed_rig: SimRig, key: bytes | None) -> None:
    rig = signed_rig
    rig.api_link.enable_signing(KEY)  # the commands are properly signed; only the setpoints are not
    rig.run(0.5, streaming(key))
    c = rig.vehicle.counters
    assert c.setpoints_accepted == 0 and c.setpoints_rejected == 0  # dropped before decoding
    assert rig.set_mode(FlightMode.OFFBOARD).result == M.MAV_RESULT_TEMPORARILY_REJECTED


def test_correctly_signed_commands_and_setpoints_work(signed_rig: SimRig) -> None:
    rig = signed_rig
    rig.api_link.enable_signing(KEY)  # VehicleLink now signs everything and checks what it receives
    rig.run(0.3, streaming(KEY))
    assert rig.vehicle.counters.setpoints_accepted >= 14
    assert rig.set_mode(FlightMode.OFFBOARD, streaming(KEY)).accepted
    assert rig.command(commands.arm(), streaming(KEY)).accepted
    assert rig.vehicle.commander.armed and rig.mode() == FlightMode.OFFBOARD
    assert rig.api_link.stats.rx_bad == 0  # every vehicle message verified with our key


def test_a_replayed_signed_command_is_refused(signed_rig: SimRig) -> None:
    rig = signed_rig
    data = inject(rig, ARM, KEY)
    rig.run(0.2)
    assert rig.vehicle.commander.armed
    rig.api_link.enable_signing(KEY)
    assert rig.command(commands.disarm()).accepted and not rig.vehicle.commander.armed
    rig.api_link.send_bytes(data)  # the same signed bytes again: an old timestamp on that stream
    rig.run(0.5)
    assert not rig.vehicle.commander.armed


@pytest.mark.parametrize("msg_id", ["HEARTBEAT", "RADIO_STATUS"])
def test_unsigned_allowlisted_messages_pass(signed_rig: SimRig, msg_id: str) -> None:
    rig = signed_rig
    link = rig.vehicle_links[0]
    before = link.stats.rx_messages
    msg = (
        M.MAVLink_heartbeat_message(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3)
        if msg_id == "HEARTBEAT"
        else M.MAVLink_radio_status_message(200, 180, 50, 10, 5, 0, 0)
    )
    inject(rig, msg, None)
    rig.step(0.02)
    assert link.stats.rx_messages == before + 1  # everything else the unsigned client sent was dropped


def test_everything_the_vehicle_sends_is_signed(signed_rig: SimRig) -> None:
    rig = signed_rig
    rig.run(0.5)
    frames = [m for _, m in rig.api_log]
    assert frames and all(m.get_msgbuf()[2] & 0x01 for m in frames)  # MAVLINK_IFLAG_SIGNED
    wrong = codec(WRONG_KEY)
    out = [m for m in wrong.parse_buffer(bytes(frames[-1].get_msgbuf())) or ()]
    assert all(m.get_type() == "BAD_DATA" for m in out)  # a receiver with another key rejects them


# pymavlink 2.4.50 records a stream's timestamp before verifying the signature; mavlink_bridge.link
# checks the signature first (as the MAVLink C library does), which this test pins down.
def test_a_forged_frame_cannot_block_the_real_senders_stream(signed_rig: SimRig) -> None:
    rig = signed_rig
    real = codec(KEY)
    forger = new_codec(1, 191)
    forger.signing.secret_key, forger.signing.sign_outgoing = WRONG_KEY, True
    forger.signing.link_id = real.signing.link_id  # the real sender's stream
    forger.signing.timestamp = real.signing.timestamp + 10**9  # ~3 h ahead
    rig.api_link.send_bytes(bytes(M.MAVLink_command_long_message(1, 1, 31000, 0, 0, 0, 0, 0, 0, 0, 0).pack(forger)))
    rig.step(0.05)
    inject(rig, ARM, KEY)
    rig.step(0.05)
    assert rig.vehicle.commander.armed


@pytest.mark.sitl
def test_plant_sitl_signing_key_option() -> None:
    client_port = free_udp_port()
    with start_sitl("--speed-factor", "2", "--no-gcs", "--signing-key", KEY.hex(), api_remote_port=client_port) as sitl:
        api = sitl.api_link()  # not signing yet
        try:
            api.wait_for_vehicle(timeout_s=5.0)  # signed HEARTBEATs still parse for a client without the key
            with pytest.raises(CommandTimeout):  # dropped by the vehicle: no ACK at all
                api.run_command(commands.arm(), ack_timeout_s=0.5, retries=0, timeout_s=2.0)
            api.link.enable_signing(KEY, link_id=3)
            api.run_command(commands.arm())
            assert api.wait_until(lambda: api.status is not None and api.status.armed, 2.0)
        finally:
            api.close()
