"""Start ``plant-sitl`` as a separate process on free loopback ports (demo, bench, HIL tests).

The companion never imports the plant: it runs ``python -m plant_sitl`` exactly as a user
would run PX4 SITL, and talks to it over UDP. The process is always stopped on exit
(SIGTERM, then SIGKILL), and its stderr is kept for error messages.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from mavlink_bridge import resources


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that is free right now."""
    return free_udp_ports(1)[0]


def free_udp_ports(count: int) -> list[int]:
    """``count`` distinct free UDP ports on 127.0.0.1 (all held while picking, so none repeats)."""
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(count)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        return [int(s.getsockname()[1]) for s in socks]
    finally:
        for s in socks:
            s.close()


@dataclass
class SitlProcess:
    """A running plant-sitl and the URL a companion uses to reach it."""

    process: subprocess.Popen[bytes]
    companion_url: str
    api_port: int
    gcs_port: int | None
    gcs_remote_port: int | None
    stderr_path: Path

    def stderr_text(self) -> str:
        """What the vehicle printed on stderr so far."""
        try:
            return self.stderr_path.read_text(errors="replace")
        except OSError:
            return ""

    def peak_rss_mb(self) -> float:
        """Peak resident memory of the vehicle process (Linux VmHWM), NaN if unknown."""
        try:
            for line in Path(f"/proc/{self.process.pid}/status").read_text().splitlines():
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
        except (OSError, ValueError, IndexError):
            pass
        return float("nan")

    def kill(self) -> None:
        """Stop the vehicle (SIGKILL)."""
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait(timeout=5)

    def stop(self, timeout_s: float = 5.0) -> int:
        """SIGTERM, then SIGKILL after timeout_s; returns the exit code."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=timeout_s)
        return int(self.process.returncode)


@contextlib.contextmanager
def start_sitl(
    *,
    lockstep: bool = True,
    airframe: str = "px4_sih_quad",
    params: Mapping[str, float | int | str] | None = None,
    log_path: Path | None = None,
    extra_args: Sequence[str] = (),
    gcs: bool = False,
    speed_factor: float = 1.0,
) -> Iterator[SitlProcess]:
    """Run plant-sitl on free 127.0.0.1 ports for the duration of the block."""
    companion_port, api_port, gcs_pick, gcs_remote_pick = free_udp_ports(4)
    args = [
        sys.executable,
        "-m",
        "plant_sitl",
        "--airframe",
        airframe,
        "--api-bind",
        f"127.0.0.1:{api_port}",
        "--api-remote",
        f"127.0.0.1:{companion_port}",
        "--speed-factor",
        str(speed_factor),
    ]
    gcs_port = gcs_remote = None
    if gcs:
        gcs_port, gcs_remote = gcs_pick, gcs_remote_pick
        args += ["--gcs-bind", f"127.0.0.1:{gcs_port}", "--gcs-remote", f"127.0.0.1:{gcs_remote}"]
    else:
        args.append("--no-gcs")
    if lockstep:
        args.append("--lockstep")
    for name, value in (params or {}).items():
        args += ["--param", f"{name}={value}"]
    if log_path is not None:
        args += ["--log", str(log_path)]
    args += list(extra_args)
    err = tempfile.NamedTemporaryFile(prefix="plant-sitl-", suffix=".stderr", delete=False)
    # the plant reads its airframes from the same configs folder as the companion (an override included)
    env = dict(os.environ, PYTHONUNBUFFERED="1", **{resources.ENV_VAR: str(resources.configs_dir())})
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=err, env=env)
    sitl = SitlProcess(proc, f"udpin://127.0.0.1:{companion_port}", api_port, gcs_port, gcs_remote, Path(err.name))
    try:
        time.sleep(0)  # the companion's wait_for_vehicle bounds the start-up wait
        yield sitl
    finally:
        sitl.stop()
        err.close()
        with contextlib.suppress(OSError):
            os.unlink(err.name)


__all__ = ["SitlProcess", "free_udp_port", "free_udp_ports", "start_sitl"]
