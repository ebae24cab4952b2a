"""Offboard setpoint sender tied to the controller loop: no autonomous resend, fail-stop on faults.

PX4 keeps OFFBOARD while setpoints keep arriving within COM_OF_LOSS_T (1 s) and otherwise runs
its offboard-loss failsafe (COM_OBL_RC_ACT / NAV_RCL_ACT; facts file §3). MAVSDK's offboard
plugin resends the last setpoint every 50 ms from its own thread, so a dead Python control loop
keeps the vehicle flying the stale command and the failsafe never fires (MAVSDK-Python issues
374 and 741; ecosystem_reliability.md §A.1, §C.8.1). This streamer does the opposite
(design.md §9, decision 4):

* :meth:`SetpointStreamer.publish` sends a setpoint only when the controller produced one on
  this tick; nothing is ever sent again on a timer.
* Deadline and health supervision: the loop reports each tick with :meth:`tick_ok` or
  :meth:`tick_failed`. After ``max_consecutive_failures`` failures in a row (missed deadlines,
  controller exceptions) the streamer latches ``stopped``, logs a warning and refuses every
  publish until :meth:`rearm`, so the vehicle's own failsafe takes over.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

from mavlink_bridge.codec import encode_attitude_target, encode_position_target
from mavlink_bridge.link import Link
from mavlink_bridge.types import Address, AttitudeSetpoint, PositionTarget

_log = logging.getLogger(__name__)


class SetpointStreamer:
    """Sends the controller's setpoints, and stops for good when the controller is unhealthy.

    Args:
        link: Where to send.
        target: The vehicle's autopilot address.
        clock_fn: Our clock (seconds), used to stamp sends and the stop.
        max_consecutive_failures: k failed ticks in a row that latch the stop.
    """

    def __init__(
        self,
        link: Link,
        target: Address,
        clock_fn: Callable[[], float],
        *,
        max_consecutive_failures: int = 3,
    ) -> None:
        if max_consecutive_failures < 1:
            raise ValueError(f"max_consecutive_failures must be >= 1, got {max_consecutive_failures}")
        self.link = link
        self.target = target
        self.clock_fn = clock_fn
        self.max_consecutive_failures = max_consecutive_failures
        self.sent = 0
        self.failed_ticks = 0
        self.refused = 0
        self.consecutive_failures = 0
        self.stopped = False
        self.stop_reason: str | None = None
        self.stopped_at_s: float | None = None
        self.last_sent_s: float | None = None
        self.last_failure: str | None = None

    def publish(self, setpoint: AttitudeSetpoint | PositionTarget, time_boot_ms: int) -> bool:
        """Encode and send one setpoint now; returns False (and sends nothing) while stopped."""
        if self.stopped:
            self.refused += 1
            return False
        try:
            if isinstance(setpoint, AttitudeSetpoint):
                msg = encode_attitude_target(setpoint, self.target, time_boot_ms)
            else:
                msg = encode_position_target(setpoint, self.target, time_boot_ms)
        except (ValueError, TypeError, OverflowError) as exc:
            self.tick_failed(f"setpoint could not be encoded: {exc}")
            return False
        self.link.send(msg)
        self.sent += 1
        self.last_sent_s = self.clock_fn()
        return True

    def tick_ok(self) -> None:
        """The controller met its deadline this tick: reset the failure run."""
        self.consecutive_failures = 0

    def tick_failed(self, reason: str) -> None:
        """The controller missed its deadline or raised; latch the stop after k in a row."""
        self.failed_ticks += 1
        self.consecutive_failures += 1
        self.last_failure = reason
        if self.stopped:
            return
        if self.consecutive_failures >= self.max_consecutive_failures:
            self.stopped = True
            self.stopped_at_s = self.clock_fn()
            self.stop_reason = f"{self.consecutive_failures} consecutive controller failures, last: {reason}"
            _log.warning(
                "setpoint stream to %d/%d STOPPED (%s); the vehicle's offboard-loss failsafe will take over",
                self.target.system_id,
                self.target.component_id,
                self.stop_reason,
            )
        else:
            _log.debug(
                "controller tick failed (%d/%d): %s", self.consecutive_failures, self.max_consecutive_failures, reason
            )

    def run_tick(
        self,
        controller: Callable[[], AttitudeSetpoint | PositionTarget | None],
        time_boot_ms: int,
        *,
        deadline_s: float | None = None,
    ) -> bool:
        """Run one controller tick under supervision and publish its setpoint.

        An exception from ``controller`` is a failed tick (nothing is sent). A setpoint that
        arrives after ``deadline_s`` (seconds of ``clock_fn`` from the start of the call) is a
        failed tick too, but it is still fresh and is sent unless that failure latched the stop.
        ``None`` means "no setpoint this tick" and is not a failure. Returns True if sent.
        """
        start = self.clock_fn()
        try:
            setpoint = controller()
        except Exception as exc:  # the in-flight loop must survive any controller bug
            self.tick_failed(f"controller raised {type(exc).__name__}: {exc}")
            return False
        elapsed = self.clock_fn() - start
        if deadline_s is not None and elapsed > deadline_s:
            self.tick_failed(f"deadline missed: {elapsed * 1e3:.1f} ms > {deadline_s * 1e3:.1f} ms")
        else:
            self.tick_ok()
        if setpoint is None:
            return False
        return self.publish(setpoint, time_boot_ms)

    def rearm(self) -> None:
        """Clear the latched stop (an explicit operator/mission decision)."""
        if self.stopped:
            _log.warning("setpoint stream re-armed after stop (%s)", self.stop_reason)
        self.stopped = False
        self.stop_reason = None
        self.stopped_at_s = None
        self.consecutive_failures = 0


__all__ = ["SetpointStreamer"]
