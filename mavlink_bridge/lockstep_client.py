"""Companion side of the lockstep protocol in :mod:`mavlink_bridge.lockstep`.

The vehicle sends its telemetry for time ``t``, then a step request (TIMESYNC ``tc1 = 0``,
``ts1 = t`` ns) and waits. The companion drains the link up to that request, runs its controller
tick, publishes its setpoint, and only then calls :meth:`LockstepClient.grant` with the time it
wants to be woken at (``t + controller period``). The grant must advance time by more than 0 and
at most :data:`~mavlink_bridge.lockstep.MAX_GRANT_NS`, or the vehicle ignores it.

A request for the time this client granted last is a re-sent one whose grant was lost (UDP under a
flood: the kernel drops what a full socket buffer cannot hold; the vehicle re-sends its request
every ``REQUEST_RESEND_ENGAGED_S``): it is answered at once with the same grant (``regrants``),
without running the controller again, so a lost grant costs one re-send interval, not the
vehicle's 0.5 s grant timeout.

A request for a time before the last grant is stale and ignored (counted in ``stale_requests``): while it waits
at t = 0 the vehicle re-sends its first request every 0.25 s, and a companion that starts slowly finds several
copies queued. Taking a copy after the first grant ran a second tick at t = 0, so the flight depended on how
slowly the companion had started (a loaded machine): the same seed gave different numbers.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Any

from mavlink_bridge import lockstep
from mavlink_bridge.link import AdaptiveSpin, Link, wait_any
from mavlink_bridge.lockstep import MAX_GRANT_NS, StepRequest
from mavlink_bridge.types import Address

_log = logging.getLogger(__name__)


class LockstepClient:
    """Tracks the vehicle's pending step request and sends grants.

    Args:
        link: Where to send grants.
        vehicle: The vehicle's address; only its requests count.
    """

    def __init__(self, link: Link, vehicle: Address) -> None:
        self.link = link
        self.vehicle = vehicle
        self.pending_request: StepRequest | None = None
        self.last_request: StepRequest | None = None
        self.last_grant_ns: int | None = None
        self.requests = 0
        self.grants = 0
        self.refused_grants = 0
        self.clamped_grants = 0
        self.regrants = 0
        self._granted: tuple[int, int] | None = None  # (request ns, granted ns) of the last grant
        self.stale_requests = 0

    def handle(self, msg: Any) -> bool:
        """Feed a received message; returns True if it was a step request from the vehicle."""
        if msg.get_srcSystem() != self.vehicle.system_id or msg.get_srcComponent() != self.vehicle.component_id:
            return False
        request = lockstep.as_step_request(msg)
        if request is None:
            return False
        if self._granted is not None and request.time_ns == self._granted[0]:
            self.link.send(lockstep.grant(request.time_ns, self._granted[1] / lockstep.NS_PER_S))
            self.regrants += 1  # the vehicle did not get our grant: the same answer again
            return True
        if self.last_grant_ns is not None and request.time_ns < self.last_grant_ns:
            self.stale_requests += 1  # a re-sent copy of a request already granted
            return True
        self.pending_request = request
        self.last_request = request
        self.requests += 1
        return True

    def grant(self, next_time_s: float) -> bool:
        """Grant the pending request up to ``next_time_s`` (vehicle time); call after publishing.

        A grant beyond the protocol's maximum step is clamped to it. Returns False, sending
        nothing, if there is no pending request or ``next_time_s`` does not advance time.
        """
        request = self.pending_request
        if request is None:
            self.refused_grants += 1
            return False
        next_ns = lockstep.time_to_ns(next_time_s)
        if next_ns <= request.time_ns:
            self.refused_grants += 1
            _log.warning(
                "lockstep grant to %.6f s does not advance past the request at %.6f s", next_time_s, request.time_s
            )
            return False
        if next_ns - request.time_ns > MAX_GRANT_NS:
            self.clamped_grants += 1
            next_ns = request.time_ns + MAX_GRANT_NS
        self.link.send(lockstep.grant(request.time_ns, next_ns / lockstep.NS_PER_S))
        self.pending_request = None
        self.last_grant_ns = next_ns
        self._granted = (request.time_ns, next_ns)
        self.grants += 1
        return True

    def wait_for_request(
        self,
        timeout_s: float,
        *,
        on_message: Callable[[Any], object] | None = None,
        clock: Callable[[], float] = time.monotonic,
        spin: AdaptiveSpin | None = None,
    ) -> StepRequest | None:
        """Block (at most ``timeout_s`` of ``clock``) until a step request is pending.

        Every message read is passed to ``on_message`` first, so telemetry stays current; reading
        stops right after the request. Waits with :func:`~mavlink_bridge.link.wait_any`, or
        with ``spin`` (spin-then-sleep). A link with no file descriptor (in-memory) cannot receive
        while we block, so the wait ends as soon as it runs dry.
        """
        if self.pending_request is not None:
            return self.pending_request
        deadline = clock() + max(0.0, timeout_s)
        while True:
            remaining = deadline - clock()
            msg = self.link.recv(0.0)
            if msg is None and remaining > 0.0 and self.link.fileno() >= 0:
                if spin is not None:
                    spin.wait([self.link], remaining)
                else:
                    wait_any([self.link], remaining)
                msg = self.link.recv(0.0)
            if msg is not None:
                if on_message is not None:
                    on_message(msg)  # may itself feed handle()
                if self.pending_request is None:
                    self.handle(msg)
                if self.pending_request is not None:
                    return self.pending_request
                continue
            if remaining <= 0.0 or self.link.fileno() < 0:
                return None


__all__ = ["LockstepClient"]
