"""The lockstep loop's compute floor and where the rest of its wall time goes (issue 15).

The floor is the sum over the run of the in-process times of the work the loop cannot avoid:
the C plant's steps (vehicle ``kernel_s``), the companion's estimator and controller steps
(:attr:`companion.runtime.flight.Flight.compute_s`) and pymavlink's pack/parse on both sides
(``LinkStats.encode_s`` / ``decode_s``). The vehicle's half comes from its ``--timing-report``
(:mod:`plant_sitl.server.run_timing`, a separate process). The breakdown splits the rest into
the vehicle's other per-chunk Python work (``advance_s`` and ``poll_s`` minus its floor share),
the companion's other per-tick work (its tick times minus its floor share) and what is left:
waking up, socket hops and the scheduler.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from companion.runtime.flight import Flight
from companion.runtime.loop import LoopStats


def read_vehicle_timing(path: Path) -> dict[str, Any] | None:
    """The vehicle's timing report, or None if it did not write one."""
    try:
        data: dict[str, Any] = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data


def floor_breakdown(flight: Flight, stats: LoopStats, vehicle: dict[str, Any] | None) -> dict[str, float]:
    """Wall time, compute floor and their split (seconds); NaN where the vehicle's report is missing."""
    nan = math.nan
    v = vehicle or {}
    v_kernel, v_enc, v_dec = (float(v.get(k, nan)) for k in ("kernel_s", "encode_s", "decode_s"))
    v_busy = float(v.get("advance_s", nan)) + float(v.get("poll_s", nan))
    c_est, c_ctl = flight.compute_s["estimator"], flight.compute_s["controller"]
    c_floor = c_est + c_ctl + stats.encode_s + stats.decode_s
    v_floor = v_kernel + v_enc + v_dec
    floor = c_floor + v_floor
    wall = stats.wall_time_s
    c_tick = sum(stats.tick_time_s)
    return {
        "wall_s": wall,
        "floor_s": floor,
        "wall_over_floor": wall / floor if floor > 0 else nan,
        "real_time_factor": stats.real_time_factor,
        "vehicle_kernel_s": v_kernel,
        "vehicle_codec_s": v_enc + v_dec,
        "companion_estimator_s": c_est,
        "companion_controller_s": c_ctl,
        "companion_codec_s": stats.encode_s + stats.decode_s,
        "vehicle_other_python_s": v_busy - v_floor,
        "vehicle_telemetry_s": float(v.get("telemetry_s", nan)) - v_enc,  # pack is in the floor
        "companion_other_tick_s": c_tick - (c_est + c_ctl),
        "waits_and_hops_s": wall - v_busy - c_tick - stats.decode_s,
    }


def format_rows(runs: list[dict[str, float]]) -> list[tuple[str, str]]:
    """Table rows, one column per run."""
    def col(key: str, fmt: str = "{:.2f} s") -> str:
        return ", ".join(fmt.format(r[key]) for r in runs)

    return [
        ("compute floor (sum of in-process times)", col("floor_s")),
        ("wall / floor", col("wall_over_floor", "{:.2f}x")),
        ("  vehicle kernel steps", col("vehicle_kernel_s", "{:.3f} s")),
        ("  vehicle pack+parse", col("vehicle_codec_s", "{:.3f} s")),
        ("  companion estimator", col("companion_estimator_s", "{:.3f} s")),
        ("  companion controller steps", col("companion_controller_s", "{:.3f} s")),
        ("  companion pack+parse", col("companion_codec_s", "{:.3f} s")),
        ("rest: vehicle per-chunk Python", col("vehicle_other_python_s", "{:.3f} s")),
        ("  of which telemetry: due, snapshot, build", col("vehicle_telemetry_s", "{:.3f} s")),
        ("rest: companion per-tick Python", col("companion_other_tick_s", "{:.3f} s")),
        ("rest: waits, wake-ups, socket hops", col("waits_and_hops_s", "{:.3f} s")),
    ]


__all__ = ["floor_breakdown", "format_rows", "read_vehicle_timing"]
