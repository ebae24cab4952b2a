"""GA tuning of PI^λ-D and the integer PD / PID baselines on ITAE (seed 001, eq. 30–31, Steps 1–3).

Step 1: T_df's bound from eq. 23 (:func:`.stability.t_df_upper_bound`). Step 2: the CRB gives the box K
(Table 1). Step 3: the GA (:mod:`.ga`) starts from random values inside K (the Remark) and minimises
ITAE = ∫ t |e| dt of the unit step on the loop's model (:func:`.plant_model.simulate_step`: eq. 32 with
the exact delay, 5 ms) — eq. 31's Σ k|e_k| times dt², the same argmin. An unstable individual scores
:data:`PENALTY`. PD and PID get the same GA, seed, budget and box (K_d shares T_df's bound, K_i K_i's;
PD has no K_i, PID no λ). The gains are searched as log10 (:class:`GeneCoding`, [reading]) with a floor
of 1e-6 × the upper bound that decodes to 0. Budget: 80 individuals × 60 generations (≈ 4 800 ITAE
evaluations per loop and controller); with it three seeds agree to 2 % on every PI^λ-D loop checked
(x 0.02973–0.03033, z 0.02770–0.02787 s²).

Table 1 box (lower bounds all 0 [paper]):

=====  ====================  ===========  =========  =========
loop   K_p upper             K_i upper    λ upper    T_df upper
=====  ====================  ===========  =========  =========
x, y   33.98 [reading]       36.172       0.5        1.699
z      27.80 [reading]       29.595       0.5        1.390
roll   0.20 [reading]        0.045        0.5        0.002
pitch  0.20 [reading]        0.060        0.5        0.002
yaw    0.30 [reading]        0.089        0.5        0.003
=====  ====================  ===========  =========  =========

[reading] Table 1's K_p column is lost in the paper's text; K_p's bound here is the CRB's K_p intercept
T_df/θ_t (:func:`.stability.crossing_frequency`), the largest K_p of the region for any λ. The paper's
K_i bounds are not reproduced by the CRB (x at λ = 0.5, T_df = 1.699 gives 57.5, not 36.172); they are
used as printed. y has x's plant and box, so x is tuned once and y takes its gains (Table 2 lists them
equal). Step horizons [reading]: 10 s for x, y, z; 2 s for the attitude loops.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from companion.controllers.fractional.config import PildConfig, write_pild_config
from companion.controllers.fractional.ga import GaResult, run_ga
from companion.controllers.fractional.operator import DEFAULT_SAMPLE_TIME_S
from companion.controllers.fractional.pild import (
    DEFAULT_ETA,
    PAPER_TABLE2,
    IntegerPid,
    PidGains,
    PiLambdaD,
    PildGains,
)
from companion.controllers.fractional.plant_model import (
    SoiPlant,
    airframe_loops,
    input_limits,
    paper_loops,
    simulate_step,
    with_input_limits,
)

KINDS = ("pild", "pd", "pid")
ALL_KINDS = (*KINDS, "pd_y", "pid_y")
TUNED_LOOPS = ("x", "z", "roll", "pitch", "yaw")
PENALTY = 1e6
HORIZON_S = {"x": 10.0, "y": 10.0, "z": 10.0, "roll": 2.0, "pitch": 2.0, "yaw": 2.0}
# (K_p, K_i, λ, T_df) upper bounds, see the module docstring.
TABLE1_UPPER: dict[str, tuple[float, float, float, float]] = {
    "x": (1.699 / 0.05, 36.172, 0.5, 1.699),
    "y": (1.699 / 0.05, 36.172, 0.5, 1.699),
    "z": (1.390 / 0.05, 29.595, 0.5, 1.390),
    "roll": (0.002 / 0.01, 0.045, 0.5, 0.002),
    "pitch": (0.002 / 0.01, 0.060, 0.5, 0.002),
    "yaw": (0.003 / 0.01, 0.089, 0.5, 0.003),
}
DEFAULT_POPULATION = 80
DEFAULT_GENERATIONS = 60
DEFAULT_SEED = 1


def genes_upper(kind: str, loop: str) -> tuple[float, ...]:
    """Upper bounds of K per kind: pild (K_p, K_i, λ, T_df), pd/pd_y (K_p, K_d), pid/pid_y (K_p, K_i, K_d)."""
    kp, ki, lam, t_df = TABLE1_UPPER[loop]
    if kind == "pild":
        return kp, ki, lam, t_df
    if kind in ("pd", "pd_y"):
        return kp, t_df
    if kind in ("pid", "pid_y"):
        return kp, ki, t_df
    raise ValueError(f"controller kind must be one of {ALL_KINDS}, got {kind!r}")


def controller_from_genes(
    kind: str, genes: Sequence[float], dt: float = DEFAULT_SAMPLE_TIME_S
) -> PiLambdaD | IntegerPid:
    """The streaming controller a gene vector stands for."""
    if kind == "pild":
        return PiLambdaD(PildGains(genes[0], genes[1], genes[2], genes[3], eta=DEFAULT_ETA), dt=dt)
    return IntegerPid(pid_gains_from_genes(kind, genes), dt=dt)


def pid_gains_from_genes(kind: str, genes: Sequence[float]) -> PidGains:
    """PD / PID gains of a baseline gene vector (``_y`` kinds differentiate the measurement)."""
    on = "measurement" if kind.endswith("_y") else "error"
    if kind in ("pd", "pd_y"):
        return PidGains(genes[0], 0.0, genes[1], eta=DEFAULT_ETA, derivative_on=on)
    if kind in ("pid", "pid_y"):
        return PidGains(genes[0], genes[1], genes[2], eta=DEFAULT_ETA, derivative_on=on)
    raise ValueError(f"controller kind must be one of {ALL_KINDS}, got {kind!r}")


@dataclass(frozen=True)
class GeneCoding:
    """How the GA sees the box [0, upper]: a gain gene either as is (linear) or as log10 of the gain.

    [reading] With the log coding a gain g ∈ [LOG_FLOOR · upper, upper] is searched as log10 g, and a value
    at the floor decodes to exactly 0 (the box's lower bound); λ always stays linear. ITAE's optimum sits
    at K_i → 0 behind a narrow valley (any small integral adds a slow creeping tail that t·|e| weighs
    heavily), which uniform samples of [0, 36] almost never reach: measured with the linear coding, PID
    with the derivative on the output stalled at ITAE 0.088 on z for both seeds while its own K_i = 0
    face scores 0.0277.
    """

    upper: tuple[float, ...]
    log_genes: tuple[bool, ...]

    def bounds(self) -> tuple[list[float], list[float]]:
        """The GA's box in coded space."""
        lo = [math.log10(u * LOG_FLOOR) if g else 0.0 for u, g in zip(self.upper, self.log_genes, strict=True)]
        hi = [math.log10(u) if g else u for u, g in zip(self.upper, self.log_genes, strict=True)]
        return lo, hi

    def decode(self, coded: Sequence[float]) -> list[float]:
        """Gains from a coded gene vector (the floor decodes to 0)."""
        lo, _ = self.bounds()
        return [
            (0.0 if c <= low + 1e-12 else 10.0**c) if g else float(c)
            for c, low, g in zip(coded, lo, self.log_genes, strict=True)
        ]


LOG_FLOOR = 1e-6


def gene_coding(kind: str, loop: str, coding: str = "log") -> GeneCoding:
    """The coding of one kind's genes: gains log-coded (``coding="log"``) or all linear."""
    upper = genes_upper(kind, loop)
    if coding not in ("log", "linear"):
        raise ValueError(f"gene coding must be 'log' or 'linear', got {coding!r}")
    log = coding == "log"
    flags = tuple(log and not (kind == "pild" and i == 2) for i in range(len(upper)))
    return GeneCoding(upper, flags)


@dataclass(frozen=True)
class ItaeObjective:
    """Picklable fitness: ITAE of the model's unit step (PENALTY when unstable) of a coded gene vector."""

    kind: str
    plant: SoiPlant
    horizon_s: float
    dt: float = DEFAULT_SAMPLE_TIME_S
    coding: GeneCoding | None = None  # None: the genes are the gains

    def __call__(self, genes: Sequence[float]) -> float:
        """ITAE [s²] of one gene vector."""
        gains = list(genes) if self.coding is None else self.coding.decode(genes)
        result = simulate_step(controller_from_genes(self.kind, gains, self.dt), self.plant, self.horizon_s, self.dt)
        itae = result.itae()
        return itae if np.isfinite(itae) else PENALTY


def initial_population(
    upper: Sequence[float], size: int, seed: int, lower: Sequence[float] | None = None
) -> list[list[float]]:
    """The Remark's start: ``size`` random vectors uniform inside the (coded) box [lower, upper]."""
    rng = np.random.default_rng(seed)
    low = [0.0] * len(upper) if lower is None else list(lower)
    return [list(map(float, rng.uniform(low, upper))) for _ in range(size)]


@dataclass(frozen=True)
class TuneRun:
    """One GA run: controller kind, loop, result and wall time."""

    kind: str
    loop: str
    result: GaResult
    seconds: float


def tune_all(
    plants: dict[str, SoiPlant],
    kinds: Sequence[str] = KINDS,
    loops: Sequence[str] = TUNED_LOOPS,
    population: int = DEFAULT_POPULATION,
    generations: int = DEFAULT_GENERATIONS,
    seed: int = DEFAULT_SEED,
    workers: int = 2,
    progress: Callable[[str], None] = print,
    coding: str = "log",
) -> list[TuneRun]:
    """GA-tune every (kind, loop) with the same budget and seed, spreading evaluations over ``workers``."""
    runs: list[TuneRun] = []
    pool = multiprocessing.Pool(workers) if workers > 1 else None
    try:
        map_fn = pool.map if pool is not None else map
        for kind in kinds:
            for loop in loops:
                genes_coding = gene_coding(kind, loop, coding)
                lower, upper = genes_coding.bounds()
                objective = ItaeObjective(kind, plants[loop], HORIZON_S[loop], coding=genes_coding)
                start = time.perf_counter()
                coded = run_ga(
                    objective,
                    lower,
                    upper,
                    initial_population(upper, population, seed, lower),
                    generations,
                    seed,
                    map_fn,
                )
                best = tuple(genes_coding.decode(coded.best))
                result = GaResult(best, coded.fitness, coded.history, coded.evaluations)
                seconds = time.perf_counter() - start
                runs.append(TuneRun(kind, loop, result, seconds))
                genes = ", ".join(f"{g:.4g}" for g in result.best)
                progress(
                    f"  GA {kind:4s} {loop:5s}: ITAE {result.fitness:.5g} s^2 [{genes}] "
                    f"({result.evaluations} evaluations, {seconds:.1f} s)"
                )
    finally:
        if pool is not None:
            pool.close()
            pool.join()
    return runs


def tuned_config(runs: Sequence[TuneRun], dt: float = DEFAULT_SAMPLE_TIME_S) -> PildConfig:
    """The runs as a controller config (y copies x; loops without a PI^λ-D run keep Table 2)."""
    pild: dict[str, PildGains] = dict(PAPER_TABLE2)
    baselines: dict[str, dict[str, PidGains]] = {}
    for run in runs:
        g = run.result.best
        targets = ("x", "y") if run.loop == "x" else (run.loop,)
        for loop in targets:
            if run.kind == "pild":
                pild[loop] = PildGains(g[0], g[1], g[2], g[3])
            else:
                baselines.setdefault(run.kind, {})[loop] = pid_gains_from_genes(run.kind, g)
    order = ("z", "x", "y", "roll", "pitch", "yaw")
    return PildConfig(
        pild={k: pild[k] for k in order},
        baselines={kind: {k: t[k] for k in order if k in t} for kind, t in baselines.items()},
        sample_time_s=dt,
    )


def main(argv: Sequence[str] | None = None) -> int:
    """``companion tune pild``: GA-tune PI^λ-D, PD and PID on the model and write a controller config."""
    parser = argparse.ArgumentParser(prog="companion tune pild", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/pild_tuned.toml"), help="config TOML to write")
    parser.add_argument("--plant", choices=("paper", "airframe"), default="paper", help="eq. 32 or parrot_minidrone")
    parser.add_argument(
        "--saturate", action="store_true", help="clamp each loop's input to the airframe's authority (plant_model)"
    )
    parser.add_argument("--population", type=int, default=DEFAULT_POPULATION)
    parser.add_argument("--generations", type=int, default=DEFAULT_GENERATIONS)
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED)
    parser.add_argument("--workers", type=int, default=2, help="processes evaluating the fitness")
    parser.add_argument("--coding", choices=("log", "linear"), default="log", help="gain genes as log10 or as is")
    parser.add_argument("--kinds", default=",".join(KINDS), help=f"comma list of {','.join(ALL_KINDS)}")
    args = parser.parse_args(argv)
    kinds = tuple(k for k in args.kinds.split(",") if k)
    bad = [k for k in kinds if k not in ALL_KINDS]
    if bad or not kinds:
        print(f"error: --kinds must be a comma list of {ALL_KINDS}, got {args.kinds!r}", file=sys.stderr)
        return 2
    if args.population < 4 or args.generations < 1 or args.workers < 1:
        print("error: --population >= 4, --generations >= 1 and --workers >= 1 are required", file=sys.stderr)
        return 2
    from companion.controllers.fractional.tuning_report import report_lines

    plants = paper_loops() if args.plant == "paper" else airframe_loops()
    if args.saturate:
        plants = with_input_limits(plants, input_limits())
    model = f"{args.plant}{' saturated' if args.saturate else ''}"
    print(
        f"GA tuning on the {model} model: population {args.population}, {args.generations} generations, "
        f"seed {args.seed}, {args.workers} workers, {args.coding} gain genes"
    )
    start = time.perf_counter()
    runs = tune_all(
        plants, kinds, TUNED_LOOPS, args.population, args.generations, args.seed, args.workers, coding=args.coding
    )
    total = time.perf_counter() - start
    print(f"GA wall time for {len(kinds)} controllers x {len(TUNED_LOOPS)} loops: {total:.1f} s")
    config = tuned_config(runs)
    header = (
        f"GA-tuned on the {model} model (companion/controllers/fractional/tuning.py): population "
        f"{args.population}, {args.generations} generations, seed {args.seed}, {args.coding} gain genes; "
        f"GA wall time {total:.1f} s"
    )
    path = write_pild_config(args.out, config, header=header)
    for line in report_lines(config, plants):
        print(line)
    print(f"wrote {path}")
    from companion.controllers.fractional.position_config import write_position_configs

    for written in write_position_configs(args.out.with_suffix(""), config, header=header):
        print(f"wrote {written} (companion controller 'pild', position loops)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
