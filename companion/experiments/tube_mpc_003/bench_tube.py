"""``companion bench tube_mpc_paper``: seed 003's controller comparison, flown over MAVLink in lockstep.

For every disturbance seed and every controller of the scenario (``configs/scenarios/tube_mpc_paper.toml``,
:mod:`companion.experiments.scenario_config`) one flight: ``plant-sitl`` started as its own process on loopback
(:func:`~companion.runtime.sitl_process.start_sitl`, lockstep, the scenario's airframe and parameters plus
``SIM_SEED``), the companion's :class:`~companion.runtime.flight.Flight` on a UDP
:class:`~mavlink_bridge.vehicle_link.VehicleLink`, the mission run by
:func:`~companion.runtime.loop.run_lockstep` — the path ``companion fly --lockstep`` takes, plus a tick hook
that keeps each tick's ``ControlOutput.log`` entries the record does not (u0 and the tube's x̄).
Flights run ``jobs`` at a time in worker processes (default: one per core; each flight is two processes taking
turns) or on a Dask cluster (``scheduler``, :mod:`companion.experiments.runner`); the numbers do not depend on
the executor, the timings do: the closing lines print a digest of all results but the timings
(:func:`companion.experiments.digest.results_digest`) to compare campaigns by.

Prints one table next to the paper's numbers (:mod:`companion.experiments.tube_mpc_003.bench_tube_report`; metric
definitions in :mod:`companion.experiments.tube_mpc_003.bench_tube_metrics`) and writes ``results.json``,
``results.md`` and PNGs (3-D paths, error over time, the tube around x̄) to the report folder.
``python -m companion.experiments.tube_mpc_003.bench_tube --help`` has more options than the ``companion bench`` entry.
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from companion.controller_configs import controller_config
from companion.controllers import make_controller
from companion.controllers.base import ControllerConfigError
from companion.experiments.digest import results_digest
from companion.experiments.runner import (
    CampaignError,
    add_campaign_arguments,
    default_jobs,
    describe_executor,
    run_flights,
)
from companion.experiments.scenario_config import Scenario, estimator_model_mismatches, load_scenario
from companion.experiments.scenario_flight import fly_scenario
from companion.experiments.tube_mpc_003.bench_tube_metrics import RunData, controller_box, run_metrics
from companion.experiments.tube_mpc_003.bench_tube_report import format_table, summarise, write_report
from companion.experiments.tuning_config import check_held_out, tuning_summary
from companion.reports.report import flight_metrics
from companion.runtime.mission_config import MissionError

DEFAULT_SCENARIO = "tube_mpc_paper"
_U0 = ("u0_n", "u0_e", "u0_d")
_XBAR = ("xbar_n", "xbar_e", "xbar_d", "xbar_vn", "xbar_ve", "xbar_vd")
_BOX = ("u_box_n", "u_box_e")
_UBAR = ("ubar_n", "ubar_e", "ubar_d", "tube_u_lo_n", "tube_u_lo_e", "tube_u_lo_d", "tube_u_hi_n", "tube_u_hi_e")
_LOGGED = (*_U0, *_XBAR, "in_tube", *_BOX, *_UBAR, "tube_u_hi_d")
STEP_KEYS = (
    "step_overshoot_percent", "step_settling_time_s", "input_bound_ticks_before_wind", "rate_bound_ticks_before_wind",
    "tightened_bound_ticks_before_wind",
)  # fmt: skip
"""What a table takes from its step scenario's flight of the same controller and seed (the bound ticks renamed
``step_*_bound_ticks``)."""

Progress = Callable[[float], None]


def fly_run(
    scenario: Scenario,
    label: str,
    seed: int,
    progress: Progress | None = None,
    *,
    vehicle_timeout_s: float = 30.0,
    vehicle_params: Mapping[str, float] | None = None,
) -> RunData:
    """One flight of ``label`` with disturbance seed ``seed``; a vehicle that never answers is a failed run.

    ``vehicle_params`` replace the scenario's plant parameters (``--set``: e.g. ``SIM_DIST_SIG=0`` flies the
    paper's disturbance without its noise term).
    """
    run = fly_scenario(scenario, label, seed, _LOGGED, progress, vehicle_timeout_s=vehicle_timeout_s,
                       vehicle_params=vehicle_params)
    flight, stats, logs = run.flight, run.stats, run.logs
    if flight is None or stats is None:
        return _failed(label, seed, run.error or "no flight", run.wall_time_s)
    a = flight.record.arrays()
    extra = np.array(logs[: len(a["time_s"])], dtype=float).reshape(-1, len(_LOGGED))
    tube = getattr(flight.controllers[0], "tube", None)
    half_widths = None if tube is None else np.concatenate([tube.position_margin, tube.velocity_margin])
    metrics = flight_metrics(flight, stats)
    return RunData(
        label=label,
        seed=seed,
        time_s=a["time_s"],
        position_ned_m=a["position_ned_m"],
        reference_ned_m=a["reference_ned_m"],
        velocity_ned_m_s=a["velocity_ned_m_s"],
        euler_rad=a["euler_rad"],
        thrust_setpoint=a["thrust_setpoint"],
        solve_time_s=a["solve_time_s"],
        step_time_s=a["step_time_s"],
        u0_ned_m_s2=extra[:, :3],
        nominal_state=extra[:, 3:9] if half_widths is not None else None,
        in_tube=extra[:, 9],
        u_box_ne_m_s2=extra[:, 10:12],
        nominal_input=extra[:, 12:21] if half_widths is not None else None,
        tube_half_widths=half_widths,
        hover_thrust=flight.hover_thrust,
        flight={k: metrics[k] for k in ("overshoot_percent", "settling_time_s", "fallbacks")},
        result=metrics["result"],
        error=flight.error,
        wall_time_s=run.wall_time_s,
    )


def _failed(label: str, seed: int, error: str, wall_s: float) -> RunData:
    e3, e1 = np.zeros((0, 3)), np.zeros(0)
    return RunData(label, seed, e1, e3, e3, e3, e3, e1, e1, e1, e3, None, e1, None, 0.5, {}, "error", error, wall_s)


def measure(scenario: Scenario, run: RunData) -> dict[str, float]:
    """:func:`~companion.experiments.tube_mpc_003.bench_tube_metrics.run_metrics` with the controller's boxes."""
    entry = scenario.controller(run.label)
    box = controller_box(controller_config(str(entry.config_path), entry.overrides), entry.label)
    m = scenario.mission
    return run_metrics(run, box, scenario.rmse_window, scenario.turn_window, m.wind_window, m.step_windows)


def _flight(
    source: str, label: str, seed: int, params: Mapping[str, float], report: Callable[[float], None]
) -> tuple[RunData, dict[str, float]]:
    scenario = load_scenario(source)
    run = fly_run(scenario, label, seed, report, vehicle_params=params)
    return run, measure(scenario, run)


def check_controllers(scenario: Scenario, labels: Sequence[str]) -> None:
    """An unknown label (KeyError), a bad controller table or an unfair estimator fails before anything flies."""
    for label in labels:
        entry = scenario.controller(label)
        try:
            make_controller(controller_config(str(entry.config_path), entry.overrides))
        except (ControllerConfigError, ValueError) as exc:
            raise ControllerConfigError(f"{scenario.name}: controller {label!r}: {exc}") from exc
    unfair = estimator_model_mismatches(scenario)  # rule 1 of companion.experiments
    if unfair:
        raise ControllerConfigError("; ".join(unfair))


def campaign_cpu_s() -> float:
    """User + system CPU seconds of this process and of its finished descendants (workers, plant-sitl, ...).

    RUSAGE_CHILDREN counts descendants that ended and were waited for, grandchildren included: the campaign's CPU
    cost whatever the machine's load, which a loaded machine's wall time is not.
    """
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


BENCH_NAMES = {"tube_mpc_paper": "tube_mpc_paper", "tube_mpc_flight": "tube_mpc_flight"}
"""Scenario name -> its ``companion bench`` name (others run through ``python -m ...bench_tube SCENARIO``)."""


def campaign_command(name: str, seeds: int, jobs: int | None, scheduler: str | None, step: bool) -> str:
    """The command line that reproduces a campaign (written into its results)."""
    bench = BENCH_NAMES.get(name)
    head = f"companion bench {bench}" if bench else f"python -m companion.experiments.tube_mpc_003.bench_tube {name}"
    tail = (f" --jobs {jobs}" if jobs is not None else "") + (f" --scheduler {scheduler}" if scheduler else "")
    return f"{head} --seeds {seeds}{tail}" + ("" if step or bench else " --no-step")


def merge_step(
    table: Sequence[tuple[RunData, dict[str, float]]], step: Sequence[tuple[RunData, Mapping[str, float]]]
) -> None:
    """Copy :data:`STEP_KEYS` of each step flight into the table's flight of the same controller and seed."""
    by_run = {(run.label, run.seed): m for run, m in step}
    for run, m in table:
        found = by_run.get((run.label, run.seed), {})
        for key in STEP_KEYS:
            name = key if key.startswith("step_") else "step_" + key.removesuffix("_before_wind")
            m[name] = float(found.get(key, math.nan))


def run(
    scenario_name: str = DEFAULT_SCENARIO,
    *,
    seeds: int | None = None,
    report: Path | None = None,
    jobs: int | None = None,
    scheduler: str | None = None,
    controllers: Sequence[str] | None = None,
    progress: bool | None = None,
    vehicle_params: Mapping[str, float] | None = None,
    step: bool = True,
) -> dict[str, Any]:
    """Fly every (controller, seed), print the table, write the report folder; returns the summary.

    With ``step`` and a ``scenario.step_scenario``, the same controllers and seeds also fly that scenario in the same
    campaign; its step metrics fill the table's overshoot and settling columns (:func:`merge_step`), its own table
    is ``summary["step"]`` and ``report/step/``. ``jobs`` flights at a time in local processes (default: one per
    core), or on the Dask cluster at ``scheduler`` (``"local"``: an embedded one of ``jobs`` workers); a bad value
    of either is a :class:`~companion.experiments.runner.CampaignError` before anything flies.
    """
    params = dict(vehicle_params or {})
    scenario = load_scenario(scenario_name)
    labels = list(controllers) if controllers else [c.label for c in scenario.controllers]
    stepped = load_scenario(scenario.step_scenario) if step and scenario.step_scenario else None
    for s in (scenario, stepped):
        if s is not None:
            check_controllers(s, labels)
    seed_list = scenario.seed_values(seeds)
    flown = [scenario] + ([stepped] if stepped is not None else [])
    for s in flown:  # rule 2: the table flies held-out seeds
        check_held_out(s.source, s.tuning, seed_list)
    tasks = [(s.source, label, seed, params) for s in flown for seed in seed_list for label in labels]
    wall0, load0, cpu0 = time.perf_counter(), os.getloadavg()[0], campaign_cpu_s()
    results = run_flights(
        _flight,
        tasks,
        [f"{Path(src).stem} {label} seed {seed}" for src, label, seed, _ in tasks],
        jobs=jobs,
        scheduler=scheduler,
        progress=progress,
    )
    wall = time.perf_counter() - wall0
    n_jobs = default_jobs() if jobs is None else jobs
    table = results[: len(seed_list) * len(labels)]
    step_results = results[len(table) :]
    if stepped is not None:
        merge_step(table, step_results)
    summary = summarise(scenario, table, wall, n_jobs)
    summary["step_scenario"] = None if stepped is None else stepped.name
    summary["flights"] = len(tasks)
    summary["load_average_1min"] = [load0, os.getloadavg()[0]]  # the machine's load at the start and the end
    summary["cpu_time_s"] = campaign_cpu_s() - cpu0  # this process and every flight's processes, user + system
    summary["command"] = campaign_command(scenario.name, len(seed_list), jobs, scheduler, step and stepped is not None)
    summary["executor"] = describe_executor(jobs, scheduler)
    summary["results_digest"] = results_digest(results)
    summary["tuning"] = tuning_summary(scenario.tuning, scenario.source)
    if stepped is not None:
        summary["step"] = summarise(stepped, step_results, wall, n_jobs)
    print(format_table(summary))
    if stepped is not None:
        head = f"\n{stepped.name} (the step behind the overshoot and settling columns):\n"
        print(head + format_table(summary["step"]))
    if report is not None:
        files = write_report(report, summary, [r for r, _ in table])
        if stepped is not None:
            files += write_report(report / "step", summary["step"], [r for r, _ in step_results])
        print(f"report: {report} ({', '.join(sorted({p.name for p in files}))})")
    print(f"wall time {wall:.1f} s for {len(tasks)} flights ({summary['executor']}), {len(tasks) / wall:.3f} flights/s")
    print(
        f"CPU time {summary['cpu_time_s']:.1f} s ({summary['cpu_time_s'] / len(tasks):.2f} s a flight); 1-min load "
        f"average {load0:.1f} -> {summary['load_average_1min'][1]:.1f}"
    )
    print(f"results digest (all but the timings): {summary['results_digest']}")
    return summary


def parse_param_assignments(items: Sequence[str]) -> dict[str, float]:
    """``["SIM_DIST_SIG=0.0", "SIM_NOISE_EN=0"]`` -> ``{"SIM_DIST_SIG": 0.0, "SIM_NOISE_EN": 0}``.

    An integer literal stays an int (plant-sitl refuses ``0.0`` for an INT32 parameter such as
    SIM_NOISE_EN; a FLOAT parameter takes the int); a malformed item is a ValueError naming it.
    """
    out: dict[str, float] = {}
    for item in items:
        name, sep, text = item.partition("=")
        name = name.strip()
        value = _finite_number(text.strip())
        if not sep or not name or value is None:
            raise ValueError(f"--set {item!r}: expected PARAM=VALUE with a finite number")
        out[name] = value
    return out


def _finite_number(text: str) -> float | None:
    """An int for an integer literal, else a finite float, else None."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        value = float(text)
    except ValueError:
        return None
    return value if math.isfinite(value) else None


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the seed 003 bench.

    ``python -m companion.experiments.tube_mpc_003.bench_tube [SCENARIO] [--seeds N] [--report DIR] [--jobs J]
    [--scheduler tcp://HOST:8786|local] [--controllers a,b]``.
    """
    p = argparse.ArgumentParser(
        prog="companion.experiments.tube_mpc_003.bench_tube", description=__doc__.splitlines()[0]
    )
    p.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO, help="name in configs/scenarios or a path")
    p.add_argument("--seeds", type=int, default=None, help="disturbance seeds (default: the scenario's)")
    p.add_argument("--report", type=Path, default=Path(f"runs/bench_{DEFAULT_SCENARIO}"), help="output folder")
    add_campaign_arguments(p)
    p.add_argument("--controllers", default=None, help="comma-separated labels (default: all of the scenario)")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--no-step", action="store_true", help="do not fly the scenario's step_scenario")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="PARAM=VALUE",
        help="plant parameter for every flight, over the scenario's (e.g. SIM_DIST_SIG=0: no noise term)",
    )
    args = p.parse_args(list(argv) if argv is not None else None)
    labels = [x for x in args.controllers.split(",") if x] if args.controllers else None
    try:
        params = parse_param_assignments(args.set)
    except ValueError as exc:
        p.error(str(exc))
    try:
        summary = run(
            args.scenario,
            seeds=args.seeds,
            report=args.report,
            jobs=args.jobs,
            scheduler=args.scheduler,
            controllers=labels,
            progress=False if args.no_progress else None,
            vehicle_params=params,
            step=not args.no_step,
        )
    except (MissionError, ControllerConfigError, CampaignError, KeyError) as exc:
        message = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"companion.experiments.tube_mpc_003.bench_tube: error: {message}", file=sys.stderr)
        return 2
    return 0 if all(r["errors"] == [] for r in summary["results"].values()) else 1


__all__ = [
    "DEFAULT_SCENARIO",
    "STEP_KEYS",
    "check_controllers",
    "fly_run",
    "main",
    "measure",
    "merge_step",
    "parse_param_assignments",
    "run",
]


if __name__ == "__main__":
    raise SystemExit(main())
