"""``companion demo`` (``make demo``): the main job, end to end over UDP MAVLink.

Starts ``plant-sitl`` as its own process in lockstep on loopback, flies the default mission
(configs/missions/tube_mpc_paper.toml: take-off, the tube-MPC paper trajectory, land) with the
linear MPC, prints the results table and writes a run folder: ``metrics.json``,
``companion.mcap`` and ``vehicle.mcap`` (same format, lined up on vehicle time) and PNG plots.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from companion.commands_fly import fly_mission
from companion.controller_configs import configs_dir
from companion.reports.report import flight_metrics, results_table, write_run_folder
from companion.runtime.preflight import load_checked_mission
from companion.runtime.sitl_process import start_sitl
from mavlink_bridge.errors import LinkError

DEFAULT_MISSION = "tube_mpc_paper"


def demo(args: argparse.Namespace) -> int:
    """Run the demo; exit code 0 when the mission completed."""
    mission_path = args.mission or configs_dir() / "missions" / f"{DEFAULT_MISSION}.toml"
    mission = load_checked_mission(mission_path, controller_override=args.controller)
    folder: Path = args.report
    folder.mkdir(parents=True, exist_ok=True)
    controller = args.controller or mission.segments[0].controller
    print(f"demo: plant-sitl ({args.airframe}, lockstep, seed {args.seed}) + companion ({controller}) over UDP")
    with start_sitl(
        lockstep=True, airframe=args.airframe, params={"SIM_SEED": args.seed}, log_path=folder / "vehicle.mcap"
    ) as sitl:
        try:
            flight, stats = fly_mission(
                sitl.companion_url,
                mission,
                controller=args.controller,
                lockstep=True,
                log_path=folder / "companion.mcap",
                vehicle_timeout_s=20.0,
            )
        except LinkError as exc:
            print(f"companion: {exc}\nplant-sitl stderr:\n{sitl.stderr_text()}", file=sys.stderr)
            return 3
    metrics = flight_metrics(flight, stats)
    print(results_table({controller: metrics}))
    files = write_run_folder(folder, {controller: flight}, {controller: metrics})
    print(f"run folder: {folder} ({', '.join(p.name for p in files)}, companion.mcap, vehicle.mcap)")
    if flight.error is not None:
        print(f"companion: mission aborted: {flight.error}", file=sys.stderr)
        return 1
    if metrics["result"] == "fail":
        print(f"companion: mission failed its criteria: {'; '.join(metrics['criteria_failed'])}", file=sys.stderr)
        return 1
    return 0


__all__ = ["demo"]
