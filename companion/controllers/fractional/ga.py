"""A bounded real-coded genetic algorithm on DEAP (the only DEAP importer), as seed 001 uses MATLAB's ``ga``.

Algorithm 1 of the paper (initialise, then fitness → selection → crossover → mutation per generation),
with the operators set as MATLAB's ``ga`` defaults are in spirit: elitism (the best ``elite`` individuals
pass unchanged; ga's EliteCount is 5 % of the population), crossover fraction 0.8, tournament selection
(size 3), and bounded operators so every individual stays inside the box K (Table 1): simulated binary
crossover and polynomial mutation (Deb & Agrawal 1995; DEAP ``cxSimulatedBinaryBounded``,
``mutPolynomialBounded``). The initial population is the caller's (the Remark: random values inside K).
Fitness evaluation goes through ``map_fn`` so a ``multiprocessing.Pool.map`` spreads it over the cores.
"""

from __future__ import annotations

import random
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from deap import base, creator, tools

CROSSOVER_PROBABILITY = 0.8
MUTATION_PROBABILITY = 0.2
TOURNAMENT_SIZE = 3
SBX_ETA = 15.0
MUTATION_ETA = 20.0

if not hasattr(creator, "Seed001Fitness"):
    creator.create("Seed001Fitness", base.Fitness, weights=(-1.0,))
    creator.create("Seed001Individual", list, fitness=creator.Seed001Fitness)


@dataclass(frozen=True)
class GaResult:
    """Best genes, their fitness, the best fitness per generation and the number of evaluations."""

    best: tuple[float, ...]
    fitness: float
    history: tuple[float, ...]
    evaluations: int


def run_ga(
    fitness: Callable[[Sequence[float]], float],
    lower: Sequence[float],
    upper: Sequence[float],
    initial: Sequence[Sequence[float]],
    generations: int,
    seed: int,
    map_fn: Callable[[Callable[[Any], float], Iterable[Any]], Iterable[float]] = map,
    elite: int = 2,
) -> GaResult:
    """Minimise ``fitness`` over the box [lower, upper] from the ``initial`` population."""
    if len(lower) != len(upper) or any(not lo < hi for lo, hi in zip(lower, upper, strict=True)):
        raise ValueError(f"GA bounds must have lower < upper per gene, got {lower!r} / {upper!r}")
    if len(initial) < 4 or generations < 1:
        raise ValueError(f"GA needs >= 4 individuals and >= 1 generation, got {len(initial)} / {generations}")
    rng_state = random.getstate()
    random.seed(seed)
    try:
        return _evolve(fitness, list(lower), list(upper), initial, generations, map_fn, elite)
    finally:
        random.setstate(rng_state)


def _evolve(
    fitness: Callable[[Sequence[float]], float],
    lower: list[float],
    upper: list[float],
    initial: Sequence[Sequence[float]],
    generations: int,
    map_fn: Callable[[Callable[[Any], float], Iterable[Any]], Iterable[float]],
    elite: int,
) -> GaResult:
    toolbox = base.Toolbox()
    toolbox.register("mate", tools.cxSimulatedBinaryBounded, eta=SBX_ETA, low=lower, up=upper)
    toolbox.register(
        "mutate", tools.mutPolynomialBounded, eta=MUTATION_ETA, low=lower, up=upper, indpb=1.0 / len(lower)
    )
    toolbox.register("select", tools.selTournament, tournsize=TOURNAMENT_SIZE)
    population = [creator.Seed001Individual(list(map(float, genes))) for genes in initial]
    evaluations = _evaluate(population, fitness, map_fn)
    history = [min(ind.fitness.values[0] for ind in population)]
    for _ in range(generations):
        elites = [toolbox.clone(ind) for ind in tools.selBest(population, elite)]
        offspring = [toolbox.clone(ind) for ind in toolbox.select(population, len(population) - elite)]
        for a, b in zip(offspring[::2], offspring[1::2], strict=False):
            if random.random() < CROSSOVER_PROBABILITY:
                toolbox.mate(a, b)
                del a.fitness.values, b.fitness.values
        for ind in offspring:
            if random.random() < MUTATION_PROBABILITY:
                toolbox.mutate(ind)
                del ind.fitness.values
        evaluations += _evaluate(offspring, fitness, map_fn)
        population = elites + offspring
        history.append(min(ind.fitness.values[0] for ind in population))
    best = tools.selBest(population, 1)[0]
    return GaResult(tuple(best), float(best.fitness.values[0]), tuple(history), evaluations)


def _evaluate(
    individuals: list[Any],
    fitness: Callable[[Sequence[float]], float],
    map_fn: Callable[[Callable[[Any], float], Iterable[Any]], Iterable[float]],
) -> int:
    todo = [ind for ind in individuals if not ind.fitness.valid]
    for ind, value in zip(todo, map_fn(fitness, [list(ind) for ind in todo]), strict=True):
        ind.fitness.values = (float(value),)
    return len(todo)
