"""Tables and report folders of ``companion bench lbmpc``: ours next to seed 002's figures, JSON and PNGs.

Per scenario: a text table (printed), ``results.json`` (the summary of
:mod:`companion.experiments.lbmpc_002.bench_lbmpc_metrics` plus the per-tick series of every flight) and the figures
of the paper: Fig. 2 (thrust ratio and altitude in and out of ground effect), Fig. 3 (step responses, overshoot per
step), Fig. 4 (altitude, β̂ against its bounds and the QP slack under mis-learning). Ball catching (Fig. 5) writes
its own report.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from companion.experiments.lbmpc_002.bench_lbmpc_flight import LbmpcRun
from companion.experiments.lbmpc_002.bench_lbmpc_metrics import GroundEffect
from companion.experiments.report import write_results
from companion.reports.plots import plot_panels


def _fmt(v: Any, spec: str = ".3f") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int | float):
        return format(v, spec)
    return str(v)


def _table(rows: Sequence[tuple[str, str, Sequence[str]]], labels: Sequence[str]) -> list[str]:
    width = max(len(r[0]) for r in rows) if rows else 10
    cols = [max(10, len(lab) + 2) for lab in labels]
    lines = [f"  {'':<{width}}  {'paper':>12}" + "".join(f"{lab:>{c}}" for lab, c in zip(labels, cols, strict=True))]
    for name, paper, values in rows:
        cells = "".join(f"{v:>{c}}" for v, c in zip(values, cols, strict=True))
        lines.append(f"  {name:<{width}}  {paper:>12}" + cells)
    return lines


def _goals(summary: Mapping[str, Any]) -> list[str]:
    out = []
    for g in summary.get("goals", []):
        met = {True: "met", False: "NOT met", None: "not measured"}[g["met"]]
        out.append(f"  goal: {g['name']}: {_fmt(g['measured'])} vs {_fmt(g['goal'], 'g')} -> {met}")
        if g.get("note"):
            out.append(f"        ({g['note']})")
    return out


def format_table(summary: Mapping[str, Any]) -> str:
    """The scenario's table beside the paper's figures, its goals and any flight errors."""
    kind = summary["kind"]
    head = [f"\n== {summary['scenario']}: {summary['description']}", f"   paper: {summary['paper_source']}"]
    tables = {"ground_effect": _ground_effect, "step_response": _step_response, "mislearning": _mislearning}
    body = tables[kind](summary)
    errors = [f"  flight error: {e}" for e in summary.get("errors", [])]
    return "\n".join(head + body + _goals(summary) + errors)


def _ground_effect(s: Mapping[str, Any]) -> list[str]:
    g, p, c = s["geometry"], s["paper"], s["controllers"]
    labels = list(c)
    lines = [
        f"   geometry: {100 * g['commanded_clearance_m']:.0f} cm clearance -> body z_ned = "
        f"{-g['commanded_clearance_m']:.3f} m, rotor plane {g['commanded_rotor_plane_m']:.3f} m above ground "
        f"(rests {g['rotor_plane_height_m']:.2f} m up); plant gain there {g['gain_at_command']:.4f} "
        f"(k = {g['coefficient']:.4f}, R = {g['rotor_radius_m']:.3f} m)"
    ]

    def row(name: str, key: str, paper: str = "", spec: str = ".3f", scale: float = 1.0) -> tuple[str, str, list[str]]:
        vals = [c[lab].get(key) for lab in labels]
        return name, paper, [_fmt(v * scale if isinstance(v, float) else v, spec) for v in vals]

    rows = [
        row("hold altitude [m]", "hold_altitude_m", _fmt(g["commanded_clearance_m"], ".3f") + " cmd"),
        row("hold error [cm]", "hold_error_m", "", ".1f", 100.0),
        row("rotor plane at hold [m]", "hold_rotor_plane_m", "~0.19"),
        row("true gain at hold", "true_gain_at_hold", _fmt(p.get("ground_effect_gain"), ".2f"), ".4f"),
        row("learned ratio before (1 m) [-]", "ratio_before", "1", ".4f"),
        row("learned ratio, hold mean", "ratio_hold", "", ".4f"),
        row("learned ratio, hold std", "ratio_hold_std", "", ".4f"),
        row("ratio rise vs before [%]", "ratio_increase_percent", "~6", ".2f"),
        row("ratio vs true gain [%]", "ratio_error_percent", "", "+.2f"),
        row("ground-effect onset after command [s]", "ground_effect_onset_s", "", ".2f"),
        row("arrival after command [s]", "arrival_s", "", ".2f"),
        row("learned (1 %) after command [s]", "learn_time_s", "~" + _fmt(p.get("learn_time_s"), "g"), ".2f"),
        row("  after ground-effect onset [s]", "learn_time_from_onset_s", "", ".2f"),
        row("  after arrival [s]", "learn_time_from_arrival_s", "", ".2f"),
        row("learned ratio at the end (1 m)", "ratio_after", "", ".4f"),
        row("  true gain there", "true_gain_after", "", ".4f"),
        row("reverted (1 %) after climb cmd [s]", "revert_time_s", "~" + _fmt(p.get("revert_time_s"), "g"), ".2f"),
        row("ground contacts (true, ticks)", "ground_contacts", "", "d"),
        row("fallbacks", "fallbacks", "", "d"),
    ]
    return lines + _table(rows, labels)


def _step_response(s: Mapping[str, Any]) -> list[str]:
    c = s["controllers"]
    labels = [lab for lab in c if "steps" in c[lab]]
    k = s["settings"]["compare_step"]
    pairs = s.get("reductions", {})
    widths = [max(14, len(lab) + 2) for lab in labels]
    pair_w = [max(12, len(name) + 2) for name in pairs]
    lines = [
        "  overshoot past the new setpoint in mm (% of the 2 m step) | its reduction, LBMPC vs linear MPC",
        "  step    to"
        + "".join(f"{lab:>{w}}" for lab, w in zip(labels, widths, strict=True))
        + " |"
        + "".join(f"{name:>{w}}" for name, w in zip(pairs, pair_w, strict=True)),
    ]
    n = max((len(c[lab]["steps"]) for lab in labels), default=0)
    for i in range(n):
        cells = ""
        for lab, w in zip(labels, widths, strict=True):
            st = c[lab]["steps"][i] if i < len(c[lab]["steps"]) else None
            cell = "-" if st is None else f"{1000 * st['overshoot_m']:.1f} ({st['overshoot_percent']:.2f})"
            cells += f"{cell:>{w}}"
        step = c[labels[0]]["steps"][i]
        red = ""
        for rows, w in zip(pairs.values(), pair_w, strict=True):
            value = rows[i]["reduction_percent"] if i < len(rows) else None
            red += f"{_fmt(value, '+.0f') + ' %':>{w}}"
        mark = "  <- compared (paper: 62 % less)" if step["step"] == k else ""
        lines.append(f"  {step['step']:>4}  {step['to_m']:+.0f} m{cells} |{red}{mark}")
    lines.append("  rise time 10-90 % [s] / error at the end of the step [mm]:")
    for lab in labels:
        st = c[lab]["steps"]
        lines.append(
            f"    {lab:<24} rise "
            + " ".join(_fmt(x["rise_time_s"], ".2f") for x in st)
            + " | end "
            + " ".join(_fmt(None if x["end_error_m"] is None else 1000 * x["end_error_m"], "+.0f") for x in st)
        )
    lines.append(
        f"  paper: {_fmt(s['paper'].get('overshoot_reduction_percent'), 'g')} % less overshoot (Fig. 3); "
        "fallbacks " + ", ".join(f"{lab} {c[lab].get('fallbacks', '-')}" for lab in labels)
    )
    return lines


def _mislearning(s: Mapping[str, Any]) -> list[str]:
    c, p = s["controllers"], s["paper"]
    labels = list(c)

    def row(name: str, key: str, paper: str = "", spec: str = ".3f") -> tuple[str, str, list[str]]:
        return name, paper, [_fmt(c[lab].get(key), spec) for lab in labels]

    rows = [
        row("min true altitude [m]", "min_altitude_m", ">= " + _fmt(p.get("min_altitude_m"), "g")),
        row("  at t [s]", "min_altitude_time_s", "", ".2f"),
        row("low-hover reference [m]", "low_hover_reference_m", "", ".2f"),
        row("low hover, mean last 4 s [m]", "low_hover_altitude_m", "~0.1"),
        row("failed QPs (fallbacks)", "fallbacks", _fmt(p.get("infeasible_solves"), "g"), "d"),
        row("softened-constraint ticks", "softened_ticks", "", "d"),
        row("betas that hit a bound", "betas_at_bound", "yes", "d"),
        row("ticks with a beta at a bound", "any_at_bound_fraction", "", ".2f"),
        row("EKF covariance restarts", "covariance_restarts", "", ".0f"),
        row("ground contacts (true, ticks)", "ground_contacts", "0", "d"),
    ]
    lines = _table(rows, labels)
    for lab in labels:
        frac = c[lab].get("at_bound_fraction") or []
        if frac:
            lines.append(
                f"  {lab}: fraction of learning ticks at the bound, beta_1..12: " + " ".join(f"{x:.2f}" for x in frac)
            )
    return lines


def format_ball_table(result: Mapping[str, Any]) -> str:
    """Seed 002 §VI-D next to the paper (> 90 %) and the issue's goal (>= 95 %)."""
    if "catch_rate" not in result:
        return f"\n== ball catching: {result.get('error', 'no result')}"
    flight = result.get("flight", {})
    name = result.get("scenario", "ball catching")
    return "\n".join(
        [
            f"\n== {name}: seed 002 §VI-D / Fig. 5 (controller {result.get('controller')})",
            f"  catches          {result['catches']}/{result['throws']} = {100 * result['catch_rate']:.1f} %"
            f"   paper: {result.get('paper_catch_rate', '> 0.90')}   goal: >= {result.get('target_catch_rate', 0.95)}",
            f"  median miss      {_fmt(result.get('median_miss_m'), '.3f')} m"
            f"   max {_fmt(result.get('max_miss_m'), '.3f')} m",
            f"  flight           {flight.get('result')} {flight.get('error') or ''}"
            f"   fallbacks {flight.get('fallbacks')}   wall {_fmt(result.get('wall_time_s_total'), '.1f')} s",
        ]
    )


# Report folder ------------------------------------------------------------------------------------
def _series(run: LbmpcRun) -> dict[str, Any]:
    keep = ("thrust_gain_ratio", "slack", *[f"beta_{i}" for i in range(1, 13)])
    return {
        "label": run.label,
        "seed": run.seed,
        "rate_hz": run.rate_hz,
        "time_s": run.time_s.round(4).tolist(),
        "position_ned_m": run.position_ned_m.round(4).tolist(),
        "reference_ned_m": run.reference_ned_m.round(4).tolist(),
        "true_time_s": run.truth_time_s.round(4).tolist(),
        "true_position_ned_m": run.truth_position_ned_m.round(4).tolist(),
        "log": {k: [None if not math.isfinite(x) else round(x, 6) for x in run.log[k].tolist()] for k in keep},
    }


def write_report(folder: Path, summary: Mapping[str, Any], runs: Mapping[str, LbmpcRun]) -> list[Path]:
    """``results.json``, ``results.txt`` and the scenario's PNGs; returns the files written."""
    data = {"summary": summary, "runs": {lab: _series(r) for lab, r in runs.items() if r.time_s.size}}
    files = write_results(folder, data, format_table(summary) + "\n", table_name="results.txt", indent=1)
    ok = {lab: r for lab, r in runs.items() if r.time_s.size}
    if ok:
        files += {"ground_effect": _plot_ground_effect, "step_response": _plot_steps, "mislearning": _plot_mislearning}[
            summary["kind"]
        ](folder, summary, ok)
    return files


def _tracked(run: LbmpcRun) -> np.ndarray:
    """Mask of the vehicle-log samples inside the tracking window (no take-off, no landing)."""
    if run.time_s.size == 0:
        return np.zeros(run.truth_time_s.shape, dtype=bool)
    return (run.truth_time_s >= run.time_s[0]) & (run.truth_time_s <= run.time_s[-1])


def _altitude_lines(runs: Mapping[str, LbmpcRun]) -> list[tuple[np.ndarray, np.ndarray, str, str]]:
    first = next(iter(runs.values()))
    lines = [(first.time_s, -first.reference_ned_m[:, 2], "reference", "k--")]
    for lab, r in runs.items():
        m = _tracked(r)
        lines.append((r.truth_time_s[m], -r.truth_position_ned_m[m, 2], lab, "-"))
    return lines


def _plot_ground_effect(folder: Path, s: Mapping[str, Any], runs: Mapping[str, LbmpcRun]) -> list[Path]:
    g = s["geometry"]
    ge = GroundEffect(g["rotor_plane_height_m"], g["coefficient"], 10.0, g["rotor_radius_m"])
    learner = runs.get(s["settings"]["learner"])
    ratio_lines = []
    if learner is not None:
        tracked = _tracked(learner)
        ratio_lines = [
            (learner.time_s, learner.log["thrust_gain_ratio"], f"{learner.label}: (B+H)10,3 / B10,3", "-"),
            (learner.truth_time_s[tracked], ge.gain(learner.truth_position_ned_m[tracked, 2]), "plant gain", "k--"),
        ]
    path = plot_panels(
        [("thrust ratio", ratio_lines), ("altitude [m]", _altitude_lines(runs))],
        folder / "fig2_thrust_ratio.png",
        f"{s['scenario']}: learned thrust mapping vs the plant's ground-effect gain (seed 002 Fig. 2)",
    )
    return [path]


def _plot_steps(folder: Path, s: Mapping[str, Any], runs: Mapping[str, LbmpcRun]) -> list[Path]:
    first = next(iter(runs.values()))
    whole = [(first.time_s, first.reference_ned_m[:, 0], "reference", "k--")]
    for lab, r in runs.items():
        m = _tracked(r)
        whole.append((r.truth_time_s[m], r.truth_position_ned_m[m, 0], lab, "-"))
    c = s["controllers"]
    per_step = [(np.array([st["step"] for st in c[lab]["steps"]]), np.array([st["overshoot_percent"] for st in
                c[lab]["steps"]]), lab, "o-") for lab in runs if c.get(lab, {}).get("steps")]  # fmt: skip
    paths = [
        plot_panels(
            [("north x [m]", whole)],
            folder / "fig3_steps.png",
            f"{s['scenario']}: x = -1 m <-> +1 m every 3.5 s (seed 002 Fig. 3)",
        )
    ]
    paths.append(
        plot_panels(
            [("overshoot [% of step]", per_step)],
            folder / "fig3_overshoot_per_step.png",
            f"{s['scenario']}: overshoot per step",
            xlabel="step",
        )
    )
    k = s["settings"]["compare_step"]
    seg = s["settings"]["first_step_segment"] + k - 1
    windows = s.get("segment_windows", [])
    if seg < len(windows):
        a, b = windows[seg]
        lines = []
        for lab, r in runs.items():
            sel = (r.truth_time_s >= a) & (r.truth_time_s < b)
            lines.append((r.truth_time_s[sel] - a, r.truth_position_ned_m[sel, 0], lab, "-"))
        sel = (first.time_s >= a) & (first.time_s < b)
        lines.append((first.time_s[sel] - a, first.reference_ned_m[sel, 0], "reference", "k--"))
        title = f"{s['scenario']}: step {k} (the paper's comparison)"
        paths.append(
            plot_panels(
                [("north x [m]", lines)], folder / f"fig3_step_{k}.png", title, xlabel="time since the step [s]"
            )
        )
    return paths


def _plot_mislearning(folder: Path, s: Mapping[str, Any], runs: Mapping[str, LbmpcRun]) -> list[Path]:
    floor = s["settings"]["floor_m"]
    first = next(iter(runs.values()))
    alt = [*_altitude_lines(runs), (first.time_s, np.full(first.time_s.shape, floor), f"floor {floor:g} m", "r:")]
    learner = runs.get(s["settings"]["learner"], first)
    names = {7: "thrust gain", 10: "down accel offset", 8: "north accel offset", 2: "pitch stiffness"}
    bounds = s["controllers"].get(learner.label, {}).get("beta_bound") or [1.0] * 12
    beta_lines = [
        (learner.time_s, learner.log[f"beta_{i}"] / bounds[i - 1], f"beta_{i} {name}", "-") for i, name in names.items()
    ]
    slack = [(r.time_s, r.log["slack"], lab, "-") for lab, r in runs.items()]
    path = plot_panels(
        [("true altitude [m]", alt), (f"{learner.label}: beta / bound", beta_lines), ("QP slack", slack)],
        folder / "fig4_mislearning.png",
        f"{s['scenario']}: safety when learning goes awry (seed 002 Fig. 4)",
    )
    return [path]


__all__ = ["format_ball_table", "format_table", "write_report"]
