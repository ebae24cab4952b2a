"""The figures of ``companion bench tube_mpc_paper``, from one flight and over the seeds.

Per flight (:func:`run_metrics`; times are seconds after tracking starts):

* ``rmse_m``: sqrt(mean ||p − r||²) over the scenario's ``rmse_window_s`` (all samples without one);
  ``rmse_all_m`` over the whole flight.
* ``overshoot_percent`` / ``settling_time_s``: the worst of the mission's step windows, as
  :func:`companion.reports.metrics.step_metrics` defines them (overshoot past the step's end point along the
  step, in % of the step; settling = until the error to the moving reference stays within
  max(5 % of the step, 0.05 m) to the end of the window).
* ``turn_overshoot_percent`` / ``turn_overshoot_m``: the systematic overshoot in the turns. At every
  turning point of the reference's north and east coordinates inside ``turn_window_s`` (where its
  velocity component changes sign) the *excursion* is how far the vehicle's path goes past the
  reference's extreme value (negative: it turns inside). The path is the least-squares quadratic
  through the measured coordinate within :data:`TURN_FIT_HALF_WINDOW_S` of the turning point (the
  turn's shape without the position sensor's ~3 mm rms noise). The overshoot is the larger over the
  two axes of the mean excursion over that axis' turns, in m and in % of the axis' reference
  half-range, signed (negative: the vehicle turns inside the reference, no overshoot): an overshoot
  (seed 003's MPC: "20-30 %") happens at every turn, while the paper's N(0, 0.1) force noise moves the
  path ~2 cm rms at random (both signs, any turn) and a slowly varying offset pushes maxima out and
  minima in; the mean keeps the first and averages out the others, and left unclipped it stays an
  unbiased figure to average over seeds.
  ``turn_excursion_worst_m``: the largest single excursion (JSON), noise included.
* ``step_overshoot_percent`` / ``step_settling_time_s`` (:func:`step_response`; a scenario with a real step, such
  as ``tube_mpc_paper_step``): the worst over the mission's step windows, measured from the instant the reference
  jumps inside the window (overshoot past the new setpoint along the step in % of the step; settling until
  ||p − r|| stays within max(5 % of the step, 0.05 m) to the window's end, NaN if it never does).
* ``max_wind_error_m``: max ||p − r|| over the mission's wind window.
* ``*_bound_ticks_before_wind``: is a constraint active? Ticks before the wind on which, on some axis, the applied
  input u0 sits on U (``input_bound``: within 1e-6 m/s² of a face of the box :func:`violations` checks, or beyond
  it), the change of u0 from the tick before reaches the jerk limit's jerk · dt (``rate_bound``, within 1e-6; NaN
  for controllers that do not enforce one, :data:`RATE_LIMITED_CONTROLLERS`, or whose limit is inf), or
  the tube's nominal ū sits on its tightened box U ⊖ K S + ŵ (``tightened_bound``, logged ``tube_u_lo/hi_*``;
  NaN for other controllers). Zero everywhere means the constrained controllers flew as their unconstrained
  (LQR) laws.
* ``state_violations``: ticks whose measured NED velocity lies outside the controller's configured box
  X (``[limits]``: |v_n|, |v_e| ≤ max horizontal, −max up ≤ v_d ≤ max down), by more than 1e-6 m/s.
* ``input_violations``: ticks on which (a) the commanded virtual control u0 (the acceleration the outer
  loop hands to the attitude map, logged as ``u0_*``, before the map's tilt and thrust limiting) lies
  outside the controller's box U = :func:`~companion.controllers.attitude_map.acceleration_bounds` at the
  vehicle's hover thrust (horizontally the half-widths the controller logged that tick, ``u_box_*``,
  when its box follows the disturbance estimate) by more than 1e-6 m/s², or (b) the thrust setpoint lies outside
  [thrust_min, thrust_max], or (c) the measured tilt exceeds ``max_tilt_deg`` by more than
  :data:`TILT_TOLERANCE_DEG` (the inner loop's tracking error at the limit). Controllers that stream
  position targets (``px4``) have only (c).
* ``*_before_wind``: the same two counts before the wind window starts (the disturbance there stays
  inside the scenario's bound ε_D; the wind does not); ``tube_exit_ticks_before_wind``: ticks on which
  the tube controller logged x − x̄ ∉ S (NaN for other controllers).
* solve time p50/p99 and controller step time p99 (µs) from the per-tick timings.

:func:`aggregate` turns the per-seed figures into mean and (population) standard deviation.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from companion.controllers.attitude_map import AttitudeLimits, MotionLimits, acceleration_bounds
from companion.controllers.base import dataclass_from_config
from companion.reports.metrics import percentiles_us
from companion.runtime.mission_config import StepWindow

TURN_FIT_HALF_WINDOW_S = 0.5
"""Half-width of the quadratic fit at each turning point (50 samples at 50 Hz; the reference's own
departure from a parabola over it, A·(ωΔt)⁴/24, is 0.8 mm at the window's edges on seed 003's east axis)."""

TILT_TOLERANCE_DEG = 0.5
"""Measured tilt above the configured maximum that still counts as within it (inner-loop tracking)."""

METRIC_KEYS = (
    "rmse_m", "rmse_all_m", "overshoot_percent", "settling_time_s", "turn_overshoot_m", "turn_overshoot_percent",
    "turn_excursion_worst_m",
    "max_wind_error_m", "state_violations", "input_violations", "state_violations_before_wind",
    "input_violations_before_wind", "tube_exit_ticks_before_wind", "solve_p50_us", "solve_p99_us", "step_p99_us",
    "fallbacks", "wall_time_s", "step_overshoot_percent", "step_settling_time_s", "input_bound_ticks_before_wind",
    "rate_bound_ticks_before_wind", "tightened_bound_ticks_before_wind",
)  # fmt: skip
"""Every figure :func:`run_metrics` returns besides ``ok`` and ``samples``."""

SUMMED = (
    "state_violations", "input_violations", "state_violations_before_wind", "input_violations_before_wind",
    "tube_exit_ticks_before_wind", "input_bound_ticks_before_wind", "rate_bound_ticks_before_wind",
    "tightened_bound_ticks_before_wind", "step_input_bound_ticks", "step_rate_bound_ticks",
    "step_tightened_bound_ticks",
)  # fmt: skip
"""Counts that are also reported as totals over the seeds (``step_*``: from the table's step scenario)."""

ACTIVE_TOLERANCE = 1e-6
"""How close (m/s², or m/s² a tick for the rate) to a bound counts as on it."""


@dataclass(frozen=True)
class RunData:
    """One flight of one controller and seed: the per-tick columns the metrics and plots need.

    Arrays are per tracking tick; ``u0_ned_m_s2`` is NaN where the controller logs no u0;
    ``nominal_state`` (x̄ [p, v] NED per tick), ``in_tube`` (1 if x − x̄ ∈ S, 0 if not; NaN for other
    controllers) and ``tube_half_widths`` (the bounding box of S, [p, v]) are the tube controller's.
    """

    label: str
    seed: int
    time_s: np.ndarray
    position_ned_m: np.ndarray
    reference_ned_m: np.ndarray
    velocity_ned_m_s: np.ndarray
    euler_rad: np.ndarray
    thrust_setpoint: np.ndarray
    solve_time_s: np.ndarray
    step_time_s: np.ndarray
    u0_ned_m_s2: np.ndarray
    nominal_state: np.ndarray | None
    in_tube: np.ndarray
    tube_half_widths: np.ndarray | None
    hover_thrust: float
    flight: Mapping[str, Any]
    result: str
    error: str | None
    wall_time_s: float
    u_box_ne_m_s2: np.ndarray | None = None
    """Per tick, the horizontal half-widths (N, E) of the box U the controller used (NaN: not logged)."""
    nominal_input: np.ndarray | None = None
    """Per tick, the tube's ū (N, E, D) and its tightened box: columns [ū (3), lo (3), hi (3)] (NaN: not logged)."""


@dataclass(frozen=True, slots=True)
class Box:
    """The configured constraint boxes of one controller: X (velocity) and U (tilt, thrust, acceleration)."""

    limits: MotionLimits
    attitude: AttitudeLimits
    rate_limited: bool = True
    """Whether the controller enforces ``limits.max_jerk_m_s3`` (only then is a rate bound counted as active)."""


RATE_LIMITED_CONTROLLERS = ("mpc", "tube_mpc", "lqr", "pid")
"""The controllers that hold ``limits.max_jerk_m_s3`` (the MPCs in their QP's Δu rows, the LQR and PID through
companion/controllers/input_rate.py; the PX4 row's vehicle has its own)."""


def controller_box(config: Mapping[str, Any], where: str) -> Box:
    """X and U from a controller config table's ``[limits]`` and ``[attitude]`` (defaults if absent)."""
    return Box(
        dataclass_from_config(MotionLimits, config.get("limits", {}), f"{where}.limits"),
        dataclass_from_config(AttitudeLimits, config.get("attitude", {}), f"{where}.attitude"),
        config.get("controller") in RATE_LIMITED_CONTROLLERS,
    )


def _window_mask(t: np.ndarray, window: StepWindow | None) -> np.ndarray:
    if window is None:
        return np.ones(t.shape, dtype=bool)
    return (t >= window.start_s) & (t <= window.end_s)


def turn_excursions(
    time_s: np.ndarray,
    position_ned_m: np.ndarray,
    reference_ned_m: np.ndarray,
    window: StepWindow,
    fit_half_window_s: float = TURN_FIT_HALF_WINDOW_S,
) -> list[tuple[int, float, float, float]]:
    """(axis, time, excursion m, axis half-range m) at each N/E turning point (module docstring)."""
    sel = _window_mask(time_s, window)
    t, p, r = time_s[sel], position_ned_m[sel], reference_ned_m[sel]
    out: list[tuple[int, float, float, float]] = []
    if t.size < 3:
        return out
    for j in range(2):
        dr = np.diff(r[:, j])
        turns = np.nonzero(np.sign(dr[1:]) * np.sign(dr[:-1]) < 0)[0] + 1  # sign change of the velocity
        half_range = 0.5 * float(r[:, j].max() - r[:, j].min())
        if half_range < 1e-6:
            continue
        for k in turns:
            near = np.abs(t - t[k]) <= fit_half_window_s
            if np.count_nonzero(near) < 5:
                continue
            sign = 1.0 if r[k, j] > r[k - 1, j] else -1.0  # a maximum: the coordinate rose into it
            dt = t[near] - t[k]
            path = np.polyval(np.polyfit(dt, sign * (p[near, j] - r[k, j]), 2), dt)
            out.append((j, float(t[k]), float(path.max()), half_range))
    return out


def turn_overshoot(
    time_s: np.ndarray, position_ned_m: np.ndarray, reference_ned_m: np.ndarray, window: StepWindow
) -> tuple[float, float]:
    """Systematic overshoot in the turns (m, % of the axis half-range; signed); NaN without turning points."""
    return systematic_overshoot(turn_excursions(time_s, position_ned_m, reference_ned_m, window))


def systematic_overshoot(found: Sequence[tuple[int, float, float, float]]) -> tuple[float, float]:
    """:func:`turn_overshoot` from the :func:`turn_excursions` already found."""
    worst_m, worst_pct = -math.inf, math.nan
    for j in range(2):
        ex = [(e, h) for axis, _, e, h in found if axis == j]
        if ex:
            mean = float(np.mean([e for e, _ in ex]))
            if mean > worst_m:
                worst_m, worst_pct = mean, 100.0 * mean / ex[0][1]
    return (worst_m, worst_pct) if found else (math.nan, math.nan)


def violations(run: RunData, box: Box, mask: np.ndarray) -> tuple[int, int]:
    """(state, input) violation ticks among ``mask`` (definitions in the module docstring)."""
    v_lo, v_hi = (np.array(b) for b in box.limits.velocity_box())
    v = run.velocity_ned_m_s[mask]
    state = np.any((v < v_lo - 1e-6) | (v > v_hi + 1e-6), axis=1)
    u_lo, u_hi = (np.array(b) for b in acceleration_bounds(run.hover_thrust, box.attitude, box.limits))
    u = run.u0_ned_m_s2[mask]
    if run.u_box_ne_m_s2 is not None:  # the box moved with the disturbance estimate: the one in force that tick
        logged = run.u_box_ne_m_s2[mask]
        u_hi = np.tile(u_hi, (u.shape[0], 1))
        u_hi[:, :2] = np.where(np.isfinite(logged), logged, u_hi[:, :2])
        u_lo = np.tile(u_lo, (u.shape[0], 1))
        u_lo[:, :2] = np.where(np.isfinite(logged), -logged, u_lo[:, :2])
    with np.errstate(invalid="ignore"):
        command = np.any((u < u_lo - 1e-6) | (u > u_hi + 1e-6), axis=1)
        thrust = run.thrust_setpoint[mask]
        thrust_out = (thrust < box.attitude.thrust_min - 1e-9) | (thrust > box.attitude.thrust_max + 1e-9)
    e = run.euler_rad[mask]
    tilt_deg = np.degrees(np.arccos(np.clip(np.cos(e[:, 0]) * np.cos(e[:, 1]), -1.0, 1.0)))
    tilt = tilt_deg > box.attitude.max_tilt_deg + TILT_TOLERANCE_DEG
    return int(np.count_nonzero(state)), int(np.count_nonzero(command | thrust_out | tilt))


def step_response(
    time_s: np.ndarray, position_ned_m: np.ndarray, reference_ned_m: np.ndarray, window: StepWindow
) -> tuple[float, float]:
    """(overshoot %, settling s) of the step inside ``window`` (module docstring); NaN without a jump there."""
    sel = _window_mask(time_s, window)
    t, p, r = time_s[sel], position_ned_m[sel], reference_ned_m[sel]
    if t.size < 2:
        return math.nan, math.nan
    moved = np.nonzero(np.linalg.norm(r - r[0], axis=1) > 1e-6)[0]
    if moved.size == 0:
        return math.nan, math.nan
    k = int(moved[0])
    step = r[-1] - r[0]
    size = float(np.linalg.norm(step))
    if size < 1e-6:
        return math.nan, math.nan
    past = (p[k:] - r[-1]) @ (step / size)
    overshoot = max(0.0, float(past.max())) / size * 100.0
    outside = np.nonzero(np.linalg.norm(p[k:] - r[k:], axis=1) > max(0.05 * size, 0.05))[0]
    if outside.size == 0:
        settling = 0.0
    elif outside[-1] == t.size - k - 1:
        settling = math.nan
    else:
        settling = float(t[k + outside[-1] + 1] - t[k])
    return overshoot, settling


def active_constraints(run: RunData, box: Box, mask: np.ndarray) -> tuple[float, float, float]:
    """(input_bound, rate_bound, tightened_bound) tick counts among ``mask`` (module docstring)."""
    u = run.u0_ned_m_s2
    if u.size == 0 or not np.isfinite(u).any():
        return math.nan, math.nan, math.nan
    bounds = acceleration_bounds(run.hover_thrust, box.attitude, box.limits)
    u_lo, u_hi = (np.tile(np.array(b), (u.shape[0], 1)) for b in bounds)
    if run.u_box_ne_m_s2 is not None:
        logged = run.u_box_ne_m_s2
        u_hi[:, :2] = np.where(np.isfinite(logged), logged, u_hi[:, :2])
        u_lo[:, :2] = np.where(np.isfinite(logged), -logged, u_lo[:, :2])
    tol = ACTIVE_TOLERANCE
    with np.errstate(invalid="ignore"):
        on_box = np.any((u <= u_lo + tol) | (u >= u_hi - tol), axis=1)
        jerk = box.limits.max_jerk_m_s3
        on_rate = np.zeros(u.shape[0], dtype=bool)
        if box.rate_limited and math.isfinite(jerk) and u.shape[0] > 1:
            dt = np.diff(run.time_s)
            on_rate[1:] = np.any(np.abs(np.diff(u, axis=0)) >= jerk * dt[:, None] - tol, axis=1)
        tight = math.nan
        nom = run.nominal_input
        if nom is not None and nom.shape[0] == u.shape[0] and np.isfinite(nom[:, 3:]).any():
            ubar, lo, hi = nom[:, :3], nom[:, 3:6], nom[:, 6:9]
            tight = float(np.count_nonzero(np.any((ubar <= lo + tol) | (ubar >= hi - tol), axis=1) & mask))
    rate = float(np.count_nonzero(on_rate & mask)) if box.rate_limited and math.isfinite(jerk) else math.nan
    return float(np.count_nonzero(on_box & mask)), rate, tight


def run_metrics(
    run: RunData,
    box: Box,
    rmse_window: StepWindow | None,
    turn_window: StepWindow | None,
    wind_window: StepWindow | None,
    step_windows: Sequence[StepWindow] = (),
) -> dict[str, float]:
    """Every per-flight figure of the bench (see the module docstring); NaN where not measurable."""
    t, p, r = run.time_s, run.position_ned_m, run.reference_ned_m
    nan = math.nan
    out: dict[str, float] = {"ok": 1.0 if run.result == "ok" else 0.0, "samples": float(t.size)}
    if t.size == 0:  # the flight never tracked: every figure is missing
        return {**out, **{k: nan for k in METRIC_KEYS}}
    err = np.linalg.norm(p - r, axis=1)
    sel = _window_mask(t, rmse_window)
    out["rmse_m"] = float(np.sqrt(np.mean(err[sel] ** 2))) if sel.any() else nan
    out["rmse_all_m"] = float(np.sqrt(np.mean(err**2)))
    out["overshoot_percent"] = float(run.flight.get("overshoot_percent", nan))
    out["settling_time_s"] = float(run.flight.get("settling_time_s", nan))
    steps = [step_response(t, p, r, w) for w in step_windows]
    overshoots = [o for o, _ in steps if math.isfinite(o)]
    out["step_overshoot_percent"] = max(overshoots) if overshoots else nan
    # the slowest step; one that never settles (NaN) is the worst of all
    settlings = [st for o, st in steps if math.isfinite(o)]
    out["step_settling_time_s"] = max(settlings, key=lambda x: math.inf if math.isnan(x) else x) if settlings else nan
    found = turn_excursions(t, p, r, turn_window) if turn_window is not None else []
    out["turn_overshoot_m"], out["turn_overshoot_percent"] = systematic_overshoot(found)
    out["turn_excursion_worst_m"] = max((e for _, _, e, _ in found), default=nan)
    if wind_window is not None:
        in_wind = _window_mask(t, wind_window)
        out["max_wind_error_m"] = float(err[in_wind].max()) if in_wind.any() else nan
        before = t < wind_window.start_s
    else:
        out["max_wind_error_m"] = nan
        before = np.ones(t.shape, dtype=bool)
    out["state_violations"], out["input_violations"] = (float(n) for n in violations(run, box, np.ones_like(sel)))
    state_before, input_before = violations(run, box, before)
    out["state_violations_before_wind"], out["input_violations_before_wind"] = float(state_before), float(input_before)
    (
        out["input_bound_ticks_before_wind"],
        out["rate_bound_ticks_before_wind"],
        out["tightened_bound_ticks_before_wind"],
    ) = active_constraints(run, box, before)
    flags = run.in_tube[before] if run.in_tube.shape == t.shape else np.zeros(0)
    logged = flags[np.isfinite(flags)]
    out["tube_exit_ticks_before_wind"] = float(np.count_nonzero(logged == 0.0)) if logged.size else nan
    solve = percentiles_us(run.solve_time_s)
    out["solve_p50_us"], out["solve_p99_us"] = solve["p50_us"], solve["p99_us"]
    out["step_p99_us"] = percentiles_us(run.step_time_s)["p99_us"]
    out["fallbacks"] = float(run.flight.get("fallbacks", 0))
    out["wall_time_s"] = run.wall_time_s
    return out


def aggregate(per_seed: Sequence[Mapping[str, float]]) -> dict[str, dict[str, float]]:
    """``{"mean": ..., "std": ..., "min": ..., "max": ...}`` per metric over the seeds (NaNs skipped)."""
    keys = sorted({k for m in per_seed for k in m})
    out: dict[str, dict[str, float]] = {"mean": {}, "std": {}, "min": {}, "max": {}, "total": {}}
    for k in keys:
        values = np.array([m.get(k, math.nan) for m in per_seed], dtype=float)
        finite = values[np.isfinite(values)]
        out["mean"][k] = float(finite.mean()) if finite.size else math.nan
        out["std"][k] = float(finite.std()) if finite.size else math.nan
        out["min"][k] = float(finite.min()) if finite.size else math.nan
        out["max"][k] = float(finite.max()) if finite.size else math.nan
        if k in SUMMED:
            out["total"][k] = float(finite.sum())
    return out


__all__ = [
    "ACTIVE_TOLERANCE",
    "METRIC_KEYS",
    "RATE_LIMITED_CONTROLLERS",
    "SUMMED",
    "TILT_TOLERANCE_DEG",
    "TURN_FIT_HALF_WINDOW_S",
    "Box",
    "RunData",
    "active_constraints",
    "aggregate",
    "controller_box",
    "run_metrics",
    "step_response",
    "systematic_overshoot",
    "turn_excursions",
    "turn_overshoot",
    "violations",
]
