"""Time for the SITL vehicle: real time with a speed factor, or lockstep with one companion.

Real time (PX4 SITL default, ``PX4_SIM_SPEED_FACTOR`` = 1): simulated time follows the
monotonic clock times ``speed_factor``; incoming messages are handled as they arrive.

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

import logging
import threading
import time
from dataclasses import dataclass
from typing import Protocol

from mavlink_bridge.link import AdaptiveSpin, Link

log = logging.getLogger(__name__)

REQUEST_RESEND_S = 0.25
# Engaged, a grant comes within a controller tick: a request or grant lost to a flood (the kernel
# drops what a full socket buffer cannot hold) is re-requested this often rather than costing the
# whole grant timeout; the client answers a repeated request with the same grant.
REQUEST_RESEND_ENGAGED_S = 0.05
FREE_RUN_CHUNK_S = 0.004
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

    def advance_to(self, time_s: float) -> None:
        """Integrate to time_s, handling control and telemetry on the way."""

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


def run(vehicle: SteppableVehicle, config: RunConfig, stop: threading.Event | None = None) -> None:
    """Run until duration_s of simulated time has passed or `stop` is set."""
    stop = stop or threading.Event()
    spin = AdaptiveSpin(config.spin_s)
    engaged = False
    ever_engaged = False
    wall0, sim0 = time.monotonic(), vehicle.time_s
    next_flush = time.monotonic() + 0.5
    while not stop.is_set():
        if config.duration_s is not None and vehicle.time_s >= config.duration_s - 1e-9:
            break
        now = time.monotonic()
        if now >= next_flush:
            vehicle.flush_log()
            next_flush = now + 0.5
        if config.lockstep and (engaged or not ever_engaged):
            granted = _wait_for_grant(vehicle, config, stop, spin, waiting_for_first=not ever_engaged)
            if granted is not None:
                if not engaged:
                    log.info("lockstep engaged at t=%.3f s", vehicle.time_s)
                engaged = ever_engaged = True
                vehicle.advance_to(max(vehicle.time_s, granted / 1e9))
                continue
            if ever_engaged:
                engaged = False
                vehicle.announce(4, "Lockstep client silent: free-running")
                wall0, sim0 = time.monotonic(), vehicle.time_s
            continue
        # Free run (also the fallback of a lockstep vehicle whose client went silent).
        vehicle.poll()
        if config.lockstep:
            granted = vehicle.take_grant()
            if granted is not None:
                engaged = True
                vehicle.announce(6, "Lockstep client back: lockstep resumed")
                continue
        target = sim0 + (time.monotonic() - wall0) * config.speed_factor
        if target > vehicle.time_s:
            vehicle.advance_to(min(target, vehicle.time_s + 0.05))
            if config.lockstep:
                vehicle.send_step_request()
        else:
            vehicle.wait_input(min(FREE_RUN_CHUNK_S, (vehicle.time_s - target) / config.speed_factor + 1e-4))
    vehicle.flush_log()


def _wait_for_grant(
    vehicle: SteppableVehicle,
    config: RunConfig,
    stop: threading.Event,
    spin: AdaptiveSpin,
    *,
    waiting_for_first: bool,
) -> int | None:
    vehicle.send_step_request()
    deadline = time.monotonic() + config.grant_timeout_s
    resend_at = time.monotonic() + (REQUEST_RESEND_S if waiting_for_first else REQUEST_RESEND_ENGAGED_S)
    while not stop.is_set():
        vehicle.poll()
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
    return None


__all__ = ["LOCKSTEP_SPIN_S", "REQUEST_RESEND_ENGAGED_S", "RunConfig", "SteppableVehicle", "run"]
