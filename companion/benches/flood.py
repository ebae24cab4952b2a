"""Flood bench: plant-sitl under a UDP datagram flood on one port, measured from outside (issue 12).

The vehicle runs as a process in real time with both links (API 100 Hz ATTITUDE, GCS 50 Hz, PX4's
ONBOARD and NORMAL profiles). A listener on each link announces itself with a HEARTBEAT (so each
port answers it, not the flooder), then ``flooders`` processes (``python -m companion.benches.flood
flooder``) send small datagrams at the vehicle's API or GCS port, each printing the rate it reached.
Measured over the flood window: ATTITUDE rate on each link (mean, worst one-second window, longest
gap), the physics real-time factor (``time_boot_ms`` advance over wall time) and the vehicle's CPU
share. Optionally a ``companion fly`` over the API link runs during the flood; its exit code is
reported. Flooding the API port while flying over it needs ``--warmup`` long enough for the
companion to speak first: the vehicle's ports answer their first sender (PX4's rule), so a flooder
heard first becomes the API peer (issue 12, hole 7).

Usage::

    python -m companion.benches.flood [--port api|gcs|both] [--seconds S] [--rate R] [--flooders N]
        [--payload heartbeat|junk|fd-ff-00] [--fly [--lockstep]]
    python -m companion.benches.flood flooder --port P --seconds S [--rate R] [--payload NAME]
    python -m companion.benches.flood cost          # us per datagram to receive and reject, per payload
    python -m companion.benches.flood rss [FRAMES]   # RSS growth over FRAMES distinct bad frames, in process

A ``--rate`` of 0 sends as fast as the flooder can. Goal (issue 12): at 50 000 datagrams/s, physics at
real time, ATTITUDE >= 45 Hz on the other link and >= 40 Hz on the flooded one.
"""

from __future__ import annotations

import argparse
import itertools
import math
import resource
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from companion.benches.proc_stats import cpu_time_s
from companion.runtime.sitl_process import SitlProcess, start_sitl
from mavlink_bridge.link import PeerPolicy, UdpLink
from mavlink_bridge.mavlink import mavlink2 as M
from mavlink_bridge.mavlink import new_codec

FLOODER_BATCH = 256
SHORT_MISSION = """
[mission]
name = "flood_short"
takeoff = "px4"
takeoff_altitude_m = 1.0
prime_s = 1.0
hold_s = 0.5

[[segment]]
controller = "mpc"
duration_s = 3.0
[segment.trajectory]
name = "circle"
radius_m = 0.5
angular_speed_rad_s = 0.8
"""


def flood_payload(name: str) -> bytes:
    """The datagram a flooder repeats: a valid GCS HEARTBEAT (parsed in full), junk, or issue 12's FD FF 00."""
    if name == "heartbeat":
        return bytes(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(new_codec(250, 190)))
    if name == "junk":
        return b"\x00" * 16
    if name == "fd-ff-00":
        return b"\xfd\xff\x00"
    raise ValueError(f"unknown flood payload {name!r} (heartbeat, junk, fd-ff-00)")


def flood(port: int, seconds: float, rate_hz: float, payload: bytes, sockets: int = 4) -> tuple[int, float]:
    """Send payload to 127.0.0.1:port for `seconds` (at rate_hz, or as fast as possible if 0); (sent, elapsed)."""
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(max(1, sockets))]
    addr = ("127.0.0.1", port)
    sent = 0
    t0 = time.monotonic()
    end = t0 + seconds
    try:
        while True:
            now = time.monotonic()
            if now >= end:
                break
            if rate_hz > 0:
                ahead_s = sent / rate_hz - (now - t0)
                if ahead_s > 0:
                    time.sleep(min(ahead_s, end - now))
                    continue
            for i in range(FLOODER_BATCH):
                try:
                    socks[i % len(socks)].sendto(payload, addr)
                except OSError:  # ENOBUFS / ECONNREFUSED while the receiver is away: keep going
                    continue
                sent += 1
    finally:
        for s in socks:
            s.close()
    return sent, time.monotonic() - t0


@dataclass
class LinkRate:
    """ATTITUDE arrivals on one link during the flood window."""

    name: str
    arrivals_s: list[float] = field(default_factory=list)
    boot_ms: list[int] = field(default_factory=list)

    def mean_hz(self, t0: float, t1: float) -> float:
        """ATTITUDE per second over [t0, t1)."""
        return sum(1 for t in self.arrivals_s if t0 <= t < t1) / max(1e-9, t1 - t0)

    def worst_window_hz(self, t0: float, t1: float) -> float:
        """Fewest ATTITUDE in any whole one-second window of [t0, t1)."""
        windows = int(t1 - t0)
        if windows < 1:
            return self.mean_hz(t0, t1)
        return float(min(sum(1 for t in self.arrivals_s if t0 + k <= t < t0 + k + 1) for k in range(windows)))

    def max_gap_s(self, t0: float, t1: float) -> float:
        """Longest time without an ATTITUDE in [t0, t1)."""
        inside = [t0, *(t for t in self.arrivals_s if t0 <= t < t1), t1]
        return max(b - a for a, b in itertools.pairwise(inside))

    def real_time_factor(self, t0: float, t1: float) -> float:
        """Simulated time (ATTITUDE time_boot_ms) over wall time in [t0, t1)."""
        pairs = [(t, b) for t, b in zip(self.arrivals_s, self.boot_ms, strict=True) if t0 <= t < t1]
        if len(pairs) < 2:
            return 0.0
        return (pairs[-1][1] - pairs[0][1]) / 1000.0 / max(1e-9, pairs[-1][0] - pairs[0][0])


@dataclass
class FloodResult:
    """One flood run."""

    port: str
    payload: str
    flood_rate_hz: float
    rates: dict[str, LinkRate]
    t0: float
    t1: float
    fly_exit: int | None = None
    vehicle_cpu: float = math.nan  # CPU seconds of the vehicle process per wall second in the window

    def line(self) -> str:
        """The result as one printed line."""
        parts = [f"flood {self.port} port {self.payload} at {self.flood_rate_hz:,.0f} datagrams/s:"]
        for name, r in self.rates.items():
            t0, t1 = self.t0, self.t1
            parts.append(
                f"{name} ATTITUDE mean {r.mean_hz(t0, t1):.1f} Hz, worst 1 s {r.worst_window_hz(t0, t1):.0f} Hz, "
                f"max gap {r.max_gap_s(t0, t1) * 1e3:.0f} ms, RTF {r.real_time_factor(t0, t1):.3f};"
            )
        parts.append(f"vehicle CPU {self.vehicle_cpu * 100:.0f} %;")
        if self.fly_exit is not None:
            parts.append(f"companion fly exit {self.fly_exit}")
        return " ".join(parts)


def _listener(bind_port: int, vehicle_port: int, timeout_s: float = 20.0) -> UdpLink:
    """A link on the port the vehicle sends to; once the vehicle is heard, one HEARTBEAT makes us its peer.

    The vehicle's ports answer the first sender (PX4's rule): announcing before the vehicle is up would
    be lost, and the flooder would become the peer of the flooded port.
    """
    link = UdpLink(system_id=255, component_id=190, bind=("127.0.0.1", bind_port),
                   remote=("127.0.0.1", vehicle_port), peer_policy=PeerPolicy.FIXED)
    if link.recv(timeout_s) is None:
        link.close()
        raise RuntimeError(f"no telemetry from the vehicle on UDP {bind_port} within {timeout_s} s")
    link.send(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    return link


def _start_flooders(port: int, seconds: float, rate_hz: float, payload: str, n: int) -> list[subprocess.Popen[str]]:
    args = [sys.executable, "-m", "companion.benches.flood", "flooder", "--port", str(port), "--seconds", str(seconds),
            "--rate", str(rate_hz / n if rate_hz > 0 else 0), "--payload", payload]
    return [subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(n)]


def _flooder_rate(procs: list[subprocess.Popen[str]], timeout_s: float) -> float:
    total = 0.0
    for p in procs:
        try:
            out, err = p.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            p.kill()
            out, err = p.communicate()
        for word in out.split():
            if word.startswith("rate="):
                total += float(word[5:])
        if p.returncode not in (0, None) and err:
            print(f"flooder: {err.strip()}", file=sys.stderr)
    return total


def run_flood(
    port: str = "gcs", *, seconds: float = 3.0, rate_hz: float = 50_000.0, flooders: int = 1,
    payload: str = "heartbeat", warmup_s: float = 1.5, fly: bool = False, lockstep: bool = False,
) -> FloodResult:
    """Start plant-sitl, listen on both links, flood one port, and measure (see the module docstring).

    ``lockstep`` (with ``fly``): the vehicle and the companion run in lockstep, so the real-time
    factor is the lockstep pace, not 1.
    """
    flood_payload(payload)  # a bad name fails before anything starts
    if lockstep and not fly:
        raise ValueError("a lockstep vehicle only runs with a companion: use fly=True")
    with start_sitl(lockstep=lockstep, gcs=True, params={"SIM_SEED": 1}) as sitl:
        assert sitl.gcs_port is not None and sitl.gcs_remote_port is not None
        api_remote = int(sitl.companion_url.rsplit(":", 1)[1])
        links = {"gcs": _listener(sitl.gcs_remote_port, sitl.gcs_port)}
        if not fly:
            links["api"] = _listener(api_remote, sitl.api_port)
        rates = {name: LinkRate(name) for name in links}
        try:
            return _measure(sitl, links, rates, port, seconds, rate_hz, flooders, payload, warmup_s, fly, lockstep)
        finally:
            for link in links.values():
                link.close()


def _measure(
    sitl: SitlProcess, links: dict[str, UdpLink], rates: dict[str, LinkRate], port: str, seconds: float,
    rate_hz: float, flooders: int, payload: str, warmup_s: float, fly: bool, lockstep: bool,
) -> FloodResult:
    fly_proc = None
    mission_dir = tempfile.TemporaryDirectory(prefix="bench-flood-")
    if fly:
        mission = Path(mission_dir.name) / "flood_short.toml"
        mission.write_text(SHORT_MISSION)
        fly_proc = subprocess.Popen([sys.executable, "-m", "companion", "fly", "--mission", str(mission),
                                     "--connect", sitl.companion_url, "--vehicle-timeout", "20",
                                     *(["--lockstep"] if lockstep else [])],
                                    stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    _read_until(links, rates, time.monotonic() + warmup_s)
    by_name: dict[str, list[int]] = {"gcs": [sitl.gcs_port or 0], "api": [sitl.api_port],
                                     "both": [sitl.api_port, sitl.gcs_port or 0]}
    targets = by_name[port]
    share_hz = rate_hz / len(targets)
    procs = [p for target in targets for p in _start_flooders(target, seconds, share_hz, payload, flooders)]
    t0 = time.monotonic() + 0.2  # the flooders' start-up
    t1 = t0 + seconds - 0.2
    _read_until(links, rates, t0)
    cpu0 = _cpu_s(sitl.process.pid)
    _read_until(links, rates, t1)
    vehicle_cpu = (_cpu_s(sitl.process.pid) - cpu0) / max(1e-9, t1 - t0)
    achieved = _flooder_rate(procs, seconds + 10.0)
    fly_exit = None
    if fly_proc is not None:
        deadline = time.monotonic() + 60.0
        while fly_proc.poll() is None and time.monotonic() < deadline:
            _read_until(links, rates, time.monotonic() + 0.2)
        if fly_proc.poll() is None:
            fly_proc.kill()
        _, err = fly_proc.communicate()
        fly_exit = fly_proc.returncode
        if fly_exit != 0:
            print(f"companion fly: {err.strip()[-500:]}", file=sys.stderr)
    mission_dir.cleanup()
    return FloodResult(port, payload, achieved, rates, t0, t1, fly_exit, vehicle_cpu)


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process, NaN where unknown."""
    seconds = cpu_time_s(pid)
    return math.nan if seconds is None else seconds


def _read_until(links: dict[str, UdpLink], rates: dict[str, LinkRate], end: float) -> None:
    while (now := time.monotonic()) < end:
        for name, link in links.items():
            msg = link.recv(0.0)
            while msg is not None:
                if msg.get_type() == "ATTITUDE":
                    rates[name].arrivals_s.append(time.monotonic())
                    rates[name].boot_ms.append(int(msg.time_boot_ms))
                msg = link.recv(0.0)
        time.sleep(min(0.002, max(0.0, end - now)))


def distinct_bad_frames(n: int) -> Iterator[bytes]:
    """Yield n MAVLink 2 frames that each give pymavlink a different error text (message id and CRC vary)."""
    ids = sorted(M.mavlink_map)
    for i in range(n):
        msg_id = ids[i % len(ids)]
        crc = (i // len(ids)) & 0xFFFF
        header = bytes([0xFD, 0, 0, 0, 0, 1, 191]) + msg_id.to_bytes(3, "little")  # empty payload
        yield header + crc.to_bytes(2, "little")


def rss_kb() -> int:
    """Resident memory of this process (Linux /proc/self/statm), KiB."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() // 1024


def rss_growth(frames: int) -> tuple[int, int]:
    """(RSS growth KiB, number of bad-reason keys) after `frames` distinct bad frames into one UDP link's ingest."""
    link = UdpLink(system_id=1, component_id=1, bind=("127.0.0.1", 0))
    try:
        for data in distinct_bad_frames(20_000):  # warm up allocator pools
            link._ingest(data)
        before = rss_kb()
        for data in distinct_bad_frames(frames):
            link._ingest(data)
        return rss_kb() - before, len(link.stats.bad_reasons)
    finally:
        link.close()


def ingest_cost_us(payload: str, n: int = 20_000) -> float:
    """Microseconds per datagram to receive (recvmsg) and accept or reject `payload` on a UdpLink."""
    data = flood_payload(payload)
    link = UdpLink(system_id=1, component_id=1, bind=("127.0.0.1", 0))
    out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        total_s = 0.0
        for _ in range(n // 500):
            for _ in range(500):  # fits the socket buffer
                out.sendto(data, ("127.0.0.1", link.local_port))
            t = time.perf_counter()
            link.recv_some(500, 1 << 30)
            total_s += time.perf_counter() - t
        return total_s / (n // 500 * 500) * 1e6
    finally:
        out.close()
        link.close()


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m companion.benches.flood``: print the measurement (or run one flooder)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["flooder"]:
        p = argparse.ArgumentParser(prog="bench_flood flooder")
        p.add_argument("--port", type=int, required=True)
        p.add_argument("--seconds", type=float, default=3.0)
        p.add_argument("--rate", type=float, default=0.0)
        p.add_argument("--payload", default="heartbeat")
        a = p.parse_args(argv[1:])
        sent, elapsed = flood(a.port, a.seconds, a.rate, flood_payload(a.payload))
        print(f"flooder: sent={sent} elapsed={elapsed:.3f} rate={sent / max(1e-9, elapsed):.0f}", flush=True)
        return 0
    if argv[:1] == ["cost"]:
        for name in ("junk", "fd-ff-00", "heartbeat"):
            print(f"ingest cost {name}: {ingest_cost_us(name):.1f} us/datagram")
        return 0
    if argv[:1] == ["rss"]:
        frames = int(argv[1]) if len(argv) > 1 else 1_000_000
        t = time.perf_counter()
        growth_kb, keys = rss_growth(frames)
        print(f"RSS growth over {frames:,} distinct bad frames: {growth_kb / 1024:.2f} MiB, {keys} counter keys, "
              f"{(time.perf_counter() - t) / frames * 1e6:.1f} us/frame")
        return 0
    p = argparse.ArgumentParser(prog="bench_flood", description=__doc__.split("\n\n")[0])
    p.add_argument("--port", choices=("api", "gcs", "both"), default="gcs")
    p.add_argument("--seconds", type=float, default=5.0)
    p.add_argument("--rate", type=float, default=50_000.0, help="datagrams/s in total (0: as fast as possible)")
    p.add_argument("--flooders", type=int, default=1, help="flooder processes per flooded port")
    p.add_argument("--payload", default="heartbeat", choices=("heartbeat", "junk", "fd-ff-00"))
    p.add_argument("--fly", action="store_true", help="fly a short mission over the API link during the flood")
    p.add_argument("--lockstep", action="store_true", help="with --fly: vehicle and companion in lockstep")
    p.add_argument("--warmup", type=float, default=1.5, help="seconds before the flood starts")
    a = p.parse_args(argv)
    result = run_flood(a.port, seconds=a.seconds, rate_hz=a.rate, flooders=a.flooders, payload=a.payload, fly=a.fly,
                       lockstep=a.lockstep, warmup_s=a.warmup)
    print(result.line())
    return 0 if math.isfinite(result.flood_rate_hz) else 1


if __name__ == "__main__":
    sys.exit(main())
