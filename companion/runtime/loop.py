"""The companion's main loop: one controller tick per period, in lockstep or in real time.

Lockstep (:mod:`mavlink_bridge.lockstep`): wait for the vehicle's step request at time t,
tick, publish the setpoint, grant ``t + period``. Deterministic and as fast as the two
processes allow. No request for ``link_timeout_s`` means the vehicle is gone.

Real time: ticks are triggered by the vehicle's attitude telemetry (ATTITUDE_QUATERNION,
50 Hz on PX4's onboard link) so the setpoint leaves as soon as fresh state is in, with a
timer fallback at 1.5 periods. The controller's time is the vehicle's clock from telemetry.
A tick slower than its period is a deadline miss; k misses (or controller exceptions) in a row
stop the stream (:class:`mavlink_bridge.streamer.SetpointStreamer`) so PX4's offboard-loss
failsafe takes over — the companion never resends a stale setpoint.
"""

from __future__ import annotations

import logging
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from companion.runtime.flight import Flight, Phase, TickInfo
from mavlink_bridge.link import AdaptiveSpin, wait_any
from mavlink_bridge.streamer import SetpointStreamer
from mavlink_bridge.vehicle_link import VehicleLink

log = logging.getLogger(__name__)

TRIGGER_MESSAGE = "ATTITUDE_QUATERNION"
# A lockstep vehicle sends a step request every control period while running and re-sends it every
# 0.25 s while waiting (plant_sitl.server.runner); half a second without one means it is gone, which
# keeps link-loss detection under a second of wall time.
LOCKSTEP_LINK_TIMEOUT_S = 0.5
# Lockstep: poll for the vehicle's step request this long before sleeping in select.
LOCKSTEP_SPIN_S = 0.002


@dataclass(slots=True)
class LoopStats:
    """What the loop measured."""

    ticks: int = 0
    setpoints_sent: int = 0
    deadline_misses: int = 0
    wall_time_s: float = 0.0
    sim_time_s: float = 0.0
    tick_time_s: list[float] = field(default_factory=list)
    latency_s: list[float] = field(default_factory=list)
    stream_stopped: str | None = None
    link_lost: str | None = None
    encode_s: float = 0.0  # in-process seconds in the link's pack() / parse_buffer() over the flight
    decode_s: float = 0.0

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall second."""
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else math.nan


ProgressFn = Callable[[Flight, float], None]


def run_lockstep(
    vehicle: VehicleLink,
    flight: Flight,
    *,
    rate_hz: float = 50.0,
    link_timeout_s: float = LOCKSTEP_LINK_TIMEOUT_S,
    progress: ProgressFn | None = None,
    max_time_s: float = 3600.0,
    spin_s: float = LOCKSTEP_SPIN_S,
) -> LoopStats:
    """Fly ``flight`` against a lockstep SITL.

    ``spin_s``: poll for the step request this long before sleeping (the vehicle answers a
    grant within its chunk time; both processes then use a core each while flying). The
    budget backs off by itself when the vehicle answers slower (:class:`AdaptiveSpin`).
    """
    period = 1.0 / rate_hz
    stats = LoopStats()
    streamer = vehicle.make_streamer()
    spin = AdaptiveSpin(spin_s)
    wall0 = time.perf_counter()
    t0: float | None = None
    while not flight.done:
        request = vehicle.wait_for_step(link_timeout_s, spin=spin)
        if request is None:
            stats.link_lost = f"no lockstep step request from {vehicle.url} for {link_timeout_s:.1f} s: vehicle lost"
            flight.abort(stats.link_lost)
            break
        t = request.time_s
        t0 = t if t0 is None else t0
        start = time.perf_counter()
        with vehicle.link.batched():  # setpoint, commands and the grant in one datagram
            info = flight.tick(t)
            if info.setpoint is not None:
                streamer.tick_ok()
            _publish(streamer, info, t, stats)
            stats.tick_time_s.append(time.perf_counter() - start)
            vehicle.lockstep.grant(t + period)
        _count_tick(stats, flight, t, t0, max_time_s, progress)
    return _finish(stats, streamer, vehicle, wall0)


def run_realtime(
    vehicle: VehicleLink,
    flight: Flight,
    *,
    rate_hz: float = 50.0,
    max_consecutive_failures: int = 3,
    progress: ProgressFn | None = None,
    max_time_s: float = 3600.0,
    busy_poll: bool = True,
) -> LoopStats:
    """Fly ``flight`` in real time, ticking on fresh attitude telemetry.

    ``busy_poll``: poll the socket instead of sleeping in select (``sched_yield`` between
    polls), at the cost of one core. A process woken from select by the datagram pays the
    wake-up and cold caches; measured on this 2-core VM, telemetry-to-setpoint latency p50 /
    p99 was 1.0 / 3.8 ms sleeping, 1.0-1.8 / 3.0-3.8 ms polling only the last 3-8 ms before the
    expected telemetry, and 0.69 / 1.5 ms polling all the time. False sleeps (no CPU cost).
    """
    period = 1.0 / rate_hz
    stats = LoopStats()
    streamer = vehicle.make_streamer(max_consecutive_failures=max_consecutive_failures)
    wall0 = time.perf_counter()
    last_tick = -math.inf
    seen = vehicle.telemetry.count(TRIGGER_MESSAGE)
    t0: float | None = None
    links = [vehicle.link]
    while not flight.done:
        now = time.perf_counter()
        timeout = max(0.0, min(period * 0.5, last_tick + 1.5 * period - now))
        wait_any(links, timeout, spin_s=timeout if busy_poll else 0.0)
        woke = time.perf_counter()
        vehicle.poll()
        count = vehicle.telemetry.count(TRIGGER_MESSAGE)
        fresh = count != seen
        if not ((fresh and woke - last_tick >= 0.8 * period) or woke - last_tick >= 1.5 * period):
            continue
        seen = count
        last_tick = woke
        tel = vehicle.telemetry  # a clock jump (spoofed or stray sample) is not the time (telemetry_guard)
        t = flight.guard.vehicle_time(tel.vehicle_time_s, woke, tel.vehicle_reboots)
        if t is None:
            t = woke - wall0
        t0 = t if t0 is None else t0
        info = flight.tick(t)
        computed = time.perf_counter()
        if computed - woke > period:
            stats.deadline_misses += 1
            streamer.tick_failed(f"tick took {1e3 * (computed - woke):.1f} ms > {1e3 * period:.1f} ms period")
        elif info.setpoint is not None:
            streamer.tick_ok()
        sent = _publish(streamer, info, t, stats)
        done = time.perf_counter()
        stats.tick_time_s.append(done - woke)
        if sent and fresh:
            stats.latency_s.append(done - woke)
        _count_tick(stats, flight, t, t0, max_time_s, progress)
    return _finish(stats, streamer, vehicle, wall0)


def _count_tick(
    stats: LoopStats, flight: Flight, t: float, t0: float, max_time_s: float, progress: ProgressFn | None
) -> None:
    """After a tick: count it, report progress, abort a mission that ran past ``max_time_s``."""
    stats.ticks += 1
    stats.sim_time_s = t - t0
    if progress is not None:
        progress(flight, t)
    if t - t0 > max_time_s:
        flight.abort(f"mission exceeded {max_time_s:.0f} s", t)


def _finish(stats: LoopStats, streamer: SetpointStreamer, vehicle: VehicleLink, wall0: float) -> LoopStats:
    """The loop's closing figures: wall time, why the stream stopped, the link's codec time."""
    stats.wall_time_s = time.perf_counter() - wall0
    stats.stream_stopped = streamer.stop_reason if streamer.stopped else None
    stats.encode_s, stats.decode_s = vehicle.link.stats.encode_s, vehicle.link.stats.decode_s
    return stats


def _publish(streamer: SetpointStreamer, info: TickInfo, t: float, stats: LoopStats) -> bool:
    if info.setpoint is None:
        return False
    ok = streamer.publish(info.setpoint, int(t * 1000))
    if ok:
        stats.setpoints_sent += 1
    return ok


class ProgressBar:
    """A one-line progress bar on stderr (only when it is a terminal, or when forced)."""

    def __init__(self, total_s: float, *, enabled: bool | None = None, width: int = 30) -> None:
        self.total_s = max(total_s, 1e-6)
        self.width = width
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self._last_draw = 0.0
        self._phase: Phase | None = None

    def __call__(self, flight: Flight, t: float) -> None:
        """Redraw at most 10 times a second, and on phase changes."""
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self._last_draw < 0.1 and flight.phase is self._phase:
            return
        self._last_draw, self._phase = now, flight.phase
        tracked = flight.tracking_time_s
        frac = 0.0 if math.isnan(tracked) else min(1.0, tracked / self.total_s)
        filled = int(frac * self.width)
        bar = "#" * filled + "." * (self.width - filled)
        sys.stderr.write(f"\r[{bar}] {100 * frac:5.1f}%  t={t:7.2f} s  {flight.phase.name:<14}")
        sys.stderr.flush()

    def close(self) -> None:
        """End the line."""
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()


__all__ = [
    "LOCKSTEP_LINK_TIMEOUT_S",
    "LOCKSTEP_SPIN_S",
    "LoopStats",
    "ProgressBar",
    "run_lockstep",
    "run_realtime",
]
