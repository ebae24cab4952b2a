"""Rule 3 of :mod:`companion.experiments` for seed 003's tables: mean ± 95 % CI per metric, orderings by paired test.

* :func:`confidence` — per metric of :data:`~companion.experiments.tube_mpc_003.bench_tube_metrics.METRIC_KEYS`,
  :func:`companion.experiments.statistics.mean_ci` over the seeds (``{"mean", "half_width", "n", "dropped"}``).
* :func:`comparisons` — for each compared metric and pair of controllers, the two-sided paired t-test over the seeds
  both flew (:func:`companion.experiments.statistics.paired_test`, paired by ``SIM_SEED``) and its verdict
  (``"A < B"``, ``"B < A"`` or ``"tie"`` at p < 0.05, :func:`companion.experiments.statistics.ordering`): the
  goal controller against every other, and each neighbour pair of the scenario's ordering.
* :func:`ordering_met` — a claimed ordering holds only when every neighbour pair's verdict says so.

Lower is better for every compared metric (errors, overshoot, settling), so "A < B" reads "A is better".
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from companion.experiments.statistics import ALPHA, mean_ci, ordering, paired_test

COMPARED = ("rmse_m", "max_wind_error_m", "step_overshoot_percent", "step_settling_time_s")
"""The metrics whose orderings a table may state (each only through the paired test)."""


def confidence(per_seed: Sequence[Mapping[str, float]], keys: Iterable[str]) -> dict[str, dict[str, float]]:
    """``{metric: {"mean", "half_width", "n", "dropped"}}``: Student-t 95 % interval of the mean over the seeds."""
    out: dict[str, dict[str, float]] = {}
    for k in keys:
        ci = mean_ci([float(m.get(k, math.nan)) for m in per_seed])
        out[k] = {"mean": ci.mean, "half_width": ci.half_width, "n": float(ci.n), "dropped": float(ci.dropped)}
    return out


def paired_values(
    a: Sequence[Mapping[str, float]], b: Sequence[Mapping[str, float]], key: str
) -> tuple[list[float], list[float], list[int]]:
    """The values of ``key`` for the seeds both controllers flew, in seed order (per-seed rows carry ``seed``)."""
    by_a = {int(m["seed"]): float(m.get(key, math.nan)) for m in a}
    by_b = {int(m["seed"]): float(m.get(key, math.nan)) for m in b}
    seeds = sorted(set(by_a) & set(by_b))
    return [by_a[s] for s in seeds], [by_b[s] for s in seeds], seeds


def pairs(labels: Sequence[str], goal: str | None, claimed: Sequence[str]) -> list[tuple[str, str]]:
    """(goal, other) for every other label, then each neighbour pair of ``claimed`` not listed yet."""
    out: list[tuple[str, str]] = []
    if goal is not None and goal in labels:
        out += [(goal, other) for other in labels if other != goal]
    present = [c for c in claimed if c in labels]
    for a, b in itertools.pairwise(present):
        if (a, b) not in out and (b, a) not in out:
            out.append((a, b))
    return out


def comparisons(
    results: Mapping[str, Mapping[str, Any]],
    goal: str | None,
    claimed: Sequence[str],
    metrics: Sequence[str] = COMPARED,
) -> list[dict[str, Any]]:
    """One entry per (metric, pair) with finite pairs: mean difference a − b, p-value, pairs and the verdict."""
    out = []
    for metric in metrics:
        for a, b in pairs(list(results), goal, claimed):
            xa, xb, seeds = paired_values(results[a]["per_seed"], results[b]["per_seed"], metric)
            test = paired_test(xa, xb)
            if test.n == 0:  # not measured in this scenario (no wind, no step): nothing to compare
                continue
            out.append(
                {
                    "metric": metric,
                    "a": a,
                    "b": b,
                    "mean_difference": test.mean_difference,
                    "p_value": test.p_value,
                    "n": test.n,
                    "verdict": ordering(xa, xb, (a, b)),
                    "seeds": seeds,
                }
            )
    return out


def ordering_met(found: Sequence[Mapping[str, Any]], claimed: Sequence[str], metric: str = "rmse_m") -> bool:
    """Whether the paired tests separate every neighbour pair of ``claimed`` in that order (p < 0.05)."""
    verdicts = {(c["a"], c["b"]): c["verdict"] for c in found if c["metric"] == metric}
    for a, b in itertools.pairwise(claimed):
        if verdicts.get((a, b)) != f"{a} < {b}" and verdicts.get((b, a)) != f"{a} < {b}":
            return False
    return len(claimed) >= 2


def format_comparisons(found: Sequence[Mapping[str, Any]], units: Mapping[str, str]) -> list[str]:
    """One line per metric: each pair's verdict with Δ (a − b) and p."""
    lines = []
    for metric in dict.fromkeys(c["metric"] for c in found):
        parts = []
        for c in (c for c in found if c["metric"] == metric):
            p = c["p_value"]
            shown = "n/a" if not math.isfinite(p) else (f"{p:.3f}" if p >= 1e-3 else f"{p:.0e}")
            d = c["mean_difference"]
            delta = "n/a" if not math.isfinite(d) else f"{d:+.3g}"
            parts.append(f"{c['a']} vs {c['b']}: {c['verdict']} (Δ {delta} {units.get(metric, '')}, p {shown})")
        head = f"paired test {metric} (two-sided paired t over the same seeds, p < {ALPHA:g}): "
        lines.append(head + "; ".join(parts))
    return lines


__all__ = ["COMPARED", "comparisons", "confidence", "format_comparisons", "ordering_met", "paired_values", "pairs"]
