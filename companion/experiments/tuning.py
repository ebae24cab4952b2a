"""The experiments' gain tuner: one seeded, budgeted search, the same for every controller of a table (rule 2).

Seed 003 (Tube-MPC + CFO-MCC, sec. 4) compares its controllers without saying how each one's gains were found;
issue 13's rule 2 asks that each controller's free gains be tuned by the same procedure and budget on training
seeds, and the table flown on held-out seeds (:mod:`~companion.experiments.tuning_config` declares the free gains,
their boxes and the seeds; :func:`~companion.experiments.tuning_config.check_held_out` refuses an overlap).

The procedure (:class:`Search`), per controller, ``budget`` evaluations in all:

1. **Coding.** Every gain is searched as log10 in its box ``[lo, hi]`` mapped to [0, 1] (:class:`LogBox`): the
   gains are positive weights and gains whose useful values span decades (Q from 0.5 to 200), as seed 001's GA
   (:class:`companion.controllers.fractional.tuning.GeneCoding`) codes them.
2. **Design.** Candidate 0 is the controller's hand-set gains, so the tuned gains can never score worse than the hand
   gains on the training seeds (ties keep the earlier candidate); then ``design_size - 1`` points of a scrambled
   Latin hypercube (:class:`scipy.stats.qmc.LatinHypercube`: any number of points, where a Sobol design wants a power
   of two, and every gain's range is cut into as many strata as there are points).
3. **Refinement.** ``refine_rounds`` equal rounds of a small Latin hypercube in a cube around the best point so far,
   half as wide each round (1/4 of the box, then 1/8, ...), clipped to the box.

The budget is small (each evaluation is one flight per training seed) and the objective noisy, so the search is a
space-filling design plus a short local look, not an evolutionary run of thousands of evaluations as seed 001's
model-based ITAE can afford (:mod:`companion.controllers.fractional.ga`). The winner of N noisy evaluations scores
optimistically on its training seeds (the winner's curse): only the held-out table says how good it is.

Every controller's round is asked before any is told, so one round of all controllers is one batch of independent
flights (:func:`tune_all`: the caller flies a batch through :func:`companion.experiments.runner.run_flights`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import qmc

FIRST_RADIUS = 0.25
"""Half-width of the first refinement cube, as a fraction of the coded box (halved every round)."""


@dataclass(frozen=True)
class LogBox:
    """log10 coding of positive gains in their boxes: gain g in [lo, hi] <-> u = log(g/lo) / log(hi/lo) in [0, 1]."""

    lower: tuple[float, ...]
    upper: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.lower) != len(self.upper) or not self.lower:
            raise ValueError(f"LogBox: lower {self.lower} and upper {self.upper} must be equally long, not empty")
        for lo, hi in zip(self.lower, self.upper, strict=True):
            if not (0.0 < lo < hi and math.isfinite(hi)):
                raise ValueError(f"LogBox: every box needs 0 < low < high, got [{lo}, {hi}]")

    @property
    def dimension(self) -> int:
        """Number of gains."""
        return len(self.lower)

    def encode(self, gains: Sequence[float]) -> np.ndarray:
        """Gains -> the unit cube (a gain outside its box is a ValueError)."""
        g = np.asarray(gains, dtype=float)
        lo, hi = np.array(self.lower), np.array(self.upper)
        if g.shape != lo.shape or np.any(g < lo * (1 - 1e-12)) or np.any(g > hi * (1 + 1e-12)):
            raise ValueError(f"LogBox: gains {list(gains)} outside the box {list(self.lower)} - {list(self.upper)}")
        return np.clip(np.log(g / lo) / np.log(hi / lo), 0.0, 1.0)

    def decode(self, unit: Sequence[float] | np.ndarray) -> list[float]:
        """The unit cube -> gains."""
        u = np.clip(np.asarray(unit, dtype=float), 0.0, 1.0)
        lo, hi = np.array(self.lower), np.array(self.upper)
        return [float(x) for x in lo * (hi / lo) ** u]


@dataclass
class Candidate:
    """One evaluated (or to be evaluated) gain vector."""

    index: int
    round: int
    gains: list[float]
    objective: float = math.nan


@dataclass
class Search:
    """The procedure of the module docstring for one controller: :meth:`ask` a round, :meth:`tell` its objectives."""

    box: LogBox
    hand: Sequence[float]
    budget: int
    design_size: int
    refine_rounds: int
    seed: int
    candidates: list[Candidate] = field(default_factory=list)
    _round: int = 0
    _asked: int = 0

    def __post_init__(self) -> None:
        rest = self.budget - self.design_size
        if not 1 <= self.design_size <= self.budget or (self.refine_rounds == 0 and rest):
            raise ValueError(f"Search: design_size {self.design_size} and budget {self.budget} do not fit")
        if self.refine_rounds and (rest < self.refine_rounds or rest % self.refine_rounds):
            raise ValueError(f"Search: {rest} refinement candidates do not split into {self.refine_rounds} rounds")
        self.box.encode(self.hand)  # the hand gains must lie in the box
        self._rng = np.random.default_rng(self.seed)

    @property
    def rounds(self) -> int:
        """The design round plus the refinement rounds."""
        return 1 + self.refine_rounds

    @property
    def done(self) -> bool:
        """True once every round has been told."""
        return self._round >= self.rounds

    def ask(self) -> list[Candidate]:
        """This round's candidates (the previous round must have been told)."""
        if self.done or self._asked > self._round:
            raise RuntimeError("Search.ask: the search is done, or the last round was not told")
        if self._round == 0:
            units = [self.box.encode(self.hand)]
            if self.design_size > 1:
                lhs = qmc.LatinHypercube(d=self.box.dimension, scramble=True, seed=self._rng)
                units += list(lhs.random(self.design_size - 1))
        else:
            size = (self.budget - self.design_size) // self.refine_rounds
            centre = self.box.encode(self.best.gains)
            radius = FIRST_RADIUS / 2 ** (self._round - 1)
            lhs = qmc.LatinHypercube(d=self.box.dimension, scramble=True, seed=self._rng)
            units = [np.clip(centre + radius * (2 * p - 1), 0.0, 1.0) for p in lhs.random(size)]
        start = len(self.candidates)
        new = [Candidate(start + i, self._round, list(self.hand) if start + i == 0 else self.box.decode(u))
               for i, u in enumerate(units)]  # fmt: skip
        self.candidates += new
        self._asked = self._round + 1
        return new

    def tell(self, objectives: Sequence[float]) -> None:
        """The objectives of the last :meth:`ask`, in its order (NaN counts as +inf)."""
        pending = [c for c in self.candidates if c.round == self._round]
        if self._asked != self._round + 1 or len(objectives) != len(pending):
            raise RuntimeError(f"Search.tell: expected {len(pending)} objectives of round {self._round}")
        for c, value in zip(pending, objectives, strict=True):
            c.objective = float(value) if math.isfinite(value) else math.inf
        self._round += 1

    @property
    def best(self) -> Candidate:
        """The evaluated candidate with the lowest objective (the earliest on a tie)."""
        told = [c for c in self.candidates if not math.isnan(c.objective)]
        if not told:
            raise RuntimeError("Search.best: nothing evaluated yet")
        return min(told, key=lambda c: (c.objective, c.index))


Evaluate = Callable[[Sequence[tuple[str, Candidate]]], Sequence[float]]
"""One batch: (controller label, candidate) pairs -> their objectives, in order."""


def tune_all(searches: Mapping[str, Search], evaluate: Evaluate) -> dict[str, Candidate]:
    """Run every search round by round, each round of all controllers as one ``evaluate`` batch; the best of each."""
    rounds = {s.rounds for s in searches.values()}
    if len(rounds) > 1:
        raise ValueError(f"tune_all: every controller needs the same procedure, got rounds {sorted(rounds)}")
    for _ in range(rounds.pop() if rounds else 0):
        batch = [(label, c) for label, s in searches.items() for c in s.ask()]
        values = list(evaluate(batch))
        if len(values) != len(batch):
            raise RuntimeError(f"tune_all: {len(batch)} candidates but {len(values)} objectives")
        at = 0
        for s in searches.values():
            n = sum(1 for c in s.candidates if c.round == s._round)
            s.tell(values[at : at + n])
            at += n
    return {label: s.best for label, s in searches.items()}


def flight_objective(
    metrics: Sequence[Mapping[str, float]],
    objective: str,
    penalised: Sequence[str],
    violation_penalty: float,
    failure_penalty: float,
) -> tuple[float, list[float]]:
    """The mean over the training flights of each flight's score, and the scores.

    A flight's score is its ``objective`` metric, plus ``violation_penalty`` if any ``penalised`` metric is > 0;
    a flight that failed (``ok`` not 1, or the metric not finite) scores ``failure_penalty``.
    """
    scores = []
    for m in metrics:
        value = float(m.get(objective, math.nan))
        if m.get("ok", 0.0) != 1.0 or not math.isfinite(value):
            scores.append(failure_penalty)
            continue
        bad = any(float(m.get(k, 0.0)) > 0 for k in penalised)
        scores.append(value + (violation_penalty if bad else 0.0))
    return (float(np.mean(scores)) if scores else failure_penalty), scores


__all__ = ["FIRST_RADIUS", "Candidate", "Evaluate", "LogBox", "Search", "flight_objective", "tune_all"]
