"""``companion bench ftc_paper [--seeds N] [--jobs N]``: seed 004 §4.1-4.4 and the FDD trials, mean ± 95 % CI.

Every (scenario, controller, fault or fault-free, seed) is one flight over MAVLink in lockstep against its own
``plant-sitl`` process (:func:`companion.experiments.ftc_004.ftc_lockstep.fly_lockstep`: qball_x4 airframe,
``SIM_SEED`` = the seed, the controller's ``vehicle_params`` such as its onboard SIM_INNER_LOOP, the seed's [chosen]
force disturbance, the fault as the plant's timed SIM_FLT_* fault), run by the experiments' flight runner
(:func:`companion.experiments.runner.run_flights`: ``--jobs`` forked workers, or Dask with ``--scheduler``). A
lockstep flight depends only on its task, so the tables do not depend on ``--jobs``. The same seeds and limits fly
every controller, so comparisons are paired (:mod:`companion.experiments.statistics`).

``--model-crosscheck`` also flies every task in-process on the §2 model (:func:`companion.ftc.ftc_flight.fly`, the
seed drawing its sensor noise) and writes those tables under ``model_crosscheck`` (results.json only): a check of
the model against the plant, not the bench's result. The FDD trials (:mod:`companion.ftc.fdd_trials`, in-process on
the §2 model) draw ``fdd_trials.draws`` random faults and fly ``fault_free`` fault-free flights; the FDD timings
of the flown scenarios are in the scenario tables. Output in ``--report`` (default runs/bench_ftc_paper):
results.json, results.md, one PNG per scenario.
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
from companion.experiments.ftc_004.ftc_lockstep import LockstepFlight, disturbance_params, fly_lockstep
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


def _int_if_whole(v: float) -> float:
    return int(v) if float(v).is_integer() else v  # plant-sitl refuses "5.0" for an INT32 such as SIM_INNER_LOOP


def fly_task(
    path: str,
    scenario: str,
    label: str,
    fault: int,
    seed: int,
    keep_trace: bool,
    model: bool,
    report: Callable[[float], None],
) -> dict[str, Any]:
    """One flight (over MAVLink; on the §2 model with ``model``): its metrics (+ a 20 Hz trace if ``keep_trace``)."""
    bench = load_ftc_bench(path)
    sc = next(s for s in bench.scenarios if s.name == scenario)
    spec = next(c for c in sc.controllers if c.label == label)
    params = load_qball_airframe()
    alpha = sc.faults[fault].alpha if fault != FAULT_FREE else (1.0, 1.0, 1.0, 1.0)
    extra: dict[str, Any] = {}
    if model:
        setup = FlightSetup(sc.duration_s, sc.fault_time_s, alpha, fdd=with_delay(bench.fdd, spec))
        rec = fly(params, spec.build(params), sc.make_reference(), setup, seed)
    else:
        vehicle_params = {k: _int_if_whole(v) for k, v in spec.vehicle_params}
        flight = LockstepFlight(
            params, spec.build(params), sc.make_reference(), sc.duration_s, sc.fault_time_s, alpha,
            sc.faults[fault].plant if fault != FAULT_FREE else "thrust", with_delay(bench.fdd, spec), seed,
            {**disturbance_params(seed, bench.disturbance_n), **vehicle_params}, send_gain_set=spec.kind == "gs_pid",
        )  # fmt: skip
        flown = fly_lockstep(flight, report)
        rec = flown.record
        extra = {"crashed": flown.crashed, "error": flown.error, "statustexts": list(flown.statustexts),
                 "fallbacks": flown.fallbacks, "fdd_updates": flown.fdd_updates,
                 "sim_time_s": flown.sim_time_s}  # fmt: skip
    report(1.0)
    out: dict[str, Any] = {"metrics": flight_metrics(rec, fault != FAULT_FREE), **extra}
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
    model_crosscheck: bool = False,
) -> dict[str, Any]:
    """Fly everything, write results.json / results.md / PNGs into ``report``; the summary."""
    bench = load_ftc_bench(scenario_file)
    n = seeds if seeds is not None else bench.seeds
    if n < 1:
        raise CampaignError(f"--seeds must be >= 1, got {n}")
    seed_list = [bench.first_seed + i for i in range(n)]
    tasks: list[tuple[Any, ...]] = []
    names: list[str] = []
    for model in (False, True) if model_crosscheck else (False,):
        for sc in bench.scenarios:
            for spec in sc.controllers:
                for fault in (FAULT_FREE, *range(len(sc.faults))):
                    for seed in seed_list:
                        tasks.append((bench.source_file, sc.name, spec.label, fault, seed, seed == seed_list[0], model))
                        names.append(f"{'model/' if model else ''}{sc.name}/{spec.label}/{fault}/{seed}")
    t0 = time.monotonic()
    flights = run_flights(fly_task, tasks, names, jobs=jobs, scheduler=scheduler, progress=progress)
    flown_wall = time.monotonic() - t0
    n_draws, n_free = int(bench.trials.get("draws", 40)), int(bench.trials.get("fault_free", 20))
    fdd_tasks = [(bench.source_file, i, 100 + i, True) for i in range(n_draws)]
    fdd_tasks += [(bench.source_file, i, 500 + i, False) for i in range(n_free)]
    trials = run_flights(fdd_task, fdd_tasks, [f"fdd/{i}" for i in range(len(fdd_tasks))], jobs=jobs,
                         scheduler=scheduler, progress=progress)  # fmt: skip
    wall = time.monotonic() - t0
    flown = [(t, o) for t, o in zip(tasks, flights, strict=True) if not t[6]]
    errors = [f"{t[1]}/{t[2]}/{t[3]}/seed {t[4]}: {o['error']}" for t, o in flown if o.get("error")]
    texts = sorted({x for _, o in flown for x in o.get("statustexts", [])})
    results: dict[str, Any] = {
        "command": f"companion bench ftc_paper --seeds {n}" + (f" --jobs {jobs}" if jobs else ""),
        "seeds": seed_list, "source": bench.source, "scenario_file": Path(bench.source_file).name,
        "flown": "over MAVLink in lockstep, one plant-sitl (qball_x4) per flight", "wall_time_s": wall,
        "flown_wall_time_s": flown_wall, "flights": len(flown), "flight_errors": errors,
        "sim_time_s": sum(float(o.get("sim_time_s", 0.0)) for _, o in flown),
        "disturbance_n": bench.disturbance_n, "fdd_statustexts": texts[:20],
        "fallbacks": sum(int(o.get("fallbacks", 0)) for _, o in flown), "scenarios": {},
        "fdd_trials": summarize_trials(trials, bench),
    }  # fmt: skip
    from companion.experiments.ftc_004 import ftc_step  # step times of each controller part (also `bench ftc_step`)

    results["step_times"] = ftc_step.run(2000)
    report.mkdir(parents=True, exist_ok=True)
    results["scenarios"] = _tables(bench, flown, report)
    if model_crosscheck:
        on_model = [(t, o) for t, o in zip(tasks, flights, strict=True) if t[6]]
        results["model_crosscheck"] = _tables(bench, on_model, None)
    write_results(report, results, markdown(results))
    return results


def _tables(bench: FtcBench, flights: list[tuple[tuple[Any, ...], dict[str, Any]]], plots: Path | None
            ) -> dict[str, Any]:  # fmt: skip
    """Per scenario: the mean ± CI of every metric per (controller, run), the claims and (``plots``) the PNG."""
    per: dict[tuple[str, str, int], list[dict[str, Any]]] = {}
    outs: dict[tuple[str, str, int], list[dict[str, Any]]] = {}
    traces: dict[tuple[str, str, int], dict[str, Any]] = {}
    for task, out in flights:
        key = (task[1], task[2], task[3])
        per.setdefault(key, []).append(out["metrics"])
        outs.setdefault(key, []).append(out)
        if "trace" in out:
            traces[key] = out["trace"]
    scenarios: dict[str, Any] = {}
    for sc in bench.scenarios:
        entry: dict[str, Any] = {"section": sc.section, "title": sc.title, "fault_time_s": sc.fault_time_s,
                                 "duration_s": sc.duration_s, "faults": [f.label for f in sc.faults],
                                 "controllers": {}}  # fmt: skip
        for spec in sc.controllers:
            cols: dict[str, Any] = {}
            for fault in (FAULT_FREE, *range(len(sc.faults))):
                runs = per[(sc.name, spec.label, fault)]
                keys = sorted({k for r in runs for k in r if k not in ("diverged", "fdd_false_alarm")})
                crashed = [o.get("crashed", False) for o in outs[(sc.name, spec.label, fault)]]
                col: dict[str, Any] = {k: _ci([r.get(k, math.nan) for r in runs]) for k in keys}
                col["per_seed"] = {k: [r.get(k, math.nan) for r in runs] for k in keys}
                col["diverged"] = sum(bool(r["diverged"]) for r in runs)
                col["crashed"] = sum(bool(c) for c in crashed)
                col["recovered"] = sum(1 for r in runs if math.isfinite(r.get("recovery_time_s", math.nan)))
                col["fdd_false_alarms"] = sum(bool(r.get("fdd_false_alarm")) for r in runs)
                cols["fault_free" if fault == FAULT_FREE else sc.faults[fault].label] = col
            entry["controllers"][spec.label] = cols
        entry["claims"] = claim_verdicts(sc, entry)
        if plots is not None:
            entry["plot"] = plot_scenario(sc, traces, plots).name
        scenarios[sc.name] = entry
    return scenarios


def main(argv: Sequence[str] | None = None) -> int:
    """CLI of the bench (also reached through ``companion bench ftc_paper``)."""
    ap = argparse.ArgumentParser(prog="companion bench ftc_paper", description=__doc__)
    ap.add_argument("--seeds", type=int, default=None, help="number of seeds (default: the scenario file's)")
    ap.add_argument("--report", type=Path, default=Path("runs/bench_ftc_paper"), help="results folder")
    ap.add_argument("--scenario-file", default=None, help="default configs/scenarios/ftc_paper.toml")
    ap.add_argument(
        "--model-crosscheck",
        action="store_true",
        help="also fly every task in-process on the section 2 model (results.json: model_crosscheck)",
    )
    add_campaign_arguments(ap)
    args = ap.parse_args(list(argv or []))
    try:
        results = run(seeds=args.seeds, report=args.report, jobs=args.jobs, scheduler=args.scheduler,
                      scenario_file=args.scenario_file, model_crosscheck=args.model_crosscheck)  # fmt: skip
    except (CampaignError, ScenarioError) as exc:
        print(f"companion bench ftc_paper: error: {exc}", file=sys.stderr)
        return 2
    print((args.report / "results.md").read_text())
    held = [c["verdict"] for s in results["scenarios"].values() for c in s["claims"]]
    print(f"claims: {held.count('holds')} hold, {len(held) - held.count('holds')} do not; report in {args.report}")
    print(
        f"wall time {results['wall_time_s']:.1f} s ({results['flights']} flights over MAVLink in "
        f"{results['flown_wall_time_s']:.1f} s, {results['sim_time_s']:.0f} vehicle s)"
    )
    return 1 if results["flight_errors"] else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

__all__ = ["fdd_task", "fly_task", "main", "run", "summarize_trials"]
