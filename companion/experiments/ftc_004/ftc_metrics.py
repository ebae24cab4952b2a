"""Metrics of one seed 004 flight (the issue's list), computed from a :class:`companion.ftc.ftc_flight.FlightRecord`.

Windows: *before* = [settle_s, fault time) (the first ``settle_s`` = 3 s of take-over transient left out),
*after* = [fault time, end]. A fault-free flight uses the same windows, so its figures sit beside the faulty ones.

* ``rms_*_m`` / ``peak_*_m``: RMS / maximum of the position error norm |p − p_ref|;
* ``altitude_loss_m``: max over *after* of z_ref − z (how far below the reference it sank; ≥ 0);
* ``recovery_time_s``: from the fault until the error norm enters and stays within the band
  max(0.05 m, 2 × RMS before) to the end; NaN if it never does (a drift), 0 if it never leaves;
* ``saturation_s``: time any rotor's PWM command was at 0 or u_max (after the fault);
* ``z_over_xy_rms_after``: RMS of the z error over RMS of the horizontal error, after the fault;
* FDD: detection, identification delay after the fault, identification error max |α̂ − α| (faulty runs only),
  and whether it raised an alarm before the fault (a false alarm).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from companion.ftc.ftc_flight import FlightRecord

SETTLE_S = 3.0
RECOVERY_BAND_M = 0.05


def _rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(a**2))) if a.size else math.nan


def flight_metrics(rec: FlightRecord, faulty: bool) -> dict[str, Any]:
    """The metrics of :mod:`this module <companion.experiments.ftc_004.ftc_metrics>` for one flight."""
    t, tf = rec.t_s, rec.fault_time_s
    err = rec.position_m - rec.reference_m
    norm = np.linalg.norm(err, axis=1)
    before = (t >= SETTLE_S) & (t < tf)
    after = t >= tf
    out: dict[str, Any] = {"diverged": rec.diverged}
    if rec.diverged:
        return out | {k: math.nan for k in ("rms_before_m", "peak_before_m", "rms_after_m", "peak_after_m",
                                             "altitude_loss_m", "recovery_time_s", "saturation_s",
                                             "z_over_xy_rms_after")}  # fmt: skip
    rms_before = _rms(norm[before])
    band = max(RECOVERY_BAND_M, 2.0 * rms_before)
    outside = np.flatnonzero(norm[after] > band)
    if outside.size == 0:
        recovery = 0.0
    elif outside[-1] == int(after.sum()) - 1:
        recovery = math.nan
    else:
        recovery = float(t[after][outside[-1] + 1] - tf)
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    out |= {
        "rms_before_m": rms_before,
        "peak_before_m": float(norm[before].max()) if before.any() else math.nan,
        "rms_after_m": _rms(norm[after]),
        "peak_after_m": float(norm[after].max()),
        "altitude_loss_m": max(0.0, float(np.max(rec.reference_m[after, 2] - rec.position_m[after, 2]))),
        "recovery_time_s": recovery,
        "saturation_s": float(rec.saturated[after].sum() * dt),
        "z_over_xy_rms_after": _rms(err[after, 2]) / max(_rms(np.linalg.norm(err[after, 0:2], axis=1)), 1e-9),
    }
    rep = rec.fdd
    out["fdd_false_alarm"] = rep.detected_s is not None and (not faulty or rep.detected_s < tf)
    if faulty:
        out["fdd_detection_s"] = rep.detected_s - tf if rep.detected_s is not None else math.nan
        out["fdd_identification_s"] = rep.identified_s - tf if rep.identified_s is not None else math.nan
        a = rep.alpha_at_identification
        out["fdd_error"] = float(np.max(np.abs(a - rec.alpha_true[-1]))) if a is not None else math.nan
    return out


__all__ = ["RECOVERY_BAND_M", "SETTLE_S", "flight_metrics"]
