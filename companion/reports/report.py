"""Results of a flight: the metrics table, ``metrics.json`` and the PNG plots of a run folder."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from companion.reports.metrics import percentiles_us, tracking_metrics
from companion.reports.plots import plot_attitude, plot_errors, plot_histogram, plot_paths_3d
from companion.reports.verdict import judged_errors, verdict
from companion.runtime.flight import Flight
from companion.runtime.loop import LoopStats


def flight_metrics(flight: Flight, stats: LoopStats) -> dict[str, Any]:
    """Every figure the results table shows, as plain numbers."""
    a = flight.record.arrays()
    mission = flight.mission
    windows = [(w.start_s, w.end_s) for w in mission.step_windows]
    tm = tracking_metrics(a["time_s"], a["position_ned_m"], a["reference_ned_m"], windows)
    out: dict[str, Any] = {
        "mission": mission.name,
        "result": "ok" if flight.error is None else "aborted",
        "error": flight.error,
        "samples": tm.samples,
        "rmse_m": tm.rmse_m,
        "max_error_m": tm.max_error_m,
        "rmse_xyz_m": list(tm.rmse_xyz_m),
        "steps": [
            {
                "window_s": [s.start_s, s.end_s],
                "overshoot_percent": s.overshoot_percent,
                "settling_time_s": s.settling_time_s,
            }
            for s in tm.steps
        ],
        "overshoot_percent": _worst([s.overshoot_percent for s in tm.steps], nan_wins=False),
        "settling_time_s": _worst([s.settling_time_s for s in tm.steps], nan_wins=True),
        "solve_time": percentiles_us(a["solve_time_s"]),
        "step_time": percentiles_us(a["step_time_s"]),
        "fallbacks": flight.controller_fallbacks(),
        "deadline_misses": stats.deadline_misses,
        "ticks": stats.ticks,
        "setpoints_sent": stats.setpoints_sent,
        "sim_time_s": stats.sim_time_s,
        "wall_time_s": stats.wall_time_s,
        "real_time_factor": stats.real_time_factor,
        "latency": percentiles_us(stats.latency_s),
        "stream_stopped": stats.stream_stopped,
        "telemetry_rejected": flight.guard.counts(),
    }
    if mission.wind_window is not None and tm.samples:
        w = mission.wind_window
        mask = (a["time_s"] >= w.start_s) & (a["time_s"] <= w.end_s)
        err = np.linalg.norm(a["position_ned_m"][mask] - a["reference_ned_m"][mask], axis=1)
        out["max_wind_error_m"] = float(err.max()) if err.size else math.nan
    judged = judged_errors(a["time_s"], a["position_ned_m"], a["reference_ned_m"], mission.criteria.get("skip_s", 0.0))
    out.update(verdict(mission, out, judged))
    return out


def _worst(values: list[float], *, nan_wins: bool) -> float:
    """Largest value; NaN (not measurable / never settled) wins or is skipped, whatever the order."""
    finite = [v for v in values if not math.isnan(v)]
    if not finite or (nan_wins and len(finite) < len(values)):
        return math.nan
    return max(finite)


def _fmt(value: Any, unit: str = "", digits: int = 3) -> str:
    if value is None:
        return "—"
    if isinstance(value, float):
        if math.isnan(value):
            return "—"  # the reason is in the notes under the table
        return f"{value:.{digits}f}{unit}"
    return f"{value}{unit}"


def results_table(rows: Mapping[str, Mapping[str, Any]]) -> str:
    """A fixed-width table: one column per run (e.g. per controller)."""
    lines = [
        ("RMSE", lambda m: _fmt(m["rmse_m"], " m")),
        ("max error", lambda m: _fmt(m["max_error_m"], " m")),
        ("judged RMSE", lambda m: _fmt(m.get("judged_rmse_m") if m.get("criteria") else None, " m")),
        ("max overshoot", lambda m: _fmt(m["overshoot_percent"], " %", 1)),
        ("settling time", lambda m: _fmt(m["settling_time_s"], " s", 2)),
        ("max wind error", lambda m: _fmt(m.get("max_wind_error_m"), " m")),
        ("solve p50", lambda m: _fmt(m["solve_time"]["p50_us"], " us", 0)),
        ("solve p99", lambda m: _fmt(m["solve_time"]["p99_us"], " us", 0)),
        ("solve max", lambda m: _fmt(m["solve_time"]["max_us"], " us", 0)),
        ("step p99", lambda m: _fmt(m["step_time"]["p99_us"], " us", 0)),
        ("fallbacks", lambda m: _fmt(m["fallbacks"])),
        ("deadline misses", lambda m: _fmt(m["deadline_misses"])),
        ("real-time factor", lambda m: _fmt(m["real_time_factor"], "x", 1)),
        ("rejected telemetry", lambda m: _fmt(sum(m.get("telemetry_rejected", {}).values()))),
        ("result", lambda m: _fmt(m["result"])),
    ]
    names = list(rows)
    width = max([14, *(len(n) + 2 for n in names)])
    out = ["metric".ljust(18) + "".join(n.rjust(width) for n in names)]
    out.append("-" * len(out[0]))
    for label, get in lines:
        out.append(label.ljust(18) + "".join(get(rows[n]).rjust(width) for n in names))
    for n in names:
        for failure in rows[n].get("criteria_failed") or ():
            out.append(f"{n}: FAIL {failure}")
    notes = dict.fromkeys(note for n in names for note in rows[n].get("notes") or ())
    if notes:
        out.append("notes:")
        out.extend(f"  {note}" for note in notes)
    return "\n".join(out)



def write_run_folder(
    folder: Path, flights: Mapping[str, Flight], metrics: Mapping[str, Mapping[str, Any]]
) -> list[Path]:
    """metrics.json and the PNG plots; returns the files written."""
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    metrics_path = folder / "metrics.json"
    metrics_path.write_text(json.dumps(json_safe(metrics), indent=2))
    written.append(metrics_path)
    arrays = {name: f.record.arrays() for name, f in flights.items() if len(f.record)}
    if not arrays:
        return written
    first = next(iter(arrays.values()))
    title = next(iter(flights.values())).mission.name
    written.append(
        plot_paths_3d(
            {n: a["position_ned_m"] for n, a in arrays.items()},
            first["reference_ned_m"],
            folder / "path_3d.png",
            f"{title}: path vs reference",
        )
    )
    written.append(
        plot_errors(
            {n: a["time_s"] for n, a in arrays.items()},
            {n: a["position_ned_m"] - a["reference_ned_m"] for n, a in arrays.items()},
            folder / "error.png",
            f"{title}: position error (measured - reference)",
        )
    )
    written.append(
        plot_attitude(
            first["time_s"],
            first["euler_rad"],
            first["euler_setpoint_rad"],
            first["thrust_setpoint"],
            folder / "attitude_thrust.png",
            f"{title}: attitude setpoint vs achieved, thrust setpoint",
        )
    )
    written.append(plot_histogram({n: a["solve_time_s"] * 1e6 for n, a in arrays.items()}, folder / "solve_time.png",
                                  title=f"{title}: controller solve time per tick (log scale)"))
    return written


def json_safe(value: Any) -> Any:
    """``value`` with only JSON types inside (NaN and ±inf as None)."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool) or value is None or isinstance(value, (int, str)):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    return str(value)



__all__ = ["flight_metrics", "json_safe", "results_table", "write_run_folder"]
