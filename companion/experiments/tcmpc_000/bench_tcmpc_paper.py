"""``companion bench tcmpc_paper``: seed 000's simulation (section IV.A) and rig experiments (IV.B) over MAVLink.

For every scenario (``configs/scenarios/tcmpc_*.toml``, :mod:`.tcmpc_scenario`), controller and seed one lockstep
flight (:func:`.tcmpc_flight.fly_run`: plant-sitl over UDP, the onboard attitude loop chosen by SIM_INNER_LOOP,
the companion streaming attitude + thrust), measured on the vehicle's log (:mod:`.tcmpc_metrics`), summarised with
95 % CIs and paired orderings (:mod:`.tcmpc_report`), written to ``results.json`` / ``results.md`` and one PNG per
scenario in the report folder. Flights run ``--jobs`` at a time (:func:`companion.experiments.runner.run_flights`).

The scenarios (defaults in brackets): ``tcmpc_sim_calm`` and ``tcmpc_sim_wind`` (take-off to (0, 0, 1) m, the wind
from 0.7 m, a 10 deg yaw pulse; TCMPC vs AEMPC vs EMPC vs PID), ``tcmpc_rig_pulse`` (the 15 deg yaw pulse on the
rig; TCMPC vs unconstrained MPC vs PID), ``tcmpc_rig_wind`` (the same with the fan V_B = [1.3, 2.8, 0.2] m/s,
9.5-18 s; TCMPC vs PID vs EMPC), ``tcmpc_rig_sine`` (sinusoidal attitude tracking with the fan; TCMPC vs EMPC vs
PID). ``python -m companion.experiments.tcmpc_000.bench_tcmpc_paper --help`` lists the options.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from companion.experiments.digest import results_digest
from companion.experiments.runner import CampaignError, add_campaign_arguments, describe_executor, run_flights
from companion.experiments.tcmpc_000.tcmpc_flight import RunData, fly_run
from companion.experiments.tcmpc_000.tcmpc_metrics import run_metrics
from companion.experiments.tcmpc_000.tcmpc_report import plot_runs, summarise, write_report
from companion.experiments.tcmpc_000.tcmpc_scenario import SCENARIOS, load_tcmpc_scenario

DEFAULT_REPORT = Path("runs/bench_tcmpc_paper")


def _flight(
    name: str, label: str, seed: int, keep: bool, report: Callable[[float], None]
) -> tuple[dict[str, float], RunData | None, str]:
    """One flight's metrics (worker side), its data when ``keep`` (for the plots), and its error."""
    ts = load_tcmpc_scenario(name)
    run = fly_run(ts, label, seed, report)
    return run_metrics(ts, run), run if keep else None, run.error


def run(
    scenarios: Sequence[str] = SCENARIOS,
    *,
    seeds: int | None = None,
    report: Path = DEFAULT_REPORT,
    jobs: int | None = None,
    scheduler: str | None = None,
    progress: bool | None = None,
) -> dict[str, Any]:
    """Fly every scenario's controllers over its seeds; write the report; the summary."""
    loaded = [load_tcmpc_scenario(n) for n in scenarios]
    tasks, names = [], []
    for ts in loaded:
        seed_list = ts.scenario.seed_values(seeds)
        for c in ts.scenario.controllers:
            for seed in seed_list:
                tasks.append((ts.name, c.label, seed, seed == seed_list[0]))
                names.append(f"{ts.name}:{c.label}:{seed}")
    wall0 = time.perf_counter()
    results = run_flights(_flight, tasks, names, jobs=jobs, scheduler=scheduler, progress=progress)
    wall = time.perf_counter() - wall0
    summaries, errors, figures = [], [], []
    report.mkdir(parents=True, exist_ok=True)
    n_seeds = 0
    for ts in loaded:
        metrics: dict[str, list[dict[str, float]]] = {}
        kept: dict[str, RunData] = {}
        for (name, label, seed, _), (m, data, error) in zip(tasks, results, strict=True):
            if name != ts.name:
                continue
            metrics.setdefault(label, []).append(m)
            if data is not None:
                kept[label] = data
            if error:
                errors.append(f"{name}:{label}:{seed}: {error}")
        n_seeds = max(len(v) for v in metrics.values())
        summaries.append(summarise(ts, metrics))
        figures += [str(p) for p in plot_runs(ts, kept, report)]
    extra = {"flights": len(tasks), "wall_s": wall, "errors": errors, "figures": figures,
             "executor": describe_executor(jobs, scheduler), "command": " ".join(sys.argv)}  # fmt: skip
    text = write_report(report, summaries, n_seeds, extra)
    print(text)
    print(f"{len(tasks)} flights in {wall:.0f} s ({describe_executor(jobs, scheduler)}); {len(errors)} failed")
    for e in errors:
        print(f"  failed: {e}")
    print(f"results digest {results_digest(summaries)}; report in {report}")
    return {"summaries": summaries, "errors": errors, "wall_s": wall}


def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry."""
    ap = argparse.ArgumentParser(description="seed 000 (TCMPC) simulation and rig experiments over MAVLink")
    ap.add_argument("--seeds", type=int, default=None, help="seeds per controller (default: the scenario's, 10)")
    ap.add_argument("--scenarios", default="all", help=f"comma-separated subset of {', '.join(SCENARIOS)}, or all")
    ap.add_argument("--report", type=Path, default=DEFAULT_REPORT, help="results folder")
    add_campaign_arguments(ap)
    args = ap.parse_args(argv)
    chosen = list(SCENARIOS) if args.scenarios == "all" else [s.strip() for s in args.scenarios.split(",")]
    unknown = [s for s in chosen if s not in SCENARIOS]
    if unknown:
        print(f"tcmpc_paper: unknown scenario(s) {unknown}; known: {', '.join(SCENARIOS)}", file=sys.stderr)
        return 2
    try:
        out = run(chosen, seeds=args.seeds, report=args.report, jobs=args.jobs, scheduler=args.scheduler)
    except CampaignError as exc:
        print(f"tcmpc_paper: error: {exc}", file=sys.stderr)
        return 2
    return 0 if not out["errors"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
