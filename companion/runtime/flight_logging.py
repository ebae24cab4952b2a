"""The companion's flight log: the same MCAP/JSON format as the vehicle's, on vehicle time.

Topics: ``/companion/phase`` (on change), ``/companion/state`` (the estimate the controller
used), ``/companion/setpoint`` (what was streamed), ``/companion/reference`` and
``/companion/controller`` (the controller's per-tick record: solve time, cost, fallback...).
Opened in Foxglove/PlotJuggler next to the vehicle's log they line up on time.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING

from mavlink_bridge.flight_log import FlightLog

if TYPE_CHECKING:
    from companion.runtime.flight import Flight, Phase, TickInfo


def _fields(value: object) -> dict[str, object]:
    """Shallow field dict of a slotted dataclass (``asdict`` deep-copies and is ~10x slower)."""
    return {f.name: getattr(value, f.name) for f in dataclasses.fields(value)}  # type: ignore[arg-type]


class CompanionLog:
    """Writes one record set per tick."""

    def __init__(self, path: Path) -> None:
        self.log = FlightLog(path, source="companion")
        self._phase: Phase | None = None

    def tick(self, flight: Flight, now_s: float, info: TickInfo) -> None:
        """Log one tick (called by Flight after each tick)."""
        if info.phase is not self._phase:
            self._phase = info.phase
            self.log.write("/companion/phase", now_s, {"phase": info.phase.name, "error": flight.error})
        state = flight.vehicle.state
        if state is not None:
            self.log.write("/companion/state", now_s, _fields(state))
        if info.setpoint is not None:
            self.log.write(
                "/companion/setpoint",
                now_s,
                {"kind": type(info.setpoint).__name__, **_fields(info.setpoint)},
            )
        if info.reference_ned_m is not None:
            self.log.write("/companion/reference", now_s, {"position_ned_m": info.reference_ned_m})
        if info.output is not None:
            self.log.write("/companion/controller", now_s, {**info.output.log, "fallback": info.output.fallback})

    def close(self) -> None:
        """Finish the file."""
        self.log.close()


__all__ = ["CompanionLog"]
