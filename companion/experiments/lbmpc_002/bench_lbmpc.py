"""``companion bench lbmpc``: seed 002's LBMPC experiments (§VI-A–D), flown over MAVLink in lockstep.

Scenarios (``configs/scenarios/lbmpc_*.toml``, :mod:`companion.experiments.lbmpc_002.bench_lbmpc_scenario`):

* ``ground_effect`` (Fig. 2): hover, 3 cm clearance, climb; the learned thrust ratio against the plant's gain.
* ``step_response`` (Fig. 3): x = −1 m ↔ +1 m every 3.5 s on the paper's printed model, plus a plant-error sweep;
  overshoot per step, LBMPC vs linear MPC, paired test per step.
* ``mislearning`` (Fig. 4): Υ × 10⁴ and a drift fault drive β̂ to its bounds at a 0.85 m hover; feasibility, true
  and estimated altitude against the floor.
* ``ball_catching`` (Fig. 5): :func:`companion.experiments.lbmpc_002.ball_campaign.run_catch_campaign` (held-out
  test seeds, catch rate with a Wilson interval).

Every scenario flies ``--seeds`` seeds (default: the scenario's, 20) per controller; the tables are mean ± 95 % CI
with orderings from the paired test (:mod:`companion.experiments.lbmpc_002.bench_lbmpc_seeds`), written as
``results.json`` / ``results.md`` per scenario, the first seed's figures in ``seed_<n>/``, and ``run.json`` (command,
wall and CPU time, load) in the report folder; the README's tables come from a committed copy
(:mod:`companion.experiments.lbmpc_002.lbmpc_readme`).

Every (scenario, controller) is one flight over UDP in lockstep against ``plant-sitl`` on the Pelican
airframe with the ground effect on (:mod:`companion.experiments.lbmpc_002.bench_lbmpc_flight`); flights run
``jobs`` at a time in worker processes (default: one per core; each flight is two processes taking turns) or on a
Dask cluster (``scheduler``, :mod:`companion.experiments.runner`), with the same numbers either way (the closing line
prints :func:`companion.experiments.digest.results_digest` of the flights).
Metrics: :mod:`companion.experiments.lbmpc_002.bench_lbmpc_metrics`; tables, JSON and PNGs:
:mod:`companion.experiments.lbmpc_002.bench_lbmpc_report`.

Run: ``companion bench lbmpc [--scenario NAME|all] [--report DIR] [--seed N] [--seeds N] [--jobs N]
[--scheduler ADDRESS]`` or
``python -m companion.experiments.lbmpc_002.bench_lbmpc --help``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import resource
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from companion.controller_configs import configs_dir
from companion.experiments.digest import results_digest
from companion.experiments.lbmpc_002.bench_lbmpc_flight import LbmpcRun, fly_run
from companion.experiments.lbmpc_002.bench_lbmpc_metrics import analyse
from companion.experiments.lbmpc_002.bench_lbmpc_report import write_report
from companion.experiments.lbmpc_002.bench_lbmpc_scenario import LbmpcScenario, load_lbmpc_scenario
from companion.experiments.lbmpc_002.bench_lbmpc_seeds import aggregate, markdown
from companion.experiments.report import write_results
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


def seed_list(lb: LbmpcScenario, seed: int | None, seeds: int | None) -> list[int]:
    """SIM_SEED of each flight: ``seeds`` (default the scenario's) consecutive seeds from ``seed`` (or its first)."""
    first = lb.scenario.first_seed if seed is None else seed
    count = lb.scenario.seeds if seeds is None else seeds
    if count < 1:
        raise ValueError(f"seeds must be >= 1, got {count}")
    return [first + i for i in range(count)]


def run(
    which: str | Sequence[str] = "all",
    *,
    report: Path | None = None,
    seed: int | None = None,
    seeds: int | None = None,
    jobs: int | None = None,
    scheduler: str | None = None,
    throws: int | None = None,
    progress: bool | None = None,
) -> dict[str, Any]:
    """Fly the selected scenarios, print their tables, write the report folder; returns the summaries.

    ``which`` is a name of :data:`CHOICES` or several; the report folder gets one subfolder per scenario.
    ``seeds`` flights per controller (default: the scenario's ``seeds``), SIM_SEED from ``seed`` (default: the
    scenario's ``first_seed``) on: the summary is the table over the seeds
    (:func:`~companion.experiments.lbmpc_002.bench_lbmpc_seeds.aggregate`) plus each seed's own summary.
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
    tasks = [(lb, label, s) for lb in scenarios for s in seed_list(lb, seed, seeds) for label in lb.labels]
    wall0 = time.perf_counter()
    runs = fly_all(tasks, jobs, progress, scheduler) if tasks else []
    summaries: dict[str, Any] = {}
    for name, lb in zip(names, scenarios, strict=True):
        mine = [r for r in runs if r.scenario == lb.name]
        per_seed = {s: analyse(lb, {r.label: r for r in mine if r.seed == s}) for s in seed_list(lb, seed, seeds)}
        table = aggregate(lb, per_seed)
        text = markdown(table)
        print("\n" + text)
        summary = {"table": table, "per_seed": {str(s): v for s, v in per_seed.items()}}
        if report is not None:
            first = min(per_seed)
            files = write_results(report / name, summary, text, table_name="results.md", indent=1)
            files += write_report(
                report / name / f"seed_{first}", per_seed[first], {r.label: r for r in mine if r.seed == first}
            )
            print(f"report: {report / name} ({', '.join(p.name for p in files)})")
        summaries[name] = summary
    if tasks:
        wall = time.perf_counter() - wall0
        print(f"\nwall time {wall:.1f} s for {len(tasks)} flights ({describe_executor(jobs, scheduler)})")
        print(f"results digest (all but the timings): {results_digest(runs)}")
        for summary in summaries.values():
            summary["table"]["wall_time_s_all_flights"] = wall
    if "ball_catching" in chosen:
        summaries["ball_catching"] = _ball_catching(report, throws, seeds, jobs, scheduler, progress)
    return summaries


def _ball_catching(
    report: Path | None,
    throws: int | None,
    seeds: int | None = None,
    jobs: int | None = None,
    scheduler: str | None = None,
    progress: bool | None = None,
) -> dict[str, Any]:
    """Seed 002 §VI-D on the held-out test seeds (:mod:`companion.experiments.lbmpc_002.ball_campaign`)."""
    from companion.experiments.lbmpc_002 import ball_campaign

    path = configs_dir() / "scenarios" / f"{BALL_SCENARIO}.toml"
    folder = report / "ball_catching" if report is not None else None
    wall0 = time.perf_counter()
    try:
        table = ball_campaign.run_catch_campaign(
            path, seeds=seeds, throws=throws, jobs=jobs, scheduler=scheduler, report_dir=folder, progress=progress
        )
    except ImportError as exc:
        print(f"\n== ball catching: not available ({exc})")
        return {"error": f"not available: {exc}"}
    table["wall_time_s"] = time.perf_counter() - wall0
    text = ball_campaign.markdown(table)
    print("\n" + text + f"\nwall time {table['wall_time_s']:.1f} s for {len(table['test_seeds'])} flights")
    if folder is not None:
        write_results(folder, {"table": table}, text, table_name="results.md", indent=1)
        print(f"report: {folder}")
    return {"table": table}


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
    p.add_argument("--seed", type=int, default=None, help="SIM_SEED of the first seed (default: the scenario's)")
    p.add_argument("--seeds", type=int, default=None, help="seeds per controller (default: the scenario's, 20)")
    add_campaign_arguments(p)
    p.add_argument("--throws", type=int, default=None, help="ball catching: throws per test seed (default: scenario's)")
    p.add_argument("--quick", action="store_true", help="ball catching: 3 throws per test seed")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(list(argv) if argv is not None else None)
    throws = args.throws if args.throws is not None else (3 if args.quick else None)
    wall0, load0 = time.perf_counter(), os.getloadavg()[0]
    try:
        summaries = run(
            args.scenario,
            report=args.report,
            seed=args.seed,
            seeds=args.seeds,
            jobs=args.jobs,
            scheduler=args.scheduler,
            throws=throws,
            progress=False if args.no_progress else None,
        )
    except CampaignError as exc:
        print(f"companion bench lbmpc: error: {exc}", file=sys.stderr)
        return 2
    wall = time.perf_counter() - wall0
    load1 = os.getloadavg()[0]
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime  # every flight process is a waited child
    print(
        f"\ncompanion bench lbmpc: {wall:.1f} s wall in all, {cpu:.0f} s CPU (this process and every flight's); "
        f"1-min load average {load0:.1f} -> {load1:.1f}"
    )
    run_info = {
        "command": "companion bench lbmpc " + " ".join(list(argv) if argv is not None else sys.argv[1:]),
        "scenarios": sorted(summaries),
        "seeds": args.seeds,
        "jobs": args.jobs,
        "cpus": os.cpu_count(),
        "wall_time_s": wall,
        "cpu_time_s": cpu,
        "load_average_1min": [load0, load1],
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%MZ"),
    }
    args.report.mkdir(parents=True, exist_ok=True)
    (args.report / "run.json").write_text(json.dumps(run_info, indent=1) + "\n")
    errors = [s for s in summaries.values() if s.get("error") or s.get("table", {}).get("errors")]
    return 1 if errors else 0


__all__ = ["CHOICES", "SCENARIOS", "fly_all", "main", "run", "seed_list"]


if __name__ == "__main__":
    raise SystemExit(main())
