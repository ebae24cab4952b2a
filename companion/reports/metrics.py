"""Flight metrics from a logged run: tracking error, overshoot, settling, timing.

Definitions (the ones the seed papers' tables use, made precise):

* RMSE = sqrt(mean ||p − p_ref||²) over the evaluated samples (3-D position error).
* Overshoot of a step window [t0, t1] with reference moving from r0 to r1: the largest
  excursion of the position past r1 along (r1 − r0), in percent of ||r1 − r0||.
* Settling time: from t0 until ||p − r(t)|| stays within max(5 % of ||r1 − r0||, 0.05 m) for the
  rest of the window (NaN if it never settles).
* Solve time percentiles from per-tick controller timings.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class StepMetrics:
    """Overshoot and settling of one step window."""

    start_s: float
    end_s: float
    overshoot_percent: float
    settling_time_s: float


@dataclass(frozen=True, slots=True)
class TrackingMetrics:
    """Summary of a tracked segment."""

    samples: int
    rmse_m: float
    max_error_m: float
    rmse_xyz_m: tuple[float, float, float]
    steps: tuple[StepMetrics, ...] = ()

    def as_dict(self) -> dict[str, object]:
        """JSON-ready dict."""
        return asdict(self)


def tracking_metrics(
    time_s: np.ndarray,
    position_ned_m: np.ndarray,
    reference_ned_m: np.ndarray,
    step_windows: Sequence[tuple[float, float]] = (),
) -> TrackingMetrics:
    """Compute RMSE/max error over all samples and step metrics over the given windows."""
    t = np.asarray(time_s, dtype=float)
    p = np.asarray(position_ned_m, dtype=float).reshape(-1, 3)
    r = np.asarray(reference_ned_m, dtype=float).reshape(-1, 3)
    if len(t) == 0:
        nan = math.nan
        return TrackingMetrics(0, nan, nan, (nan, nan, nan))
    err = p - r
    norm = np.linalg.norm(err, axis=1)
    rmse_xyz = np.sqrt(np.mean(err**2, axis=0))
    steps = tuple(step_metrics(t, p, r, a, b) for a, b in step_windows)
    return TrackingMetrics(
        samples=len(t),
        rmse_m=float(np.sqrt(np.mean(norm**2))),
        max_error_m=float(np.max(norm)),
        rmse_xyz_m=(float(rmse_xyz[0]), float(rmse_xyz[1]), float(rmse_xyz[2])),
        steps=steps,
    )


def step_metrics(
    time_s: np.ndarray, position_ned_m: np.ndarray, reference_ned_m: np.ndarray, start_s: float, end_s: float
) -> StepMetrics:
    """Overshoot (%) and settling time (s) of the step in [start_s, end_s]."""
    mask = (time_s >= start_s) & (time_s <= end_s)
    if mask.sum() < 2:
        return StepMetrics(start_s, end_s, math.nan, math.nan)
    t, p, r = time_s[mask], position_ned_m[mask], reference_ned_m[mask]
    r0, r1 = r[0], r[-1]
    step = r1 - r0
    size = float(np.linalg.norm(step))
    if size < 1e-6:
        return StepMetrics(start_s, end_s, 0.0, 0.0)
    direction = step / size
    past = (p - r1) @ direction
    overshoot = max(0.0, float(np.max(past))) / size * 100.0
    band = max(0.05 * size, 0.05)
    # Error to the reference at each instant: meaningful for steps and for moving references alike.
    dist = np.linalg.norm(p - r, axis=1)
    outside = np.nonzero(dist > band)[0]
    if len(outside) == 0:
        settling = 0.0
    elif outside[-1] == len(t) - 1:
        settling = math.nan
    else:
        settling = float(t[outside[-1] + 1] - start_s)
    return StepMetrics(start_s, end_s, overshoot, settling)


def percentiles_us(samples_s: Sequence[float] | np.ndarray) -> dict[str, float]:
    """p50/p99/max of durations in microseconds (NaN when empty)."""
    a = np.asarray(samples_s, dtype=float)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return {"p50_us": math.nan, "p99_us": math.nan, "max_us": math.nan, "count": 0}
    return {
        "p50_us": float(np.percentile(a, 50) * 1e6),
        "p99_us": float(np.percentile(a, 99) * 1e6),
        "max_us": float(np.max(a) * 1e6),
        "count": int(a.size),
    }


__all__ = ["StepMetrics", "TrackingMetrics", "percentiles_us", "step_metrics", "tracking_metrics"]
