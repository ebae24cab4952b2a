"""``companion bench ftmpc_paper``: seed 004 §4.5-4.6 flown over MAVLink in lockstep (issue 19).

Scenario 1 (configs/scenarios/ftmpc_hover_faults.toml): plain MPC / FT-MPC with the true α / FT-MPC + α MHE from the
ground to hover at (2, 3, 4) m, faults α = (0.9, 0.7, 0.8, 1.0) at 5 s; per seed the steady-state position and
attitude errors, the MHE's convergence time (first time after the fault from which max |α̂ − α| ≤ 0.05 holds to the
end) and final error; mean ± 95 % CI over seeds and the paired test (:mod:`companion.experiments.statistics`).
The MHE acceptance over random fault draws runs in-process (:func:`companion.ftc.mhe_report.fault_draw_run`).
Scenario 2 (configs/scenarios/ftmpc_flatness_replan.toml): the flatness plan (0, 0) → (20, 30) m fault-free, with
the rotor-4 fault and no re-plan, and re-planned at 2.5 s; the ρ reading table (:mod:`companion.ftc.flatness_report`).
Flights: :func:`~.rotor_flight.fly_rotors`, ``jobs`` at a time (:func:`companion.experiments.runner.run_flights`).
Writes results.json / results.md and PNGs into ``--report``.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from companion.experiments.ftmpc_004.bench_ftmpc_report import markdown, plots
from companion.experiments.ftmpc_004.qball_frames import px4_alpha_params
from companion.experiments.ftmpc_004.rotor_controllers import FlatTracker, HoverController
from companion.experiments.ftmpc_004.rotor_flight import ParamEvent, fly_rotors
from companion.experiments.report import write_results
from companion.experiments.runner import CampaignError, add_campaign_arguments, describe_executor, run_flights
from companion.experiments.statistics import mean_ci, ordering, paired_test
from companion.ftc.flatness_reference import FlatnessReference
from companion.ftc.flatness_report import READINGS, reading_figures
from companion.ftc.mhe_report import fault_draw_run, random_alphas
from companion.ftc.qball_model import load_qball_airframe
from mavlink_bridge import resources

S1, S2 = "ftmpc_hover_faults", "ftmpc_flatness_replan"
_TRACE_EVERY = 5  # plots keep every 5th tick (10 Hz)


class ScenarioError(ValueError):
    """A scenario file is missing or lacks a key; the message names the file and the key."""


def load(name: str) -> dict[str, Any]:
    """configs/scenarios/<name>.toml as a table (errors name the file)."""
    path = resources.config_folder("scenarios") / f"{name}.toml"
    return dict(resources.read_toml(path, ScenarioError, "scenario"))


def _get(sc: dict[str, Any], key: str) -> Any:
    if key not in sc:
        raise ScenarioError(f"configs/scenarios/{sc.get('name', '?')}.toml: key {key!r} is missing")
    return sc[key]


def _convergence_s(t: np.ndarray, err: np.ndarray, t_fault: float, tol: float) -> float:
    after = t >= t_fault
    bad = np.nonzero(after & (err > tol))[0]
    if not bad.size:
        return 0.0
    return float("inf") if bad[-1] == t.size - 1 else float(t[bad[-1] + 1] - t_fault)


def hover_flight(kind: str, seed: int, report: Callable[[float], None]) -> dict[str, Any]:
    """One scenario-1 flight; its metrics and a 10 Hz trace."""
    sc, p = load(S1), load_qball_airframe()
    alpha = np.asarray(_get(sc, "alpha_after"), dtype=float)
    ref = np.asarray(_get(sc, "reference_xyz_psi"), dtype=float)
    t_fault, dur = float(_get(sc, "fault_time_s")), float(_get(sc, "duration_s"))
    ctl = HoverController(p, kind, ref, fault_time_s=t_fault, alpha_after=alpha, fdd_delay_s=float(sc["fdd_delay_s"]))
    rec = fly_rotors(ctl, max_pwm=p.max_pwm, duration_s=dur, vehicle_params={"SIM_SEED": seed},
                     events=[ParamEvent(t_fault, px4_alpha_params(tuple(alpha)))], progress=report)  # fmt: skip
    a = rec.arrays()
    t, y = a["t_s"], a["y"]
    steady = t >= dur - float(_get(sc, "steady_window_s"))
    pos_err = np.linalg.norm(y[:, 0:3] - ref[:3], axis=1)
    att_err = np.linalg.norm(y[:, 3:6] - np.array([0.0, 0.0, ref[3]]), axis=1)
    a_err = np.abs(a["alpha_hat"] - np.where(t[:, None] >= t_fault, alpha, 1.0)).max(axis=1)
    return {
        "scenario": S1, "controller": kind, "seed": seed, "error": rec.error, "wall_s": rec.wall_s,
        "steady_position_error_m": float(pos_err[steady].mean()) if steady.any() else float("nan"),
        "steady_attitude_error_rad": float(att_err[steady].mean()) if steady.any() else float("nan"),
        "alpha_convergence_s": _convergence_s(t, a_err, t_fault, float(sc["alpha_tolerance"])),
        "alpha_final_error": float(a_err[-1]) if a_err.size else float("nan"),
        "step_ms": (a["step_s"] * 1e3).tolist(),
        "trace": {"t_s": t[::_TRACE_EVERY].tolist(), "position_error_m": pos_err[::_TRACE_EVERY].tolist(),
                  "alpha_hat": a["alpha_hat"][::_TRACE_EVERY].tolist()},
    }  # fmt: skip


def flat_flight(variant: str, seed: int, report: Callable[[float], None]) -> dict[str, Any]:
    """One scenario-2 flight; its metrics and a 10 Hz trace."""
    sc, p = load(S2), load_qball_airframe()
    (sx, sy, sz), (gx, gy, gz) = _get(sc, "start_xyz"), _get(sc, "goal_xyz")
    ref = FlatnessReference(start_ned_m=(sx, -sy, -sz), goal_ned_m=(gx, -gy, -gz), max_thrust_n=sc["max_thrust_n"],
                            rho=sc["rho"], reading=sc["reading"], airframe=p)  # fmt: skip
    faulty = variant != "nominal_fault_free"
    alpha = np.asarray(_get(sc, "fault_rotor_alpha"), dtype=float) if faulty else np.ones(4)
    start, t_fault = float(_get(sc, "hover_before_s")), float(_get(sc, "fault_time_s"))
    ctl = FlatTracker(p, ref, start_s=start, fault_time_s=t_fault, alpha_after=alpha,
                      fdd_delay_s=float(sc["fdd_delay_s"]), replan=variant.startswith("replanned"),
                      fdd="mhe" if variant.endswith("_mhe") else "truth")  # fmt: skip
    dur = start + float(_get(sc, "after_s"))
    events = [ParamEvent(start + t_fault, px4_alpha_params(tuple(alpha)))] if faulty else []
    rec = fly_rotors(ctl, max_pwm=p.max_pwm, duration_s=dur, vehicle_params={"SIM_SEED": seed}, events=events,
                     progress=report)  # fmt: skip
    a = rec.arrays()
    t, y = a["t_s"] - start, a["y"]
    goal = np.array([gx, gy, gz], dtype=float)
    t_f = ctl.replanned_t_f_s if ctl.replanned_t_f_s is not None else ref.t_f_s
    dist = np.linalg.norm(y[:, 0:3] - goal, axis=1)
    k_f = min(int(np.searchsorted(t, t_f)), t.size - 1) if t.size else 0
    plan_pos = np.asarray(ctl.reference_log, dtype=float).reshape(-1, 3)
    during = (t >= 0) & (t <= t_f)
    tol = float(sc["arrive_tolerance_m"])
    outside = np.nonzero((t >= 0) & (dist > tol))[0]
    arrive = float(t[outside[-1] + 1]) if outside.size and outside[-1] + 1 < t.size else float("nan")
    sat = np.asarray(ctl.saturated, dtype=bool).reshape(-1, 4)[(t >= 0) & (t <= t_f)]
    return {
        "scenario": S2, "controller": variant, "seed": seed, "error": rec.error, "wall_s": rec.wall_s,
        "plan_t_f_s": float(ref.t_f_s), "flown_t_f_s": float(t_f),
        "fdd_alpha": None if ctl.fdd_alpha is None else ctl.fdd_alpha.tolist(),
        "distance_at_t_f_m": float(dist[k_f]) if dist.size else float("nan"),
        "nominal_t_f_distance_m": float(dist[min(int(np.searchsorted(t, ref.t_f_s)), t.size - 1)]) if t.size else 0.0,
        "peak_tracking_error_m": float(np.linalg.norm(y[during, :3] - plan_pos[during], axis=1).max()),
        "arrival_s": arrive,
        "saturated_fraction_plan": float(sat.any(axis=1).mean()) if sat.size else float("nan"),
        "rotor4_saturated_fraction_plan": float(sat[:, 3].mean()) if sat.size else float("nan"),
        "step_ms": (a["step_s"] * 1e3).tolist(),
        "trace": {"t_s": t[::_TRACE_EVERY].tolist(), "xy_m": y[::_TRACE_EVERY, :2].tolist(),
                  "distance_m": dist[::_TRACE_EVERY].tolist(),
                  "tracking_error_m": np.linalg.norm(y[:, :3] - plan_pos, axis=1)[::_TRACE_EVERY].tolist(),
                  "rotor4_command": (a["pwm"][:, 3] / p.max_pwm)[::_TRACE_EVERY].tolist(),
                  "rotor4_bound": (np.asarray(ctl.cap_log)[:, 3] / p.max_pwm)[::_TRACE_EVERY].tolist()},
    }  # fmt: skip


def _work(scenario: str, kind: str, seed: int, report: Callable[[float], None]) -> dict[str, Any]:
    return hover_flight(kind, seed, report) if scenario == S1 else flat_flight(kind, seed, report)


def _summaries(runs: list[dict[str, Any]], keys: Sequence[str]) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for kind in dict.fromkeys(r["controller"] for r in runs):
        mine = [r for r in runs if r["controller"] == kind]
        entry: dict[str, Any] = {"errors": [r["error"] for r in mine if r["error"]], "seeds": len(mine)}
        for k in keys:
            ci = mean_ci([r[k] for r in mine])
            entry[k] = {"mean": ci.mean, "ci95": ci.half_width, "n": ci.n}
        steps = np.concatenate([np.asarray(r["step_ms"]) for r in mine]) if mine else np.zeros(0)
        entry["step_ms_p50"], entry["step_ms_p99"] = np.percentile(steps, [50, 99]).tolist() if steps.size else [0, 0]
        out[kind] = entry
    return out


def run(*, seeds: int | None, jobs: int | None, scheduler: str | None, report: Path | None,
        mhe_draws: int | None = None) -> dict[str, Any]:  # fmt: skip
    """Fly both scenarios, print the tables, write the report folder; the summary."""
    s1, s2 = load(S1), load(S2)
    n1 = seeds or int(s1["seeds"])
    n2 = min(n1, int(s2["seeds"]))
    tasks = [(S1, k, seed) for seed in range(1, n1 + 1) for k in s1["controllers"]]
    tasks += [(S2, v, seed) for seed in range(1, n2 + 1) for v in s2["variants"]]
    wall0 = time.perf_counter()
    runs = run_flights(_work, tasks, [f"{k} seed {s}" for _, k, s in tasks], jobs=jobs, scheduler=scheduler)
    wall = time.perf_counter() - wall0
    r1 = [r for r in runs if r["scenario"] == S1]
    r2 = [r for r in runs if r["scenario"] == S2]
    summary: dict[str, Any] = {
        "command": f"companion bench ftmpc_paper --seeds {n1}", "executor": describe_executor(jobs, scheduler),
        "wall_time_s": wall, "flights": len(tasks),
        "scenario1": _summaries(r1, ("steady_position_error_m", "steady_attitude_error_rad", "alpha_convergence_s",
                                     "alpha_final_error")),
        "scenario2": _summaries(r2, ("distance_at_t_f_m", "nominal_t_f_distance_m", "peak_tracking_error_m",
                                     "arrival_s", "saturated_fraction_plan",
                                     "rotor4_saturated_fraction_plan")),
        "scenario2_t_f": {"plan_s": r2[0]["plan_t_f_s"] if r2 else None,
                          "replanned_s": next((r["flown_t_f_s"] for r in r2 if r["controller"] == "replanned"), None),
                          "replanned_mhe_s": [r["flown_t_f_s"] for r in r2 if r["controller"] == "replanned_mhe"],
                          "mhe_fdd_alpha": [r["fdd_alpha"] for r in r2 if r["controller"] == "replanned_mhe"]},
    }  # fmt: skip
    plain = [r["steady_position_error_m"] for r in r1 if r["controller"] == "plain_mpc"]
    for kind in ("ft_mpc_known", "ft_mpc_mhe"):
        ft = [r["steady_position_error_m"] for r in r1 if r["controller"] == kind]
        reduction = [1.0 - f / q for f, q in zip(ft, plain, strict=True)]
        ci = mean_ci(reduction)
        summary["scenario1"][kind]["reduction_vs_plain"] = {"mean": ci.mean, "ci95": ci.half_width, "n": ci.n}
        summary["scenario1"][kind]["paired_p_vs_plain"] = paired_test(ft, plain).p_value
        summary["scenario1"][kind]["ordering_vs_plain"] = ordering(ft, plain, (kind, "plain_mpc"))
    summary["mhe_draws"] = mhe_acceptance(mhe_draws or int(s1["mhe_draws"]), float(s1["alpha_tolerance"]))
    summary["rho_readings"] = rho_table()
    text = markdown(summary)
    print(text)
    if report is not None:
        files = write_results(report, summary, text)
        files += plots(report, r1, r2)
        print(f"report: {report} ({', '.join(p.name for p in files)})")
    return summary


def mhe_acceptance(draws: int, tolerance: float) -> dict[str, Any]:
    """In-process: α_i ~ U[0.6, 1] draws at t = 2 s in hover; convergence time to ``tolerance`` and late errors."""
    p = load_qball_airframe()
    res = [fault_draw_run(p, a, seed=100 + i, tolerance=tolerance) for i, a in enumerate(random_alphas(draws, 4))]
    conv = np.array([r.convergence_s for r in res])
    return {"draws": draws, "tolerance": tolerance, "convergence_s_max": float(conv.max()),
            "convergence_s_p50": float(np.median(conv)), "all_converged": bool(np.all(np.isfinite(conv))),
            "max_error_from_1s": float(max(r.max_error_from_1s for r in res))}  # fmt: skip


def rho_table() -> list[dict[str, Any]]:
    """t_f fault-free and re-planned (own plan, strict / relaxed) for each reading of ρ T_max."""
    p = load_qball_airframe()
    out = []
    for name in READINGS:
        f = reading_figures(p, name)
        out.append({"reading": name, "t_f_s": f.t_f_s, "search_ms": f.search_ms,
                    "replan_strict_s": f.replan_own_strict_s, "replan_relaxed_s": f.replan_own_relaxed_s,
                    "notes": list(f.notes)})  # fmt: skip
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m companion.experiments.ftmpc_004.bench_ftmpc [--seeds N] [--jobs N] [--report DIR]``."""
    ap = argparse.ArgumentParser(prog="companion bench ftmpc_paper", description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=None, help="scenario 1 seeds (default: the scenario's 10)")
    ap.add_argument("--mhe-draws", type=int, default=None, help="random fault draws for the MHE (default 20)")
    ap.add_argument("--report", type=Path, default=Path("runs/bench_ftmpc_paper"))
    add_campaign_arguments(ap)
    args = ap.parse_args(list(argv) if argv is not None else None)
    if args.seeds is not None and args.seeds < 2:
        ap.error("--seeds must be >= 2 (confidence intervals)")
    try:
        summary = run(seeds=args.seeds, jobs=args.jobs, scheduler=args.scheduler, report=args.report,
                      mhe_draws=args.mhe_draws)  # fmt: skip
    except (ScenarioError, CampaignError) as exc:
        print(f"companion bench ftmpc_paper: error: {exc}", file=sys.stderr)
        return 2
    errors = [e for s in ("scenario1", "scenario2") for v in summary[s].values() for e in v["errors"]]
    return 1 if errors else 0


__all__ = ["flat_flight", "hover_flight", "load", "main", "mhe_acceptance", "rho_table", "run"]

if __name__ == "__main__":
    raise SystemExit(main())
