"""MAVLink TIMESYNC on the companion: answer the vehicle's requests, estimate its clock offset.

PX4 semantics (facts file §8; PX4 ``mavlink_timesync.cpp`` and ``lib/timesync/Timesync.cpp``):

* A request has ``tc1 = 0`` and ``ts1`` = the sender's clock in ns. The reply is
  ``tc1`` = our clock in ns, ``ts1`` = the request's ``ts1``. PX4 sends requests at 10 Hz on
  ONBOARD links and uses the replies to map companion timestamps into its own clock.
* From the replies to *our* requests we estimate ``offset = vehicle - local`` as
  ``tc1 - (ts1 + now) / 2`` (symmetric-delay assumption) and smooth it like PX4: samples with a
  round trip over ``max_rtt_s`` (10 ms) are rejected; a double exponential filter whose gains
  fall from 0.05 to 0.003 over the first 500 samples; once converged, samples more than 100 ms
  off the estimate are rejected, and more than 10 of them in a row reset the filter (a clock
  jump, e.g. a vehicle reboot).

Do not use this in lockstep mode: there a TIMESYNC with ``tc1 = 0`` is a step request and a
reply is a grant (:mod:`mavlink_bridge.lockstep`).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

from mavlink_bridge.link import Link
from mavlink_bridge.mavlink import mavlink2
from mavlink_bridge.types import Address

_NS = 1_000_000_000
_ALPHA_INITIAL = 0.05
_ALPHA_FINAL = 0.003
_CONVERGENCE_WINDOW = 500
_MAX_DEVIATION_S = 0.1
_MAX_CONSECUTIVE_HIGH_DEVIATION = 10
_OUTSTANDING = 32


def _ns(t_s: float) -> int:
    return round(t_s * _NS)


class Timesync:
    """TIMESYNC responder and offset estimator for one vehicle.

    Args:
        link: Where to send requests and replies.
        vehicle: The vehicle's address; only its TIMESYNCs are used.
        respond: Answer the vehicle's requests with our clock.
        request_period_s: Period of our own requests in :meth:`poll` (None: never send).
        max_rtt_s: Reject samples with a longer round trip.
    """

    def __init__(
        self,
        link: Link,
        vehicle: Address,
        *,
        respond: bool = True,
        request_period_s: float | None = 0.1,
        max_rtt_s: float = 0.01,
    ) -> None:
        self.link = link
        self.vehicle = vehicle
        self.respond = respond
        self.request_period_s = request_period_s
        self.max_rtt_s = max_rtt_s
        self.replies_sent = 0
        self.requests_sent = 0
        self.samples = 0
        self.rejected_rtt = 0
        self.rejected_deviation = 0
        self.resets = 0
        self.last_rtt_s: float | None = None
        self._offset_s = 0.0
        self._skew_s = 0.0
        self._sequence = 0
        self._high_deviation = 0
        self._outstanding: deque[int] = deque(maxlen=_OUTSTANDING)
        self._next_request_s: float | None = None

    # Estimate --------------------------------------------------------------------------------
    @property
    def synced(self) -> bool:
        """At least one good sample has been filtered in."""
        return self._sequence > 0

    @property
    def converged(self) -> bool:
        """The filter has seen its convergence window (PX4 ``sync_converged``)."""
        return self._sequence >= _CONVERGENCE_WINDOW

    @property
    def offset_s(self) -> float | None:
        """Estimated vehicle clock minus our clock, seconds (None before the first sample)."""
        return self._offset_s if self.synced else None

    def vehicle_time_s(self, local_s: float) -> float | None:
        """Our time -> vehicle time (time since its boot)."""
        offset = self.offset_s
        return None if offset is None else local_s + offset

    def local_time_s(self, vehicle_s: float) -> float | None:
        """Vehicle time -> our time."""
        offset = self.offset_s
        return None if offset is None else vehicle_s - offset

    # Protocol --------------------------------------------------------------------------------
    def request(self, now_s: float) -> None:
        """Send one request stamped with our clock."""
        ts1 = max(1, _ns(now_s))
        self._outstanding.append(ts1)
        self.link.send(mavlink2.MAVLink_timesync_message(0, ts1))
        self.requests_sent += 1

    def poll(self, now_s: float) -> None:
        """Send our periodic request when due."""
        if self.request_period_s is None:
            return
        if self._next_request_s is None or now_s >= self._next_request_s:
            self.request(now_s)
            self._next_request_s = now_s + self.request_period_s

    def handle(self, msg: Any, now_s: float) -> bool:
        """Feed a received message; returns True if it was a TIMESYNC from the vehicle."""
        if msg.get_type() != "TIMESYNC":
            return False
        if msg.get_srcSystem() != self.vehicle.system_id or msg.get_srcComponent() != self.vehicle.component_id:
            return False
        tc1, ts1 = int(msg.tc1), int(msg.ts1)
        if tc1 == 0:
            if self.respond:
                # tc1 = 0 would read as another request; our clock is never 0 in practice.
                self.link.send(mavlink2.MAVLink_timesync_message(max(1, _ns(now_s)), ts1))
                self.replies_sent += 1
            return True
        if ts1 in self._outstanding:
            self._outstanding.remove(ts1)
            self._sample(tc1, ts1, _ns(now_s))
        return True

    def _sample(self, tc1_ns: int, ts1_ns: int, now_ns: int) -> None:
        rtt_s = (now_ns - ts1_ns) / _NS
        self.last_rtt_s = rtt_s
        if rtt_s < 0.0 or rtt_s > self.max_rtt_s:
            self.rejected_rtt += 1
            return
        offset_s = (tc1_ns - (ts1_ns + now_ns) / 2) / _NS
        if self.converged and abs(offset_s - self._offset_s) > _MAX_DEVIATION_S:
            self.rejected_deviation += 1
            self._high_deviation += 1
            if self._high_deviation > _MAX_CONSECUTIVE_HIGH_DEVIATION:
                self._reset()
            return
        self._filter(offset_s)
        self._high_deviation = 0

    def _filter(self, offset_s: float) -> None:
        if self._sequence == 0:
            self._offset_s, self._skew_s = offset_s, 0.0
        else:
            if self.converged:
                alpha = _ALPHA_FINAL
            else:
                # PX4's sigmoid gain schedule from the initial to the final gain.
                progress = self._sequence / _CONVERGENCE_WINDOW
                p = 1.0 - math.exp(0.5 * (1.0 - 1.0 / (1.0 - progress)))
                alpha = p * _ALPHA_FINAL + (1.0 - p) * _ALPHA_INITIAL
            beta = alpha  # PX4 uses equal alpha/beta schedules
            previous = self._offset_s
            self._offset_s = alpha * offset_s + (1.0 - alpha) * (self._offset_s + self._skew_s)
            self._skew_s = beta * (self._offset_s - previous) + (1.0 - beta) * self._skew_s
        self._sequence += 1
        self.samples += 1

    def _reset(self) -> None:
        self.resets += 1
        self._sequence = 0
        self._offset_s = self._skew_s = 0.0
        self._high_deviation = 0


__all__ = ["Timesync"]
