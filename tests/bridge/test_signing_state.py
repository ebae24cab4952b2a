"""The vehicle-wide MAVLink 2 signing state (mavlink_bridge/signing.py): the spec's timestamp rules.

A model-based property test checks every accept/refuse decision against the rules of
mavlink.io message_signing (per (link id, system, component) stream strictly increasing, a new
stream at most one minute behind the local timestamp) plus the restart floor; the rest pins the
local timestamp (never behind the wall clock, never back), the key file (PX4 .secret layout,
mode 0600, persisted timestamp) and that one state shared by two links refuses a frame replayed
from one link to the other through pymavlink's real parser.
"""

from __future__ import annotations

import hashlib
import stat
import struct
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mavlink_bridge.link import MemoryLink
from mavlink_bridge.mavlink import mavlink2 as M
from mavlink_bridge.signing import (
    NEW_STREAM_WINDOW,
    TICKS_PER_S,
    UNSIGNED_ALLOWLIST,
    SigningKeyError,
    SigningState,
    parse_key_hex,
    read_key_file,
    wall_clock_timestamp,
    write_key_file,
)

KEY = bytes(range(1, 33))
WRONG = bytes(range(50, 82))
NOW_S = 1_766_500_000.0  # a fixed wall clock (Dec 2025)
NOW = wall_clock_timestamp(NOW_S)


def frame(key: bytes, link_id: int, timestamp: int, body: bytes = b"\xfd\x09\x01\x00\x00payload") -> bytes:
    """Something with a MAVLink 2 signature trailer: body + link id + 48-bit timestamp + signature."""
    signed_part = body + bytes([link_id]) + struct.pack("<Q", timestamp)[:6]
    return signed_part + hashlib.sha256(key + signed_part).digest()[:6]


def state(**kw: object) -> SigningState:
    return SigningState(KEY, clock=lambda: NOW_S, **kw)  # type: ignore[arg-type]


stream_st = st.tuples(st.integers(0, 2), st.sampled_from([1, 255]), st.sampled_from([1, 191]))
offset_st = st.integers(-90 * TICKS_PER_S, 90 * TICKS_PER_S)


@settings(max_examples=200, deadline=None)
@given(
    events=st.lists(st.tuples(stream_st, offset_st, st.booleans()), min_size=1, max_size=40),
    floor_offset=st.integers(-120 * TICKS_PER_S, 0),
)
def test_every_decision_follows_the_spec_rules(
    events: list[tuple[tuple[int, int, int], int, bool]], floor_offset: int
) -> None:
    s = state(initial_timestamp=NOW + floor_offset)
    last: dict[tuple[int, int, int], int] = {}
    local = max(NOW, NOW + floor_offset)
    for (link_id, sysid, compid), offset, good_key in events:
        ts = NOW + offset
        expected = good_key and (
            ts > last[(link_id, sysid, compid)]
            if (link_id, sysid, compid) in last
            else ts > NOW + floor_offset and ts + NEW_STREAM_WINDOW >= local
        )
        before = (dict(s.streams), s.timestamp)
        assert s.check(frame(KEY if good_key else WRONG, link_id, ts), sysid, compid) == expected
        if expected:
            last[(link_id, sysid, compid)] = ts
            local = max(local, ts)
        else:
            assert (dict(s.streams), s.timestamp) == before  # a refused frame changes nothing
        assert s.streams == last and s.timestamp == local


def test_a_70_s_old_new_stream_is_refused_and_a_30_s_old_one_accepted() -> None:
    s = state()
    assert not s.check(frame(KEY, 0, NOW - 70 * TICKS_PER_S), 255, 190)
    assert s.check(frame(KEY, 1, NOW - 30 * TICKS_PER_S), 255, 190)
    assert s.rejected["stale new stream"] == 1 and s.accepted == 1


def test_a_forged_future_frame_does_not_block_the_stream() -> None:
    s = state()
    assert not s.check(frame(WRONG, 0, NOW + 10**9), 255, 190)
    assert s.check(frame(KEY, 0, NOW + 5), 255, 190)


def test_the_local_timestamp_follows_the_wall_clock_and_never_goes_back() -> None:
    wall = [NOW_S]
    s = SigningState(KEY, clock=lambda: wall[0])
    t0 = s.timestamp
    assert t0 == NOW
    wall[0] += 70.0  # pymavlink's per-link timestamp stayed at t0 + frames sent: the 70 s hole
    assert s.timestamp == NOW + 70 * TICKS_PER_S
    wall[0] -= 3600.0  # the clock stepped back
    assert s.timestamp == NOW + 70 * TICKS_PER_S
    s.advance(s.timestamp + 1)  # what pymavlink's `timestamp += 1` does per frame sent
    assert s.timestamp == NOW + 70 * TICKS_PER_S + 1


def test_one_state_on_two_links_refuses_a_frame_replayed_on_the_other_link() -> None:
    """Hole 1 at the link level: the GCS link's frame, replayed on the API link."""
    shared = SigningState(KEY)
    vehicle_api, api_client = MemoryLink.pair((1, 1), (1, 191))
    vehicle_gcs, gcs_client = MemoryLink.pair((1, 1), (255, 190))
    for link_id, link in enumerate((vehicle_api, vehicle_gcs)):
        link.attach_signing(shared, link_id=link_id, allow_unsigned=lambda i: i in UNSIGNED_ALLOWLIST)
    gcs_client.enable_signing(KEY)
    disarm = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196, 0, 0, 0, 0, 0)
    data = bytes(disarm.pack(gcs_client.codec))
    gcs_client.send_bytes(data)
    assert [m.get_type() for m in vehicle_gcs.recv_all()] == ["COMMAND_LONG"]
    api_client.send_bytes(data)  # recorded on the GCS link, replayed to the API port
    assert vehicle_api.recv_all() == []
    assert shared.rejected["replay"] == 1
    # Control: two links with their own state each (the old behaviour) take the replay.
    api2, api2_client = MemoryLink.pair((1, 1), (1, 191))
    api2.enable_signing(KEY)
    api2_client.send_bytes(data)
    assert [m.get_type() for m in api2.recv_all()] == ["COMMAND_LONG"]


def test_a_key_change_and_a_zero_key_apply_to_every_link_at_once() -> None:
    shared = SigningState(None)
    vehicle, client = MemoryLink.pair((1, 1), (1, 191))
    vehicle.attach_signing(shared, allow_unsigned=lambda i: i in UNSIGNED_ALLOWLIST)
    ping = M.MAVLink_ping_message(1, 2, 0, 0)
    client.send(ping)
    assert len(vehicle.recv_all()) == 1  # no key: signing off
    shared.set_key(KEY)
    client.send(ping)
    assert vehicle.recv_all() == [] and vehicle.stats.rx_bad == 1
    vehicle.send(ping)
    assert client.recv_all()[0].get_msgbuf()[2] & 0x01  # we sign now
    shared.set_key(bytes(32))
    assert not shared.enabled
    client.send(ping)
    assert len(vehicle.recv_all()) == 1


# Key file --------------------------------------------------------------------------------------
def test_key_file_round_trip_mode_0600_and_timestamp_persisted(tmp_path: Path) -> None:
    path = tmp_path / "secret"
    s = SigningState(KEY, key_file=path, clock=lambda: NOW_S)
    assert s.check(frame(KEY, 0, NOW + 500), 255, 190)
    assert s.save()
    assert stat.S_IMODE(path.stat().st_mode) == 0o600 and path.stat().st_size == 40
    key, timestamp = read_key_file(path)
    assert key == KEY and timestamp == NOW + 500
    again = SigningState.from_key_file(path)
    assert again.key == KEY and again.timestamp >= NOW + 500
    # After the restart nothing signed up to the saved timestamp is accepted, even on a new stream
    # and within the spec's one-minute window; later frames are.
    assert not again.check(frame(KEY, 2, NOW + 400), 255, 190)
    assert again.rejected["before restart"] == 1
    assert again.check(frame(KEY, 2, max(again.timestamp, NOW + 501) + 1), 255, 190)


def test_key_file_formats(tmp_path: Path) -> None:
    raw, text, px4 = tmp_path / "raw", tmp_path / "hex", tmp_path / "px4"
    raw.write_bytes(KEY)
    text.write_text(KEY.hex() + "\n")
    write_key_file(px4, KEY, 1234)
    assert read_key_file(raw) == (KEY, 0) and read_key_file(text) == (KEY, 0) and read_key_file(px4) == (KEY, 1234)


@pytest.mark.parametrize(
    ("content", "message"),
    [(b"\x01" * 33, "33 bytes"), (b"zz" * 32, "not hexadecimal"), (b"ab" * 31, "64 hex digits"), (b"", "0 bytes")],
)
def test_bad_key_files_are_named_errors(tmp_path: Path, content: bytes, message: str) -> None:
    path = tmp_path / "key"
    path.write_bytes(content)
    with pytest.raises(SigningKeyError, match=message) as info:
        read_key_file(path)
    assert str(path) in str(info.value)


def test_missing_key_file(tmp_path: Path) -> None:
    with pytest.raises(SigningKeyError, match="does not exist"):
        read_key_file(tmp_path / "nope")
    fresh = SigningState.from_key_file(tmp_path / "nope", missing_ok=True)
    assert not fresh.enabled and not fresh.save()  # nothing written until a key is set
    assert not (tmp_path / "nope").exists()
    with pytest.raises(SigningKeyError, match="directory"):
        SigningState.from_key_file(tmp_path / "no" / "dir", missing_ok=True)


@given(st.binary(min_size=0, max_size=40))
def test_parse_key_hex_accepts_exactly_32_bytes(data: bytes) -> None:
    if len(data) == 32:
        assert parse_key_hex(data.hex()) == data
    else:
        with pytest.raises(SigningKeyError, match="64 hex digits"):
            parse_key_hex(data.hex())


def test_allowlist_is_heartbeat_and_radio_status() -> None:
    assert {M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_RADIO_STATUS} == UNSIGNED_ALLOWLIST


def test_enable_signing_refuses_a_zero_key() -> None:
    link, _ = MemoryLink.pair((1, 1), (2, 1))
    with pytest.raises(ValueError, match="all-zero"):
        link.enable_signing(bytes(32))
