"""``companion``: fly missions over MAVLink against the SITL or a real PX4.

Subcommands::

    companion fly --mission FILE --connect URL [--controller NAME] [--lockstep] [--report DIR]
    companion demo [--report DIR]          # what `make demo` runs: SITL + MPC mission over UDP
    companion run SCRIPT.py --connect URL  # a mission script using companion.runtime.script_api
    companion check FILE                   # validate a mission .toml or script .py without a vehicle
    companion bench [mpc|plant|loop|idle|latency|tube_step|tube_mpc_paper|lbmpc|lbmpc_step|ftmpc_paper|all] [--seeds N]
    companion bench tube_mpc_wind|tube_mpc_flight [--seeds N] [--jobs N]  # seed 003's wind sweep, real-flight table
                    [--jobs N] [--scheduler tcp://HOST:8786|local]   # the campaigns: flights on all cores or a cluster
    companion bench reliability [--fuzz-inputs N] [--soak-minutes N] [--out DIR] ...  # its own options, see --help
    companion bench tcmpc_step [--quick]  # seed 000's onboard TCMPC sample time vs Table 4
    companion bench tcmpc_paper [--seeds N] [--jobs N] [--scenario a,b]  # seed 000's simulation + rig experiments
    companion bench ftc_paper [--seeds N] [--jobs N]  # seed 004 sections 4.1-4.4 + FDD trials; ftc_step: step times
    companion bench lbmpc [--scenario ground_effect|step_response|mislearning|ball_catching|all] [--seed N] [--seeds N]
    companion bench pild_paper [--seeds N] [--jobs N]  # seed 001's four scenarios (pild: operator, steps, GA time)
    companion tune pild [--out FILE] [--workers N] ...  # seed 001's GA tuning of PI^l-D, PD, PID; see --help
    companion tune tube_mpc_paper|tube_mpc_flight [--jobs N]  # seed 003's gains on training seeds (configs/tuning/)
    companion sign-setup --connect URL (--key-file F | --generate F)  # MAVLink 2 signing (SETUP_SIGNING)
    companion identify --connect URL [--lockstep] [--airframe-name NAME] [--out FILE]  # or --sitl --airframe NAME

``--config-dir DIR`` (before the subcommand) or ``$MPC_COMPANION_CONFIG_DIR`` replaces the shipped ``configs/``
folder (see :mod:`mavlink_bridge.resources`).

Exit codes: 0 success; 1 the flight was aborted (refused command, timeout, link lost —
the message says which); 2 bad arguments or configuration (named file and key), nothing flown;
3 the link could not be opened or the vehicle never appeared; 130 stopped by SIGINT/SIGTERM
(the vehicle was commanded to Hold or Land, see ``--on-interrupt``).
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from companion.controllers.base import ControllerConfigError
from companion.references import TrajectoryConfigError
from companion.runtime.mission_config import MissionError
from companion.runtime.preflight import MAX_RATE_HZ, MIN_RATE_HZ, check_rate_hz
from companion.runtime.safe_stop import ON_INTERRUPT
from companion.runtime.signing import (
    add_sign_setup_parser,
    add_signing_arguments,
    sign_setup_command,
)
from mavlink_bridge import resources
from mavlink_bridge.errors import BridgeError, LinkError, UrlError
from mavlink_bridge.signing import SigningKeyError

log = logging.getLogger("companion")

EXIT_OK, EXIT_ABORTED, EXIT_CONFIG, EXIT_LINK = 0, 1, 2, 3


HELP = argparse.ArgumentDefaultsHelpFormatter  # every option's help ends with its default


def rate_hz(text: str) -> float:
    """Parse --rate-hz: a finite rate the loop and PX4 can both live with."""
    try:
        return check_rate_hz(float(text))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc


def positive_s(text: str) -> float:
    """Parse a timeout: finite seconds > 0."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number of seconds > 0, got {text!r}")
    return value


def _flight_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--connect", default="udpin://0.0.0.0:14540", help="MAVSDK-style URL of the vehicle")
    p.add_argument("--lockstep", action="store_true", help="the vehicle is a lockstep SITL")
    p.add_argument("--rate-hz", type=rate_hz, default=50.0,
                   help=f"control loop rate, {MIN_RATE_HZ:g}..{MAX_RATE_HZ:g} Hz")
    p.add_argument("--on-interrupt", choices=ON_INTERRUPT, default="hold",
                   help="what the vehicle is commanded on Ctrl-C / SIGTERM (or untrusted telemetry)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar on stderr (default: when stderr is a terminal)")
    add_signing_arguments(p)


def build_parser() -> argparse.ArgumentParser:
    """The companion argument parser."""
    p = argparse.ArgumentParser(prog="companion", description="MPC companion computer for PX4 over MAVLink",
                                formatter_class=HELP)
    p.add_argument("-v", "--verbose", action="store_true", help="log progress and phases (INFO) to stderr")
    p.add_argument(
        "--config-dir", type=Path, default=None,
        help=f"configs folder to use instead of the shipped one (same layout as configs/; or set ${resources.ENV_VAR})",
    )  # fmt: skip
    sub = p.add_subparsers(dest="command", required=True, parser_class=argparse.ArgumentParser)

    def parser(name: str, text: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=text, description=text, formatter_class=HELP)  # type: ignore[no-any-return]

    fly = parser("fly", "fly a mission file against a vehicle")
    fly.add_argument("--mission", required=True, type=Path, help="mission TOML file (see configs/missions/)")
    fly.add_argument("--controller", default=None, help="override every segment's controller")
    fly.add_argument("--estimator", default="kalman", choices=("kalman", "passthrough"), help="state estimator")
    fly.add_argument("--report", type=Path, default=None, help="write metrics.json, log and plots here")
    fly.add_argument("--vehicle-timeout", type=positive_s, default=15.0, help="seconds to wait for the vehicle")
    fly.add_argument(
        "--no-busy-poll", action="store_true",
        help="real time: sleep until telemetry arrives (saves a core; telemetry-to-setpoint p99 ~4 ms instead of ~1.5)",
    )  # fmt: skip
    _flight_options(fly)
    fly.add_argument("--rt-priority", type=int, default=None, metavar="N",
                     help="fly under SCHED_FIFO priority N (sleeps instead of busy-polling; mavlink_bridge.realtime)")

    check = parser("check", "check a mission file or script without a vehicle (exit 0 ok, 2 not)")
    check.add_argument("file", type=Path, help="mission .toml or mission script .py")
    check.add_argument("--controller", default=None, help="check with this controller on every segment")

    demo = parser("demo", "start plant-sitl in lockstep and fly the default mission with MPC")
    demo.add_argument("--report", type=Path, default=Path("runs/demo"), help="run folder")
    demo.add_argument("--mission", type=Path, default=None,
                      help="mission file (default: configs/missions/tube_mpc_paper.toml)")
    demo.add_argument("--controller", default=None, help="override the mission's controller")
    demo.add_argument("--airframe", default="px4_sih_quad", help="plant-sitl airframe")
    demo.add_argument("--seed", type=int, default=1, help="SIM_SEED of the vehicle")

    run = parser("run", "run a mission script (see companion.runtime.script_api); dry-run checked first")
    run.add_argument("script", type=Path, help="Python file with a main(drone) function")
    run.add_argument("--report", type=Path, default=None, help="write metrics.json and plots of every drone.fly here")
    _flight_options(run)

    bench = parser("bench", "benchmarks (printed tables; numbers for the README)")
    bench.add_argument(
        "which", nargs="?", default="all", help="which benchmark",
        choices=("all", "mpc", "plant", "loop", "idle", "latency", "tube_step", "tube_mpc_paper", "lbmpc", "lbmpc_step",
                 "reliability", "tcmpc_step", "tcmpc_paper", "ftmpc_paper", "ftmpc_step", "ftc_paper", "ftc_step",
                 "tube_mpc_wind", "tube_mpc_flight", "pild", "pild_paper"),
    )  # fmt: skip
    bench.add_argument("--quick", action="store_true", help="fewer repetitions")
    bench.add_argument("--seeds", type=int, default=None, help="paper campaigns: number of seeds")
    bench.add_argument("--report", type=Path, default=None, help="tube_mpc_paper, lbmpc: results folder")
    bench.add_argument(
        "--scenario", default="all", help="lbmpc: ground_effect, step_response, mislearning, ball_catching or all"
    )
    bench.add_argument("--seed", type=int, default=None, help="lbmpc: SIM_SEED of every flight")
    bench.add_argument("--rt-priority", type=int, default=None, metavar="N",
                       help="loop, latency, idle: run vehicle and companion under SCHED_FIFO priority N, sleeping")
    from companion.experiments.campaign_options import add_campaign_arguments

    add_campaign_arguments(bench)  # tube_mpc_paper, lbmpc: --jobs N, --scheduler ADDRESS

    tune = parser("tune", "tune a controller's gains offline (its own options: companion tune pild --help)")
    tune.add_argument("what", choices=("pild", "tube_mpc_paper", "tube_mpc_flight"),
                      help="pild: seed 001's GA on ITAE for PI^l-D, PD and PID; tube_mpc_*: seed 003's tables' gains")

    from companion.identification.identify import add_identify_parser

    add_identify_parser(sub)
    add_sign_setup_parser(sub)
    for action in sub.choices.values():  # the parsers other modules add show their defaults too
        action.formatter_class = HELP
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:2] == ["bench", "reliability"]:  # its own options: companion.benches.reliability
        from companion.benches.bench import bench

        return bench("reliability", argv=argv[2:])
    if argv[:2] == ["tune", "pild"]:  # its own options: companion.controllers.fractional.tuning
        from companion.controllers.fractional.tuning import main as tune_pild

        return tune_pild(argv[2:])
    if argv[:2] in (["tune", "tube_mpc_paper"], ["tune", "tube_mpc_flight"]):  # options: ...tube_mpc_003.tune_tube
        from companion.experiments.tube_mpc_003.tune_tube import main as tune_tube

        return tune_tube(argv[1:])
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
            from companion.commands_fly import run

            return run(args)
        if args.command == "check":
            from companion.commands_fly import check

            return check(args)
        if args.command == "bench":
            from companion.benches.bench import bench

            return bench(
                args.which,
                quick=args.quick,
                seeds=args.seeds,
                report=args.report,
                scenario=args.scenario,
                seed=args.seed,
                rt_priority=args.rt_priority,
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
