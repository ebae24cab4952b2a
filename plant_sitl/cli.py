"""``plant-sitl``: run the simulated PX4 vehicle on MAVLink, like ``make px4_sitl sihsim_quadx``.

With no arguments: real time (speed factor 1), instance 0, PX4 SITL's ports (API link bound on
UDP 14580 sending to 127.0.0.1:14540, GCS link bound on 18570 sending to 127.0.0.1:14550), the
default airframe. ``-i N`` offsets ports and system id like PX4 (14580+N -> 14540+N,
18570+N -> 14550, sysid 1+N). ``--lockstep`` waits for a lockstep companion
(:mod:`mavlink_bridge.lockstep`). Exit codes: 0 done, 2 bad arguments/configuration, 3 a port
could not be opened.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
from collections.abc import Sequence
from pathlib import Path

from mavlink_bridge.errors import LinkError
from mavlink_bridge.link import Link, PeerPolicy, UdpLink
from mavlink_bridge.realtime import set_realtime_priority
from mavlink_bridge.signing import parse_key_hex
from mavlink_bridge.types import GeoPoint
from plant_sitl.parameters.params import ParamError
from plant_sitl.physics.airframe import AirframeError, available_airframes, load_airframe
from plant_sitl.server.run_timing import RunTiming, write_report
from plant_sitl.server.runner import LOCKSTEP_SPIN_S, RunConfig, run
from plant_sitl.server.streams import Profile
from plant_sitl.server.vehicle import DEFAULT_HOME, SitlVehicle, VehicleConfig

log = logging.getLogger("plant_sitl")


def _host_port(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or not 0 <= int(port) < 65536:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    return (host or "127.0.0.1", int(port))


def _param(text: str) -> tuple[str, str]:
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    return name.strip(), value.strip()


def _home(text: str) -> GeoPoint:
    try:
        lat, lon, alt = (float(x) for x in text.split(","))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected LAT,LON,ALT_AMSL, got {text!r}") from exc
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise argparse.ArgumentTypeError(f"home {text!r} is not a valid latitude/longitude")
    return GeoPoint(lat, lon, alt)


def build_parser() -> argparse.ArgumentParser:
    """The plant-sitl argument parser."""
    p = argparse.ArgumentParser(prog="plant-sitl", description=__doc__.split("\n\n")[0])
    p.add_argument("-i", "--instance", type=int, default=0, help="instance number (port and sysid offsets)")
    p.add_argument(
        "--airframe", default="px4_sih_quad", help=f"airframe name or TOML path ({', '.join(available_airframes())})"
    )
    p.add_argument("--speed-factor", type=float, default=1.0, help="real-time multiple (PX4_SIM_SPEED_FACTOR)")
    p.add_argument("--lockstep", action="store_true", help="advance only when the lockstep companion grants time")
    p.add_argument("--grant-timeout", type=float, default=0.5, help="wall seconds without a grant before free-running")
    p.add_argument("--lockstep-spin-us", type=float, default=None,
                   help=f"lockstep: poll for the grant this many microseconds before sleeping (0: always sleep; "
                        f"default {LOCKSTEP_SPIN_S * 1e6:g}, 0 with --rt-priority)")
    p.add_argument("--rt-priority", type=int, default=None, metavar="N",
                   help="run under SCHED_FIFO at priority N (1-99) like PX4 on Linux: woken at once by a datagram or "
                        "a deadline on a busy machine (mavlink_bridge.realtime); lockstep then sleeps, never spins")
    p.add_argument("--duration", type=float, default=None, help="stop after this much simulated time (s)")
    p.add_argument("--api-bind", type=_host_port, default=None, help="API link local HOST:PORT (0.0.0.0:14580+i)")
    p.add_argument("--api-remote", type=_host_port, default=None, help="API link peer (default 127.0.0.1:14540+i)")
    p.add_argument("--gcs-bind", type=_host_port, default=None, help="GCS link local HOST:PORT (0.0.0.0:18570+i)")
    p.add_argument("--gcs-remote", type=_host_port, default=None, help="GCS link peer (default 127.0.0.1:14550)")
    p.add_argument("--no-gcs", action="store_true", help="no GCS link")
    p.add_argument("--param", type=_param, action="append", default=[], metavar="NAME=VALUE", help="set a parameter")
    p.add_argument("--seed", type=int, default=None, help="seed of every random process (SIM_SEED)")
    p.add_argument("--home", type=_home, default=DEFAULT_HOME, help="home LAT,LON,ALT_AMSL")
    p.add_argument("--log", type=Path, default=None, help="MCAP flight log path")
    p.add_argument("--log-rate", type=float, default=100.0, help="flight log samples per second (at most 1 per step)")
    signing = p.add_mutually_exclusive_group()
    signing.add_argument("--signing-key", default=None, help="MAVLink 2 signing key, 64 hex digits (in memory)")
    signing.add_argument(
        "--signing-key-file", type=Path, default=None, metavar="PATH",
        help="PX4 .secret-style key file (32-byte key + 8-byte timestamp, mode 0600); if missing, "
        "the vehicle starts unsigned and a SETUP_SIGNING provisions it",
    )  # fmt: skip
    p.add_argument("--physics-dt", type=float, default=0.001, help="physics step (s), default 1 ms")
    p.add_argument("--timing-report", type=Path, default=None, metavar="PATH",
                   help="at exit, write what the loop measured (real-time physics rate and chunk lateness, "
                        "in-process kernel and MAVLink pack/parse seconds) as JSON")
    p.add_argument("-v", "--verbose", action="store_true")
    return p


def _open_links(args: argparse.Namespace) -> list[tuple[Link, Profile]]:
    i = args.instance
    api_bind = args.api_bind or ("0.0.0.0", 14580 + i)
    api_remote = args.api_remote or ("127.0.0.1", 14540 + i if i <= 9 else 14549)
    links: list[tuple[Link, Profile]] = [
        (
            UdpLink(system_id=1 + i, component_id=1, bind=api_bind, remote=api_remote,
                    peer_policy=PeerPolicy.FIRST_SENDER),
            Profile.ONBOARD,
        )
    ]
    if not args.no_gcs:
        gcs_bind = args.gcs_bind or ("0.0.0.0", 18570 + i)
        gcs_remote = args.gcs_remote or ("127.0.0.1", 14550)
        links.append(
            (UdpLink(system_id=1 + i, component_id=1, bind=gcs_bind, remote=gcs_remote,
                     peer_policy=PeerPolicy.FIRST_SENDER), Profile.NORMAL)
        )
    return links


def _spin_s(args: argparse.Namespace) -> float:
    if args.lockstep_spin_us is not None:
        return float(args.lockstep_spin_us) * 1e-6
    return 0.0 if args.rt_priority is not None else LOCKSTEP_SPIN_S


def _signing_note(vehicle: SitlVehicle) -> str:
    state = vehicle.signing.state
    if state is None:
        return ""
    if state.enabled:
        return ", MAVLink 2 signing on all links"
    return f", unsigned until a SETUP_SIGNING provisions {state.key_file}"


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit code."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    try:
        key = parse_key_hex(args.signing_key, "--signing-key") if args.signing_key is not None else None
        params = dict(args.param)
        if args.seed is not None:
            params["SIM_SEED"] = str(args.seed)
        airframe = load_airframe(args.airframe)
        config = VehicleConfig(
            airframe=airframe.name, system_id=1 + args.instance, physics_dt_s=args.physics_dt, home=args.home,
            params=params, signing_key=key, signing_key_file=args.signing_key_file, log_path=args.log,
            log_rate_hz=args.log_rate, instance=args.instance,
        )
        run_config = RunConfig(lockstep=args.lockstep, speed_factor=args.speed_factor, duration_s=args.duration,
                               grant_timeout_s=args.grant_timeout, spin_s=_spin_s(args))
    except (AirframeError, ParamError, ValueError) as exc:
        print(f"plant-sitl: {exc}", file=sys.stderr)
        return 2
    try:
        links = _open_links(args)
    except LinkError as exc:
        print(f"plant-sitl: {exc}", file=sys.stderr)
        return 3
    try:
        vehicle = SitlVehicle(config, links, airframe)
    except (ParamError, ValueError) as exc:
        print(f"plant-sitl: {exc}", file=sys.stderr)
        for link, _ in links:
            link.close()
        return 2
    if run_config.speed_factor != 1.0 and "COM_OF_LOSS_T" not in dict(args.param):
        vehicle.params.set("COM_OF_LOSS_T", min(60.0, vehicle.params.get("COM_OF_LOSS_T") * run_config.speed_factor))
    vehicle.lockstep = run_config.lockstep
    if args.rt_priority is not None:
        try:
            set_realtime_priority(args.rt_priority)
        except (OSError, ValueError) as exc:
            print(f"plant-sitl: --rt-priority: {exc}", file=sys.stderr)
            vehicle.close()
            return 2
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    print(
        f"plant-sitl: {airframe.name}, sysid {config.system_id}, "
        f"{'lockstep' if run_config.lockstep else f'speed factor {run_config.speed_factor:g}'}, "
        f"API udp {links[0][0].local_port} -> {links[0][0].remote}"  # type: ignore[attr-defined]
        f"{_signing_note(vehicle)}",
        flush=True,
    )
    timing = RunTiming()
    try:
        run(vehicle, run_config, stop, timing)
    finally:
        if args.timing_report is not None:
            _write_timing(args.timing_report, vehicle, timing)
        vehicle.close()
    return 0


def _write_timing(path: Path, vehicle: SitlVehicle, timing: RunTiming) -> None:
    dt = vehicle.config.physics_dt_s
    report = timing.report(
        physics_dt_s=dt, kernel_s=vehicle.kernel_s, kernel_steps=round(vehicle.time_s / dt), sim_time_s=vehicle.time_s,
        advance_s=vehicle.advance_s, poll_s=vehicle.poll_s, telemetry_s=vehicle.telemetry_s,
        encode_s=sum(link.stats.encode_s for link in vehicle.links),
        decode_s=sum(link.stats.decode_s for link in vehicle.links),
    )
    try:
        write_report(path, report)
    except OSError as exc:
        print(f"plant-sitl: cannot write the timing report {path}: {exc}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
