"""Benchmark of the MPC step and of each QP backend on this project's own QPs.

Method (performance_anchors.md §1.2 and §7): N = 20 at 50 Hz, the tube-MPC paper's trajectory
(seed 003 §4.2, 70 s = 3500 steps) flown in closed loop against the linear prediction model
with a small disturbance (a constant, a slow sinusoid, Gaussian noise and the paper's 60–70 s
gust), with velocity and jerk limits tight enough that some constraints are active. The loop is
driven by a tight reference (DAQP, primal tolerance 1e-10), which records every QP.

For each backend:

* **step** — a fresh :class:`MpcController` on that backend replays the recorded contexts;
  ``perf_counter_ns`` around ``step()`` (state → reference preview → QP update → solve →
  attitude setpoint).
* **bare** — the backend alone on exactly the recorded QP vectors: update + solve.
* **|u0 − u0*|∞** — first input of the bare solves against the reference solve of the same QP;
  the accuracy bar is 1e-4 m/s².

``main()`` prints the table; :func:`run` returns it as a dict for ``companion bench``.
"""

from __future__ import annotations

import os

# Small-matrix BLAS calls must not wake OpenBLAS's thread pool (measured: p50 +60 %, max ×10 on
# this 2-core VM); effective only if numpy is not imported yet, see single_threaded_blas().
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import ctypes
import gc
import glob
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from companion.controllers.base import ControlContext, Controller
from companion.controllers.mpc.mpc import MpcConfig, MpcController
from companion.controllers.qp_solvers import QpProblem, QpResult, QpSolver, QpSolverError, make_solver
from companion.references import TubeMpcPaperTrajectory
from mavlink_bridge.types import VehicleState

ACCURACY_BAR = 1e-4
SOLVERS_DEFAULT = ("daqp", "osqp", "osqp_default", "piqp", "piqp_sparse")
REFERENCE_SETTINGS = {"primal_tol": 1e-10, "dual_tol": 1e-12}


def single_threaded_blas() -> None:
    """Limit numpy's bundled OpenBLAS to one thread even if numpy was imported first.

    The companion process should do this (or export OPENBLAS_NUM_THREADS=1 before numpy is
    imported): every matrix in the control loop is small, and a woken OpenBLAS pool competes
    with the loop for the two cores.
    """
    libs = glob.glob(os.path.join(os.path.dirname(np.__file__), os.pardir, "numpy.libs", "libscipy_openblas*.so"))
    for path in libs:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in ("scipy_openblas_set_num_threads64_", "openblas_set_num_threads"):
            fn = getattr(lib, name, None)
            if fn is not None:
                fn(1)
                return


def bench_config() -> MpcConfig:
    """The MPC configuration benchmarked: configs/controllers/mpc.toml, with limits that bind now and then."""
    return MpcController.default_config(limits={"max_velocity_horizontal_m_s": 1.2, "max_jerk_m_s3": 6.0})


@dataclass(frozen=True)
class _Recorded:
    contexts: list[ControlContext]
    vectors: list[tuple[np.ndarray, np.ndarray, np.ndarray]]
    u0: np.ndarray
    problem: QpProblem
    rmse_m: float
    active_fraction: float


def _disturbance(t_s: float, rng: np.random.Generator) -> np.ndarray:
    w = np.array([0.15, -0.10, 0.05]) + 0.2 * math.sin(0.1 * t_s) * np.array([1.0, 0.5, 0.0])
    w += rng.normal(0.0, 0.05, 3)
    if 60.0 <= t_s < 70.0:
        w[0] += 0.8
    return w


def _record(config: MpcConfig, steps: int, seed: int) -> _Recorded:
    ref_cfg = replace(config, solver="daqp", solver_settings=REFERENCE_SETTINGS)
    ctrl = MpcController(ref_cfg)
    qp, model = ctrl.qp, ctrl.model
    traj = TubeMpcPaperTrajectory()
    rng = np.random.default_rng(seed)
    x = np.zeros(model.nx)
    contexts, vectors, u0s, errors = [], [], [], []
    active = 0
    nU = qp.N * qp.nu
    for k in range(steps):
        t = k * config.dt_s
        state = VehicleState(t, (x[0], x[1], x[2]), (x[3], x[4], x[5]), (1.0, 0.0, 0.0, 0.0))
        ctx = ControlContext(t, state, traj, 0.5)
        out = ctrl.step(ctx)
        plan = ctrl.last_plan
        if out.fallback is not None or plan is None:
            raise RuntimeError(f"reference solve failed at t={t:.2f} s: {out.fallback}")
        contexts.append(ctx)
        vectors.append((qp.f.copy(), qp.lower.copy(), qp.upper.copy()))
        u0s.append(plan.inputs[0].copy())
        z = np.append(plan.inputs.reshape(-1), plan.slack)[: qp.n]
        rows = np.concatenate([z, qp.G @ z])
        tight = (np.abs(rows - qp.lower) < 1e-7) | (np.abs(rows - qp.upper) < 1e-7)
        active += bool(tight[:nU].any() or tight[qp.n :].any() or plan.slack > 1e-9)
        errors.append(float(np.linalg.norm(x[:3] - np.array(traj.sample(t).position_ned_m))))
        x = model.step(x, np.array(out.acceleration_ned_m_s2), _disturbance(t, rng))
    problem = QpProblem(H=qp.H, f=vectors[0][0], G=qp.G, lower=vectors[0][1], upper=vectors[0][2])
    # the bare solvers replay from the first QP; keep the recorded sequence self-contained
    rmse = float(np.sqrt(np.mean(np.square(errors))))
    return _Recorded(contexts, vectors, np.array(u0s), problem, rmse, active / steps)


def _percentiles_us(ns: np.ndarray) -> dict[str, float]:
    a = np.asarray(ns, dtype=float) / 1e3
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)), "max": float(a.max())}


def replay_step_times(ctrl: Controller, contexts: Sequence[ControlContext], repeats: int) -> tuple[np.ndarray, float]:
    """Per-tick ns, the minimum over ``repeats`` identical replays (each from reset); raw p99 in us."""
    raw: list[float] = []
    best = np.full(len(contexts), np.iinfo(np.int64).max, dtype=np.int64)
    clock = time.perf_counter_ns
    for _ in range(repeats):
        ctrl.reset()
        ns = np.empty(len(contexts), dtype=np.int64)
        gc.disable()
        try:
            for i, ctx in enumerate(contexts):
                t0 = clock()
                ctrl.step(ctx)
                ns[i] = clock() - t0
        finally:
            gc.enable()
        np.minimum(best, ns, out=best)
        raw.append(float(np.percentile(ns, 99)) / 1e3)
    return best, float(np.median(raw))


def _time_bare(solver: QpSolver, rec: _Recorded, repeats: int) -> tuple[np.ndarray, float, list[QpResult]]:
    raw: list[float] = []
    best = np.full(len(rec.vectors), np.iinfo(np.int64).max, dtype=np.int64)
    clock = time.perf_counter_ns
    results: list[QpResult] = []
    for _ in range(repeats):
        solver.reset()
        ns = np.empty(len(rec.vectors), dtype=np.int64)
        results = []
        gc.disable()
        try:
            for i, (f, lo, hi) in enumerate(rec.vectors):
                t0 = clock()
                solver.update(f, lo, hi)
                result = solver.solve()
                ns[i] = clock() - t0
                results.append(result)
        finally:
            gc.enable()
        np.minimum(best, ns, out=best)
        raw.append(float(np.percentile(ns, 99)) / 1e3)
    return best, float(np.median(raw)), results


def _bench_solver(name: str, config: MpcConfig, rec: _Recorded, warmup: int, repeats: int) -> dict[str, Any]:
    ctrl = MpcController(replace(config, solver=name))
    for ctx in rec.contexts[:warmup]:
        ctrl.step(ctx)
    step_ns, step_raw_p99 = replay_step_times(ctrl, rec.contexts, repeats)
    solver = make_solver(name)
    solver.setup(rec.problem)
    bare_ns, bare_raw_p99, results = _time_bare(solver, rec, repeats)
    errors, iterations, failures = [], [], 0
    for result, u_star in zip(results, rec.u0, strict=True):
        iterations.append(result.iterations)
        if not result.status_ok or not np.isfinite(result.x[:3]).all():
            failures += 1
        else:
            errors.append(float(np.max(np.abs(result.x[:3] - u_star))))
    err = np.asarray(errors) if errors else np.array([math.inf])
    return {
        "step_us": _percentiles_us(step_ns),
        "bare_us": _percentiles_us(bare_ns),
        "step_raw_p99_us": step_raw_p99,
        "bare_raw_p99_us": bare_raw_p99,
        "u0_error_p50": float(np.median(err)),
        "u0_error_max": float(err.max()),
        "iterations_p50": float(np.median(iterations)),
        "iterations_max": int(max(iterations)),
        "failures": failures,
        "fallbacks": ctrl.fallback_count,
        "accurate": bool(failures == 0 and err.max() <= ACCURACY_BAR),
    }


def run(
    solvers: Sequence[str] = SOLVERS_DEFAULT,
    steps: int = 3500,
    seed: int = 0,
    warmup: int = 200,
    repeats: int = 3,
    config: MpcConfig | None = None,
) -> dict[str, Any]:
    """Run the benchmark; returns per-solver numbers and the fastest accurate backend.

    Each timing is the per-tick minimum over ``repeats`` identical replays, which removes the
    preemptions of a shared machine but keeps the cost of hard QPs (the replays are
    deterministic). Fallback warnings of inaccurate solvers are silenced and counted instead.
    """
    single_threaded_blas()
    cfg = config if config is not None else bench_config()
    rec = _record(cfg, steps, seed)
    results: dict[str, Any] = {}
    quiet = logging.getLogger("companion.controllers")
    level = quiet.level
    quiet.setLevel(logging.ERROR)
    try:
        for name in solvers:
            try:
                results[name] = _bench_solver(name, cfg, rec, min(warmup, steps), max(1, repeats))
            except QpSolverError as exc:
                results[name] = {"error": str(exc)}
    finally:
        quiet.setLevel(level)
    accurate = [n for n, r in results.items() if r.get("accurate")]
    fastest = min(accurate, key=lambda n: results[n]["step_us"]["p99"]) if accurate else None
    fastest_bare = min((r["bare_us"]["p99"] for r in results.values() if "bare_us" in r), default=math.nan)
    return {
        "steps": steps,
        "horizon": cfg.horizon_steps,
        "rate_hz": 1.0 / cfg.dt_s,
        "closed_loop_rmse_m": rec.rmse_m,
        "active_constraint_fraction": rec.active_fraction,
        "solvers": results,
        "fastest_accurate": fastest,
        "fastest_bare_p99_us": fastest_bare,
        "step_p99_over_fastest_bare_p99": (
            results[fastest]["step_us"]["p99"] / fastest_bare if fastest is not None else math.nan
        ),
    }


def format_report(report: dict[str, Any]) -> str:
    """Human-readable table of :func:`run`'s result."""
    lines = [
        f"MPC QP benchmark: N={report['horizon']}, {report['rate_hz']:.0f} Hz, {report['steps']} steps, "
        f"tube-MPC paper trajectory, closed-loop RMSE {report['closed_loop_rmse_m']:.4f} m, "
        f"{100 * report['active_constraint_fraction']:.1f} % of QPs with an active constraint",
        f"{'solver':<13} {'step p50/p99/max us':>22} {'bare p50/p99/max us':>22} "
        f"{'|u0-u0*| max':>12} {'iters p50/max':>13} {'fail':>5} {'ok':>3}",
        "(times: per-tick minimum over the repeats; |u0-u0*| over the solves that succeeded)",
    ]
    for name, r in report["solvers"].items():
        if "error" in r:
            lines.append(f"{name:<13} {r['error']}")
            continue
        s, b = r["step_us"], r["bare_us"]
        lines.append(
            f"{name:<13} {s['p50']:6.1f} /{s['p99']:7.1f} /{s['max']:7.1f} "
            f"{b['p50']:6.1f} /{b['p99']:7.1f} /{b['max']:7.1f} "
            f"{r['u0_error_max']:12.1e} {r['iterations_p50']:6.0f} /{r['iterations_max']:5d} "
            f"{r['failures']:5d} {'yes' if r['accurate'] else 'no':>3}"
        )
    best = report["fastest_accurate"]
    if best is not None:
        r = report["solvers"][best]
        lines.append(
            f"{best} without the per-tick minimum (median over repeats of each pass's p99): "
            f"step {r['step_raw_p99_us']:.1f} us, bare {r['bare_raw_p99_us']:.1f} us"
        )
    lines.append(
        f"fastest accurate (|u0-u0*| <= {ACCURACY_BAR:g}): {report['fastest_accurate']}; its step p99 = "
        f"{report['step_p99_over_fastest_bare_p99']:.2f} x the fastest bare p99 "
        f"({report['fastest_bare_p99_us']:.1f} us)"
    )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Print the benchmark table: ``python -m companion.benches.bench_mpc [--quick] [--steps N] ...``."""
    parser = argparse.ArgumentParser(prog="companion.benches.bench_mpc", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="1000 steps, 2 repeats")
    parser.add_argument("--steps", type=int, default=None, help="closed-loop steps (default 3500 = 70 s)")
    parser.add_argument("--repeats", type=int, default=None, help="replays per solver (default 3)")
    parser.add_argument("--solvers", default=",".join(SOLVERS_DEFAULT), help="comma-separated backends")
    args = parser.parse_args(list(argv) if argv is not None else None)
    steps = args.steps if args.steps is not None else (1000 if args.quick else 3500)
    repeats = args.repeats if args.repeats is not None else (2 if args.quick else 3)
    solvers = tuple(name for name in args.solvers.split(",") if name)
    print(format_report(run(solvers=solvers, steps=steps, repeats=repeats)))
    return 0


__all__ = ["ACCURACY_BAR", "bench_config", "format_report", "main", "replay_step_times", "run", "single_threaded_blas"]


if __name__ == "__main__":
    raise SystemExit(main())
