"""``companion bench ftc_paper [--seeds N] [--jobs N]``: seed 004 §4.1-4.4 and the FDD trials, mean ± 95 % CI.

Every (scenario, controller, fault or fault-free, seed) is one in-process flight on the §2 model
(:func:`companion.ftc.ftc_flight.fly`; the seed draws the sensor noise), run by the experiments' flight runner
(:func:`companion.experiments.runner.run_flights`: ``--jobs`` forked workers, or Dask with ``--scheduler``). The
same seeds fly every controller, so comparisons are paired (:mod:`companion.experiments.statistics`). The FDD
trials (:mod:`companion.ftc.fdd_trials`) draw ``fdd_trials.draws`` random faults and fly ``fault_free`` fault-free
flights. Output in ``--report`` (default runs/bench_ftc_paper): results.json, results.md, one PNG per scenario.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from companion.experiments.campaign_options import add_campaign_arguments
from companion.experiments.ftc_004.ftc_metrics import flight_metrics
from companion.experiments.ftc_004.ftc_report import claim_verdicts, markdown, plot_scenario
from companion.experiments.ftc_004.ftc_scenario import FtcBench, load_ftc_bench, with_delay
from companion.experiments.report import write_results
from companion.experiments.runner import CampaignError, run_flights
from companion.experiments.statistics import mean_ci
from companion.experiments.validate import ScenarioError
from companion.ftc.fdd_trials import draw_fault, run_trial
from companion.ftc.ftc_flight import FlightSetup, fly
from companion.ftc.qball_model import load_qball_airframe

TRACE_HZ = 20.0
FAULT_FREE = -1


def fly_task(
    path: str, scenario: str, label: str, fault: int, seed: int, keep_trace: bool, report: Callable[[float], None]
) -> dict[str, Any]:
    """One flight: its metrics (and a 20 Hz trace of position/reference when ``keep_trace``)."""
    bench = load_ftc_bench(path)
    sc = next(s for s in bench.scenarios if s.name == scenario)
    spec = next(c for c in sc.controllers if c.label == label)
    params = load_qball_airframe()
    alpha = sc.faults[fault].alpha if fault != FAULT_FREE else (1.0, 1.0, 1.0, 1.0)
    setup = FlightSetup(sc.duration_s, sc.fault_time_s, alpha, fdd=with_delay(bench.fdd, spec))
    rec = fly(params, spec.build(params), sc.make_reference(), setup, seed)
    report(1.0)
    out: dict[str, Any] = {"metrics": flight_metrics(rec, fault != FAULT_FREE)}
    if keep_trace:
        step = max(1, int(round(1.0 / (TRACE_HZ * (rec.t_s[1] - rec.t_s[0])))))
        out["trace"] = {
            "t_s": rec.t_s[::step].tolist(), "position_m": rec.position_m[::step].tolist(),
            "reference_m": rec.reference_m[::step].tolist(), "alpha_hat": rec.alpha_hat[::step].tolist(),
        }  # fmt: skip
    return out


def fdd_task(path: str, index: int, seed: int, faulty: bool, report: Callable[[float], None]) -> dict[str, Any]:
    """One FDD trial: draw ``index`` of the seeded stream (faulty) or a fault-free flight."""
    bench = load_ftc_bench(path)
    rng = np.random.default_rng(10_000 + index)
    draw = draw_fault(rng) if faulty else None
    trial = run_trial(load_qball_airframe(), draw, seed, config=bench.fdd)
    report(1.0)
    return {
        "alpha": list(draw.alpha) if draw else None, "onset_s": draw.onset_s if draw else None,
        "detection_delay_s": trial.detection_delay_s, "isolation_correct": trial.isolation_correct,
        "identification_delay_s": trial.identification_delay_s, "identification_error": trial.identification_error,
        "false_alarm": trial.false_alarm,
    }  # fmt: skip


def _ci(values: Sequence[float]) -> dict[str, Any]:
    m = mean_ci(values)
    return {"mean": m.mean, "half_width": m.half_width, "n": m.n, "dropped": m.dropped}


def summarize_trials(trials: list[dict[str, Any]], bench: FtcBench) -> dict[str, Any]:
    """Acceptance figures of the FDD trials."""
    faulty = [t for t in trials if t["alpha"] is not None]
    free = [t for t in trials if t["alpha"] is None]
    det = [t["detection_delay_s"] for t in faulty]
    limit = bench.trials.get("detection_time_s", 0.3)
    tol = bench.trials.get("identification_tolerance", 0.05)
    return {
        "draws": len(faulty), "fault_free_flights": len(free),
        "detected_within_time": sum(1 for d in det if math.isfinite(d) and 0.0 <= d <= limit),
        "detection_time_s": limit, "identification_tolerance": tol,
        "detection_delay_s": _ci(det), "detection_delay_max_s": max(det) if det else math.nan,
        "isolation_correct": sum(bool(t["isolation_correct"]) for t in faulty),
        "identification_delay_s": _ci([t["identification_delay_s"] for t in faulty]),
        "identification_delay_max_s": max((t["identification_delay_s"] for t in faulty), default=math.nan),
        "identification_error_max": max((t["identification_error"] for t in faulty), default=math.nan),
        "identified_within_tolerance": sum(1 for t in faulty if t["identification_error"] <= tol),
        "false_alarms_fault_free": sum(bool(t["false_alarm"]) for t in free),
        "false_alarms_before_onset": sum(bool(t["false_alarm"]) for t in faulty),
        "trials": trials,
    }  # fmt: skip


def run(
    *,
    seeds: int | None = None,
    report: Path,
    jobs: int | None = None,
    scheduler: str | None = None,
    scenario_file: str | None = None,
    progress: bool | None = None,
) -> dict[str, Any]:
    """Fly everything, write results.json / results.md / PNGs into ``report``; the summary."""
    bench = load_ftc_bench(scenario_file)
    n = seeds if seeds is not None else bench.seeds
    if n < 1:
        raise CampaignError(f"--seeds must be >= 1, got {n}")
    seed_list = [bench.first_seed + i for i in range(n)]
    tasks: list[tuple[Any, ...]] = []
    names: list[str] = []
    for sc in bench.scenarios:
        for spec in sc.controllers:
            for fault in (FAULT_FREE, *range(len(sc.faults))):
                for seed in seed_list:
                    tasks.append((bench.source_file, sc.name, spec.label, fault, seed, seed == seed_list[0]))
                    names.append(f"{sc.name}/{spec.label}/{fault}/{seed}")
    t0 = time.monotonic()
    flights = run_flights(fly_task, tasks, names, jobs=jobs, scheduler=scheduler, progress=progress)
    n_draws, n_free = int(bench.trials.get("draws", 40)), int(bench.trials.get("fault_free", 20))
    fdd_tasks = [(bench.source_file, i, 100 + i, True) for i in range(n_draws)]
    fdd_tasks += [(bench.source_file, i, 500 + i, False) for i in range(n_free)]
    trials = run_flights(fdd_task, fdd_tasks, [f"fdd/{i}" for i in range(len(fdd_tasks))], jobs=jobs,
                         scheduler=scheduler, progress=progress)  # fmt: skip
    wall = time.monotonic() - t0
    per: dict[tuple[str, str, int], list[dict[str, Any]]] = {}
    traces: dict[tuple[str, str, int], dict[str, Any]] = {}
    for task, out in zip(tasks, flights, strict=True):
        key = (task[1], task[2], task[3])
        per.setdefault(key, []).append(out["metrics"])
        if "trace" in out:
            traces[key] = out["trace"]
    results: dict[str, Any] = {
        "command": f"companion bench ftc_paper --seeds {n}", "seeds": seed_list, "source": bench.source,
        "scenario_file": Path(bench.source_file).name, "wall_time_s": wall, "scenarios": {},
        "fdd_trials": summarize_trials(trials, bench),
    }  # fmt: skip
    from companion.experiments.ftc_004 import ftc_step  # step times of each controller part (also `bench ftc_step`)

    results["step_times"] = ftc_step.run(2000)
    report.mkdir(parents=True, exist_ok=True)
    for sc in bench.scenarios:
        entry: dict[str, Any] = {"section": sc.section, "title": sc.title, "fault_time_s": sc.fault_time_s,
                                 "faults": [f.label for f in sc.faults], "controllers": {}}  # fmt: skip
        for spec in sc.controllers:
            cols: dict[str, Any] = {}
            for fault in (FAULT_FREE, *range(len(sc.faults))):
                runs = per[(sc.name, spec.label, fault)]
                keys = [k for k in runs[0] if k not in ("diverged", "fdd_false_alarm")]
                col: dict[str, Any] = {k: _ci([r.get(k, math.nan) for r in runs]) for k in keys}
                col["per_seed"] = {k: [r.get(k, math.nan) for r in runs] for k in keys}
                col["diverged"] = sum(bool(r["diverged"]) for r in runs)
                col["recovered"] = sum(1 for r in runs if math.isfinite(r.get("recovery_time_s", math.nan)))
                col["fdd_false_alarms"] = sum(bool(r.get("fdd_false_alarm")) for r in runs)
                cols["fault_free" if fault == FAULT_FREE else sc.faults[fault].label] = col
            entry["controllers"][spec.label] = cols
        entry["claims"] = claim_verdicts(sc, entry)
        entry["plot"] = plot_scenario(sc, traces, report).name
        results["scenarios"][sc.name] = entry
    write_results(report, results, markdown(results))
    return results


def main(argv: Sequence[str] | None = None) -> int:
    """CLI of the bench (also reached through ``companion bench ftc_paper``)."""
    ap = argparse.ArgumentParser(prog="companion bench ftc_paper", description=__doc__)
    ap.add_argument("--seeds", type=int, default=None, help="number of seeds (default: the scenario file's)")
    ap.add_argument("--report", type=Path, default=Path("runs/bench_ftc_paper"), help="results folder")
    ap.add_argument("--scenario-file", default=None, help="default configs/scenarios/ftc_paper.toml")
    add_campaign_arguments(ap)
    args = ap.parse_args(list(argv or []))
    try:
        results = run(seeds=args.seeds, report=args.report, jobs=args.jobs, scheduler=args.scheduler,
                      scenario_file=args.scenario_file)  # fmt: skip
    except (CampaignError, ScenarioError) as exc:
        print(f"companion bench ftc_paper: error: {exc}", file=sys.stderr)
        return 2
    print((args.report / "results.md").read_text())
    held = [c["verdict"] for s in results["scenarios"].values() for c in s["claims"]]
    print(f"claims: {held.count('holds')} hold, {len(held) - held.count('holds')} do not; report in {args.report}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

__all__ = ["fdd_task", "fly_task", "main", "run", "summarize_trials"]
