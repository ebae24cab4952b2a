"""Seed 001's measures of one flight, per axis x, y, z, ψ (Tables 3–5), as the paper defines them and in SI.

Signals: x = north, y = east, z = −down (altitude) of the vehicle's reported position; ψ the reported yaw
(unwrapped); the references are the recorded reference position and the commanded yaw (the controller sends
the reference's ψ). Times are seconds after tracking starts.

* Step (Table 3), for a step of ``size`` at ``t0`` on one axis, over [t0, next step or the end):
  overshoot % = max(0, max_t (y − y_0)/size − 1) · 100 with y_0 the reference before the step (signed, so a
  negative step works the same way); settling time = the last time after t0 that |y − r| > band · |size|,
  minus t0 (inf when it is still outside at the window's end). [reading] the 2 % band.
* Tracking (Table 5): ITAE = ∫ t |e| dt [unit·s²] and ISE = ∫ e² dt over the window, e = r − y, by the
  rectangle rule on the 50 Hz record; and eq. 31 as printed, Σ_k k |e_k| and Σ_k e_k² with k the index of the
  paper's 5 ms samples — ∫ t|e| dt / dt² and ∫ e² dt / dt, dt = 5 ms [reading: eq. 31 is a sum over samples;
  Table 5's ISE is not consistent with either form for z and ψ, see the README].
* Control-signal measure (Table 4 "absolute difference between each input sample"): Σ_k |u_k − u_{k−1}| of
  each axis's law output (u_x, u_y tilt rad; u_z thrust N) over the window. [reading] Table 4 measures rotor
  speeds, which plant-sitl does not send over MAVLink; the law outputs are what the three controllers differ in.
"""

from __future__ import annotations

import math

import numpy as np

from companion.experiments.pild_001.flight import FlightData
from companion.experiments.pild_001.scenario import AXES, Step

PAPER_DT_S = 0.005  # [paper] the 5 ms sample time eq. 31's index k counts


def signals(run: FlightData) -> tuple[np.ndarray, np.ndarray]:
    """(measured, reference), each (n, 4) in the paper's axes x, y, z (up), ψ."""
    p, r = run.position_ned_m, run.reference_ned_m
    measured = np.column_stack([p[:, 0], p[:, 1], -p[:, 2], np.unwrap(run.euler_rad[:, 2])])
    reference = np.column_stack([r[:, 0], r[:, 1], -r[:, 2], np.unwrap(run.euler_setpoint_rad[:, 2])])
    return measured, reference


def step_metrics(run: FlightData, steps: tuple[Step, ...], band: float) -> dict[str, dict[str, float]]:
    """Per step axis: overshoot_percent and settling_time_s (NaN for a failed run)."""
    out: dict[str, dict[str, float]] = {}
    if not run.ok or run.time_s.size < 2:
        return {s.axis: {"overshoot_percent": math.nan, "settling_time_s": math.nan} for s in steps}
    y, r = signals(run)
    t = run.time_s
    ends = [s.time_s for s in steps[1:]] + [math.inf]
    for step, end in zip(steps, ends, strict=True):
        i = AXES.index(step.axis)
        inside = (t >= step.time_s) & (t < end)
        before = t < step.time_s
        y0 = float(r[before, i][-1]) if before.any() else float(r[inside, i][0]) - step.size
        yi, ri, ti = y[inside, i], r[inside, i], t[inside]
        peak = float(np.max((yi - y0) / step.size))
        overshoot = max(0.0, peak - 1.0) * 100.0
        outside = np.nonzero(np.abs(yi - ri) > band * abs(step.size))[0]
        if outside.size == 0:
            settling = 0.0
        elif outside[-1] == yi.size - 1:
            settling = math.inf
        else:
            settling = float(ti[outside[-1] + 1] - step.time_s)
        out[step.axis] = {"overshoot_percent": overshoot, "settling_time_s": settling}
    return out


def tracking_metrics(run: FlightData, window_s: tuple[float, float] | None) -> dict[str, dict[str, float]]:
    """Per axis: itae, ise (SI), itae_eq31, ise_eq31 (5 ms samples) and control_measure over the window."""
    keys = ("itae", "ise", "itae_eq31", "ise_eq31", "control_measure")
    if not run.ok or run.time_s.size < 2:
        return {a: dict.fromkeys(keys, math.nan) for a in AXES}
    y, r = signals(run)
    t = run.time_s
    lo, hi = window_s if window_s is not None else (-math.inf, math.inf)
    keep = (t >= lo) & (t <= hi)
    dt = float(np.median(np.diff(t)))
    e = (r - y)[keep]
    tk = t[keep]
    u = run.law_output[keep]
    out: dict[str, dict[str, float]] = {}
    for i, axis in enumerate(AXES):
        itae = float(np.sum(tk * np.abs(e[:, i])) * dt)
        ise = float(np.sum(e[:, i] ** 2) * dt)
        if i < 3:
            du = np.abs(np.diff(u[:, i]))
            control = float(np.sum(du[np.isfinite(du)]))
        else:
            control = math.nan  # ψ's law is onboard: its torque is not telemetered
        out[axis] = {
            "itae": itae,
            "ise": ise,
            "itae_eq31": itae / PAPER_DT_S**2,
            "ise_eq31": ise / PAPER_DT_S,
            "control_measure": control,
        }
    return out


def gust_metrics(run: FlightData, window_s: tuple[float, float]) -> dict[str, float]:
    """Largest horizontal error (m) in the window and its time (s after tracking starts)."""
    if not run.ok or run.time_s.size < 2:
        return {"max_gust_error_m": math.nan, "max_gust_error_time_s": math.nan}
    y, r = signals(run)
    keep = (run.time_s >= window_s[0]) & (run.time_s <= window_s[1])
    err = np.hypot(*(r - y)[keep, :2].T)
    k = int(np.argmax(err))
    return {"max_gust_error_m": float(err[k]), "max_gust_error_time_s": float(run.time_s[keep][k])}


__all__ = ["PAPER_DT_S", "gust_metrics", "signals", "step_metrics", "tracking_metrics"]
