"""Statistics for paper tables: mean ± 95 % confidence interval over seeds, and the paired test behind an ordering.

Rule 3 of :mod:`companion.experiments`: a table reports mean ± CI over ≥ 20 seeds and states "A < B" only when a
paired test over the same seeds separates them at p < 0.05, else "tie".

* :func:`mean_ci` — Student-t interval of the mean, ``mean ± t_{0.975, n-1} · s / sqrt(n)`` (s the sample standard
  deviation); non-finite values (a diverged run's NaN) are counted and left out, never averaged in.
* :func:`paired_test` — two-sided paired t-test on the per-seed differences ``a_i - b_i`` (the same seed flies both
  controllers, so the disturbance draw cancels); with every difference equal (zero spread) the p-value is 0 for a
  non-zero difference and 1 for none.
* :func:`ordering` — ``"A < B"``, ``"B < A"`` or ``"tie"`` from the paired test.
* :func:`wilson_interval` — the Wilson score interval of a success rate (k of n trials: a catch rate), which
  stays inside [0, 1] and keeps its coverage near 0 and 1 where the normal-approximation interval fails.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.stats

CONFIDENCE = 0.95
ALPHA = 0.05


@dataclass(frozen=True, slots=True)
class MeanCi:
    """Mean of the finite values, the half-width of its confidence interval, and the counts."""

    mean: float
    half_width: float
    n: int
    dropped: int = 0  # non-finite values left out

    @property
    def low(self) -> float:
        """Lower end of the interval."""
        return self.mean - self.half_width

    @property
    def high(self) -> float:
        """Upper end of the interval."""
        return self.mean + self.half_width

    def format(self, spec: str = ".4f") -> str:
        """``"0.0219 ± 0.0011 (n = 20)"``; the dropped runs are named when there are any."""
        text = f"{self.mean:{spec}} ± {self.half_width:{spec}} (n = {self.n})"
        return text + (f", {self.dropped} non-finite left out" if self.dropped else "")


@dataclass(frozen=True, slots=True)
class PairedTest:
    """Paired comparison of a against b over the same seeds."""

    mean_difference: float  # mean of a_i - b_i
    p_value: float
    n: int


def _finite(values: Sequence[float]) -> tuple[np.ndarray, int]:
    a = np.asarray(values, dtype=float).reshape(-1)
    keep = np.isfinite(a)
    return a[keep], int(a.size - keep.sum())


def mean_ci(values: Sequence[float], confidence: float = CONFIDENCE) -> MeanCi:
    """Mean and Student-t confidence half-width of the finite values (half-width NaN with fewer than two)."""
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    a, dropped = _finite(values)
    n = int(a.size)
    if n == 0:
        return MeanCi(math.nan, math.nan, 0, dropped)
    if n == 1:
        return MeanCi(float(a[0]), math.nan, 1, dropped)
    s = float(np.std(a, ddof=1))
    t = float(scipy.stats.t.ppf(0.5 + confidence / 2.0, n - 1))
    return MeanCi(float(np.mean(a)), t * s / math.sqrt(n), n, dropped)


def paired_test(a: Sequence[float], b: Sequence[float]) -> PairedTest:
    """Two-sided paired t-test of a against b (same length, same seed order); pairs with a non-finite side drop."""
    x = np.asarray(a, dtype=float).reshape(-1)
    y = np.asarray(b, dtype=float).reshape(-1)
    if x.shape != y.shape:
        raise ValueError(f"paired samples need the same length, got {x.size} and {y.size}")
    d = (x - y)[np.isfinite(x) & np.isfinite(y)]
    n = int(d.size)
    if n < 2:
        return PairedTest(float(d.mean()) if n else math.nan, math.nan, n)
    mean = float(d.mean())
    s = float(np.std(d, ddof=1))
    if s == 0.0:
        return PairedTest(mean, 0.0 if mean != 0.0 else 1.0, n)
    t = mean / (s / math.sqrt(n))
    p = float(2.0 * scipy.stats.t.sf(abs(t), n - 1))
    return PairedTest(mean, p, n)


def ordering(a: Sequence[float], b: Sequence[float], names: tuple[str, str] = ("A", "B"), alpha: float = ALPHA) -> str:
    """``"A < B"`` / ``"B < A"`` when the paired test separates them at ``alpha``, else ``"tie"``."""
    test = paired_test(a, b)
    if not (test.p_value < alpha):  # NaN (too few pairs) is a tie too
        return "tie"
    first, second = names
    return f"{first} < {second}" if test.mean_difference < 0.0 else f"{second} < {first}"


@dataclass(frozen=True, slots=True)
class Proportion:
    """A success rate k / n with its Wilson score interval [low, high]."""

    successes: int
    n: int
    low: float
    high: float

    @property
    def rate(self) -> float:
        """The rate k / n (NaN for no trials)."""
        return self.successes / self.n if self.n else math.nan

    def format(self, percent: bool = True) -> str:
        """``"93.5 % [89.2, 96.2] (187/200)"``."""
        scale, unit = (100.0, " %") if percent else (1.0, "")
        return (
            f"{scale * self.rate:.1f}{unit} [{scale * self.low:.1f}, {scale * self.high:.1f}] "
            f"({self.successes}/{self.n})"
        )


def wilson_interval(successes: int, n: int, confidence: float = CONFIDENCE) -> Proportion:
    """Wilson score interval: (p̂ + z²/2n ± z √(p̂(1 − p̂)/n + z²/4n²)) / (1 + z²/n), z the normal quantile."""
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if n < 0 or not 0 <= successes <= max(n, 0):
        raise ValueError(f"need 0 <= successes <= n, got {successes} of {n}")
    if n == 0:
        return Proportion(0, 0, math.nan, math.nan)
    z = float(scipy.stats.norm.ppf(0.5 + confidence / 2.0))
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2.0 * n)) / denom
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n)) / denom
    low = 0.0 if successes == 0 else max(0.0, centre - half)  # exactly 0 and 1 at the ends (rounding aside)
    high = 1.0 if successes == n else min(1.0, centre + half)
    return Proportion(successes, n, low, high)


__all__ = [
    "ALPHA",
    "CONFIDENCE",
    "MeanCi",
    "PairedTest",
    "Proportion",
    "mean_ci",
    "ordering",
    "paired_test",
    "wilson_interval",
]
