"""The vehicle under test: a ``plant-sitl`` process, watched for crashes, exceptions and memory.

Started with :func:`companion.runtime.sitl_process.start_sitl` (real time, API and GCS links on free
loopback ports, optionally ``--signing-key``). While it runs a thread samples its resident
memory (``VmRSS`` in ``/proc/PID/status``). A crash is the process exiting before the bench
stops it; exceptions are the tracebacks in its stderr (the vehicle logs every handler exception
with ``log.exception("error handling ...")`` and counts it as ``handler_error``, which it does
not publish over MAVLink, so stderr is where the bench sees it).
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from companion.benches.proc_stats import cpu_time_s, vm_rss_kb
from companion.runtime.sitl_process import SitlProcess, start_sitl


def udp_socket_drops(port: int) -> int | None:
    """Datagrams the kernel dropped for the 127.0.0.1 UDP socket bound on ``port`` (receive buffer full)."""
    try:
        lines = Path("/proc/net/udp").read_text().splitlines()[1:]
    except OSError:
        return None
    for line in lines:
        cols = line.split()
        if len(cols) > 12 and cols[1].upper() == f"0100007F:{port:04X}":
            return int(cols[12])
    return None


@dataclass
class WatchedVehicle:
    """A running vehicle, its ports and what the watcher saw."""

    sitl: SitlProcess
    api_remote_port: int
    rss_kb: list[tuple[float, int]] = field(default_factory=list)
    cpu_s: list[tuple[float, float]] = field(default_factory=list)
    exit_code: int | None = None  # set if it exited on its own (a crash)
    exit_time: float | None = None

    @property
    def pid(self) -> int:
        """Process id of the vehicle."""
        return int(self.sitl.process.pid)

    def sample_now(self) -> float:
        """Take an RSS and CPU sample now (phase boundaries); returns its time."""
        now = time.monotonic()
        kb, cpu = vm_rss_kb(self.pid), cpu_time_s(self.pid)
        if kb is not None:
            self.rss_kb.append((now, kb))
        if cpu is not None:
            self.cpu_s.append((now, cpu))
        return now

    def rss_between(self, t0: float, t1: float) -> dict[str, Any]:
        """RSS at the first and last sample in [t0, t1] and its growth (take samples at both ends)."""
        inside = [kb for t, kb in sorted(self.rss_kb) if t0 <= t <= t1]
        start = inside[0] if inside else None
        end = inside[-1] if inside else None
        growth = end - start if start is not None and end is not None else None
        return {"rss_start_kb": start, "rss_end_kb": end, "rss_growth_kb": growth,
                "rss_max_kb": max(inside) if inside else None}  # fmt: skip

    def cpu_between(self, t0: float, t1: float) -> float | None:
        """Vehicle CPU use in [t0, t1] as a fraction of one core (from the nearest samples)."""
        pts = [(t, c) for t, c in self.cpu_s if t0 - 1.5 <= t <= t1 + 1.5]
        if len(pts) < 2 or pts[-1][0] - pts[0][0] <= 0:
            return None
        return (pts[-1][1] - pts[0][1]) / (pts[-1][0] - pts[0][0])

    def kernel_drops(self) -> dict[str, int | None]:
        """Kernel receive drops so far on the vehicle's API and GCS sockets."""
        gcs = self.sitl.gcs_port
        return {"api": udp_socket_drops(self.sitl.api_port), "gcs": udp_socket_drops(gcs) if gcs else None}

    def health(self) -> dict[str, Any]:
        """Crash and exception counts so far."""
        err = self.sitl.stderr_text()
        return {
            "crashed": self.exit_code is not None,
            "exit_code": self.exit_code,
            "kernel_drops": self.kernel_drops(),
            "load_average_1min": os.getloadavg()[0],
            "tracebacks": err.count("Traceback (most recent call last)"),
            "handler_errors": err.count("error handling"),
            "stderr_tail": err[-2000:],
        }


@contextlib.contextmanager
def watched_vehicle(
    *, signing_key: bytes | None = None, params: Mapping[str, float | int | str] | None = None,
    sample_period_s: float = 1.0,
) -> Iterator[WatchedVehicle]:
    """Run a real-time vehicle with a GCS link for the block, sampling its RSS."""
    extra = ["--signing-key", signing_key.hex()] if signing_key is not None else []
    with start_sitl(lockstep=False, gcs=True, params=params, extra_args=extra) as sitl:
        port = int(sitl.companion_url.rsplit(":", 1)[1])
        vehicle = WatchedVehicle(sitl, port)
        stop = threading.Event()

        def sample() -> None:
            while not stop.is_set():
                kb = vm_rss_kb(vehicle.pid)
                code = sitl.process.poll()
                if code is not None:
                    vehicle.exit_code, vehicle.exit_time = code, time.monotonic()
                    return
                cpu = cpu_time_s(vehicle.pid)
                now = time.monotonic()
                if kb is not None:
                    vehicle.rss_kb.append((now, kb))
                if cpu is not None:
                    vehicle.cpu_s.append((now, cpu))
                stop.wait(sample_period_s)

        thread = threading.Thread(target=sample, name="rss-sampler", daemon=True)
        thread.start()
        try:
            yield vehicle
        finally:
            stop.set()
            thread.join(5.0)
            if vehicle.exit_code is None and sitl.process.poll() is not None:
                vehicle.exit_code = sitl.process.returncode


__all__ = ["WatchedVehicle", "cpu_time_s", "udp_socket_drops", "vm_rss_kb", "watched_vehicle"]
