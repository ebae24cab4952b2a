"""``companion fly`` / ``run`` / ``check``: missions and scripts against whatever is at the URL (SITL or a real PX4).

Everything is checked before the link opens (:mod:`companion.runtime.preflight`, the script dry run of
:mod:`companion.runtime.script_check`); SIGINT/SIGTERM during a flight put the vehicle in Hold or Land
(:mod:`companion.runtime.safe_stop`), flush the log, print the partial result and exit 130.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from companion.reports.report import flight_metrics, results_table, write_run_folder
from companion.runtime.flight import Flight
from companion.runtime.flight_logging import CompanionLog
from companion.runtime.loop import LoopStats, ProgressBar, run_lockstep, run_realtime
from companion.runtime.mission_config import Mission
from companion.runtime.preflight import check_rate_hz, load_checked_mission, mission_summary
from companion.runtime.safe_stop import EXIT_INTERRUPTED, Interrupted, StopSignals, command_safe_mode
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
    stop: StopSignals | None = None,
    on_interrupt: str = "hold",
) -> tuple[Flight, LoopStats]:
    """Connect, fly, close; raises LinkError if the vehicle never appears.

    ``busy_poll`` (real time only): poll the link instead of sleeping, one core's worth of CPU
    for the lowest telemetry-to-setpoint latency (see :func:`companion.runtime.loop.run_realtime`).
    ``signing``: sign all traffic and require a signing vehicle (:mod:`companion.runtime.signing`).
    ``rt_priority``: fly under SCHED_FIFO at this priority (:mod:`mavlink_bridge.realtime`), sleeping
    in select instead of spinning or busy-polling; the previous policy comes back afterwards.
    ``stop``: SIGINT/SIGTERM handlers; a signal in flight aborts between ticks, then the vehicle is
    commanded to ``on_interrupt`` ("hold" or "land"), as it is after a telemetry-guard abort.
    """
    check_rate_hz(rate_hz)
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

        def tick_done(f: Flight, t: float) -> None:
            bar(f, t)
            if stop is not None and stop.requested is not None:
                f.safe_stop_wanted = True
                f.abort(f"interrupted by {stop.requested}")

        loop_guard = stop.in_loop() if stop is not None else contextlib.nullcontext()
        try:
            with loop_guard, realtime_priority(rt_priority):
                if lockstep:
                    spin = {} if rt_priority is None else {"spin_s": 0.0}
                    stats = run_lockstep(vehicle, flight, rate_hz=rate_hz, progress=tick_done, **spin)
                else:
                    stats = run_realtime(vehicle, flight, rate_hz=rate_hz, progress=tick_done,
                                         busy_poll=busy_poll and rt_priority is None)
        finally:
            bar.close()
        if flight.safe_stop_wanted:
            outcome = command_safe_mode(vehicle, on_interrupt, lockstep=lockstep, rate_hz=rate_hz)
            print(f"companion: {flight.error}; commanded {on_interrupt}: {outcome}", file=sys.stderr)
            if flight_log is not None:  # the last record: what the vehicle was left doing
                t = vehicle.telemetry.vehicle_time_s
                flight_log.log.write("/companion/safe_stop", stats.sim_time_s if t is None else t,
                                     {"reason": flight.error, "action": on_interrupt, "outcome": outcome})
        return flight, stats
    finally:
        vehicle.close()
        if flight_log is not None:
            flight_log.close()


def fly(args: argparse.Namespace) -> int:
    """The subcommand; exit code 0 when the mission completed, 130 when interrupted."""
    mission = load_checked_mission(args.mission, controller_override=args.controller)
    signing = signing_from_args(args)
    log_path = args.report / "companion.mcap" if args.report else None
    with StopSignals() as stop:
        try:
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
                progress=args.progress,
                signing=signing,
                stop=stop,
                on_interrupt=args.on_interrupt,
                rt_priority=args.rt_priority,
            )
        except Interrupted as exc:  # before the loop (nothing flying yet), or a second signal while stopping
            print(f"companion: interrupted by {exc.signal_name} outside the control loop (before the mission, or a "
                  "second signal while stopping): no mode was commanded", file=sys.stderr)
            return EXIT_INTERRUPTED
    name = args.controller or mission.segments[0].controller
    metrics = print_results(args.report, {name: (flight, stats)})[name]
    if stop.requested is not None:
        print(f"companion: mission interrupted by {stop.requested} (partial result above)", file=sys.stderr)
        return EXIT_INTERRUPTED
    if flight.error is not None:
        print(f"companion: mission aborted: {flight.error}", file=sys.stderr)
        return 1
    if metrics["result"] == "fail":
        print(f"companion: mission failed its criteria: {'; '.join(metrics['criteria_failed'])}", file=sys.stderr)
        return 1
    return 0


def print_results(report: Path | None, runs: Mapping[str, tuple[Flight, LoopStats]]) -> dict[str, dict[str, Any]]:
    """Print the results table (and write the run folder) of one or more flights; their metrics."""
    metrics = {name: flight_metrics(f, st) for name, (f, st) in runs.items()}
    print(results_table(metrics))
    if report:
        write_run_folder(report, {name: f for name, (f, _) in runs.items()}, metrics)
        print(f"run folder: {report}")
    return metrics


def run(args: argparse.Namespace) -> int:
    """``companion run``: dry run, then the script; the results table of every ``drone.fly``."""
    from companion.runtime.script_api import run_script

    flights: list[tuple[Flight, LoopStats]] = []
    with StopSignals() as stop:
        try:
            rc = run_script(args.script, args.connect, lockstep=args.lockstep, signing=signing_from_args(args),
                            progress=args.progress, flights=flights, stop=stop, on_interrupt=args.on_interrupt,
                            rate_hz=args.rate_hz)
        except Interrupted as exc:
            print(f"companion: interrupted by {exc.signal_name} outside a flight segment", file=sys.stderr)
            rc = EXIT_INTERRUPTED
    if flights:
        print_results(args.report, {f"fly {i + 1}": run for i, run in enumerate(flights)})
    if stop.requested is not None:
        return EXIT_INTERRUPTED
    if rc == 0:
        print(f"result ok: {len(flights)} segment(s) flown")
    return rc


def check(args: argparse.Namespace) -> int:
    """``companion check FILE``: the pre-flight checks of ``fly`` / ``run``, no vehicle; 0 ok, 2 not."""
    from companion.runtime.script_api import load_script
    from companion.runtime.script_check import ScriptCheckError, dry_run

    path: Path = args.file
    if path.suffix == ".py":
        entry = load_script(path)
        if isinstance(entry, str):
            print(f"companion: {entry}", file=sys.stderr)
            return 2
        try:
            drone = dry_run(path, entry)
        except ScriptCheckError as exc:
            print(f"companion: {exc}", file=sys.stderr)
            return 2
        print(f"{path}: ok — main(drone) makes {len(drone.calls)} call(s):")
        print("\n".join(f"  {c}" for c in drone.calls))
        return 0
    mission = load_checked_mission(path, controller_override=args.controller)  # MissionError: exit 2 in cli
    print("\n".join(mission_summary(mission)))
    return 0


__all__ = ["check", "fly", "fly_mission", "print_results", "run"]
