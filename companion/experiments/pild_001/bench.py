"""``companion bench pild_paper [--seeds N] [--jobs N]``: seed 001's four scenarios, flown over MAVLink in lockstep.

Scenarios (``configs/scenarios/``): ``pild_steps`` (Table 3), ``pild_square`` (eq. 38, Tables 4–5), ``pild_helix``
(eq. 39) and ``pild_circle_gust`` (§IV-E, 9 m/s gust 5–8 s). For every scenario, seed and controller one flight
(:func:`.flight.fly_run`: plant-sitl as its own process in lockstep, the companion's ``pild`` controller with the
PI^λ-D, PID or PD law, the vehicle's onboard attitude PI^λ-D, SIM_INNER_LOOP 4), ``jobs`` at a time
(:func:`companion.experiments.runner.run_flights`; default one per core). The tables (:mod:`.report`) put every
mean ± 95 % CI beside the paper's number and state orderings from the paired test only; ``results.json``,
``results.md`` and the PNGs go to the report folder.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from companion.controller_configs import controller_config
from companion.controllers import make_controller
from companion.controllers.base import ControllerConfigError
from companion.experiments.digest import results_digest
from companion.experiments.pild_001.flight import FlightData, fly_run
from companion.experiments.pild_001.metrics import gust_metrics, step_metrics, tracking_metrics
from companion.experiments.pild_001.report import (
    NAMES,
    format_markdown,
    plot_scenario,
    summarise_scenario,
    write_report,
)
from companion.experiments.pild_001.scenario import PildScenario, load_pild_scenario
from companion.experiments.runner import (
    CampaignError,
    add_campaign_arguments,
    default_jobs,
    describe_executor,
    run_flights,
)
from companion.experiments.scenario_config import ScenarioError
from companion.experiments.statistics import mean_ci, ordering

SCENARIOS = ("pild_steps", "pild_square", "pild_helix", "pild_circle_gust")
STEP_KEYS = ("overshoot_percent", "settling_time_s")
TRACKING_KEYS = ("itae_eq31", "ise_eq31", "itae", "ise", "control_measure")
GUST_WINDOW_S = (5.0, 12.0)  # [chosen] the gust (5-8 s) and the 4 s after it


def measure(pild: PildScenario, run: FlightData) -> dict[str, Any]:
    """A run's metrics: per axis ({axis: {metric: value}}), plus the gust error for the gust scenario."""
    if pild.kind == "steps":
        return step_metrics(run, pild.steps, pild.settling_band)
    out: dict[str, Any] = dict(tracking_metrics(run, pild.metrics_window_s))
    if "gust" in pild.name:
        out["gust"] = gust_metrics(run, GUST_WINDOW_S)
    return out


def gust_summary(pild: PildScenario, runs: Sequence[tuple[FlightData, dict[str, Any]]]) -> dict[str, Any]:
    """Largest horizontal error in :data:`GUST_WINDOW_S` per controller (mean ± CI) and the paired orderings."""
    values = {
        label: [m.get("gust", {}).get("max_gust_error_m", math.nan) for r, m in runs if r.label == label]
        for label in pild.labels
    }
    out: dict[str, Any] = {"window_s": list(GUST_WINDOW_S), "controllers": {}, "orderings": {}}
    for label, v in values.items():
        ci = mean_ci(v)
        out["controllers"][label] = {"mean": ci.mean, "ci95": ci.half_width, "n": ci.n, "per_seed": v}
    first = pild.labels[0]
    for other in pild.labels[1:]:
        out["orderings"][other] = ordering(
            values[first], values[other], (NAMES.get(first, first), NAMES.get(other, other))
        )
    return out


def metric_keys(pild: PildScenario) -> tuple[str, ...]:
    """The table's metrics for the scenario's kind."""
    return STEP_KEYS if pild.kind == "steps" else TRACKING_KEYS


def _flight(source: str, label: str, seed: int, report: Callable[[float], None]) -> tuple[FlightData, dict[str, Any]]:
    pild = load_pild_scenario(source)
    run = fly_run(pild, label, seed, report)
    return run, measure(pild, run)


def check_controllers(pild: PildScenario) -> None:
    """Build every compared controller once (a bad config fails before anything flies)."""
    for entry in pild.scenario.controllers:
        try:
            make_controller(controller_config(str(entry.config_path), entry.overrides))
        except (ControllerConfigError, ValueError) as exc:
            raise ControllerConfigError(f"{pild.name}: controller {entry.label!r}: {exc}") from exc


def run(
    scenarios: Sequence[str] = SCENARIOS,
    *,
    seeds: int | None = None,
    report: Path | None = None,
    jobs: int | None = None,
    scheduler: str | None = None,
    progress: bool | None = None,
    command: str = "companion bench pild_paper",
) -> dict[str, Any]:
    """Fly every (scenario, seed, controller), print the tables, write the report folder; returns the summary."""
    loaded = [load_pild_scenario(name) for name in scenarios]
    for pild in loaded:
        check_controllers(pild)
    tasks = [
        (pild.scenario.source, label, seed)
        for pild in loaded
        for seed in pild.scenario.seed_values(seeds)
        for label in pild.labels
    ]
    names = [f"{load_pild_scenario(s).name} {label} seed {seed}" for s, label, seed in tasks]
    wall0 = time.perf_counter()
    results = run_flights(_flight, tasks, names, jobs=jobs, scheduler=scheduler, progress=progress)
    wall = time.perf_counter() - wall0
    summary: dict[str, Any] = {
        "bench": "pild_paper",
        "command": command,
        "seed_values": sorted({seed for _, _, seed in tasks}),
        "executor": describe_executor(jobs, scheduler),
        "jobs": default_jobs() if jobs is None else jobs,
        "wall_time_s": wall,
        "flights": len(tasks),
        "scenarios": {},
    }
    plots: list[Path] = []
    for pild in loaded:
        mine = [(r, m) for (source, _, _), (r, m) in zip(tasks, results, strict=True) if source == pild.scenario.source]
        sc = summarise_scenario(pild, mine, metric_keys(pild))
        if "gust" in pild.name:
            sc["gust"] = gust_summary(pild, mine)
        summary["scenarios"][pild.name] = sc
        if report is not None:
            report.mkdir(parents=True, exist_ok=True)
            plots += plot_scenario(report, pild, [r for r, _ in mine])
    summary["results_digest"] = results_digest(results)
    print(format_markdown(summary))
    if report is not None:
        files = write_report(report, summary, plots)
        print(f"report: {report} ({', '.join(p.name for p in files)})")
    print(f"wall time {wall:.1f} s for {len(tasks)} flights ({summary['executor']})")
    return summary


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m companion.experiments.pild_001.bench [--scenarios a,b] [--seeds N] [--jobs N] [--report DIR]``."""
    p = argparse.ArgumentParser(prog="companion bench pild_paper", description=__doc__.splitlines()[0])
    p.add_argument("--scenarios", default=",".join(SCENARIOS), help="comma list of configs/scenarios names")
    p.add_argument("--seeds", type=int, default=None, help="seeds per scenario (default: each scenario's)")
    p.add_argument("--report", type=Path, default=Path("runs/bench_pild_paper"), help="output folder")
    p.add_argument("--no-progress", action="store_true")
    add_campaign_arguments(p)
    args = p.parse_args(list(argv) if argv is not None else None)
    names = [s for s in args.scenarios.split(",") if s]
    try:
        summary = run(
            names,
            seeds=args.seeds,
            report=args.report,
            jobs=args.jobs,
            scheduler=args.scheduler,
            progress=False if args.no_progress else None,
            command=" ".join(["companion bench pild_paper", *(argv if argv is not None else sys.argv[1:])]),
        )
    except (ScenarioError, ControllerConfigError, CampaignError) as exc:
        print(f"companion bench pild_paper: error: {exc}", file=sys.stderr)
        return 2
    return 0 if all(not sc["errors"] for sc in summary["scenarios"].values()) else 1


__all__ = ["SCENARIOS", "main", "measure", "run"]


if __name__ == "__main__":
    raise SystemExit(main())
