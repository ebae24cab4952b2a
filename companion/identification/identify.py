"""``companion identify``: fly step tests against a vehicle and write its LBMPC model (seed 002 §III.A).

Seed 002 identified the closed-loop attitude response ``G(s) = n0 / (s^2 + d1 s + d0)`` of each lateral
axis and the thrust gain ``K_T`` "based on empirical data from tests using step inputs". This does
the same over MAVLink, against plant-sitl in lockstep or a real PX4 in real time (the same code; the
loop is chosen like ``companion fly``'s, by ``--lockstep``):

1. :class:`companion.identification.identify_flight.IdentifyFlight` flies the steps in OFFBOARD and logs commanded
   vs measured angles and the vertical velocity/acceleration; an abort lands the vehicle;
2. :mod:`companion.identification.identify_fit` fits G(s) per axis and K_T with the hover thrust;
3. validation: the fitted G(s) predicts fresh steps flown after the fitted ones (RMS in degrees);
4. :mod:`companion.identification.identify_model` writes ``configs/models/<airframe>.toml``.

``companion identify --sitl --airframe asctec_pelican`` starts plant-sitl (lockstep) itself.
"""

from __future__ import annotations

import argparse
import csv
import datetime
import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path

from companion.controller_configs import configs_dir
from companion.identification.identify_fit import (
    AngleFit,
    FitError,
    ThrustFit,
    angle_rms_rad,
    fit_angle,
    fit_thrust,
    vertical_rms_m_s,
)
from companion.identification.identify_flight import IdentifyConfigError, IdentifyFlight, IdentifyPlan, Sample, windows
from companion.identification.identify_model import ModelFile, ModelFileError, default_model_path, write_model_toml
from companion.runtime.loop import run_lockstep, run_realtime
from companion.runtime.script_api import Drone
from mavlink_bridge.errors import BridgeError, LinkError
from mavlink_bridge.vehicle_link import VehicleLink

MODEL_DT_S = 0.025  # seed 002 §III.A: the LBMPC runs at 40 Hz
MIN_R_SQUARED = 0.9
EXIT_OK, EXIT_ABORTED, EXIT_CONFIG, EXIT_LINK = 0, 1, 2, 3
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


@dataclass(frozen=True, slots=True)
class IdentifyResult:
    """Fitted model, its quality and validation errors (NaN when no validation step was flown)."""

    airframe: str
    url: str
    lockstep: bool
    rate_hz: float
    plan: IdentifyPlan
    roll: AngleFit
    pitch: AngleFit
    thrust: ThrustFit
    roll_validation_rms_rad: float
    pitch_validation_rms_rad: float
    thrust_validation_rms_m_s: float
    date_utc: str

    def model(self, dt_s: float = MODEL_DT_S) -> ModelFile:
        """The parameters as the LBMPC model file holds them."""
        return ModelFile(
            airframe=self.airframe,
            source="identified",
            dt_s=dt_s,
            roll=self.roll.model,
            pitch=self.pitch.model,
            k_t_m_s2=self.thrust.model.k_t_m_s2,
            hover_thrust_normalized=self.thrust.model.hover_thrust_normalized,
        )

    @property
    def min_r_squared(self) -> float:
        """The worst R² of the three fits."""
        return min(self.roll.quality.r_squared, self.pitch.quality.r_squared, self.thrust.quality.r_squared)

    def comments(self) -> list[str]:
        """Provenance and fit-quality comment lines for the model file."""
        p, t = self.plan, self.thrust.model
        lines = [
            "Identified by `companion identify` from step tests over MAVLink (seed 002 §III.A).",
            f"date: {self.date_utc}   url: {self.url} ({'lockstep' if self.lockstep else 'real time'})   "
            f"airframe: {self.airframe}",
            f"plan: {p.fit_steps_per_axis} steps per axis of +/-{p.angle_step_deg:g} deg for {p.angle_step_s:g} s "
            f"(back to level {p.angle_level_s:g} s), {p.thrust_doublets} thrust doublets +/-{p.thrust_step:g} "
            f"({p.thrust_half_s:g}/{2 * p.thrust_half_s:g}/{p.thrust_half_s:g} s), SET_ATTITUDE_TARGET at "
            f"{self.rate_hz:g} Hz, takeoff {p.takeoff_altitude_m:g} m",
        ]
        for axis, fit, val in (
            ("roll", self.roll, self.roll_validation_rms_rad),
            ("pitch", self.pitch, self.pitch_validation_rms_rad),
        ):
            g, q = fit.model, fit.quality
            lines.append(
                f"{axis}: R^2 {q.r_squared:.4f}, residual RMS {math.degrees(q.residual_rms):.3f} deg over "
                f"{q.windows} steps; omega_n {g.natural_frequency_rad_s:.2f} rad/s, zeta {g.damping_ratio:.3f}, "
                f"DC gain {g.dc_gain:.3f}; validation step RMS {math.degrees(val):.3f} deg"
            )
        q = self.thrust.quality
        lines.append(
            f"thrust: R^2 {q.r_squared:.4f} on v_down, residual RMS {q.residual_rms:.4f} m/s over {q.windows} "
            f"doublets; K_T * hover = {t.implied_gravity_m_s2:.3f} m/s^2 (g = 9.81); not in the model: drag "
            f"{t.drag_per_s:.3f} 1/s, thrust lag {t.lag_s:.3f} s; "
            f"validation RMS {self.thrust_validation_rms_m_s:.4f} m/s"
        )
        return lines


def _land_after_abort(vehicle: VehicleLink, *, lockstep: bool, rate_hz: float) -> str:
    """Abort -> NAV_LAND (PX4 Land holds position while descending); says what happened."""
    status = vehicle.status
    if status is None or not status.armed or not vehicle.vehicle_alive():
        return "vehicle not armed (or gone): nothing to land"
    try:
        Drone(vehicle, lockstep=lockstep, rate_hz=rate_hz).land()
    except BridgeError as exc:
        return f"landing after the abort failed: {exc}"
    return "landed and disarmed after the abort"


def fly_identification(
    url: str,
    plan: IdentifyPlan | None = None,
    *,
    lockstep: bool = False,
    rate_hz: float = 40.0,
    vehicle_timeout_s: float = 15.0,
) -> tuple[IdentifyFlight, str | None]:
    """Connect, fly the plan, close; returns the flight and, after an abort, what the landing did.

    Raises LinkError (naming the URL) if the vehicle never appears.
    """
    vehicle = VehicleLink.connect(url, lockstep=lockstep)
    try:
        flight = IdentifyFlight(vehicle, plan, rate_hz=rate_hz)
        vehicle.wait_for_vehicle(vehicle_timeout_s)
        run = run_lockstep if lockstep else run_realtime
        run(vehicle, flight, rate_hz=rate_hz)
        landing = _land_after_abort(vehicle, lockstep=lockstep, rate_hz=rate_hz) if flight.error else None
        return flight, landing
    finally:
        vehicle.close()


def fit_identification(
    flight: IdentifyFlight, *, airframe: str, url: str, lockstep: bool, rate_hz: float
) -> IdentifyResult:
    """Fit G(s) per axis and K_T on the 'fit' maneuvers, validate on the 'validate' ones."""
    s, sched = flight.samples, flight.schedule
    roll = fit_angle(windows(s, sched, "roll", "fit"))
    pitch = fit_angle(windows(s, sched, "pitch", "fit"))
    thrust = fit_thrust(windows(s, sched, "thrust", "fit"))

    def validate_angle(fit: AngleFit, kind: str) -> float:
        w = windows(s, sched, kind, "validate")
        return angle_rms_rad(fit.model, w) if w else math.nan

    w_thrust = windows(s, sched, "thrust", "validate")
    return IdentifyResult(
        airframe=airframe,
        url=url,
        lockstep=lockstep,
        rate_hz=rate_hz,
        plan=flight.plan,
        roll=roll,
        pitch=pitch,
        thrust=thrust,
        roll_validation_rms_rad=validate_angle(roll, "roll"),
        pitch_validation_rms_rad=validate_angle(pitch, "pitch"),
        thrust_validation_rms_m_s=vertical_rms_m_s(thrust.model, w_thrust) if w_thrust else math.nan,
        date_utc=datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
    )


LOG_COLUMNS = (
    "time_s measured_time_s maneuver roll_cmd_deg roll_deg pitch_cmd_deg pitch_deg thrust_cmd north_m east_m down_m "
    "v_down_m_s a_down_m_s2"
).split()


def write_log_csv(path: Path, samples: list[Sample]) -> None:
    """Commanded vs measured angles, thrust, vertical velocity and acceleration (central differences)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(LOG_COLUMNS)
        for k, x in enumerate(samples):
            lo, hi = samples[max(k - 1, 0)], samples[min(k + 1, len(samples) - 1)]
            dt = hi.measured_time_s - lo.measured_time_s
            accel = (hi.velocity_down_m_s - lo.velocity_down_m_s) / dt if dt > 0 else math.nan
            degrees = (math.degrees(v) for v in (x.roll_cmd_rad, x.roll_rad, x.pitch_cmd_rad, x.pitch_rad))
            values = (*degrees, x.thrust_cmd_normalized, *x.position_ned_m, x.velocity_down_m_s, accel)
            w.writerow([f"{x.time_s:.4f}", f"{x.measured_time_s:.4f}", x.maneuver, *(f"{v:.5f}" for v in values)])


def results_text(result: IdentifyResult) -> str:
    """The table printed after a run."""
    rows = [f"{'axis':<7}{'n0':>10}{'d1':>9}{'d0':>10}{'wn rad/s':>10}{'zeta':>7}{'R2':>8}{'RMS deg':>9}{'val deg':>9}"]
    for axis, fit, val in (
        ("roll", result.roll, result.roll_validation_rms_rad),
        ("pitch", result.pitch, result.pitch_validation_rms_rad),
    ):
        g, q = fit.model, fit.quality
        rows.append(
            f"{axis:<7}{g.n0:>10.2f}{g.d1:>9.3f}{g.d0:>10.2f}{g.natural_frequency_rad_s:>10.2f}{g.damping_ratio:>7.3f}"
            f"{q.r_squared:>8.4f}{math.degrees(q.residual_rms):>9.3f}{math.degrees(val):>9.3f}"
        )
    t, q = result.thrust.model, result.thrust.quality
    rows.append(
        f"thrust K_T {t.k_t_m_s2:.3f} m/s^2, hover {t.hover_thrust_normalized:.4f} (K_T*hover "
        f"{t.implied_gravity_m_s2:.3f} m/s^2), drag {t.drag_per_s:.3f} 1/s, lag {t.lag_s:.3f} s; R2 {q.r_squared:.4f}, "
        f"RMS {q.residual_rms:.4f} m/s, validation {result.thrust_validation_rms_m_s:.4f} m/s"
    )
    return "\n".join(rows)


def identify(
    url: str,
    *,
    airframe: str,
    plan: IdentifyPlan | None = None,
    lockstep: bool = False,
    rate_hz: float = 40.0,
    vehicle_timeout_s: float = 15.0,
    log_path: Path | None = None,
) -> tuple[IdentifyResult | None, str | None]:
    """Fly and fit; returns (result, None) or (None, why the flight was aborted)."""
    flight, landing = fly_identification(
        url, plan, lockstep=lockstep, rate_hz=rate_hz, vehicle_timeout_s=vehicle_timeout_s
    )
    if log_path is not None:
        write_log_csv(log_path, flight.samples)
    if flight.error is not None:
        return None, f"identification flight aborted: {flight.error} ({landing})"
    try:
        return fit_identification(flight, airframe=airframe, url=url, lockstep=lockstep, rate_hz=rate_hz), None
    except FitError as exc:
        return None, f"identification fit failed: {exc}"


def add_identify_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """The ``identify`` subcommand's arguments."""
    p = sub.add_parser("identify", help="fly step tests and write an LBMPC model file (in --report unless --out)")
    p.add_argument("--connect", default="udpin://0.0.0.0:14540", help="MAVSDK-style URL")
    p.add_argument("--lockstep", action="store_true", help="the vehicle is a lockstep SITL")
    p.add_argument("--sitl", action="store_true", help="start plant-sitl in lockstep and identify it")
    p.add_argument("--airframe", default="px4_sih_quad", help="plant-sitl airframe (with --sitl)")
    p.add_argument("--airframe-name", default=None, help="model name (default: --airframe with --sitl, else vehicle)")
    p.add_argument("--report", type=Path, default=Path("runs/identify"),
                   help="run folder: the model is written here as NAME.toml unless --out is given")
    p.add_argument("--out", type=Path, default=None,
                   help="model file to write instead (e.g. configs/models/NAME.toml to replace the shipped one)")
    p.add_argument("--log", type=Path, default=None, help="write the commanded/measured samples as CSV")
    p.add_argument("--rate-hz", type=float, default=40.0, help="step-test loop rate, 10..250 Hz")
    p.add_argument("--step-deg", type=float, default=5.0, help="attitude step (1..10 deg)")
    p.add_argument("--thrust-step", type=float, default=0.05, help="thrust doublet amplitude (0.01..0.15)")
    p.add_argument("--takeoff-alt", type=float, default=2.0, help="identification altitude (m)")
    p.add_argument("--seed", type=int, default=1, help="SIM_SEED with --sitl")
    p.add_argument("--vehicle-timeout", type=float, default=15.0, help="seconds to wait for the vehicle")


def identify_command(args: argparse.Namespace) -> int:
    """The subcommand; 0 model written, 1 aborted or poor fit, 2 bad arguments (LinkError -> 3 in cli)."""
    name = args.airframe_name or (args.airframe if args.sitl else "vehicle")
    if not _NAME.match(name):
        print(f"companion: --airframe-name {name!r} must be letters, digits, '_', '-', '.'", file=sys.stderr)
        return EXIT_CONFIG
    if not (math.isfinite(args.rate_hz) and 10.0 <= args.rate_hz <= 250.0):
        print(f"companion: --rate-hz must be in [10, 250], got {args.rate_hz}", file=sys.stderr)
        return EXIT_CONFIG
    try:
        plan = IdentifyPlan(
            angle_step_deg=args.step_deg, thrust_step=args.thrust_step, takeoff_altitude_m=args.takeoff_alt
        )
    except IdentifyConfigError as exc:
        print(f"companion: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    # Never the tracked configs/models/NAME.toml by default: a run writes into its run folder.
    out = args.out or args.report / f"{name}.toml"
    if args.sitl:
        if not (configs_dir() / "airframes" / f"{args.airframe}.toml").is_file():
            known = sorted(p.stem for p in (configs_dir() / "airframes").glob("*.toml"))
            print(f"companion: unknown airframe {args.airframe!r} (known: {', '.join(known)})", file=sys.stderr)
            return EXIT_CONFIG
        from companion.runtime.sitl_process import start_sitl

        with start_sitl(lockstep=True, airframe=args.airframe, params={"SIM_SEED": args.seed}) as sitl:
            print(f"plant-sitl ({args.airframe}, lockstep, seed {args.seed}) on {sitl.companion_url}")
            try:
                result, error = identify(
                    sitl.companion_url,
                    airframe=name,
                    plan=plan,
                    lockstep=True,
                    rate_hz=args.rate_hz,
                    vehicle_timeout_s=max(args.vehicle_timeout, 20.0),
                    log_path=args.log,
                )
            except LinkError as exc:
                print(f"companion: {exc}\nplant-sitl stderr:\n{sitl.stderr_text()}", file=sys.stderr)
                return EXIT_LINK
    else:
        result, error = identify(
            args.connect,
            airframe=name,
            plan=plan,
            lockstep=args.lockstep,
            rate_hz=args.rate_hz,
            vehicle_timeout_s=args.vehicle_timeout,
            log_path=args.log,
        )
    if result is None:
        print(f"companion: {error}", file=sys.stderr)
        return EXIT_ABORTED
    print(results_text(result))
    if not result.min_r_squared >= MIN_R_SQUARED:
        worst = result.min_r_squared
        print(f"companion: fit quality R^2 {worst:.3f} < {MIN_R_SQUARED}: model not written", file=sys.stderr)
        return EXIT_ABORTED
    try:
        write_model_toml(out, result.model(), result.comments())
    except (ModelFileError, OSError) as exc:
        print(f"companion: model not written to {out}: {exc}", file=sys.stderr)
        return EXIT_ABORTED
    print(f"wrote {out}")
    if args.out is None:
        shipped = default_model_path(configs_dir(), name)
        print(f"(the shipped {shipped} is unchanged; pass --out {shipped} to replace it)")
    return EXIT_OK


__all__ = [
    "MIN_R_SQUARED",
    "MODEL_DT_S",
    "IdentifyResult",
    "add_identify_parser",
    "fit_identification",
    "fly_identification",
    "identify",
    "identify_command",
    "results_text",
    "write_log_csv",
]
