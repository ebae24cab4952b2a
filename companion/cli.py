"""``companion``: fly missions over MAVLink against the SITL or a real PX4.

Subcommands::

    companion fly --mission FILE --connect URL [--controller NAME] [--lockstep] [--report DIR]
    companion demo [--report DIR]          # what `make demo` runs: SITL + MPC mission over UDP
    companion run SCRIPT.py --connect URL  # a mission script using companion.runtime.script_api
    companion bench [mpc|plant|loop|latency|tube_step|tube_mpc_paper|lbmpc|lbmpc_step|all] [--seeds N] [--report DIR]
                    [--jobs N] [--scheduler tcp://HOST:8786|local]   # the campaigns: flights on all cores or a cluster
    companion bench reliability [--fuzz-inputs N] [--soak-minutes N] [--out DIR] ...  # its own options, see --help
    companion bench lbmpc [--scenario ground_effect|step_response|mislearning|ball_catching|all] [--seed N]
    companion sign-setup --connect URL (--key-file F | --generate F)  # MAVLink 2 signing (SETUP_SIGNING)
    companion identify --connect URL [--lockstep] [--airframe-name NAME] [--out FILE]  # or --sitl --airframe NAME

``--config-dir DIR`` (before the subcommand) or ``$MPC_COMPANION_CONFIG_DIR`` replaces the shipped ``configs/``
folder (see :mod:`mavlink_bridge.resources`).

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
from companion.references import TrajectoryConfigError
from companion.runtime.mission_config import MissionError
from companion.runtime.signing import (
    add_sign_setup_parser,
    add_signing_arguments,
    sign_setup_command,
    signing_from_args,
)
from mavlink_bridge import resources
from mavlink_bridge.errors import BridgeError, LinkError, UrlError
from mavlink_bridge.signing import SigningKeyError

log = logging.getLogger("companion")

EXIT_OK, EXIT_ABORTED, EXIT_CONFIG, EXIT_LINK = 0, 1, 2, 3


def build_parser() -> argparse.ArgumentParser:
    """The companion argument parser."""
    p = argparse.ArgumentParser(prog="companion", description="MPC companion computer for PX4 over MAVLink")
    p.add_argument("-v", "--verbose", action="store_true")
    p.add_argument(
        "--config-dir", type=Path, default=None,
        help=f"configs folder to use instead of the shipped one (same layout as configs/; or set ${resources.ENV_VAR})",
    )  # fmt: skip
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
    add_signing_arguments(fly)

    demo = sub.add_parser("demo", help="start plant-sitl in lockstep and fly the default mission with MPC")
    demo.add_argument("--report", type=Path, default=Path("runs/demo"))
    demo.add_argument("--mission", type=Path, default=None)
    demo.add_argument("--controller", default=None)
    demo.add_argument("--airframe", default="px4_sih_quad")
    demo.add_argument("--seed", type=int, default=1)

    run = sub.add_parser("run", help="run a mission script (see companion.runtime.script_api)")
    run.add_argument("script", type=Path)
    run.add_argument("--connect", default="udpin://0.0.0.0:14540")
    run.add_argument("--lockstep", action="store_true")
    add_signing_arguments(run)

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
    from companion.experiments.campaign_options import add_campaign_arguments

    add_campaign_arguments(bench)  # tube_mpc_paper, lbmpc: --jobs N, --scheduler ADDRESS

    from companion.identification.identify import add_identify_parser

    add_identify_parser(sub)
    add_sign_setup_parser(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:2] == ["bench", "reliability"]:  # its own options: companion.benches.reliability
        from companion.benches.bench import bench

        return bench("reliability", argv=argv[2:])
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(asctime)s %(name)s %(levelname)s %(message)s",
    )
    try:
        if args.config_dir is not None:
            resources.set_config_dir(args.config_dir)
        if args.command == "fly":
            from companion.commands_fly import fly

            return fly(args)
        if args.command == "demo":
            from companion.demo import demo

            return demo(args)
        if args.command == "run":
            from companion.runtime.script_api import run_script

            return run_script(args.script, args.connect, lockstep=args.lockstep, signing=signing_from_args(args))
        if args.command == "bench":
            from companion.benches.bench import bench

            return bench(
                args.which,
                quick=args.quick,
                seeds=args.seeds,
                report=args.report,
                scenario=args.scenario,
                seed=args.seed,
                jobs=args.jobs,
                scheduler=args.scheduler,
            )
        if args.command == "identify":
            from companion.identification.identify import identify_command

            return identify_command(args)
        if args.command == "sign-setup":
            return sign_setup_command(args)
    except (
        MissionError, ControllerConfigError, TrajectoryConfigError, UrlError, SigningKeyError, resources.ConfigDirError
    ) as exc:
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
