"""Shared measuring helpers of ``companion bench lbmpc`` (:mod:`companion.experiments.lbmpc_002.bench_lbmpc_metrics`).

Segment windows on the flight record's clock (seconds after tracking starts), the vehicle's true position at
given times, NaN-safe reductions, JSON cleaning, the "settled in a band" time and the goal record.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from companion.experiments.lbmpc_002.bench_lbmpc_scenario import LbmpcScenario


def segment_windows(lb: LbmpcScenario) -> list[tuple[float, float]]:
    """(start, end) of every segment, seconds after tracking starts."""
    out, t = [], 0.0
    for seg in lb.scenario.mission.segments:
        out.append((t, t + seg.duration_s))
        t += seg.duration_s
    return out


def window(t: np.ndarray, a: float, b: float) -> np.ndarray:
    """Mask of the times in [a, b)."""
    return (t >= a - 1e-9) & (t < b - 1e-9)


def mean(a: np.ndarray) -> float:
    """Mean, NaN for no (finite) samples."""
    a = np.asarray(a, dtype=float)
    return float(np.mean(a[np.isfinite(a)])) if np.isfinite(a).any() else math.nan


def std(a: np.ndarray) -> float:
    """Standard deviation, NaN for no (finite) samples."""
    a = np.asarray(a, dtype=float)
    return float(np.std(a[np.isfinite(a)])) if np.isfinite(a).any() else math.nan


def minimum(a: np.ndarray) -> float:
    """Minimum, NaN for no (finite) samples."""
    a = np.asarray(a, dtype=float)
    return float(np.min(a[np.isfinite(a)])) if np.isfinite(a).any() else math.nan


def clean(value: Any) -> Any:
    """NaN -> None all through a summary (JSON has no NaN)."""
    if isinstance(value, dict):
        return {k: clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [clean(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def number(x: Any) -> float | None:
    """A JSON number (None for NaN)."""
    v = float(x)
    return v if math.isfinite(v) else None


def first_settled(t: np.ndarray, ok: np.ndarray, dwell_s: float, end_s: float) -> float:
    """First time from which ``ok`` holds for ``dwell_s`` (or to ``end_s``); NaN if never."""
    for i in np.flatnonzero(ok):
        horizon = min(t[i] + dwell_s, end_s)
        sel = (t >= t[i]) & (t <= horizon)
        if np.all(ok[sel]):
            return float(t[i])
    return math.nan


def goal_record(name: str, goal: float, measured: float | None, met: bool | None, note: str = "") -> dict[str, Any]:
    """One goal of a summary: what, the bound, ours, whether it is met (None: not measured), a remark."""
    return {"name": name, "goal": goal, "measured": measured, "met": met, "note": note}


__all__ = ["clean", "first_settled", "goal_record", "mean", "minimum", "number", "segment_windows", "std", "window"]
