"""Sending the telemetry streams that are due, per link, from one snapshot per control chunk.

PX4's MAVLink instances each run their streams at their own rates (:mod:`.streams`); a message due on several
links at once is built once from the chunk's one snapshot (:mod:`.telemetry_messages`). TIMESYNC is PX4's 10 Hz
time-sync request, which lockstep's step requests replace. MISSION_CURRENT comes from the mission server, with
PX4's repeated last MISSION_ITEM_REACHED.

Lockstep deferral: while the runner advances a granted step, the telemetry due on every link but the first (the
lockstep client's) is queued and only built and sent by :meth:`TelemetryEmitter.flush_deferred`, after the step
reply has left, so the GCS's share runs while the client computes its next step. The messages, their vehicle
times and their order are unchanged; only the wall time they leave at differs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from time import perf_counter
from typing import Any

from mavlink_bridge import lockstep
from mavlink_bridge.link import Link
from plant_sitl.server.mission_protocol import MissionServer
from plant_sitl.server.mission_result import MissionResult
from plant_sitl.server.streams import StreamScheduler
from plant_sitl.server.telemetry_messages import VehicleSnapshot, build


class TelemetryEmitter:
    """The due streams of every link, sent (or deferred) once per chunk.

    Args:
        links: The vehicle's links, the lockstep client's first.
        schedulers: One stream scheduler per link.
        mission_server: MISSION_CURRENT's source.
        mission_result: The repeated MISSION_ITEM_REACHED.
        on_build_error: Called when a message cannot be built (a non-finite estimate): counted, never raised.
    """

    def __init__(self, links: Sequence[Link], schedulers: Sequence[StreamScheduler], mission_server: MissionServer,
                 mission_result: MissionResult, on_build_error: Callable[[], None]) -> None:
        self.links, self.schedulers = list(links), list(schedulers)
        self.mission_server, self.mission_result = mission_server, mission_result
        self._on_build_error = on_build_error
        self.lockstep = False
        self.seconds = 0.0  # in-process time spent building and packing
        self._deferred: list[tuple[Link, str, Any]] | None = None  # (link, name, snapshot) or (link, "", message)

    def start_deferring(self) -> None:
        """Queue the secondary links' telemetry from now until :meth:`flush_deferred`."""
        if self._deferred is None:
            self._deferred = []

    def _build(self, name: str, snap: VehicleSnapshot) -> Any | None:
        try:
            return build(name, snap)
        except (ValueError, OverflowError):  # a non-finite estimate must not stop telemetry
            self._on_build_error()
            return None

    def emit(self, now_s: float, snapshot: Callable[[], VehicleSnapshot]) -> None:
        """Send what is due at ``now_s``; ``snapshot`` is called at most once."""
        dues = [scheduler.due(now_s) for scheduler in self.schedulers]
        if not any(dues):
            return  # most 4 ms chunks: nothing due on any link
        started = perf_counter()
        snap: VehicleSnapshot | None = None
        deferred, client = self._deferred, self.links[0] if self.links else None
        built: dict[str, Any] = {}  # a stream due on both links is built once from the one snapshot
        for link, names in zip(self.links, dues, strict=True):
            for name in names:
                if name == "TIMESYNC":
                    if not self.lockstep:
                        link.send(lockstep.step_request(now_s))
                    continue
                if name == "MISSION_CURRENT":
                    out = [self.mission_server.mission_current_message()]
                    repeat = self.mission_result.repeat_reached(id(link))  # PX4 repeats the last reached 10x
                    if repeat is not None and self.mission_server.count():
                        out.append(repeat)
                    for msg in out:
                        if deferred is not None and link is not client:
                            deferred.append((link, "", msg))
                        else:
                            link.send(msg)
                    continue
                snap = snap or snapshot()
                if deferred is not None and link is not client:
                    deferred.append((link, name, snap))
                    continue
                if name not in built:
                    built[name] = self._build(name, snap)
                if built[name] is not None:
                    link.send(built[name])
        self.seconds += perf_counter() - started

    def flush_deferred(self) -> float:
        """Build and send what was deferred, in order (the caller batches per link); the seconds it took."""
        deferred, self._deferred = self._deferred, None
        if not deferred:
            return 0.0
        started = perf_counter()
        for link, name, item in deferred:
            msg = item if not name else self._build(name, item)
            if msg is not None:
                link.send(msg)
        elapsed = perf_counter() - started
        self.seconds += elapsed
        return elapsed


__all__ = ["TelemetryEmitter"]
