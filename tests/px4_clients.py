"""Independent clients for the PX4-behaviour tests: a raw GCS recorder (pymavlink through mavlink_bridge).

:class:`RawGcs` binds the SITL's GCS remote port as QGC/MAVProxy would (255/190), sends a 1 Hz GCS HEARTBEAT
(PX4 counts it for the data-link-loss failsafe) unless told not to, and records every message with its wall
time from a background thread. Every wait is bounded.
"""

from __future__ import annotations

import selectors
import subprocess
import threading
import time
from collections.abc import Callable
from typing import Any

from conftest import GCS_CLIENT, SitlProcess

from mavlink_bridge.link import PeerPolicy, UdpLink, wait_any
from mavlink_bridge.mavlink import mavlink2

M = mavlink2


class RawGcs:
    """Records everything the vehicle sends on its GCS link; sends our HEARTBEAT at 1 Hz while ``heartbeat``."""

    def __init__(self, sitl: SitlProcess, *, heartbeat: bool = True) -> None:
        self.link = UdpLink(
            system_id=GCS_CLIENT[0],
            component_id=GCS_CLIENT[1],
            bind=("127.0.0.1", sitl.gcs_remote_port),
            remote=("127.0.0.1", sitl.gcs_port),
            peer_policy=PeerPolicy.FIXED,
        )
        self.heartbeat = heartbeat
        self.messages: list[tuple[float, Any]] = []
        self.last_heartbeat_sent: float | None = None  # wall time of our latest HEARTBEAT
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="raw-gcs", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        next_hb = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if self.heartbeat and now >= next_hb:
                self.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0,
                                                      M.MAV_STATE_ACTIVE, 3))
                self.last_heartbeat_sent = now
                next_hb = now + 1.0
            msgs = self.link.recv_all()
            if msgs:
                with self._lock:
                    self.messages.extend((now, m) for m in msgs)
            wait_any([self.link], 0.01)

    def send(self, msg: Any) -> None:
        with self._lock:
            self.link.send(msg)

    def of_type(self, kind: str, since: float = 0.0) -> list[Any]:
        """Messages of one type received at or after wall time ``since``."""
        with self._lock:
            return [m for t, m in self.messages if t >= since and m.get_type() == kind]

    def first_time(self, kind: str, predicate: Callable[[Any], bool]) -> float | None:
        """Wall time of the first message of a type that satisfies predicate, or None."""
        with self._lock:
            return next((t for t, m in self.messages if m.get_type() == kind and predicate(m)), None)

    def texts(self) -> list[str]:
        """STATUSTEXT texts so far."""
        return [str(m.text) for m in self.of_type("STATUSTEXT")]

    def wait(self, predicate: Callable[[], bool], timeout_s: float, what: str) -> None:
        """Wait (bounded) until predicate holds; fail naming what did not happen."""
        deadline = time.monotonic() + timeout_s
        while not predicate():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
            time.sleep(0.02)  # the vehicle is a real-time subprocess: wall time is inherent here

    def command(self, command: int, *params: float, timeout_s: float = 3.0) -> int:
        """COMMAND_LONG to 1/1; returns the MAV_RESULT of its ACK (waits bounded, resends every 0.5 s)."""
        p = [*params, *([0.0] * (7 - len(params)))]
        since = time.monotonic()
        deadline = since + timeout_s
        while time.monotonic() < deadline:
            self.send(M.MAVLink_command_long_message(1, 1, command, 0, *p))
            until = time.monotonic() + 0.5
            while time.monotonic() < until:
                acks = [a for a in self.of_type("COMMAND_ACK", since) if a.command == command]
                if acks:
                    return int(acks[0].result)
                time.sleep(0.02)
        raise AssertionError(f"no COMMAND_ACK for command {command} within {timeout_s} s")

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self.link.close()



def read_line(proc: subprocess.Popen[str], timeout_s: float, who: str = "client") -> str:
    """The next stdout line of a client subprocess, or a note saying none came within ``timeout_s`` (bounded)."""
    assert proc.stdout is not None
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    try:
        if not sel.select(timeout_s):
            return f"<nothing from the {who} in {timeout_s} s>"
        return proc.stdout.readline().strip()
    finally:
        sel.close()

__all__ = ["RawGcs", "read_line"]
