"""The bench's attackers: paced fuzz senders and datagram floods, each in its own process.

Every worker sends raw datagrams from its own ephemeral loopback socket (never the observer's,
so the vehicle's first-sender peer stays the observer) and returns what it actually sent:
counts per fuzz category (:mod:`mavlink_bridge.fuzz`), distinct message ids, and the achieved
rate, measured as datagrams handed to the kernel per wall second. A flood's datagrams are small:
valid HEARTBEATs from a foreign system and valid-CRC setpoints with a bad thrust (the vehicle must
parse, route and refuse them), frames with a bad CRC (each one distinct, as an attacker would make
them to grow per-reason tables), random short junk, and the 3-byte ``FD FF 00`` head (issue 12
item 4: on a parser that keeps state across datagrams it swallows the next 255+ bytes). Senders
run at ``nice`` 10 by default (:data:`SENDER_NICENESS`), so the vehicle is not simply starved of CPU.

Pacing: datagram *i* is due at ``t0 + i / rate``; a worker that is ahead sleeps, one that falls
behind sends as fast as it can (so "achieved" below the target means the sender, or the CPU it
shares with the vehicle, could not keep up).
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import random
import socket
import time
from collections import Counter
from collections.abc import Callable, Sequence
from typing import Any

from mavlink_bridge.fuzz import STUCK_HEAD, FuzzGenerator
from mavlink_bridge.mavlink import mavlink2, new_codec

_CHUNK = 64
# Attackers run at a lower CPU priority: on a real link they are on another computer, and on a
# 2-core machine a full-priority sender would measure CPU starvation instead of the vehicle.
SENDER_NICENESS = 10


def _paced_sender(port: int, niceness: int) -> tuple[socket.socket, Callable[[bytes], bool]]:
    if niceness > 0:
        os.nice(niceness)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
    addr = ("127.0.0.1", port)

    def send(data: bytes) -> bool:
        try:
            sock.sendto(data, addr)
            return True
        except OSError:  # ENOBUFS / ECONNREFUSED from a vanished vehicle: counted, not fatal
            return False

    return sock, send


def _pace(t0: float, sent: int, rate_per_s: float) -> None:
    ahead = t0 + sent / rate_per_s - time.monotonic()
    if ahead > 0:
        time.sleep(ahead)


def fuzz_worker(seed: int, port: int, count: int, rate_per_s: float, key_hex: str | None, niceness: int,
                stop: Any, results: Any) -> None:  # fmt: skip
    """Send ``count`` fuzz inputs to ``port`` at ``rate_per_s`` (until ``stop``); put the tallies on ``results``."""
    gen = FuzzGenerator(seed, signing_key=bytes.fromhex(key_hex) if key_hex else None)
    sock, send = _paced_sender(port, niceness)
    categories: Counter[str] = Counter()
    ids: set[int] = set()
    errors = 0
    t0 = time.monotonic()
    done = 0
    while done < count and not stop.is_set():
        batch = gen.batch(min(_CHUNK, count - done))
        for fi in batch:
            if not send(fi.data):
                errors += 1
            categories[fi.category] += 1
            ids.add(fi.msg_id)
        done += len(batch)
        _pace(t0, done, rate_per_s)
    wall = time.monotonic() - t0
    sock.close()
    results.put({"port": port, "sent": done, "send_errors": errors, "wall_s": wall, "categories": dict(categories),
                 "msg_ids": sorted(i for i in ids if i >= 0), "t0": t0, "t1": t0 + wall})  # fmt: skip


FLOOD_KINDS = ("mixed", "valid", "junk")


def flood_datagrams(seed: int, count: int = 4096, kind: str = "mixed") -> list[bytes]:
    """A pool of small flood datagrams (see the module docstring).

    ``valid``: HEARTBEATs from system 200 and SET_ATTITUDE_TARGETs for us with a thrust outside
    [0, 1] (parsed, routed, rejected, counted: the expensive path). ``junk``: bad-CRC frames, each
    distinct, random 1-24 byte junk and a few ``FD FF 00`` heads. ``mixed``: 70 % valid, 30 % junk.
    """
    if kind not in FLOOD_KINDS:
        raise ValueError(f"flood kind must be one of {', '.join(FLOOD_KINDS)}, got {kind!r}")
    rng = random.Random(seed)
    foreign = new_codec(200, 1)
    ours = new_codec(1, 191)
    bad = FuzzGenerator(seed + 1, weights={"bad_crc_extra": 1.0}, msg_ids=[0, 20, 21, 76, 82])
    heartbeat = mavlink2.MAVLink_heartbeat_message(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
    pool: list[bytes] = []
    share_valid = {"mixed": 0.7, "valid": 1.0, "junk": 0.0}[kind]
    for _ in range(count):
        if rng.random() < share_valid:
            if rng.random() < 0.6:
                pool.append(heartbeat.pack(foreign))
            else:
                thrust = rng.choice((math.nan, math.inf, 2.0, -1.0, 1e30))
                msg = mavlink2.MAVLink_set_attitude_target_message(rng.getrandbits(32), 1, 1, 0, [1.0, 0.0, 0.0, 0.0],
                                                                   0.0, 0.0, 0.0, thrust)  # fmt: skip
                pool.append(msg.pack(ours))
            continue
        r = rng.random()
        if r < 0.6:
            pool.append(bad.next().data)
        elif r < 0.93:
            pool.append(rng.randbytes(rng.randint(1, 24)))
        else:
            pool.append(STUCK_HEAD)
    return pool


def flood_worker(seed: int, port: int, rate_per_s: float, duration_s: float, kind: str, niceness: int,
                 stop: Any, results: Any) -> None:  # fmt: skip
    """Flood ``port`` at ``rate_per_s`` for ``duration_s`` (or until ``stop``); put sent/achieved on ``results``."""
    pool = flood_datagrams(seed, kind=kind)
    sock, send = _paced_sender(port, niceness)
    sent = errors = 0
    t0 = time.monotonic()
    end = t0 + duration_s
    n = len(pool)
    while time.monotonic() < end and not stop.is_set():
        for _ in range(_CHUNK):
            if not send(pool[sent % n]):
                errors += 1
            sent += 1
        _pace(t0, sent, rate_per_s)
    wall = time.monotonic() - t0
    sock.close()
    results.put({"port": port, "sent": sent, "send_errors": errors, "wall_s": wall, "rate_per_s": sent / wall,
                 "t0": t0, "t1": t0 + wall})  # fmt: skip


class Workers:
    """Worker processes ``target(*args, stop, results)``, one per arg tuple, started at once."""

    def __init__(self, target: Callable[..., None], arg_lists: Sequence[tuple[Any, ...]]) -> None:
        ctx = mp.get_context("spawn")
        self._queue: Any = ctx.Queue()
        self._stop = ctx.Event()
        self._procs = [ctx.Process(target=target, args=(*args, self._stop, self._queue), daemon=True)
                       for args in arg_lists]  # fmt: skip
        for p in self._procs:
            p.start()

    def stop(self) -> None:
        """Ask every worker to finish now (they still report what they sent)."""
        self._stop.set()

    def collect(self, timeout_s: float, grace_s: float = 15.0) -> list[Any]:
        """Each worker's result, waiting at most timeout_s in all; a missing one is left out.

        At the deadline the workers still running are asked to stop and get ``grace_s`` to report
        what they sent, so a fuzz run paced slower than planned on a loaded machine keeps its counts;
        only then is a worker killed.
        """
        out: list[Any] = []
        deadline = time.monotonic() + timeout_s
        stopped = False
        while len(out) < len(self._procs):
            if time.monotonic() >= deadline:
                if stopped:
                    break
                self._stop.set()
                stopped = True
                deadline = time.monotonic() + grace_s
            try:
                out.append(self._queue.get(timeout=0.5))
            except Exception:  # queue.Empty: still running, or a worker died without reporting
                if not any(p.is_alive() for p in self._procs) and self._queue.empty():
                    break
        for p in self._procs:
            p.join(max(0.1, deadline - time.monotonic()))
            if p.is_alive():
                p.kill()
                p.join(5.0)
        return out


def run_workers(target: Callable[..., None], arg_lists: Sequence[tuple[Any, ...]], timeout_s: float) -> list[Any]:
    """Run the workers to completion (bounded wait) and return their results."""
    return Workers(target, arg_lists).collect(timeout_s)


__all__ = ["FLOOD_KINDS", "Workers", "flood_datagrams", "flood_worker", "fuzz_worker", "run_workers"]
