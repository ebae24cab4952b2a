"""``companion bench lbmpc``: seed 002's LBMPC experiments (§VI-A–D), flown over MAVLink in lockstep.

Scenarios (``configs/scenarios/lbmpc_*.toml``, :mod:`companion.experiments.lbmpc_002.bench_lbmpc_scenario`):

* ``ground_effect`` (Fig. 2): hover, 3 cm clearance, climb; the learned thrust ratio against the plant's gain.
* ``step_response`` (Fig. 3): x = −1 m ↔ +1 m every 3.5 s; overshoot per step, LBMPC vs linear MPC.
* ``mislearning`` (Fig. 4): Υ × 10⁴, estimates at their bounds, reference below the floor; feasibility, altitude.
* ``ball_catching`` (Fig. 5): :func:`companion.experiments.lbmpc_002.ball_catch.run_ball_catching` (its own
  scenario and report).

Every (scenario, controller) is one flight over UDP in lockstep against ``plant-sitl`` on the Pelican
airframe with the ground effect on (:mod:`companion.experiments.lbmpc_002.bench_lbmpc_flight`); flights run
``jobs`` at a time in worker processes (default: one per core; each flight is two processes taking turns) or on a
Dask cluster (``scheduler``, :mod:`companion.experiments.runner`), with the same numbers either way (the closing line
prints :func:`companion.experiments.digest.results_digest` of the flights).
Metrics: :mod:`companion.experiments.lbmpc_002.bench_lbmpc_metrics`; tables, JSON and PNGs:
:mod:`companion.experiments.lbmpc_002.bench_lbmpc_report`.

Run: ``companion bench lbmpc [--scenario NAME|all] [--report DIR] [--seed N] [--jobs N] [--scheduler ADDRESS]`` or
``python -m companion.experiments.lbmpc_002.bench_lbmpc --help``.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from companion.controller_configs import configs_dir
from companion.experiments.digest import results_digest
from companion.experiments.lbmpc_002.bench_lbmpc_flight import LbmpcRun, fly_run
from companion.experiments.lbmpc_002.bench_lbmpc_metrics import analyse
from companion.experiments.lbmpc_002.bench_lbmpc_report import format_ball_table, format_table, write_report
from companion.experiments.lbmpc_002.bench_lbmpc_scenario import LbmpcScenario, load_lbmpc_scenario
from companion.experiments.runner import CampaignError, add_campaign_arguments, describe_executor, run_flights

SCENARIOS = {
    "ground_effect": "lbmpc_ground_effect",
    "step_response": "lbmpc_step_response",
    "mislearning": "lbmpc_mislearning",
}
BALL_SCENARIO = "lbmpc_ball_catching"
CHOICES = (*SCENARIOS, "ball_catching", "all")

def _flight(source: str, label: str, seed: int, report: Callable[[float], None]) -> LbmpcRun:
    return fly_run(load_lbmpc_scenario(source), label, seed, report)


def fly_all(
    tasks: list[tuple[LbmpcScenario, str, int]],
    jobs: int | None,
    progress: bool | None,
    scheduler: str | None = None,
) -> list[LbmpcRun]:
    """Fly every (scenario, label, seed) (:func:`companion.experiments.runner.run_flights`)."""
    names = [f"{lb.kind}/{label}" for lb, label, _ in tasks]
    args = [(lb.source, label, seed) for lb, label, seed in tasks]
    return run_flights(_flight, args, names, jobs=jobs, scheduler=scheduler, progress=progress)


def run(
    which: str | Sequence[str] = "all",
    *,
    report: Path | None = None,
    seed: int | None = None,
    jobs: int | None = None,
    scheduler: str | None = None,
    throws: int | None = None,
    progress: bool | None = None,
) -> dict[str, Any]:
    """Fly the selected scenarios, print their tables, write the report folder; returns the summaries.

    ``which`` is a name of :data:`CHOICES` or several; the report folder gets one subfolder per scenario.
    ``jobs`` / ``scheduler``: where the flights run (:func:`companion.experiments.runner.run_flights`).
    """
    chosen = {which} if isinstance(which, str) else set(which)
    unknown = sorted(chosen - set(CHOICES))
    if unknown:
        raise ValueError(f"unknown LBMPC scenario {unknown[0]!r}; choose from {', '.join(CHOICES)}")
    if "all" in chosen:
        chosen = set(CHOICES)
    names = [w for w in SCENARIOS if w in chosen]
    scenarios = [load_lbmpc_scenario(SCENARIOS[n]) for n in names]
    tasks = [(lb, label, lb.scenario.first_seed if seed is None else seed) for lb in scenarios for label in lb.labels]
    wall0 = time.perf_counter()
    runs = fly_all(tasks, jobs, progress, scheduler) if tasks else []
    summaries: dict[str, Any] = {}
    for name, lb in zip(names, scenarios, strict=True):
        mine = {r.label: r for r in runs if r.scenario == lb.name}
        summary = analyse(lb, mine)
        print(format_table(summary))
        if report is not None:
            files = write_report(report / name, summary, mine)
            print(f"report: {report / name} ({', '.join(p.name for p in files)})")
        summaries[name] = summary
    if tasks:
        wall = time.perf_counter() - wall0
        print(f"\nwall time {wall:.1f} s for {len(tasks)} flights ({describe_executor(jobs, scheduler)})")
        print(f"results digest (all but the timings): {results_digest(runs)}")
    if "ball_catching" in chosen:
        summaries["ball_catching"] = _ball_catching(report, throws)
    return summaries


def _ball_catching(report: Path | None, throws: int | None) -> dict[str, Any]:
    """Seed 002 §VI-D through the ball-catching runner (imported only now: it brings zenoh)."""
    try:
        from companion.experiments.lbmpc_002.ball_catch import run_ball_catching
    except ImportError as exc:
        print(f"\n== ball catching: not available ({exc})")
        return {"error": f"not available: {exc}"}
    path = configs_dir() / "scenarios" / f"{BALL_SCENARIO}.toml"
    folder = report / "ball_catching" if report is not None else None
    wall0 = time.perf_counter()
    result = run_ball_catching(path, throws=throws, report_dir=folder)
    result["wall_time_s_total"] = time.perf_counter() - wall0
    print(format_ball_table(result))
    if folder is not None:
        print(f"report: {folder}")
    return result


def _scenarios(text: str) -> list[str]:
    names = [x.strip() for x in text.split(",") if x.strip()]
    bad = [x for x in names if x not in CHOICES]
    if bad or not names:
        name = bad[0] if bad else text
        raise argparse.ArgumentTypeError(f"unknown scenario {name!r} (choose from {', '.join(CHOICES)})")
    return names


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the seed 002 bench.

    ``python -m companion.experiments.lbmpc_002.bench_lbmpc [--scenario S] [--report DIR] [--seed N] [--jobs J]
    [--scheduler tcp://HOST:8786|local] [--throws N]``; exit 2 when the scheduler does not answer.
    """
    p = argparse.ArgumentParser(prog="companion bench lbmpc", description=__doc__.splitlines()[0])
    p.add_argument(
        "--scenario",
        default="all",
        type=_scenarios,
        help=f"one of {', '.join(CHOICES)}, or several separated by commas (default: all)",
    )
    p.add_argument("--report", type=Path, default=Path("runs/bench_lbmpc"), help="output folder")
    p.add_argument("--seed", type=int, default=None, help="SIM_SEED of every flight (default: the scenario's)")
    add_campaign_arguments(p)
    p.add_argument("--throws", type=int, default=None, help="ball catching: throws (default: the scenario's)")
    p.add_argument("--quick", action="store_true", help="ball catching: 10 throws")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(list(argv) if argv is not None else None)
    throws = args.throws if args.throws is not None else (10 if args.quick else None)
    try:
        summaries = run(
            args.scenario,
            report=args.report,
            seed=args.seed,
            jobs=args.jobs,
            scheduler=args.scheduler,
            throws=throws,
            progress=False if args.no_progress else None,
        )
    except CampaignError as exc:
        print(f"companion bench lbmpc: error: {exc}", file=sys.stderr)
        return 2
    errors = [s for s in summaries.values() if s.get("errors") or s.get("error")]
    return 1 if errors else 0


__all__ = ["CHOICES", "SCENARIOS", "fly_all", "main", "run"]


if __name__ == "__main__":
    raise SystemExit(main())
