"""Time for the SITL vehicle: real time with a speed factor, or lockstep with one companion.

Real time (PX4 SITL default, ``PX4_SIM_SPEED_FACTOR`` = 1): simulated time follows the
monotonic clock times ``speed_factor``; incoming messages are handled as they arrive. The loop
integrates whole control periods (4 ms chunks of 1 ms physics steps, on the same grid as
lockstep) and between them sleeps in one wait on the links' descriptors with the next chunk's
wall deadline as its timeout: it wakes for a datagram or the deadline, never spins (issue 15: an
idle vehicle cost 40-65 % of a core when it re-entered the loop with less than a step due).
How late each chunk started and the achieved physics rate go to :class:`RunTiming`.

Lockstep (:mod:`mavlink_bridge.lockstep`): the vehicle waits at t = 0 for the first grant,
re-sending its step request every ``REQUEST_RESEND_S`` so a companion can find it; then it
advances only as far as each grant allows. If grants stop for ``grant_timeout_s`` of wall time
(the companion died), it free-runs at ``speed_factor`` so the offboard-loss failsafe still
happens, and re-engages when grants resume.

Ingress never stalls the clock (issue 12): ``poll`` reads at most a per-link budget per 4 ms tick
(:mod:`mavlink_bridge.ingress`), and the waits only wake for links that still have budget, so
under a flood the loop still reaches ``advance_to`` on schedule and the flood gets what is left.
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
import time
from dataclasses import dataclass
from typing import Any, Protocol

from mavlink_bridge.link import AdaptiveSpin, Link
from plant_sitl.server.run_timing import RunTiming

log = logging.getLogger(__name__)

REQUEST_RESEND_S = 0.25
# Free run: a chunk counts as due this much before its wall deadline (a select timeout may end a few
# microseconds early; waking again for them would cost a loop iteration), and a late vehicle catches
# up at most this many chunks (50 ms) before it reads its links again.
DEADLINE_SLACK_S = 2e-5
MAX_CATCH_UP_CHUNKS = 12
# Engaged, a grant comes within a controller tick: a request or grant lost to a flood (the kernel
# drops what a full socket buffer cannot hold) is re-requested this often rather than costing the
# whole grant timeout; the client answers a repeated request with the same grant.
REQUEST_RESEND_ENGAGED_S = 0.05
# A lockstep companion answers a step request within a few hundred microseconds: spin that long
# rather than sleep (wake-ups dominated the loop: 70 s demo mission 3.5 s wall sleeping, 2.2 s
# spinning on this 2-core VM); after it, sleep in select so a stalled companion costs no CPU.
LOCKSTEP_SPIN_S = 0.002


class SteppableVehicle(Protocol):
    """What the runner needs from the vehicle."""

    links: list[Link]

    @property
    def time_s(self) -> float:
        """Simulated time."""

    def poll(self) -> None:
        """Read and handle what each link's ingress budget allows now."""

    def wait_input(self, timeout_s: float, spin: AdaptiveSpin | None = None) -> None:
        """Sleep until a link with budget left is readable, or timeout_s (never past the next budget tick)."""

    @property
    def chunk_s(self) -> float:
        """The control period the vehicle integrates in (simulated seconds)."""

    @property
    def steps_per_chunk(self) -> int:
        """Physics steps per chunk."""

    def batched(self) -> contextlib.AbstractContextManager[Any]:
        """Sends inside the block leave as one datagram per link."""

    def advance_to(self, time_s: float, *, defer_secondary: bool = False) -> None:
        """Integrate to time_s, handling control and telemetry on the way."""

    def flush_deferred(self) -> None:
        """Send the telemetry deferred by ``advance_to(..., defer_secondary=True)``."""
        ...

    def send_step_request(self) -> int:
        """Send the lockstep request at the current time; returns its time in ns."""

    def take_grant(self) -> int | None:
        """The granted time (ns) if a grant for the pending request arrived, else None."""

    def send_heartbeat(self) -> None:
        """HEARTBEAT on every link now (discovery while waiting for a lockstep client)."""

    def announce(self, severity: int, text: str) -> None:
        """STATUSTEXT on every link."""

    def flush_log(self) -> None:
        """Flush the flight log."""


@dataclass(frozen=True, slots=True)
class RunConfig:
    """How simulated time advances."""

    lockstep: bool = False
    speed_factor: float = 1.0
    duration_s: float | None = None
    grant_timeout_s: float = 0.5
    # Lockstep: poll for the grant this long before sleeping (mavlink_bridge.link.wait_any).
    spin_s: float = LOCKSTEP_SPIN_S

    def __post_init__(self) -> None:
        if not self.spin_s >= 0:
            raise ValueError(f"lockstep spin must be >= 0, got {self.spin_s}")
        if not self.speed_factor > 0:
            raise ValueError(f"speed factor must be > 0, got {self.speed_factor}")
        if not self.grant_timeout_s > 0:
            raise ValueError(f"grant timeout must be > 0, got {self.grant_timeout_s}")


def run(
    vehicle: SteppableVehicle, config: RunConfig, stop: threading.Event | None = None, timing: RunTiming | None = None
) -> None:
    """Run until duration_s of simulated time has passed or `stop` is set; `timing` collects what it measured."""
    stop = stop or threading.Event()
    timing = timing or RunTiming()
    spin = AdaptiveSpin(config.spin_s)
    engaged = False
    ever_engaged = False
    requested = False  # a step request for the current time is already out (sent with the last chunk)
    wall0, sim0 = time.monotonic(), vehicle.time_s
    next_flush = time.monotonic() + 0.5
    chunk_s = vehicle.chunk_s
    free_since: float | None = None
    while not stop.is_set():
        timing.loop_iterations += 1
        if config.duration_s is not None and vehicle.time_s >= config.duration_s - 1e-9:
            break
        now = time.monotonic()
        if now >= next_flush:
            vehicle.flush_log()
            next_flush = now + 0.5
        if config.lockstep and (engaged or not ever_engaged):
            if free_since is not None:
                timing.realtime_wall_s += now - free_since
                free_since = None
            granted = _wait_for_grant(vehicle, config, stop, spin, waiting_for_first=not ever_engaged,
                                      requested=requested)
            requested = False
            if granted is not None:
                if not engaged:
                    log.info("lockstep engaged at t=%.3f s", vehicle.time_s)
                engaged = ever_engaged = True
                # The telemetry for the granted time and the next step request leave in one datagram
                # per link: the companion wakes once per step, not twice.
                with vehicle.batched():
                    vehicle.advance_to(max(vehicle.time_s, granted / 1e9), defer_secondary=True)
                    if config.duration_s is None or vehicle.time_s < config.duration_s - 1e-9:
                        vehicle.send_step_request()
                        requested = True
                # The other links' (the GCS's) telemetry of the step, built and sent while the client computes.
                vehicle.flush_deferred()
                continue
            if ever_engaged:
                engaged = False
                vehicle.announce(4, "Lockstep client silent: free-running")
                wall0, sim0 = time.monotonic(), vehicle.time_s
            continue
        # Free run (also the fallback of a lockstep vehicle whose client went silent): sleep until the
        # next chunk is due or a datagram arrives, then integrate whole chunks on the control-period grid.
        if free_since is None:
            free_since = now
        vehicle.poll()
        if config.lockstep:
            granted = vehicle.take_grant()
            if granted is not None:
                engaged = True
                vehicle.announce(6, "Lockstep client back: lockstep resumed")
                continue
        now = time.monotonic()
        behind_s = sim0 + (now - wall0) * config.speed_factor - vehicle.time_s  # simulated time now due
        if behind_s >= chunk_s - DEADLINE_SLACK_S * config.speed_factor:
            n_chunks = max(1, min(MAX_CATCH_UP_CHUNKS, int(behind_s / chunk_s + 1e-9)))
            if config.duration_s is not None:  # a late catch-up must not run past the end
                n_chunks = max(1, min(n_chunks, math.ceil((config.duration_s - vehicle.time_s) / chunk_s - 1e-9)))
            for k in range(n_chunks):
                timing.chunk_late((behind_s - (k + 1) * chunk_s) / config.speed_factor, vehicle.steps_per_chunk)
            with vehicle.batched():
                vehicle.advance_to(vehicle.time_s + n_chunks * chunk_s)
                if config.lockstep:
                    vehicle.send_step_request()
        else:
            timing.waits += 1
            vehicle.wait_input((chunk_s - behind_s) / config.speed_factor)
    if free_since is not None:
        timing.realtime_wall_s += time.monotonic() - free_since
    vehicle.flush_log()


def _wait_for_grant(
    vehicle: SteppableVehicle,
    config: RunConfig,
    stop: threading.Event,
    spin: AdaptiveSpin,
    *,
    waiting_for_first: bool,
    requested: bool = False,
) -> int | None:
    if not requested:
        if waiting_for_first:
            # PX4 announces itself from boot: a client waiting for the HEARTBEAT (MAVSDK, wait_for_vehicle)
            # must not wait REQUEST_RESEND_S for the first one while the simulation stands still.
            vehicle.send_heartbeat()
        vehicle.send_step_request()
    deadline = time.monotonic() + config.grant_timeout_s
    resend_at = time.monotonic() + (REQUEST_RESEND_S if waiting_for_first else REQUEST_RESEND_ENGAGED_S)
    # Wait first, then read: the companion answers only after the request just sent, and a wait on
    # input that is already there returns at once (an empty poll per step cost ~5 % of the vehicle's loop).
    while not stop.is_set():
        granted = vehicle.take_grant()
        if granted is not None:
            return granted
        now = time.monotonic()
        if waiting_for_first:
            if now >= resend_at:
                vehicle.send_heartbeat()
                vehicle.send_step_request()
                vehicle.flush_log()
                resend_at = now + REQUEST_RESEND_S
        elif now >= deadline:
            return None
        elif now >= resend_at:
            vehicle.send_step_request()  # same time, same request: the grant may have been lost
            resend_at = now + REQUEST_RESEND_ENGAGED_S
        wake = resend_at if waiting_for_first else min(resend_at, deadline)
        timeout = min(0.05, max(1e-4, wake - now))
        vehicle.wait_input(timeout, None if waiting_for_first else spin)
        vehicle.poll()
    return None


__all__ = ["LOCKSTEP_SPIN_S", "REQUEST_RESEND_ENGAGED_S", "RunConfig", "SteppableVehicle", "run"]
