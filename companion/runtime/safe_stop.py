"""Ctrl-C, SIGTERM and untrusted telemetry: hand the vehicle to PX4's Hold (or Land), never to a failsafe.

PX4 leaves OFFBOARD for its offboard-loss failsafe (COM_OBL_RC_ACT) when setpoints stop for
COM_OF_LOSS_T; a companion that is told to stop should instead switch the vehicle to a mode PX4
flies by itself — AUTO.LOITER ("Hold", MAV_CMD_DO_SET_MODE with PX4's custom mode) or AUTO.LAND
(MAV_CMD_NAV_LAND) — and say so.

:class:`StopSignals` turns SIGINT and SIGTERM into a stop request. While the control loop runs
(:meth:`StopSignals.in_loop`) the handler only sets a flag, which the loop's progress callback
turns into ``Flight.abort`` between two ticks, so no setpoint, log record or datagram is cut in
half; outside the loop (connecting, waiting for the vehicle) it raises :class:`Interrupted`.
:func:`command_safe_mode` then sends Hold or Land and waits (bounded) for the vehicle's
HEARTBEAT to show it, granting lockstep steps meanwhile so a lockstep vehicle can act on it.
"""

from __future__ import annotations

import contextlib
import logging
import signal
import time
from collections.abc import Iterator
from types import FrameType

from mavlink_bridge.commands import PendingCommand
from mavlink_bridge.types import FlightMode
from mavlink_bridge.vehicle_link import VehicleLink

log = logging.getLogger(__name__)

ON_INTERRUPT = ("hold", "land")
EXIT_INTERRUPTED = 130  # 128 + SIGINT, what a shell reports for a process stopped by Ctrl-C


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived outside the control loop."""

    def __init__(self, signal_name: str) -> None:
        super().__init__(signal_name)
        self.signal_name = signal_name


class StopSignals:
    """SIGINT/SIGTERM handlers for the duration of a ``with`` block (restored afterwards)."""

    def __init__(self) -> None:
        self.requested: str | None = None
        self._looping = False
        self._previous: dict[int, object] = {}

    def __enter__(self) -> StopSignals:
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)  # type: ignore[arg-type]

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        name = signal.Signals(signum).name
        first = self.requested is None
        self.requested = self.requested or name
        log.warning("%s received: stopping the mission", name)
        if not self._looping or not first:
            raise Interrupted(name)  # a second Ctrl-C in the loop also breaks out at once

    @contextlib.contextmanager
    def in_loop(self) -> Iterator[None]:
        """Inside: a signal only sets :attr:`requested` (the loop stops between ticks)."""
        self._looping = True
        try:
            if self.requested is not None:
                raise Interrupted(self.requested)
            yield
        finally:
            self._looping = False


def command_safe_mode(vehicle: VehicleLink, action: str = "hold", *, timeout_s: float = 5.0,
                      lockstep: bool = False, rate_hz: float = 50.0) -> str:
    """Send Hold (AUTO.LOITER) or Land to an armed vehicle and wait for its HEARTBEAT to show it.

    Returns a one-line description of what happened (for the message and the log); never raises
    (the link may be the reason we stop).
    """
    if action not in ON_INTERRUPT:
        raise ValueError(f"on-interrupt action must be one of {ON_INTERRUPT}, got {action!r}")
    status = vehicle.status
    if status is None or not status.armed:
        return "vehicle disarmed: nothing to command"
    want = FlightMode.HOLD if action == "hold" else FlightMode.LAND
    try:
        pending: PendingCommand = vehicle.hold() if action == "hold" else vehicle.land()
        deadline = time.monotonic() + timeout_s
        period = 1.0 / rate_hz
        sent_wall = vehicle.clock()
        while time.monotonic() < deadline:
            if lockstep:
                req = vehicle.wait_for_step(0.2)
                if req is not None:
                    vehicle.lockstep.grant(req.time_s + period)
            else:
                vehicle.wait_until(lambda: False, 0.05)
            st = vehicle.status
            if pending.done and not pending.accepted:
                return f"{want.value} refused: {pending.describe()}"
            if st is not None and st.time_s > sent_wall and (st.mode == want or not st.armed):
                return f"vehicle in {st.mode.value}" + ("" if st.armed else " (disarmed)")
        return f"{want.value} not confirmed by the vehicle within {timeout_s:.0f} s ({pending.describe()})"
    except Exception as exc:  # the link is what failed: report, do not raise
        log.exception("commanding %s failed", action)
        return f"{want.value} could not be sent: {type(exc).__name__}: {exc}"


__all__ = ["EXIT_INTERRUPTED", "ON_INTERRUPT", "Interrupted", "StopSignals", "command_safe_mode"]
