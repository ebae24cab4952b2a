"""``companion fly``: one mission against whatever is at the URL (SITL or a real PX4)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from companion.reports.report import flight_metrics, results_table, write_run_folder
from companion.runtime.flight import Flight
from companion.runtime.flight_logging import CompanionLog
from companion.runtime.loop import LoopStats, ProgressBar, run_lockstep, run_realtime
from companion.runtime.mission_config import Mission, load_mission
from companion.runtime.signing import require_signed_vehicle, signing_from_args
from mavlink_bridge.realtime import realtime_priority
from mavlink_bridge.signing import SigningState
from mavlink_bridge.vehicle_link import VehicleLink


def fly_mission(
    url: str,
    mission: Mission,
    *,
    controller: str | None = None,
    estimator: str | Mapping[str, Any] = "kalman",
    lockstep: bool = False,
    rate_hz: float = 50.0,
    log_path: Path | None = None,
    vehicle_timeout_s: float = 15.0,
    progress: bool | None = None,
    busy_poll: bool = True,
    signing: SigningState | None = None,
    rt_priority: int | None = None,
) -> tuple[Flight, LoopStats]:
    """Connect, fly, close; raises LinkError if the vehicle never appears.

    ``busy_poll`` (real time only): poll the link instead of sleeping, one core's worth of CPU
    for the lowest telemetry-to-setpoint latency (see :func:`companion.runtime.loop.run_realtime`).
    ``signing``: sign all traffic and require a signing vehicle (:mod:`companion.runtime.signing`).
    ``rt_priority``: fly under SCHED_FIFO at this priority (:mod:`mavlink_bridge.realtime`), sleeping
    in select instead of spinning or busy-polling; the previous policy comes back afterwards.
    """
    vehicle = VehicleLink.connect(url, lockstep=lockstep, signing=signing)
    flight_log: CompanionLog | None = None
    try:
        # Opened once the link is: a bad URL leaves no half-written log behind.
        flight_log = CompanionLog(log_path) if log_path is not None else None
        flight = Flight(
            vehicle,
            mission,
            controller_override=controller,
            estimator=estimator,
            on_tick=flight_log.tick if flight_log else None,
            rate_hz=rate_hz,
        )
        vehicle.wait_for_vehicle(vehicle_timeout_s)
        require_signed_vehicle(vehicle)
        bar = ProgressBar(mission.tracking_duration_s, enabled=progress)
        try:
            with realtime_priority(rt_priority):
                if lockstep:
                    spin = {} if rt_priority is None else {"spin_s": 0.0}
                    stats = run_lockstep(vehicle, flight, rate_hz=rate_hz, progress=bar, **spin)
                else:
                    stats = run_realtime(vehicle, flight, rate_hz=rate_hz, progress=bar,
                                         busy_poll=busy_poll and rt_priority is None)
        finally:
            bar.close()
        return flight, stats
    finally:
        vehicle.close()
        if flight_log is not None:
            flight_log.close()


def fly(args: argparse.Namespace) -> int:
    """The subcommand; exit code 0 when the mission completed."""
    mission = load_mission(args.mission)
    signing = signing_from_args(args)
    log_path = args.report / "companion.mcap" if args.report else None
    flight, stats = fly_mission(
        args.connect,
        mission,
        controller=args.controller,
        estimator=args.estimator,
        lockstep=args.lockstep,
        rate_hz=args.rate_hz,
        log_path=log_path,
        vehicle_timeout_s=args.vehicle_timeout,
        busy_poll=not args.no_busy_poll,
        signing=signing,
        rt_priority=args.rt_priority,
    )
    metrics = flight_metrics(flight, stats)
    name = args.controller or mission.segments[0].controller
    print(results_table({name: metrics}))
    if args.report:
        write_run_folder(args.report, {name: flight}, {name: metrics})
        print(f"run folder: {args.report}")
    if flight.error is not None:
        print(f"companion: mission aborted: {flight.error}", file=sys.stderr)
        return 1
    return 0


__all__ = ["fly", "fly_mission"]
