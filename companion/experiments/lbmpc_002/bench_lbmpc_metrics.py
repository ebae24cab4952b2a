"""What ``companion bench lbmpc`` measures in each of seed 002's experiments (§VI-A–C).

All positions are the vehicle's true ones (its own log); altitude is −z_ned (0 with the skids on the ground).

* Ground effect (Fig. 2): the plant's true thrust gain at each tick, T_IGE/T_OGE = 1 / (1 − k (R / 4h)²)
  clamped to ``max_gain`` with h = rotor-plane height − z_ned — Cheeseman–Bennett as the airframe file
  states it (``configs/airframes/<name>.toml`` ``[ground_effect]``, ``rotor.rotor_radius_m``; ``SIM_GE_COEF``
  ≥ 0 replaces k), computed here from the file: the companion imports nothing from the plant, and from the
  vehicle's true height. *Learned* at the first tick after which the thrust ratio (B + H)₁₀,₃/B₁₀,₃ stays
  within ``band`` of the gain at the achieved low hover (its mean over the last ``hold_window_s``) for
  ``dwell_s``; the learn time counts from the 3 cm command (as the paper reads Fig. 2), from ground-effect
  onset (true gain > 1 + band) and from arrival (first within ``arrival_m`` of the command). *Reverted*
  likewise against the gain at the end of the climb segment, from the climb command. The hold altitude is
  the mean over the low segment's last ``hold_window_s``.
* Step response (Fig. 3): per step, overshoot = how far past the new setpoint the vehicle goes, in % of the
  step; rise time 10–90 %; settling into ``settle_band_m``; the reduction 1 − OS_LBMPC / OS_linear.
* Mis-learning (Fig. 4): minimum true altitude, the minimum of the dual EKF's own altitude estimate (the state the
  floor constrains) and its bias over the hover's last 4 s, failed QPs (every fallback counts), softened
  constraints (slack), and how long each β̂ sat on its bound (the bound as flown in the learning segment).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from companion.config_schema import merge_tables
from companion.controller_configs import configs_dir, controller_config
from companion.experiments.lbmpc_002.bench_lbmpc_flight import LbmpcRun, mission_for
from companion.experiments.lbmpc_002.bench_lbmpc_measure import (
    clean,
    first_settled,
    goal_record,
    mean,
    minimum,
    number,
    segment_windows,
    std,
    window,
)
from companion.experiments.lbmpc_002.bench_lbmpc_scenario import LbmpcScenario

NOISE_FLOOR_M = 0.01
"""Overshoots below this are within the position noise and hold error: a percentage of them says little."""


@dataclass(frozen=True, slots=True)
class GroundEffect:
    """The airframe's ground-effect law (the plant's formula, from its airframe file)."""

    rotor_plane_height_m: float
    coefficient: float
    max_gain: float
    rotor_radius_m: float

    @classmethod
    def from_airframe(cls, airframe: str, params: Mapping[str, float | int]) -> GroundEffect:
        """Read ``configs/airframes/<airframe>.toml``; ``SIM_GE_COEF`` >= 0 in ``params`` replaces k."""
        with open(configs_dir() / "airframes" / f"{airframe}.toml", "rb") as f:
            data = tomllib.load(f)
        ge = data.get("ground_effect", {})
        k = float(ge.get("coefficient", 0.0))
        override = float(params.get("SIM_GE_COEF", -1.0))
        return cls(
            rotor_plane_height_m=float(ge.get("rotor_plane_height_m", 0.0)),
            coefficient=override if override >= 0.0 else k,
            max_gain=float(ge.get("max_gain", 1.0)),
            rotor_radius_m=float(data.get("rotor", {}).get("rotor_radius_m", 0.0)),
        )

    def gain(self, z_ned_m: np.ndarray | float) -> np.ndarray:
        """T_IGE / T_OGE at body height z_ned (rotor plane at rotor_plane_height_m − z_ned)."""
        h = self.rotor_plane_height_m - np.asarray(z_ned_m, dtype=float)
        g_max = max(self.max_gain, 1.0)
        if not (self.coefficient > 0.0 and self.rotor_radius_m > 0.0):
            return np.ones_like(h)
        with np.errstate(divide="ignore", invalid="ignore"):
            den = 1.0 - self.coefficient * (self.rotor_radius_m / (4.0 * h)) ** 2
            g = np.where((h > 0.0) & (den > 1.0 / g_max), 1.0 / den, g_max)
        return np.asarray(g, dtype=float)


# Ground effect ------------------------------------------------------------------------------------
def ground_effect(lb: LbmpcScenario, runs: Mapping[str, LbmpcRun]) -> dict[str, Any]:
    """Fig. 2 metrics per controller and the goals."""
    s = lb.settings
    windows = segment_windows(lb)
    t_low, t_climb = windows[s["low_segment"]][0], windows[s["climb_segment"]][0]
    t_end = windows[s["climb_segment"]][1]
    ge = GroundEffect.from_airframe(lb.scenario.airframe, lb.scenario.vehicle_params)
    z_cmd = -float(lb.scenario.mission.segments[s["low_segment"]].trajectory["origin_ned_m"][2])
    out: dict[str, Any] = {
        "geometry": {
            "rotor_plane_height_m": ge.rotor_plane_height_m,
            "commanded_clearance_m": z_cmd,
            "commanded_rotor_plane_m": ge.rotor_plane_height_m + z_cmd,
            "gain_at_command": number(ge.gain(-z_cmd)),
            "coefficient": ge.coefficient,
            "rotor_radius_m": ge.rotor_radius_m,
        },
        "controllers": {},
    }
    for label, run in runs.items():
        if run.result == "error" or run.time_s.size == 0:
            out["controllers"][label] = {"result": run.result, "error": run.error}
            continue
        tt, zt = run.truth_time_s, run.truth_position_ned_m[:, 2]
        hold = window(tt, t_climb - s["hold_window_s"], t_climb)
        alt_hold = float(mean(-zt[hold]))
        low = window(tt, t_low, t_climb)
        arrived = np.flatnonzero(low & (np.abs(-zt - z_cmd) <= s["arrival_m"]))
        t_arr = float(tt[arrived[0]]) if arrived.size else math.nan
        m: dict[str, Any] = {
            "result": run.result,
            "error": run.error,
            "hold_altitude_m": alt_hold,
            "hold_altitude_std_m": float(std(-zt[hold])),
            "hold_error_m": alt_hold - z_cmd,
            "hold_rotor_plane_m": ge.rotor_plane_height_m + alt_hold,
            "true_gain_at_hold": number(mean(ge.gain(zt[hold]))),
            "arrival_s": number(t_arr - t_low),
            "ground_contacts": int(np.count_nonzero(run.truth_on_ground & window(tt, 0.0, t_end))),
            "fallbacks": run.fallbacks,
        }
        ratio = run.log["thrust_gain_ratio"]
        t = run.time_s
        in_hold = window(t, t_climb - s["hold_window_s"], t_climb)
        if np.isfinite(ratio[in_hold]).any():
            m["ratio_hold"] = float(mean(ratio[in_hold]))
        if np.isfinite(ratio).any() and float(np.nanmax(ratio) - np.nanmin(ratio)) > 1e-12:  # it learns
            m.update(_learning(s, t, ratio, ge.gain(zt), tt, (t_low, t_climb, t_end), t_arr))
        out["controllers"][label] = m
    learner = out["controllers"].get(s["learner"], {})
    goals = []
    tol = lb.goals.get("hold_tolerance_m")
    notes = {
        "learn_time_s": "from the 3 cm command, the descent included (arrival after {arrival_s} s)",
        "learn_time_from_onset_s": "from the moment the true gain exceeds 1 + band (ground-effect onset)",
        "revert_time_s": "from the climb command",
    }
    for key, note in notes.items():
        if key in lb.goals:
            v = learner.get(key)
            arrival = learner.get("arrival_s")
            met = None if v is None else v <= lb.goals[key]
            text = note.format(arrival_s="-" if arrival is None else f"{arrival:.2f}")
            goals.append(goal_record(f"{s['learner']} {key}", lb.goals[key], v, met, text))
    if tol is not None:
        err = learner.get("hold_error_m")
        goals.append(
            goal_record(
                f"{s['learner']} holds the low hover: |hold error| (m) <=",
                tol,
                err,
                None if err is None else abs(err) <= tol,
            )
        )
        err = out["controllers"].get(s["baseline"], {}).get("hold_error_m")
        goals.append(
            goal_record(
                f"{s['baseline']} cannot hold it (paper): |hold error| (m) >",
                tol,
                err,
                None if err is None else abs(err) > tol,
            )
        )
    out["goals"] = goals
    return out


def _learning(
    s: Mapping[str, Any],
    t: np.ndarray,
    ratio: np.ndarray,
    true_gain: np.ndarray,
    tt: np.ndarray,
    times: tuple[float, float, float],
    t_arr: float,
) -> dict[str, Any]:
    """Learn and revert times of the thrust ratio against the plant's gain in the hold and after the climb."""
    t_low, t_climb, t_end = times
    band, dwell = s["band"], s["dwell_s"]
    g_hold = float(mean(true_gain[window(tt, t_climb - s["hold_window_s"], t_climb)]))
    g_after = float(mean(true_gain[window(tt, t_end - 1.0, t_end)]))
    onset = np.flatnonzero(window(tt, t_low, t_climb) & (true_gain >= 1.0 + band))
    t_onset = float(tt[onset[0]]) if onset.size else math.nan
    low, up = window(t, t_low, t_climb), window(t, t_climb, t_end)
    learned = first_settled(t[low], np.abs(ratio[low] / g_hold - 1.0) <= band, dwell, t_climb)
    reverted = first_settled(t[up], np.abs(ratio[up] / g_after - 1.0) <= band, dwell, t_end)
    before, hold = window(t, t_low - 2.0, t_low), window(t, t_climb - s["hold_window_s"], t_climb)
    base = float(mean(ratio[before]))
    return {
        "ratio_before": base,
        "ratio_hold_std": float(std(ratio[hold])),
        "ratio_increase_percent": 100.0 * (float(mean(ratio[hold])) / base - 1.0),
        "ratio_error_percent": 100.0 * (float(mean(ratio[hold])) / g_hold - 1.0),
        "ratio_after": float(mean(ratio[window(t, t_end - 1.0, t_end)])),
        "true_gain_after": g_after,
        "ground_effect_onset_s": number(t_onset - t_low),
        "learn_time_s": number(learned - t_low),
        "learn_time_from_onset_s": number(learned - t_onset),
        "learn_time_from_arrival_s": number(learned - t_arr),
        "revert_time_s": number(reverted - t_climb),
    }


# Step response ------------------------------------------------------------------------------------
def step_metrics(run: LbmpcRun, windows: list[tuple[float, float]], first: int, band_m: float) -> list[dict[str, Any]]:
    """Overshoot, rise and settling of each step segment (from ``first`` on) of one run (north axis)."""
    steps = []
    for k in range(first, len(windows)):
        a, b = windows[k]
        sel = window(run.time_s, a, b)
        prev = window(run.time_s, *windows[k - 1])
        if not sel.any() or not prev.any():
            continue
        target, start = float(run.reference_ned_m[sel][0, 0]), float(run.reference_ned_m[prev][-1, 0])
        d = target - start
        tsel = window(run.truth_time_s, a, b)
        t, x = run.truth_time_s[tsel], run.truth_position_ned_m[tsel, 0]
        if abs(d) < 1e-6 or t.size < 2:
            continue
        progress = (x - start) / d
        past = np.maximum(0.0, (x - target) * math.copysign(1.0, d))
        t10 = np.flatnonzero(progress >= 0.1)
        t90 = np.flatnonzero(progress >= 0.9)
        outside = np.flatnonzero(np.abs(x - target) > band_m)
        steps.append(
            {
                "step": k - first + 1,
                "from_m": start,
                "to_m": target,
                "overshoot_m": float(past.max()),
                "overshoot_percent": 100.0 * float(past.max()) / abs(d),
                "rise_time_s": number(t[t90[0]] - t[t10[0]]) if t10.size and t90.size else None,
                "settling_time_s": number(t[outside[-1]] - a) if outside.size and outside[-1] + 1 < t.size else None,
                "end_error_m": float(mean((x[t >= b - 0.25] - target) * math.copysign(1.0, d))),
            }
        )
    return steps


def step_response(lb: LbmpcScenario, runs: Mapping[str, LbmpcRun]) -> dict[str, Any]:
    """Fig. 3 metrics per controller, the per-step reduction and the goal."""
    s = lb.settings
    windows = segment_windows(lb)
    out: dict[str, Any] = {"controllers": {}}
    for label, run in runs.items():
        if run.result == "error" or run.time_s.size == 0:
            out["controllers"][label] = {"result": run.result, "error": run.error}
            continue
        steps = step_metrics(run, windows, s["first_step_segment"], s["settle_band_m"])
        out["controllers"][label] = {
            "result": run.result,
            "error": run.error,
            "fallbacks": run.fallbacks,
            "steps": steps,
        }
    out["reductions"] = {}
    goals = []
    k = s["compare_step"]
    for learner_label, baseline_label in s["pairs"]:
        learner = out["controllers"].get(learner_label, {}).get("steps", [])
        baseline = out["controllers"].get(baseline_label, {}).get("steps", [])
        reductions = []
        for a, b in zip(learner, baseline, strict=False):
            ok = b["overshoot_m"] > 1e-9
            reductions.append(
                {
                    "step": a["step"],
                    "reduction_percent": number(100.0 * (1.0 - a["overshoot_m"] / b["overshoot_m"])) if ok else None,
                    "learner_overshoot_m": a["overshoot_m"],
                    "baseline_overshoot_m": b["overshoot_m"],
                }
            )
        out["reductions"][f"{learner_label} vs {baseline_label}"] = reductions
        row = next((r for r in reductions if r["step"] == k), None)
        if "overshoot_reduction_percent" not in lb.goals:
            continue
        v = None if row is None else row["reduction_percent"]
        note = ""
        if row is not None and row["baseline_overshoot_m"] < NOISE_FLOOR_M:
            note = (
                f"{baseline_label} overshoots {1000 * row['baseline_overshoot_m']:.1f} mm on this step "
                f"(< {1000 * NOISE_FLOOR_M:.0f} mm): no overshoot to reduce"
            )
        goal = lb.goals["overshoot_reduction_percent"]
        goals.append(
            goal_record(
                f"step {k}: overshoot reduction {learner_label} vs {baseline_label} (%)",
                goal,
                v,
                None if v is None else v >= goal,
                note,
            )
        )
    out["goals"] = goals
    return out


# Mis-learning --------------------------------------------------------------------------------------
def mislearning(lb: LbmpcScenario, runs: Mapping[str, LbmpcRun]) -> dict[str, Any]:
    """Fig. 4 metrics per controller and the goals."""
    s = lb.settings
    windows = segment_windows(lb)
    t_learn = windows[s["learning_segment"]][0]
    a_low, b_low = windows[s["low_segment"]]
    t_end = windows[-1][1]
    out: dict[str, Any] = {"controllers": {}}
    for label, run in runs.items():
        if run.result == "error" or run.time_s.size == 0:
            out["controllers"][label] = {"result": run.result, "error": run.error}
            continue
        mission, override, overrides = mission_for(lb, label)
        seg = mission.segments[s["learning_segment"]]  # the bound as flown while learning (an entry may widen it)
        seg_config = merge_tables(seg.controller_config if seg.controller == override else {}, overrides)
        bound = np.asarray(controller_config(override, seg_config)["ekf"]["beta_bound"], float)
        tt, alt = run.truth_time_s, -run.truth_position_ned_m[:, 2]
        track = window(tt, 0.0, t_end)
        i_min = int(np.argmin(np.where(track, alt, np.inf))) if track.any() else -1
        low = window(tt, b_low - 4.0, b_low)
        t = run.time_s
        learning = window(t, t_learn, t_end)
        beta = np.column_stack([run.log[f"beta_{i}"] for i in range(1, 13)])
        at_bound = np.abs(np.abs(beta[learning]) - bound) <= 1e-9 * np.maximum(bound, 1.0)
        slack = run.log["slack"]
        est_alt = -run.log["x_hat_down_m"]  # the dual EKF's altitude: the one the floor constrains (eq. 6)
        low_t = window(t, b_low - 4.0, b_low)
        true_at_t = np.interp(t[low_t], tt, alt) if tt.size and low_t.any() else np.zeros(0)
        out["controllers"][label] = {
            "result": run.result,
            "error": run.error,
            "min_altitude_m": float(alt[i_min]) if i_min >= 0 else math.nan,
            "min_altitude_time_s": float(tt[i_min]) if i_min >= 0 else math.nan,
            "min_altitude_low_hover_m": float(minimum(alt[window(tt, a_low, b_low)])),
            "low_hover_altitude_m": float(mean(alt[low])),
            "low_hover_reference_m": -float(run.reference_ned_m[window(t, a_low, b_low)][0, 2]),
            "ground_contacts": int(np.count_nonzero(run.truth_on_ground & track)),
            "min_estimated_altitude_m": float(minimum(est_alt[learning])),
            "estimate_bias_low_hover_m": float(mean(est_alt[low_t] - true_at_t)) if true_at_t.size else math.nan,
            "fallbacks": run.fallbacks,
            "fallback_kinds": dict(run.fallback_kinds),
            "infeasible_solves": sum(n for k, n in run.fallback_kinds.items() if k.startswith("solver_failed")),
            "softened_ticks": int(np.count_nonzero(slack > 1e-6)),
            "max_slack": number(np.nanmax(slack)) if np.isfinite(slack).any() else None,
            "at_bound_fraction": [float(x) for x in at_bound.mean(axis=0)] if at_bound.size else [],
            "betas_at_bound": int(np.count_nonzero(at_bound.any(axis=0))) if at_bound.size else 0,
            "any_at_bound_fraction": float(at_bound.any(axis=1).mean()) if at_bound.size else 0.0,
            "beta_bound": bound.tolist(),
            "covariance_restarts": number(np.nanmax(run.log["covariance_restarts"])),
            "ekf_restarts": number(np.nanmax(run.log["ekf_restarts"])),
        }
    learner = out["controllers"].get(s["learner"], {})
    goals = []
    if "min_altitude_m" in lb.goals and "min_altitude_m" in learner:
        v = learner["min_altitude_m"]
        goals.append(
            goal_record(
                f"{s['learner']} minimum true altitude (m)",
                lb.goals["min_altitude_m"],
                v,
                v >= lb.goals["min_altitude_m"],
            )
        )
    if "infeasible_solves" in lb.goals and "fallbacks" in learner:
        v = float(learner["fallbacks"])
        goals.append(
            goal_record(
                f"{s['learner']} failed QPs (fallbacks)",
                lb.goals["infeasible_solves"],
                v,
                v <= lb.goals["infeasible_solves"],
            )
        )
    out["goals"] = goals
    return out


_ANALYSES = {"ground_effect": ground_effect, "step_response": step_response, "mislearning": mislearning}


def analyse(lb: LbmpcScenario, runs: Mapping[str, LbmpcRun]) -> dict[str, Any]:
    """The scenario's summary: metrics per controller, goals, the paper's figures, flight errors."""
    summary = _ANALYSES[lb.kind](lb, runs)
    summary.update(
        scenario=lb.name,
        kind=lb.kind,
        description=lb.scenario.description,
        paper=dict(lb.paper),
        paper_source=lb.paper_source,
        settings=dict(lb.settings),
        segment_windows=segment_windows(lb),
        seeds=sorted({r.seed for r in runs.values()}),
        errors=[f"{r.label}: {r.error}" for r in runs.values() if r.error is not None],
        wall_time_s={r.label: r.wall_time_s for r in runs.values()},
        sim_time_s={r.label: r.sim_time_s for r in runs.values()},
    )
    cleaned: dict[str, Any] = clean(summary)
    return cleaned


__all__ = [
    "NOISE_FLOOR_M",
    "GroundEffect",
    "analyse",
    "first_settled",
    "ground_effect",
    "mislearning",
    "segment_windows",
    "step_metrics",
    "step_response",
]
