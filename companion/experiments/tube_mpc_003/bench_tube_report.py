"""The output of ``companion bench tube_mpc_paper``: one table next to the paper's, JSON, Markdown, PNGs.

The summary (:func:`summarise`) holds, per controller, the per-seed figures of
:mod:`companion.experiments.tube_mpc_003.bench_tube_metrics`, their mean/std/min/max and mean ± 95 % CI over the
seeds (:mod:`~companion.experiments.tube_mpc_003.bench_tube_stats`), the estimator it flew with, the paper's numbers,
the paired tests behind any ordering and the scenario's goals checked against the means (violation goals against
the totals over all seeds; an ordering goal only through the paired tests). :func:`format_table` prints it with one
row per controller and "ours | paper" column pairs (ours: mean ± CI half-width); paper values from another of its
experiments than the simulation table are marked ``†``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from companion.controller_configs import controller_config
from companion.controllers.attitude_map import acceleration_bounds
from companion.experiments.report import write_results
from companion.experiments.scenario_config import Scenario
from companion.experiments.tube_mpc_003.bench_tube_metrics import (
    METRIC_KEYS,
    RATE_LIMITED_CONTROLLERS,
    RunData,
    aggregate,
    controller_box,
)
from companion.experiments.tube_mpc_003.bench_tube_stats import (
    comparisons,
    confidence,
    format_comparisons,
    ordering_met,
)
from companion.experiments.tube_mpc_003.bench_tube_wind_bound import scenario_wind_bounds
from companion.reports.plots import plot_errors, plot_paths_3d, plot_tube

# (metric, header, unit, digits): the paired "ours | paper" columns
COLUMNS = (
    ("rmse_m", "RMSE", "m", 3),
    ("step_overshoot_percent", "max overshoot", "%", 1),
    ("step_settling_time_s", "settling", "s", 2),
    ("turn_overshoot_percent", "turn overshoot", "%", 1),
    ("max_wind_error_m", "max wind error", "m", 3),
)


def summarise(
    scenario: Scenario, runs: Sequence[tuple[RunData, Mapping[str, float]]], wall_time_s: float, jobs: int
) -> dict[str, Any]:
    """Per-controller results over the seeds, the paper's numbers and the goals (JSON-ready)."""
    results: dict[str, Any] = {}
    for c in scenario.controllers:
        mine = [(run, m) for run, m in runs if run.label == c.label]
        if not mine:
            continue
        per_seed = [dict(m, seed=float(run.seed)) for run, m in mine]
        paper = scenario.paper.get(c.label)
        results[c.label] = {
            "controller": c.controller,
            "config": str(c.config_path),
            "per_seed": per_seed,
            **aggregate([m for _, m in mine]),
            "ci": confidence(per_seed, METRIC_KEYS),
            "estimator": scenario.estimator_for(c.label),
            "gains": scenario.gains.get(c.label, "not tuned"),
            "jerk_limit": jerk_limit(scenario, c.label),
            "errors": [run.error for run, _ in mine if run.error],
            "paper": dict(paper.values) if paper else {},
            "paper_experiment": dict(paper.experiment) if paper else {},
        }
    return {
        "scenario": scenario.name,
        "source": scenario.source,
        "paper_source": scenario.paper_source,
        "seeds": sorted({run.seed for run, _ in runs}),
        "controllers": list(results),
        "rmse_window_s": _window(scenario.rmse_window),
        "wind_window_s": _window(scenario.mission.wind_window),
        "turn_window_s": _window(scenario.turn_window),
        "results": results,
        "comparisons": (found := _comparisons(scenario, results)),
        "goals": check_goals(scenario, results, found),
        "goal_controller": scenario.goals.controller,
        "wind_bound": wind_bound(scenario, runs),
        "wall_time_s": wall_time_s,
        "jobs": jobs,
    }


def jerk_limit(scenario: Scenario, label: str) -> str:
    """Rule 1's input-rate limit of one row, as flown (the controllers of RATE_LIMITED_CONTROLLERS hold one)."""
    entry = scenario.controller(label)
    config = controller_config(str(entry.config_path), entry.overrides)
    if entry.controller in RATE_LIMITED_CONTROLLERS:
        jerk = float(config.get("limits", {}).get("max_jerk_m_s3", math.inf))
        return f"{jerk:g} m/s^3" if math.isfinite(jerk) else "none (max_jerk_m_s3 = inf)"
    if entry.controller == "px4":
        return "the vehicle's own position controller's"
    return f"none ({entry.controller} has no input-rate limit)"


def reference_row(scenario: Scenario, results: Mapping[str, Any]) -> str | None:
    """The row every other is paired against: the goal controller, else the first flown."""
    return scenario.goals.controller or next(iter(results), None)


def _comparisons(scenario: Scenario, results: Mapping[str, Any]) -> list[dict[str, Any]]:
    return comparisons(results, reference_row(scenario, results), claimed_order(scenario, results))


def claimed_order(scenario: Scenario, results: Mapping[str, Any]) -> tuple[str, ...]:
    """The neighbour pairs also tested: the goals' ordering, else the rows in table order."""
    return tuple(scenario.goals.ordering) or tuple(results)


def wind_bound(scenario: Scenario, runs: Sequence[tuple[RunData, Mapping[str, float]]]) -> dict[str, float] | None:
    """The wind error's lower bounds for the goal controller's box U (None without wind or goal controller).

    :func:`~companion.experiments.tube_mpc_003.bench_tube_wind_bound.scenario_wind_bounds` at the flights' hover thrust.
    """
    label = scenario.goals.controller
    if not label:
        return None
    entry = scenario.controller(label)
    box = controller_box(controller_config(str(entry.config_path), entry.overrides), label)
    hover = next((run.hover_thrust for run, _ in runs if run.label == label and run.time_s.size), None)
    if hover is None:
        return None
    events = [(ev.param, ev.value) for ev in scenario.mission.events]
    periodic_n = float(scenario.vehicle_params.get("SIM_DIST_AMP", 0.0))

    def box_along_wind(axis: int, push_m_s2: float) -> float:  # U's half-width along the wind at a steady push
        need = [0.0, 0.0, 0.0]
        need[axis] = push_m_s2
        return acceleration_bounds(hover, box.attitude, box.limits, need)[1][axis]

    return scenario_wind_bounds(scenario.airframe, events, box.attitude.max_tilt_deg, box_along_wind, periodic_n)


def _window(window: Any) -> list[float] | None:
    return None if window is None else [window.start_s, window.end_s]


def check_goals(
    scenario: Scenario, results: Mapping[str, Any], found: Sequence[Mapping[str, Any]] | None = None
) -> list[dict[str, Any]]:
    """Each goal of ``[scenario.goals]`` with the measured value and whether it is met.

    The RMSE ordering is met only when the paired tests ``found`` (:func:`~companion.experiments.tube_mpc_003.
    bench_tube_stats.comparisons`) separate every neighbour pair in that order; without them, never.
    """
    goals, out = scenario.goals, []
    row = results.get(goals.controller or "")
    for key, bound in goals.bounds.items():
        if row is None:
            break
        total = "violations" in key
        value = row["total"].get(key, math.nan) if total else row["mean"].get(key, math.nan)
        what = "total over seeds" if total else "mean over seeds"
        goal = f"{goals.controller} {key} <= {bound:g} ({what})"
        out.append({"goal": goal, "value": value, "met": bool(value <= bound)})
    present = [label for label in goals.ordering if label in results]
    if len(present) >= 2:
        rmse = [results[label]["mean"].get("rmse_m", math.nan) for label in present]
        met = found is not None and ordering_met(found, present)
        goal = "RMSE ordering " + " < ".join(present) + " (paired test, every neighbour pair)"
        out.append({"goal": goal, "value": rmse, "met": bool(met)})
    return out


def _num(value: float, digits: int) -> str:
    return "n/a" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def _ours(row: Mapping[str, Any], key: str, digits: int) -> str:
    """Mean ± the 95 % CI half-width over the seeds (the mean alone for one seed)."""
    ci = row.get("ci", {}).get(key)
    mean = row["mean"].get(key, math.nan) if ci is None else ci["mean"]
    half = math.nan if ci is None else ci["half_width"]
    if mean is None or not math.isfinite(mean):
        return "n/a"
    if half is None or not math.isfinite(half):
        return _num(mean, digits)
    return f"{_num(mean, digits)}±{_num(half, digits)}"


PAPER_KEYS = {"step_overshoot_percent": "overshoot_percent", "step_settling_time_s": "settling_time_s"}
"""The paper's name of a metric we compute under another (ours on a real step, the paper's table column)."""


def _paper(row: Mapping[str, Any], key: str, digits: int) -> str:
    key = PAPER_KEYS.get(key, key)
    value = row["paper"].get(key)
    if value is None:
        return "-"
    mark = "" if row["paper_experiment"].get(key) == "simulation" else "†"
    return f"{value:.{digits}f}{mark}"


def _cells(row: Mapping[str, Any]) -> list[str]:
    cells = []
    for key, _, _, digits in COLUMNS:
        cells += [_ours(row, key, digits), _paper(row, key, digits)]
    tot = row["total"]
    for a, b in (
        ("state_violations", "input_violations"),
        ("state_violations_before_wind", "input_violations_before_wind"),
    ):
        cells.append(f"{_num(tot.get(a, math.nan), 0)}/{_num(tot.get(b, math.nan), 0)}")
    active = ("input_bound_ticks_before_wind", "rate_bound_ticks_before_wind", "tightened_bound_ticks_before_wind")
    cells.append("/".join(_num(tot.get(k, math.nan), 0) for k in active))
    mean = row["mean"]
    cells.append(f"{_num(mean.get('solve_p50_us', math.nan), 0)}/{_num(mean.get('solve_p99_us', math.nan), 0)}")
    cells.append(_num(mean.get("step_p99_us", math.nan), 0))
    cells.append(f"{sum(m.get('ok', 0.0) for m in row['per_seed']):.0f}/{len(row['per_seed'])}")
    return cells


def _headers() -> tuple[list[str], list[str]]:
    top, sub = [], []
    for _, name, unit, _ in COLUMNS:
        top += [f"{name} [{unit}]", ""]
        sub += ["ours", "paper"]
    top += ["violations", "before wind", "active before wind", "solve p50/p99", "step p99", "runs"]
    sub += ["state/input", "state/input", "U/rate/tight", "[us]", "[us]", "ok"]
    return top, sub


def format_table(summary: Mapping[str, Any]) -> str:
    """The fixed-width table (controllers as rows), a legend and the goals."""
    top, sub = _headers()
    rows = [[label, *_cells(summary["results"][label])] for label in summary["controllers"]]
    grid = [["controller", *top], ["", *sub], *rows]
    widths = [max(len(r[i]) for r in grid) for i in range(len(grid[0]))]
    lines = [
        "  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths, strict=True))) for r in grid
    ]
    lines.insert(2, "-" * len(lines[0]))
    seeds = summary["seeds"]
    lines.append(_legend(summary, len(seeds)))
    lines += _provenance(summary)
    lines += format_comparisons(summary.get("comparisons", []), UNITS)
    bound = _bound_line(summary)
    if bound:
        lines.append(bound)
    for g in summary["goals"]:
        value = g["value"]
        shown = ", ".join(_num(v, 3) for v in value) if isinstance(value, list) else _num(value, 3)
        lines.append(f"goal {'met    ' if g['met'] else 'NOT met'}  {g['goal']}: {shown}")
    return "\n".join(lines)


def _bound_line(summary: Mapping[str, Any]) -> str:
    b = summary.get("wind_bound")
    if not b:
        return ""
    return (
        f"wind error lower bound for this scenario's [chosen] wind (any controller, the wind known at its onset; "
        f"bench_tube_wind_bound): "
        f"{b['physics_m']:.3f} m with full thrust at any tilt, {b['tilt_m']:.3f} m within the tilt limit, "
        f"{b['box_m']:.3f} m within {summary['goal_controller']}'s box U, "
        f"{b.get('level_m', math.nan):.3f} m within U holding altitude "
        f"({b['wind_m_s']:g} m/s wind; torque {b['max_torque_n_m']:.2f} N m -> tilt rate <= "
        f"{b['max_tilt_rate_rad_s']:.2f} rad/s)" + _hold_clause(b)
    )


def _hold_clause(b: Mapping[str, Any]) -> str:
    hold, box = b.get("hold_accel_m_s2"), b.get("box_accel_m_s2")
    if hold is None or box is None or hold <= box:
        return ""
    return (
        f"; holding station takes {hold:.1f} m/s^2 when the periodic force term pushes with the wind, "
        f"more than U's {box:.1f} per axis: the box saturates and the error grows again"
    )


UNITS = {"rmse_m": "m", "max_wind_error_m": "m", "overshoot_percent": "%", "settling_time_s": "s"}


def _estimator_text(table: Mapping[str, Any] | None) -> str:
    if not table:
        return "?"
    name = table.get("estimator", "?")
    if name == "passthrough":
        return "none (passthrough)"
    drag = table.get("drag_per_s")
    return f"{name}" + ("" if drag is None else f" drag {drag:g} 1/s")


def _provenance(summary: Mapping[str, Any]) -> list[str]:
    """Where each row's numbers come from: the controller config and the estimator it flew with."""
    parts = []
    for label in summary["controllers"]:
        row = summary["results"][label]
        config = Path(str(row.get("config", ""))).name
        estimator = _estimator_text(row.get("estimator"))
        gains, jerk = row.get("gains", "not recorded"), row.get("jerk_limit", "not recorded")
        parts.append(
            f"{label} = {row.get('controller', label)} ({config}), estimator {estimator}, jerk limit {jerk}, "
            f"gains {gains}"
        )
    lines = ["rows: " + "; ".join(parts)] if parts else []
    t = summary.get("tuning")
    if t and t.get("tuned"):
        lines.append(
            f"gains tuned by `{t.get('command')}`: budget {t['budget']} per controller on training seeds "
            f"{t['training_seeds']} (held out from this table), record {t['record']} (digest {t.get('results_digest')})"
        )
    return lines


def _step_source(summary: Mapping[str, Any]) -> str:
    step = summary.get("step_scenario")
    if step:
        return f"overshoot and settling: the step of scenario {step} (same controllers and seeds; its table below)"
    return "overshoot and settling: this mission's step windows"


def _legend(summary: Mapping[str, Any], n_seeds: int) -> str:
    rmse = summary["rmse_window_s"]
    window = f"{rmse[0]:g}-{rmse[1]:g} s" if rmse else "whole flight"
    return (
        f"ours: mean±95 % CI half-width (Student t) over {n_seeds} seed(s) {summary['seeds']}; RMSE over {window}; "
        f"an ordering is stated only where the paired test below separates two rows; violations: ticks summed over "
        f"the seeds, active: ticks on which the box U, the jerk limit or the tube's tightened box binds (summed; "
        f"bench_tube_metrics defines them); {_step_source(summary)}; † paper value from its real-flight table. "
        f"Paper: {summary['paper_source']}"
    )


def format_markdown(summary: Mapping[str, Any]) -> str:
    """The same table in Markdown."""
    top, sub = _headers()
    names = [t or top[i - 1] for i, t in enumerate(top)]  # a paper column carries its metric's name
    head = ["controller"] + [
        f"{n} ({s})" if s in ("ours", "paper") else f"{n} {s}" for n, s in zip(names, sub, strict=True)
    ]
    lines = [
        f"# {summary['scenario']}: ours vs the paper",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for label in summary["controllers"]:
        lines.append("| " + " | ".join([label, *_cells(summary["results"][label])]) + " |")
    lines += ["", _legend(summary, len(summary["seeds"])), ""]
    lines += [f"- {line}" for line in _provenance(summary)] + [""]
    lines += [f"- {line}" for line in format_comparisons(summary.get("comparisons", []), UNITS)] + [""]
    bound = _bound_line(summary)
    if bound:
        lines += [bound, ""]
    for g in summary["goals"]:
        value = g["value"]
        shown = ", ".join(_num(v, 3) for v in value) if isinstance(value, list) else _num(value, 3)
        lines.append(f"- {'met' if g['met'] else '**not met**'}: {g['goal']}: {shown}")
    return "\n".join(lines) + "\n"


def write_report(folder: Path, summary: Mapping[str, Any], runs: Sequence[RunData]) -> list[Path]:
    """results.json, results.md and the PNGs of the first seed's flights; returns the files written."""
    written = write_results(folder, summary, format_markdown(summary))
    first = min((r.seed for r in runs), default=None)
    shown = [r for r in runs if r.seed == first and r.time_s.size]
    if not shown:
        return written
    title = f"{summary['scenario']} (seed {first})"
    paths = {r.label: r.position_ned_m for r in shown}
    written.append(plot_paths_3d(paths, shown[0].reference_ned_m, folder / "paths_3d.png", f"{title}: paths"))
    errors = {r.label: r.position_ned_m - r.reference_ned_m for r in shown}
    written.append(plot_errors({r.label: r.time_s for r in shown}, errors, folder / "error.png"))
    for r in shown:
        if r.nominal_state is not None and r.tube_half_widths is not None:
            state = np.hstack([r.position_ned_m, r.velocity_ned_m_s])
            path = folder / f"tube_{r.label}.png"
            label = f"{title}: {r.label}, x and x̄ ⊕ S"
            written.append(
                plot_tube(r.time_s, state, r.nominal_state, r.reference_ned_m, r.tube_half_widths, path, label)
            )
    return written


__all__ = ["COLUMNS", "PAPER_KEYS", "check_goals", "format_markdown", "format_table", "summarise", "write_report"]
