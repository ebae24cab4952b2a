"""``make bench`` entry of seed 004 part 2: the flatness t_f search time and the FT-MPC / MHE step times.

* t_f search: :func:`companion.ftc.flatness.minimal_time_plan` for §4.6's (0, 0) → (20, 30) m under the
  ``tilt_margin`` reading (bisection to 0.1 ms), fault-free and re-planned at 2.5 s with α_4 = 0.75.
* Steps: the §4.5 scenario on the §2 model (:func:`companion.ftc.ftmpc_report.run_scenario`, 50 Hz, 15 s):
  plain MPC alone and FT-MPC + α MHE (one MHE step + one MPC step, the α-dependent QP rebuilt when α̂ moved).
  Wall-clock p50 / p99 and this thread's CPU time p50 / p99 (the wall figure includes the time other processes
  hold the core: on a loaded machine it is the CPU figure that says what the step costs); goal p99 ≤ 2 ms.

Run: ``python -m companion.experiments.ftmpc_004.bench_ftmpc_step [--repeats N]``.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Sequence

import numpy as np

from companion.ftc.flatness import READINGS, RotorLimits, minimal_time_plan, replan, rest_state
from companion.ftc.ftmpc_report import Mode, run_scenario
from companion.ftc.qball_model import load_qball_airframe

GOAL = (20.0, 30.0, 0.0, 0.0)
STEP_GOAL_MS = 2.0


def search_times_ms(repeats: int) -> tuple[float, float, float, float]:
    """(fault-free t_f, its search ms, re-planned t_f, its search ms), the search times the median of ``repeats``."""
    p, r = load_qball_airframe(), READINGS["tilt_margin"]
    free, rep = [], []
    t_f = t_rep = float("nan")
    for _ in range(repeats):
        t0 = time.perf_counter()
        plan = minimal_time_plan(p, RotorLimits(8.0, 0.1), r, rest_state(0, 0), GOAL).plan
        free.append((time.perf_counter() - t0) * 1e3)
        t0 = time.perf_counter()
        t_rep = replan(plan, 2.5, p, RotorLimits(8.0, 0.1, (1.0, 1.0, 1.0, 0.75)), allow_initial_excess=True).t_f_s
        rep.append((time.perf_counter() - t0) * 1e3)
        t_f = plan.t_f_s
    return t_f, float(np.median(free)), t_rep, float(np.median(rep))


def main(argv: Sequence[str] | None = None) -> int:
    """Print the figures; 0 (a benchmark prints numbers, it does not fail on them)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="t_f searches and step-time runs (seeds)")
    args = ap.parse_args(list(argv) if argv is not None else None)
    if args.repeats < 1:
        ap.error("--repeats must be >= 1")
    t_f, free_ms, t_rep, rep_ms = search_times_ms(args.repeats)
    print(f"  t_f search (tilt_margin): fault-free t_f {t_f:.3f} s in {free_ms:.0f} ms; "
          f"re-planned at 2.5 s t_f {t_rep:.3f} s in {rep_ms:.0f} ms (median of {args.repeats})")  # fmt: skip
    p = load_qball_airframe()
    modes: tuple[tuple[Mode, str], ...] = (("plain", "plain MPC step"), ("ft_mhe", "FT-MPC + MHE step"))
    for mode, label in modes:
        runs = [run_scenario(p, mode, seed=s) for s in range(args.repeats)]
        wall = np.concatenate([r.step_times_us for r in runs]) / 1e3
        cpu = np.concatenate([r.step_cpu_us for r in runs]) / 1e3
        w50, w99 = np.percentile(wall, [50, 99])
        c50, c99 = np.percentile(cpu, [50, 99])
        verdict = "meets" if c99 <= STEP_GOAL_MS else "misses"
        print(f"  {label:18s} wall p50 {w50:.3f} / p99 {w99:.3f} ms, thread CPU p50 {c50:.3f} / p99 {c99:.3f} ms "
              f"over {wall.size} steps at 50 Hz (CPU p99 {verdict} the {STEP_GOAL_MS:g} ms goal)")  # fmt: skip
    print(f"  load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
