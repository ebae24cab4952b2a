"""The lockstep protocol between the SITL vehicle and one companion, in plain MAVLink.

Like PX4's lockstep with Gazebo (the simulator waits for the controller before the next
step), but with the roles MAVLink already gives us and only standard messages:

1. The vehicle, in lockstep mode, integrates up to its granted time ``t`` and sends every
   telemetry message due at or before ``t`` (HEARTBEAT, ATTITUDE, LOCAL_POSITION_NED, ... all
   stamped with vehicle time ``t``). It then sends a **step request**: a TIMESYNC with
   ``tc1 = 0`` and ``ts1 = t`` in nanoseconds, and waits.
2. The companion drains the link up to that request (UDP on loopback keeps order, so it has
   all telemetry for ``t``), runs its controller tick, sends its setpoint, and then sends the
   **grant**: the TIMESYNC reply ``tc1 = t_next`` (its own clock, which in lockstep *is* the
   time it wants to be woken at, e.g. ``t + 20 ms`` for a 50 Hz controller) and ``ts1 = t``.
3. The vehicle accepts a grant only on its API link, only if ``ts1`` equals its pending request
   and ``0 < tc1 - ts1 <= MAX_GRANT_NS``; it applies the setpoints received before the grant and
   advances to ``tc1``. Ordinary TIMESYNC replies (another client's real clock) fail these
   checks and are ignored.

Liveness: if no grant comes for ``grant_timeout_s`` of wall time, the vehicle free-runs at its
speed factor until grants resume, so a killed companion still meets the offboard-loss failsafe
(COM_OF_LOSS_T) in simulated time. The vehicle starts free-running and engages lockstep at the
first valid grant. Same seed + same grants => identical trajectories.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from mavlink_bridge.mavlink import MAVLinkMessage, mavlink2

NS_PER_S = 1_000_000_000
MAX_GRANT_NS = NS_PER_S  # a grant may advance at most 1 s of simulated time


def time_to_ns(time_s: float) -> int:
    """Vehicle time in seconds to integer nanoseconds (exact for whole microseconds)."""
    return round(time_s * 1_000_000) * 1000


def step_request(time_s: float) -> MAVLinkMessage:
    """The vehicle's step request at vehicle time ``time_s``."""
    return mavlink2.MAVLink_timesync_message(0, time_to_ns(time_s))


def grant(request_ts1_ns: int, next_time_s: float) -> MAVLinkMessage:
    """The companion's grant: advance from the request's time to ``next_time_s``."""
    return mavlink2.MAVLink_timesync_message(time_to_ns(next_time_s), request_ts1_ns)


@dataclass(frozen=True, slots=True)
class StepRequest:
    """A decoded step request."""

    time_ns: int

    @property
    def time_s(self) -> float:
        """Request time in seconds."""
        return self.time_ns / NS_PER_S


def as_step_request(msg: Any) -> StepRequest | None:
    """The request carried by a TIMESYNC, or None if it is not a request."""
    if msg.get_type() != "TIMESYNC" or int(msg.tc1) != 0:
        return None
    return StepRequest(int(msg.ts1))


def granted_until_ns(msg: Any, pending_request_ns: int) -> int | None:
    """If msg grants the pending request, the time (ns) the vehicle may advance to."""
    if msg.get_type() != "TIMESYNC":
        return None
    tc1, ts1 = int(msg.tc1), int(msg.ts1)
    if ts1 != pending_request_ns or not 0 < tc1 - ts1 <= MAX_GRANT_NS:
        return None
    return tc1


__all__ = [
    "MAX_GRANT_NS",
    "NS_PER_S",
    "StepRequest",
    "as_step_request",
    "grant",
    "granted_until_ns",
    "step_request",
    "time_to_ns",
]
