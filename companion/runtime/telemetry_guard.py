"""Telemetry sanity: the vehicle's clock and state are checked before a controller sees them.

Anything that reaches the companion as system 1 / component 1 is taken as the autopilot's (that
is how MAVLink addresses work), so a stray or spoofed LOCAL_POSITION_NED is merged like any other.
Two checks keep it from steering the mission:

* **Time jumps** (real time only). The vehicle's ``time_boot_ms`` must advance like the wall
  clock: a reported time more than ``max_jump_s`` away from ``last trusted + wall elapsed`` is
  rejected (counted, logged) and the extrapolated time is used instead. A vehicle reboot (the
  clock restarting near zero) is the same from here and is rejected too; the link layer counts
  reboots separately.
* **Non-finite states**: a position, velocity, attitude or rate with NaN/inf is rejected and the
  last trusted state is used.

When no trusted sample has come for ``max_untrusted_s`` the estimate cannot be trusted:
:attr:`TelemetryGuard.untrusted_reason` says why, and :class:`companion.runtime.flight.Flight`
aborts — the commands layer then puts the vehicle in Hold (:mod:`companion.runtime.safe_stop`).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

from mavlink_bridge.types import VehicleState

log = logging.getLogger(__name__)


def state_is_finite(state: VehicleState) -> bool:
    """Every number in the state is finite."""
    values = (state.time_s, *state.position_ned_m, *state.velocity_ned_m_s, *state.attitude_wxyz,
              *state.body_rates_frd_rad_s)
    return all(math.isfinite(v) for v in values)


def _worth_logging(count: int) -> bool:
    """The first five of a kind, then every hundredth: a flood of spoofed samples must not flood the log."""
    return count <= 5 or count % 100 == 0


@dataclass(slots=True)
class TelemetryGuard:
    """Rejects vehicle-clock jumps and non-finite states; counts both."""

    max_jump_s: float = 0.5
    max_untrusted_s: float = 0.5
    time_jumps: int = 0
    bad_states: int = 0
    last_time_s: float | None = None
    last_wall_s: float | None = None
    trusted_state: VehicleState | None = None
    _untrusted_since_s: float | None = None
    _clock_resets: int = 0
    _last_reported_s: float | None = None
    _jumped_now: bool = False

    def vehicle_time(self, reported_s: float | None, wall_s: float, clock_resets: int = 0) -> float | None:
        """The time to tick at: ``reported_s`` if it advanced like the wall clock, else the extrapolation.

        ``clock_resets``: the link's count of vehicle clocks going backwards (``Telemetry.vehicle_reboots``);
        a new one since the last tick means a sample jumped (ahead, then back), so this tick's state is
        not used either.
        """
        self._jumped_now = clock_resets != self._clock_resets
        self._clock_resets = clock_resets
        if reported_s is None or self.last_time_s is None or self.last_wall_s is None:
            if reported_s is not None and math.isfinite(reported_s):
                self.last_time_s, self.last_wall_s, self._last_reported_s = reported_s, wall_s, reported_s
            return reported_s
        if reported_s == self._last_reported_s and not self._jumped_now:
            return self.last_time_s  # no new stamped sample since the last tick (staleness is the link's business)
        self._last_reported_s = reported_s
        expected = self.last_time_s + (wall_s - self.last_wall_s)
        if math.isfinite(reported_s) and abs(reported_s - expected) <= self.max_jump_s and not self._jumped_now:
            self.last_time_s, self.last_wall_s = max(reported_s, self.last_time_s), wall_s
            return self.last_time_s
        self.time_jumps += 1
        self._jumped_now = True
        if _worth_logging(self.time_jumps):
            log.warning("vehicle time %.3f s rejected (#%d): expected %.3f s from the wall clock (jump %+.3f s)",
                        reported_s, self.time_jumps, expected, reported_s - expected)
        self.last_time_s, self.last_wall_s = expected, wall_s
        return expected

    def state(self, reported: VehicleState | None, now_s: float) -> VehicleState | None:
        """The state the controller may use: ``reported`` if sane, else the last trusted one."""
        if reported is None:
            return self.trusted_state
        if self._jumped_now:
            self._mark_untrusted(now_s)  # this tick's sample came with a clock jump: not used
            return self.trusted_state
        if not state_is_finite(reported):
            self.bad_states += 1
            if _worth_logging(self.bad_states):
                log.warning("non-finite vehicle state rejected (#%d): %s", self.bad_states, reported)
            self._mark_untrusted(now_s)
            return self.trusted_state
        self.trusted_state = reported
        self._untrusted_since_s = None
        return reported

    def _mark_untrusted(self, now_s: float) -> None:
        if self._untrusted_since_s is None:
            self._untrusted_since_s = now_s

    def untrusted_reason(self, now_s: float) -> str | None:
        """Why the estimate cannot be trusted any more (None while it can)."""
        since = self._untrusted_since_s
        if since is None or now_s - since < self.max_untrusted_s:
            return None
        return (f"telemetry untrusted for {now_s - since:.2f} s ({self.time_jumps} vehicle-time jumps, "
                f"{self.bad_states} non-finite states rejected)")

    def counts(self) -> dict[str, int]:
        """For the metrics: rejected samples by kind."""
        return {"time_jumps": self.time_jumps, "non_finite_states": self.bad_states}


__all__ = ["TelemetryGuard", "state_is_finite"]
