"""A mission's verdict: its ``[criteria]`` checked against the metrics, and why a metric is not shown.

``result`` is "aborted" when the flight did not complete, else "ok" when every criterion of the
mission holds and "fail" when one does not (each failure named: ``rmse 0.31 m > 0.15 m``). The
tracking criteria are judged on the samples from ``criteria.skip_s`` on, so the transient of a
trajectory that starts away from the vehicle does not decide it and does not hide either (the
whole-run RMSE and max error stay in the table). A mission without criteria is "ok" when it
completed, and the notes say that this is all "ok" means.

Notes explain a "—" in the table: overshoot and settling time only apply to missions with
``[metrics] step_windows``; a settling time of 0 s means the error never left the band.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from companion.runtime.mission_config import Mission


def judged_errors(time_s: np.ndarray, position_ned_m: np.ndarray, reference_ned_m: np.ndarray,
                  skip_s: float) -> tuple[float, float, int]:
    """RMSE, max error and sample count of the samples at or after ``skip_s``."""
    t = np.asarray(time_s, dtype=float)
    mask = t >= skip_s
    if not mask.any():
        return math.nan, math.nan, 0
    err = np.linalg.norm(np.asarray(position_ned_m)[mask] - np.asarray(reference_ned_m)[mask], axis=1)
    return float(np.sqrt(np.mean(err**2))), float(err.max()), int(mask.sum())


def verdict(mission: Mission, metrics: Mapping[str, Any], judged: tuple[float, float, int]) -> dict[str, Any]:
    """``result``, ``criteria_failed`` and ``notes`` for the metrics of a completed or aborted flight."""
    crit = mission.criteria
    rmse, max_err, n = judged
    failed: list[str] = []
    checks = (
        ("max_rmse_m", rmse, "rmse", "m"),
        ("max_error_m", max_err, "max error", "m"),
        ("max_overshoot_percent", metrics.get("overshoot_percent", math.nan), "overshoot", "%"),
        ("max_settling_time_s", metrics.get("settling_time_s", math.nan), "settling time", "s"),
    )
    for key, value, label, unit in checks:
        if key not in crit:
            continue
        if value is None or math.isnan(value):
            failed.append(f"{label} not measurable (limit {crit[key]:g} {unit})")
        elif value > crit[key]:
            failed.append(f"{label} {value:.3g} {unit} > {crit[key]:g} {unit}")
    notes: list[str] = []
    if not mission.step_windows:
        notes.append("overshoot, settling time: — the mission has no step window ([metrics] step_windows)")
    elif metrics.get("settling_time_s") == 0.0:
        notes.append("settling time 0.00 s: the error never left the settling band in the step window")
    elif metrics.get("settling_time_s") is None or math.isnan(metrics.get("settling_time_s", math.nan)):
        notes.append("settling time: — the error did not stay inside the band before the window ended")
    if mission.wind_window is None:
        notes.append("max wind error: — the mission has no wind window ([metrics] wind_window)")
    if not math.isfinite(metrics["solve_time"]["p50_us"]):
        notes.append("solve times: — this controller solves no optimisation problem")
    if not crit:
        notes.append("result: the mission defines no [criteria]: 'ok' only means it completed")
    else:
        shown = ", ".join(f"{k} = {v:g}" for k, v in crit.items())
        notes.append(f"criteria ({shown}) judged on {n} samples from t = {crit.get('skip_s', 0.0):g} s")
    if metrics.get("error") is not None:
        result = "aborted"
    else:
        result = "fail" if failed else "ok"
    return {"result": result, "criteria": dict(crit), "criteria_failed": failed, "judged_rmse_m": rmse,
            "judged_max_error_m": max_err, "notes": notes}


__all__ = ["judged_errors", "verdict"]
