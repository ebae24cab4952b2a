"""``companion``: fly missions over MAVLink against the SITL or a real PX4.

Subcommands::

    companion fly --mission FILE --connect URL [--controller NAME] [--lockstep] [--report DIR]
    companion demo [--report DIR]          # what `make demo` runs: SITL + MPC mission over UDP
    companion run SCRIPT.py --connect URL  # a mission script using companion.script_api
    companion bench [mpc|plant|loop|latency|tube_step|tube_mpc_paper|lbmpc|lbmpc_step|all] [--seeds N] [--report DIR]
    companion bench reliability [--fuzz-inputs N] [--soak-minutes N] [--out DIR] ...  # its own options, see --help
    companion bench lbmpc [--scenario ground_effect|step_response|mislearning|ball_catching|all] [--seed N]
    companion identify --connect URL [--lockstep] [--airframe-name NAME] [--out FILE]  # or --sitl --airframe NAME

Exit codes: 0 success; 1 the flight was aborted (refused command, timeout, link lost —
the message says which); 2 bad arguments or configuration (named file and key); 3 the link
could not be opened or the vehicle never appeared.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

from companion.controllers.base import ControllerConfigError
from companion.mission_config import MissionError
from companion.trajectories import TrajectoryConfigError
from mavlink_bridge.errors import BridgeError, LinkError, UrlError

log = logging.getLogger("companion")

EXIT_OK, EXIT_ABORTED, EXIT_CONFIG, EXIT_LINK = 0, 1, 2, 3


def build_parser() -> argparse.ArgumentParser:
    """The companion argument parser."""
    p = argparse.ArgumentParser(prog="companion", description="MPC companion computer for PX4 over MAVLink")
    p.add_argument("-v", "--verbose", action="store_true")
    sub = p.add_subparsers(dest="command", required=True)

    fly = sub.add_parser("fly", help="fly a mission file against a vehicle")
    fly.add_argument("--mission", required=True, type=Path)
    fly.add_argument("--connect", default="udpin://0.0.0.0:14540", help="MAVSDK-style URL")
    fly.add_argument("--controller", default=None, help="override every segment's controller")
    fly.add_argument("--estimator", default="kalman", choices=("kalman", "passthrough"))
    fly.add_argument("--lockstep", action="store_true", help="the vehicle is a lockstep SITL")
    fly.add_argument("--rate-hz", type=float, default=50.0)
    fly.add_argument("--report", type=Path, default=None, help="write metrics.json, log and plots here")
    fly.add_argument("--vehicle-timeout", type=float, default=15.0, help="seconds to wait for the vehicle")
    fly.add_argument(
        "--no-busy-poll", action="store_true",
        help="real time: sleep until telemetry arrives (saves a core; telemetry-to-setpoint p99 ~4 ms instead of ~1.5)",
    )  # fmt: skip

    demo = sub.add_parser("demo", help="start plant-sitl in lockstep and fly the default mission with MPC")
    demo.add_argument("--report", type=Path, default=Path("runs/demo"))
    demo.add_argument("--mission", type=Path, default=None)
    demo.add_argument("--controller", default=None)
    demo.add_argument("--airframe", default="px4_sih_quad")
    demo.add_argument("--seed", type=int, default=1)

    run = sub.add_parser("run", help="run a mission script (see companion.script_api)")
    run.add_argument("script", type=Path)
    run.add_argument("--connect", default="udpin://0.0.0.0:14540")
    run.add_argument("--lockstep", action="store_true")

    bench = sub.add_parser("bench", help="benchmarks (printed tables; numbers for the README)")
    bench.add_argument(
        "which", nargs="?", default="all",
        choices=("all", "mpc", "plant", "loop", "latency", "tube_step", "tube_mpc_paper", "lbmpc", "lbmpc_step",
                 "reliability"),
    )  # fmt: skip
    bench.add_argument("--quick", action="store_true", help="fewer repetitions")
    bench.add_argument("--seeds", type=int, default=None, help="tube_mpc_paper: number of seeds")
    bench.add_argument("--report", type=Path, default=None, help="tube_mpc_paper, lbmpc: results folder")
    bench.add_argument(
        "--scenario", default="all", help="lbmpc: ground_effect, step_response, mislearning, ball_catching or all"
    )
    bench.add_argument("--seed", type=int, default=None, help="lbmpc: SIM_SEED of every flight")

    from companion.identify import add_identify_parser

    add_identify_parser(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:2] == ["bench", "reliability"]:  # its own options: companion.benches.reliability
        from companion.bench import bench

        return bench("reliability", argv=argv[2:])
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(asctime)s %(name)s %(levelname)s %(message)s",
    )
    try:
        if args.command == "fly":
            from companion.commands_fly import fly

            return fly(args)
        if args.command == "demo":
            from companion.demo import demo

            return demo(args)
        if args.command == "run":
            from companion.script_api import run_script

            return run_script(args.script, args.connect, lockstep=args.lockstep)
        if args.command == "bench":
            from companion.bench import bench

            return bench(
                args.which,
                quick=args.quick,
                seeds=args.seeds,
                report=args.report,
                scenario=args.scenario,
                seed=args.seed,
            )
        if args.command == "identify":
            from companion.identify import identify_command

            return identify_command(args)
    except (MissionError, ControllerConfigError, TrajectoryConfigError, UrlError) as exc:
        print(f"companion: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    except LinkError as exc:
        print(f"companion: {exc}", file=sys.stderr)
        return EXIT_LINK
    except BridgeError as exc:
        print(f"companion: {exc}", file=sys.stderr)
        return EXIT_ABORTED
    finally:
        logging.shutdown()
    return EXIT_CONFIG


if __name__ == "__main__":
    sys.exit(main())
