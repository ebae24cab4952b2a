"""MAVLink FTP as PX4's ``mavlink_ftp.cpp`` answers it: unit tests of the server, then real clients over UDP.

The process tests drive ``plant-sitl`` with raw FILE_TRANSFER_PROTOCOL opcodes (pymavlink through mavlink_bridge,
as MAVProxy's ftp module sends them) and with MAVSDK's Ftp plugin: the capability bit is advertised, ArduPilot's
``@PARAM/param.pck`` that MAVProxy/QGC try first is NAKed FileNotFound at once (so they fall back to the parameter
protocol without a time-out), and ``/fs/microsd/params.txt`` can be listed and read.
"""

from __future__ import annotations

import struct
import time
from pathlib import Path
from typing import Any

import pytest
from conftest import start_sitl
from px4_clients import RawGcs
from test_mavsdk_acceptance import MavsdkPilot, mavsdk_port, wait_for

from mavlink_bridge.mavlink import mavlink2
from mavlink_bridge.types import Address
from plant_sitl.parameters.param_defaults import default_table
from plant_sitl.server import mavlink_ftp as ftp
from plant_sitl.server.mavlink_ftp import FtpPayload, FtpServer, crc32_px4, vehicle_files

M = mavlink2
OWN = Address(1, 1)
GCS = (255, 190)


class _Msg:
    """A FILE_TRANSFER_PROTOCOL as received (the fields the server reads)."""

    def __init__(self, payload: list[int], target: tuple[int, int] = (1, 1)) -> None:
        self.target_system, self.target_component = target
        self.payload = payload

    def get_srcSystem(self) -> int:  # pymavlink names
        return GCS[0]

    def get_srcComponent(self) -> int:
        return GCS[1]


def _request(server: FtpServer, opcode: int, seq: int = 1, *, data: bytes = b"", offset: int = 0,
             session: int = 0) -> list[FtpPayload]:
    msg = _Msg(FtpPayload(seq, session, opcode, 0, offset, data).encode())
    replies = server.handle(msg)
    assert all(r.target_system == GCS[0] and r.target_component == GCS[1] for r in replies)
    out = [FtpPayload.decode(r.payload) for r in replies]
    assert all(p is not None for p in out)
    return [p for p in out if p is not None]


@pytest.fixture
def server() -> FtpServer:
    return FtpServer(OWN, vehicle_files(default_table(), OWN))


def test_absent_file_like_ardupilot_param_pck_is_nak_file_not_found(server: FtpServer) -> None:
    (reply,) = _request(server, ftp.OPEN_RO, 7, data=b"@PARAM/param.pck\0")
    assert (reply.opcode, reply.req_opcode, reply.seq, reply.data) == (ftp.NAK, ftp.OPEN_RO, 8, bytes([10]))


def test_list_open_read_and_burst_give_the_whole_file(server: FtpServer) -> None:
    (root,) = _request(server, ftp.LIST, 1, data=b"/")
    assert root.opcode == ftp.ACK and root.data.split(b"\0")[:-1] == [b"Dfs"]
    (sd,) = _request(server, ftp.LIST, 2, data=b"/fs/microsd")
    name, size_text = sd.data.rstrip(b"\0").decode().split("\t")
    assert name == "Fparams.txt" and int(size_text) > 1000
    (eof,) = _request(server, ftp.LIST, 3, data=b"/fs/microsd", offset=1)
    assert eof.opcode == ftp.NAK and eof.data == bytes([ftp.ERR_EOF])
    (opened,) = _request(server, ftp.OPEN_RO, 4, data=b"/fs/microsd/params.txt")
    size = struct.unpack("<I", opened.data)[0]
    assert opened.opcode == ftp.ACK and size == int(size_text)
    content, seq = b"", 5
    while True:
        (chunk,) = _request(server, ftp.READ, seq, offset=len(content))
        seq += 1
        if chunk.opcode == ftp.NAK:
            assert chunk.data == bytes([ftp.ERR_EOF])
            break
        assert chunk.offset == len(content) and len(chunk.data) <= ftp.DATA_MAX
        content += chunk.data
    assert len(content) == size and b"\tMIS_TAKEOFF_ALT\t2.5\t9" in content
    burst = _request(server, ftp.BURST, seq)
    assert b"".join(p.data for p in burst[:-1]) == content and burst[-1].data == bytes([ftp.ERR_EOF])
    assert [p.seq for p in burst] == list(range(seq + 1, seq + 1 + len(burst)))
    (crc,) = _request(server, ftp.CRC32, 100, data=b"/fs/microsd/params.txt")
    assert struct.unpack("<I", crc.data)[0] == crc32_px4(content)
    (done,) = _request(server, ftp.TERMINATE, 101)
    assert done.opcode == ftp.ACK
    (no_session,) = _request(server, ftp.READ, 102)
    assert no_session.data == bytes([ftp.ERR_INVALID_SESSION])


def test_one_session_read_only_tree_and_bad_requests(server: FtpServer) -> None:
    assert _request(server, ftp.OPEN_RO, 1, data=b"/fs/microsd/params.txt")[0].opcode == ftp.ACK
    (busy,) = _request(server, ftp.OPEN_RO, 2, data=b"/fs/microsd/params.txt")
    assert busy.data == bytes([ftp.ERR_NO_SESSIONS])
    (rofs,) = _request(server, ftp.CREATE, 3, data=b"/fs/microsd/new.txt")
    assert rofs.data[0] == ftp.ERR_FAIL_ERRNO and rofs.data[1] == 30  # EROFS
    (unknown,) = _request(server, 99, 4)
    assert unknown.data == bytes([ftp.ERR_UNKNOWN_COMMAND])
    (missing_dir,) = _request(server, ftp.LIST, 5, data=b"/nope")
    assert missing_dir.data == bytes([ftp.ERR_FILE_NOT_FOUND])
    raw = FtpPayload(6, 0, ftp.READ).encode()
    raw[4] = 250  # size field beyond 239
    (oversize,) = [FtpPayload.decode(m.payload) for m in server.handle(_Msg(raw))]
    assert oversize is not None and oversize.data == bytes([ftp.ERR_INVALID_SIZE])
    assert server.handle(_Msg(FtpPayload(7, 0, ftp.NONE).encode(), target=(2, 1))) == []  # not for us
    assert server.handle(_Msg([1, 2, 3])) == [] and server.stats.dropped == 1  # shorter than the header


def test_a_resent_request_gets_the_same_reply_without_running_again(server: FtpServer) -> None:
    (first,) = _request(server, ftp.OPEN_RO, 10, data=b"/fs/microsd/params.txt")
    (again,) = _request(server, ftp.OPEN_RO, 10, data=b"/fs/microsd/params.txt")  # our ACK was lost
    assert again == first and server.stats.resent == 1  # not NoSessionsAvailable


def test_crc32_is_px4_crc32part() -> None:
    assert crc32_px4(b"") == 0
    assert crc32_px4(b"123456789") == 0x2DFD2D88  # reflected 0xEDB88320, seed 0, no final xor


# Over UDP --------------------------------------------------------------------------------------
def _ftp(gcs: RawGcs, opcode: int, seq: int, data: bytes = b"", offset: int = 0) -> FtpPayload:
    since = time.monotonic()
    gcs.send(M.MAVLink_file_transfer_protocol_message(0, 1, 1, FtpPayload(seq, 0, opcode, 0, offset, data).encode()))

    def replies() -> list[Any]:
        decoded = [FtpPayload.decode(m.payload) for m in gcs.of_type("FILE_TRANSFER_PROTOCOL", since)]
        return [p for p in decoded if p is not None and p.seq == seq + 1]

    gcs.wait(lambda: bool(replies()), 1.0, f"FTP reply to opcode {opcode}")
    return replies()[0]


def test_mavproxy_style_ftp_client_over_udp() -> None:
    with start_sitl("--seed", "20") as sitl:
        gcs = RawGcs(sitl)
        try:
            gcs.wait(lambda: bool(gcs.of_type("HEARTBEAT")), 5.0, "HEARTBEAT")
            assert gcs.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == 0
            gcs.wait(lambda: bool(gcs.of_type("AUTOPILOT_VERSION")), 2.0, "AUTOPILOT_VERSION")
            assert gcs.of_type("AUTOPILOT_VERSION")[0].capabilities & M.MAV_PROTOCOL_CAPABILITY_FTP
            t0 = time.monotonic()
            nak = _ftp(gcs, ftp.OPEN_RO, 1, b"@PARAM/param.pck?withdefaults=1\0")
            assert nak.opcode == ftp.NAK and nak.data == bytes([ftp.ERR_FILE_NOT_FOUND])
            assert time.monotonic() - t0 < 1.0  # an answer, not a time-out
            listing = _ftp(gcs, ftp.LIST, 3, b"/fs/microsd\0")
            assert listing.data.startswith(b"Fparams.txt\t")
            size = struct.unpack("<I", _ftp(gcs, ftp.OPEN_RO, 5, b"/fs/microsd/params.txt\0").data)[0]
            first = _ftp(gcs, ftp.READ, 7)
            assert size > 1000 and first.opcode == ftp.ACK and first.data.startswith(b"# Onboard parameters")
            assert _ftp(gcs, ftp.TERMINATE, 9).opcode == ftp.ACK
        finally:
            gcs.close()


def test_mavsdk_ftp_plugin_lists_and_downloads(tmp_path: Path) -> None:
    from mavsdk.plugins.ftp import FilesystemEntry, Ftp, FtpResult

    port = mavsdk_port()
    with start_sitl("--seed", "21", api_remote_port=port):
        pilot = MavsdkPilot(port)
        client = Ftp(pilot.system)
        try:
            entries = client.list_directory("/fs/microsd").entries
            kinds = [(e.name, e.entry_type, e.size_bytes > 1000) for e in entries]
            assert kinds == [("params.txt", FilesystemEntry.EntryType.FILE, True)], kinds
            results: list[Any] = []
            client.download_async("/fs/microsd/params.txt", str(tmp_path), True, lambda r, p, _: results.append(r))
            wait_for(lambda: any(r != FtpResult.NEXT for r in results), 10.0, "the MAVSDK download")
            assert results[-1] == FtpResult.SUCCESS, results
            text = (tmp_path / "params.txt").read_text()
            assert "\tMIS_TAKEOFF_ALT\t" in text and text.startswith("# Onboard parameters")
        finally:
            client.destroy()
            pilot.close()
