"""Seed 001 core benchmark: operator error and band, PI^λ-D step time, GA run time (prints; asserts nothing).

``python -m companion.benches.pild [--out DIR] [--skip-ga] [--de]`` prints

1. the Oustaloup s^α validation errors over the stated band (:mod:`.validation`);
2. the streaming PI^λ-D ``step`` time p50 / p99 (and the integer PID's), over 20 000 calls;
3. the GA tuning wall time of PI^λ-D, PD and PID on all loops with both cores (:func:`.tuning.tune_all`),
   with the tuned gains beside Table 2 and the model steps beside Table 3;
4. with ``--de``, SciPy's differential evolution on the PI^λ-D x and z loops, as a check that the GA's
   optimum is the optimum;

and, with ``--out``, writes the K_p–K_i region and stability-surface PNGs per loop.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from scipy.optimize import differential_evolution

from companion.controllers.fractional.config import PildConfig
from companion.controllers.fractional.operator import VALIDATED_BAND_RAD_S
from companion.controllers.fractional.pild import PAPER_TABLE2, IntegerPid, PidGains, PiLambdaD
from companion.controllers.fractional.plant_model import SoiPlant, paper_loops
from companion.controllers.fractional.stability import t_df_upper_bound
from companion.controllers.fractional.tuning import (
    DEFAULT_GENERATIONS,
    DEFAULT_POPULATION,
    DEFAULT_SEED,
    HORIZON_S,
    KINDS,
    TABLE1_UPPER,
    TUNED_LOOPS,
    ItaeObjective,
    genes_upper,
    tune_all,
    tuned_config,
)
from companion.controllers.fractional.tuning_report import report_lines
from companion.controllers.fractional.validation import validation_table

STEP_CALLS = 20_000


def step_time_us(step: Callable[[float, float, float], float], calls: int = STEP_CALLS) -> tuple[float, float]:
    """p50 and p99 of one controller ``step`` call [µs] on a slowly varying error/measurement."""
    times = np.empty(calls)
    clock = time.perf_counter_ns
    for i in range(calls):
        e = 0.5 * np.sin(1e-3 * i)
        t0 = clock()
        step(float(e), float(-e), 0.005)
        times[i] = clock() - t0
    return float(np.percentile(times, 50)) / 1e3, float(np.percentile(times, 99)) / 1e3


def operator_lines() -> list[str]:
    """The validation table as printed lines."""
    lines = [f"Fractional operator (Oustaloup, 5 ms Tustin), stated band {VALIDATED_BAND_RAD_S} rad/s:"]
    return lines + ["  " + e.line() for e in validation_table()]


def step_time_lines() -> list[str]:
    """PI^λ-D and integer PID step times."""
    lines = []
    for name, ctrl in (
        ("PI^l-D (z, Table 2, 17 Oustaloup sections)", PiLambdaD(PAPER_TABLE2["z"])),
        ("integer PID", IntegerPid(PidGains(3.0, 0.5, 0.7))),
    ):
        p50, p99 = step_time_us(ctrl.step)
        lines.append(f"  {name} step: p50 {p50:.2f} us, p99 {p99:.2f} us ({STEP_CALLS} calls)")
    return lines


def de_cross_check(plant: SoiPlant, loop: str, workers: int = 2, seed: int = DEFAULT_SEED) -> tuple[list[float], float]:
    """Differential evolution (SciPy) on the same PI^λ-D objective and box; returns (genes, ITAE)."""
    upper = genes_upper("pild", loop)
    result = differential_evolution(
        ItaeObjective("pild", plant, HORIZON_S[loop]),
        bounds=[(0.0, u) for u in upper],
        seed=seed,
        maxiter=60,
        popsize=15,
        tol=1e-8,
        polish=False,
        workers=workers,
        updating="deferred",
    )
    return [float(v) for v in result.x], float(result.fun)


def write_stability_pngs(out_dir: Path, config: PildConfig | None = None) -> list[Path]:
    """Per loop: the K_p–K_i region at Table 2's (λ, T_df) with Table 2 (and tuned) points; the surface."""
    from companion.reports.plots import plot_region, plot_surface

    paths = []
    for loop, plant in paper_loops().items():
        if loop == "y":
            continue
        g = PAPER_TABLE2[loop]
        points = {"Table 2": (g.kp, g.ki)}
        if config is not None:
            t = config.pild[loop]
            points["GA (ours)"] = (t.kp, t.ki)
        paths.append(plot_region(plant, g.lam, g.t_df, out_dir / f"pild_region_{loop}.png", points))
        paths.append(plot_surface(plant, TABLE1_UPPER[loop][3], out_dir / f"pild_surface_{loop}.png"))
    return paths


def main(argv: Sequence[str] | None = None) -> int:
    """Print the figures; see the module docstring."""
    parser = argparse.ArgumentParser(prog="pild-bench", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, help="directory for the PNGs")
    parser.add_argument("--skip-ga", action="store_true", help="skip the GA timing")
    parser.add_argument("--de", action="store_true", help="also run SciPy's differential evolution cross-check")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    for line in operator_lines():
        print(line)
    print("Controller step time:")
    for line in step_time_lines():
        print(line)
    plants = paper_loops()
    print("T_df bound 1/(theta k) (eq. 23): " + ", ".join(f"{k} {t_df_upper_bound(p):.4g}" for k, p in plants.items()))
    config = None
    if not args.skip_ga:
        start = time.perf_counter()
        runs = tune_all(plants, KINDS, TUNED_LOOPS, DEFAULT_POPULATION, DEFAULT_GENERATIONS, DEFAULT_SEED, args.workers)
        total = time.perf_counter() - start
        print(
            f"GA run time: {total:.1f} s for {len(KINDS)} controllers x {len(TUNED_LOOPS)} loops "
            f"(population {DEFAULT_POPULATION}, {DEFAULT_GENERATIONS} generations, {args.workers} workers)"
        )
        config = tuned_config(runs)
        for line in report_lines(config, plants):
            print(line)
        if args.de:
            for loop in ("x", "z"):
                start = time.perf_counter()
                genes, itae = de_cross_check(plants[loop], loop, args.workers)
                ga = next(r for r in runs if r.kind == "pild" and r.loop == loop).result
                print(
                    f"  DE check pild {loop}: ITAE {itae:.5g} [{', '.join(f'{g:.4g}' for g in genes)}] vs GA "
                    f"{ga.fitness:.5g} [{', '.join(f'{g:.4g}' for g in ga.best)}] ({time.perf_counter() - start:.1f} s)"
                )
    if args.out is not None:
        for path in write_stability_pngs(args.out, config):
            print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
