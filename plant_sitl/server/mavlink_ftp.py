"""MAVLink FTP (FILE_TRANSFER_PROTOCOL, id 110): the read side of PX4's ``mavlink_ftp.cpp`` over a virtual tree.

Payload (MAVLink FTP spec): seq u16, session u8, opcode u8, size u8, req_opcode u8, burst_complete u8, padding u8,
offset u32, data[239]. Every reply has seq = request seq + 1, ``req_opcode`` = the request's opcode and opcode ACK
(128) or NAK (129, data[0] = error, data[1] = errno for FailErrno). As PX4:

* target_system/target_component ours or 0, else ignored; the reply goes to the sender, target_component included.
* A resent request (seq + 1 == the last reply's seq, for replies of at most 4 data bytes) gets the last reply again.
* ListDirectory: entries "F<name><TAB><size>" / "D<name>", NUL-separated, as many as fit; ``offset`` skips entries;
  an offset past the end gives NAK EOF; an absent directory NAK FileNotFound.
* OpenFileRO: one session (0); a second open gives NoSessionsAvailable; the reply holds the size (u32). An absent
  file, e.g. ArduPilot's ``@PARAM/param.pck`` that MAVProxy/QGC try first, gives NAK FileNotFound at once
  (PX4 maps ENOENT to kErrFileNotFound), so they fall back to the parameter protocol without a time-out.
* ReadFile: up to 239 bytes at ``offset`` (session 0 open, else InvalidSession; past the end, EOF).
  BurstReadFile: the chunks from ``offset`` to the end, then NAK EOF. CalcFileCRC32: PX4 ``crc32part`` (seed 0).
* TerminateSession / ResetSessions close the session.

Served tree (read only, generated when opened): ``/fs/microsd/params.txt``, the parameters in QGroundControl's
parameter-file format (``sysid compid name value type``). Writing opcodes (Create/Write/Remove/Rename/Truncate/
Create and Remove directory, OpenFileWO) get NAK FailErrno EROFS: this SITL has no writable storage (PX4 writes
its SD card). Bad or short payloads never raise: they are NAKed (InvalidDataSize) or counted and dropped.
"""

from __future__ import annotations

import errno
import struct
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from mavlink_bridge.mavlink import mavlink2
from mavlink_bridge.types import Address
from plant_sitl.parameters.params import ParameterTable

_M = mavlink2
DATA_MAX = 239
_HEADER = struct.Struct("<HBBBBBBI")  # seq, session, opcode, size, req_opcode, burst_complete, padding, offset
# Opcodes.
NONE, TERMINATE, RESET, LIST, OPEN_RO, READ = 0, 1, 2, 3, 4, 5
CREATE, WRITE, REMOVE, MKDIR, RMDIR, OPEN_WO, TRUNCATE, RENAME, CRC32, BURST = 6, 7, 8, 9, 10, 11, 12, 13, 14, 15
ACK, NAK = 128, 129
_WRITERS = frozenset({CREATE, WRITE, REMOVE, MKDIR, RMDIR, OPEN_WO, TRUNCATE, RENAME})
# NAK errors.
ERR_FAIL, ERR_FAIL_ERRNO, ERR_INVALID_SIZE, ERR_INVALID_SESSION, ERR_NO_SESSIONS = 1, 2, 3, 4, 5
ERR_EOF, ERR_UNKNOWN_COMMAND, ERR_FILE_EXISTS, ERR_FILE_PROTECTED, ERR_FILE_NOT_FOUND = 6, 7, 8, 9, 10


@dataclass(frozen=True, slots=True)
class FtpPayload:
    """One FTP payload (request or reply)."""

    seq: int
    session: int
    opcode: int
    req_opcode: int = 0
    offset: int = 0
    data: bytes = b""
    burst_complete: int = 0
    oversize: bool = False  # the size field exceeded DATA_MAX

    def encode(self) -> list[int]:
        """The 251-byte FILE_TRANSFER_PROTOCOL payload."""
        head = _HEADER.pack(self.seq & 0xFFFF, self.session, self.opcode, len(self.data), self.req_opcode,
                            self.burst_complete, 0, self.offset & 0xFFFFFFFF)
        raw = head + self.data[:DATA_MAX]
        return list(raw + bytes(251 - len(raw)))

    @classmethod
    def decode(cls, payload: Any) -> FtpPayload | None:
        """Parse a received payload (list of ints or bytes); None if it is shorter than the header."""
        raw = bytes(payload)
        if len(raw) < _HEADER.size:
            return None
        seq, session, opcode, size, req, burst, _, offset = _HEADER.unpack_from(raw)
        data = raw[_HEADER.size : _HEADER.size + min(size, DATA_MAX)]
        return cls(seq, session, opcode, req, offset, data, burst, size > DATA_MAX)


def crc32_px4(data: bytes) -> int:
    """PX4 ``crc32part(data, len, 0)``: reflected 0xEDB88320, seed 0, no final inversion."""
    crc = 0
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ (0xEDB88320 if crc & 1 else 0)
    return crc


@dataclass(slots=True)
class FtpStats:
    """Counters of served and refused FTP requests."""

    requests: int = 0
    naks: dict[int, int] = field(default_factory=dict)
    dropped: int = 0
    resent: int = 0


class FtpServer:
    """Answers FILE_TRANSFER_PROTOCOL requests over a read-only virtual tree of generated files.

    Args:
        own: Our system/component id.
        files: Path -> callable producing the file's bytes (called when the file is opened, listed or CRC'd).
    """

    def __init__(self, own: Address, files: Mapping[str, Callable[[], bytes]]) -> None:
        self.own = own
        self.files = dict(files)
        self.stats = FtpStats()
        self._open: bytes | None = None
        self._last_reply: FtpPayload | None = None

    def handle(self, msg: Any) -> list[Any]:
        """FILE_TRANSFER_PROTOCOL in, replies out (to the sender); never raises on input."""
        try:
            if int(msg.target_system) not in (0, self.own.system_id) or int(msg.target_component) not in (
                0, self.own.component_id):
                return []
            request = FtpPayload.decode(msg.payload)
            sender = Address(int(msg.get_srcSystem()), int(msg.get_srcComponent()))
        except (AttributeError, TypeError, ValueError, struct.error):
            self.stats.dropped += 1
            return []
        if request is None:
            self.stats.dropped += 1
            return []
        self.stats.requests += 1
        last = self._last_reply
        if last is not None and (request.seq + 1) & 0xFFFF == last.seq:
            self.stats.resent += 1
            return [self._message(last, sender)]
        replies = self._serve(request)
        self._last_reply = replies[-1] if len(replies) == 1 and len(replies[0].data) <= 4 else None
        return [self._message(r, sender) for r in replies]

    # Requests ------------------------------------------------------------------------------------
    def _serve(self, r: FtpPayload) -> list[FtpPayload]:
        op = r.opcode
        if r.oversize:
            return [self._nak(r, ERR_INVALID_SIZE)]
        if op == NONE:
            return [self._ack(r)]
        if op in (TERMINATE, RESET):
            if op == TERMINATE and (r.session != 0 or self._open is None):
                return [self._nak(r, ERR_INVALID_SESSION)]
            self._open = None
            return [self._ack(r)]
        if op == LIST:
            return [self._list(r)]
        if op == OPEN_RO:
            return [self._open_ro(r)]
        if op == READ:
            return [self._read(r)]
        if op == BURST:
            return self._burst(r)
        if op == CRC32:
            content = self._content(r)
            if content is None:
                return [self._nak(r, ERR_FILE_NOT_FOUND)]
            return [self._ack(r, struct.pack("<I", crc32_px4(content)))]
        if op in _WRITERS:
            return [self._nak(r, ERR_FAIL_ERRNO, errno.EROFS)]
        return [self._nak(r, ERR_UNKNOWN_COMMAND)]

    def _list(self, r: FtpPayload) -> FtpPayload:
        path = _path(r.data)
        entries = self._entries(path)
        if entries is None:
            return self._nak(r, ERR_FILE_NOT_FOUND)
        out = bytearray()
        for entry in entries[r.offset :]:
            text = entry.encode()
            if len(out) + len(text) + 1 > DATA_MAX:
                break
            out += text + b"\0"
        if r.offset and not out:
            return self._nak(r, ERR_EOF)
        return self._ack(r, bytes(out))

    def _open_ro(self, r: FtpPayload) -> FtpPayload:
        if self._open is not None:
            return self._nak(r, ERR_NO_SESSIONS)
        content = self._content(r)
        if content is None:
            return self._nak(r, ERR_FILE_NOT_FOUND)
        self._open = content
        return self._ack(r, struct.pack("<I", len(content)), session=0)

    def _read(self, r: FtpPayload) -> FtpPayload:
        if r.session != 0 or self._open is None:
            return self._nak(r, ERR_INVALID_SESSION)
        if r.offset >= len(self._open):
            return self._nak(r, ERR_EOF)
        return self._ack(r, self._open[r.offset : r.offset + DATA_MAX])

    def _burst(self, r: FtpPayload) -> list[FtpPayload]:
        if r.session != 0 or self._open is None:
            return [self._nak(r, ERR_INVALID_SESSION)]
        out: list[FtpPayload] = []
        offset, seq = r.offset, r.seq + 1
        while offset < len(self._open):
            chunk = self._open[offset : offset + DATA_MAX]
            out.append(FtpPayload(seq & 0xFFFF, 0, ACK, BURST, offset, chunk))
            offset, seq = offset + len(chunk), seq + 1
        out.append(FtpPayload(seq & 0xFFFF, 0, NAK, BURST, offset, bytes([ERR_EOF])))
        return out

    # Tree ------------------------------------------------------------------------------------------
    def _content(self, r: FtpPayload) -> bytes | None:
        maker = self.files.get(_normal(_path(r.data)))
        return None if maker is None else maker()

    def _entries(self, path: str) -> list[str] | None:
        """Directory entries under ``path`` (sorted), or None if it is not a directory of the tree."""
        base = _normal(path).rstrip("/") + "/"
        names: dict[str, str] = {}
        for file_path, maker in sorted(self.files.items()):
            if file_path.startswith(base):
                head, _, tail = file_path[len(base) :].partition("/")
                names.setdefault(head, f"D{head}" if tail else f"F{head}\t{len(maker())}")
        if not names and base != "/":
            return None
        return [names[k] for k in sorted(names)]

    def _ack(self, r: FtpPayload, data: bytes = b"", session: int | None = None) -> FtpPayload:
        return FtpPayload((r.seq + 1) & 0xFFFF, r.session if session is None else session, ACK, r.opcode, r.offset,
                          data)

    def _nak(self, r: FtpPayload, error: int, err_no: int | None = None) -> FtpPayload:
        self.stats.naks[error] = self.stats.naks.get(error, 0) + 1
        data = bytes([error]) if err_no is None else bytes([error, err_no])
        return FtpPayload((r.seq + 1) & 0xFFFF, r.session, NAK, r.opcode, r.offset, data)

    def _message(self, p: FtpPayload, to: Address) -> Any:
        return _M.MAVLink_file_transfer_protocol_message(0, to.system_id, to.component_id, p.encode())


def _path(data: bytes) -> str:
    return data.split(b"\0", 1)[0].decode("utf-8", "replace")


def _normal(path: str) -> str:
    return "/" + path.strip().lstrip("/")


def vehicle_files(params: ParameterTable, own: Address) -> dict[str, Callable[[], bytes]]:
    """The tree this SITL serves: ``/fs/microsd/params.txt`` (current values, generated on each open)."""

    def params_txt() -> bytes:
        types = {name: int(params.spec(name).type) for name in params.names()}
        return qgc_param_file(own.system_id, own.component_id, dict(params.items()), types)

    return {"/fs/microsd/params.txt": params_txt}


def qgc_param_file(system_id: int, component_id: int, values: Mapping[str, Any], types: Mapping[str, int]) -> bytes:
    """QGroundControl's parameter file: header comments, then ``sysid compid name value type`` per line."""
    lines = [f"# Onboard parameters for Vehicle {system_id}", "#", "# Vehicle-Id Component-Id Name Value Type"]
    for name in sorted(values):
        lines.append(f"{system_id}\t{component_id}\t{name}\t{values[name]}\t{types[name]}")
    return ("\n".join(lines) + "\n").encode()


__all__ = ["DATA_MAX", "FtpPayload", "FtpServer", "FtpStats", "crc32_px4", "qgc_param_file", "vehicle_files"]
