"""The output of ``companion bench pild_paper``: tables beside the paper's Tables 3–5, paired tests, JSON, PNGs.

Per scenario and per (metric, axis): every controller's mean ± 95 % CI over the seeds
(:func:`companion.experiments.statistics.mean_ci`), the paper's number beside it, and the orderings PI^λ-D vs
PID and PI^λ-D vs PD from the paired test over the same seeds (:func:`~companion.experiments.statistics.ordering`,
"tie" unless p < 0.05). The goal of issue 17 is checked per (metric, axis) for PI^λ-D: ours ≤ 1.2 × the
paper's ("within 20 % or better"). A settling time that never came (inf) counts as non-finite (left out of the
mean, counted in the cell). Table 5's ITAE / ISE are compared in eq. 31's units (5 ms samples).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from companion.experiments.pild_001.flight import FlightData
from companion.experiments.pild_001.metrics import signals
from companion.experiments.pild_001.scenario import AXES, PildScenario
from companion.experiments.report import write_results
from companion.experiments.statistics import mean_ci, ordering, paired_test
from companion.reports.plots import plot_panels, plot_paths_3d

GOAL_FACTOR = 1.2  # issue 17: "within 20 % of the paper's or better"
FOCUS = "pild"
NAMES = {"pild": "PI^l-D", "pid": "PID", "pd": "PD"}
# scenario metric key -> paper table key (Table 5's ITAE / ISE are eq. 31's sums)
PAPER_KEY = {"itae_eq31": "itae", "ise_eq31": "ise", "overshoot_percent": "overshoot_percent"}
PAPER_KEY |= {"settling_time_s": "settling_time_s", "control_measure": "control_measure"}
DIGITS = {"overshoot_percent": ".2f", "settling_time_s": ".2f", "itae": ".4g", "ise": ".4g"}
DIGITS |= {"itae_eq31": ".4g", "ise_eq31": ".4g", "control_measure": ".4g", "max_gust_error_m": ".3f"}

Metrics = Mapping[str, Any]  # a run's metrics: {axis: {metric: value}} plus flat extras


def _per_axis(metrics: Sequence[Metrics], metric: str, axis: str) -> list[float]:
    return [float(m.get(axis, {}).get(metric, math.nan)) for m in metrics]


def summarise_scenario(
    pild: PildScenario, runs: Sequence[tuple[FlightData, Metrics]], metric_keys: Sequence[str]
) -> dict[str, Any]:
    """Rows (metric, axis, controller), orderings and goals of one scenario."""
    labels = pild.labels
    by_label = {label: [m for r, m in runs if r.label == label] for label in labels}
    seeds = {label: [r.seed for r, _ in runs if r.label == label] for label in labels}
    rows, orders, goals = [], [], []
    axes = [s.axis for s in pild.steps] if pild.kind == "steps" else list(AXES)
    for metric in metric_keys:
        for axis in axes:
            values = {label: _per_axis(by_label[label], metric, axis) for label in labels}
            if all(not np.isfinite(v).any() for v in values.values()):
                continue
            for label in labels:
                ci = mean_ci(values[label])
                paper = _paper(pild, metric, label, axis)
                rows.append(
                    {
                        "metric": metric, "axis": axis, "controller": label, "mean": ci.mean,
                        "ci95": ci.half_width, "n": ci.n, "non_finite": ci.dropped, "paper": paper,
                        "per_seed": values[label],
                    }
                )  # fmt: skip
                if label == FOCUS and paper is not None and math.isfinite(ci.mean):
                    goals.append(
                        {"metric": metric, "axis": axis, "ours": ci.mean, "paper": paper,
                         "met": bool(ci.mean <= GOAL_FACTOR * paper + 1e-12)}
                    )  # fmt: skip
            for other in labels:
                if other == FOCUS or FOCUS not in labels:
                    continue
                test = paired_test(values[FOCUS], values[other])
                verdict = ordering(values[FOCUS], values[other], (NAMES[FOCUS], NAMES.get(other, other)))
                paper_order = _paper_order(pild, metric, other, axis)
                orders.append(
                    {"metric": metric, "axis": axis, "a": FOCUS, "b": other, "mean_difference": test.mean_difference,
                     "p_value": test.p_value, "n": test.n, "verdict": verdict, "paper": paper_order}
                )  # fmt: skip
    errors = [f"{r.label} seed {r.seed}: {r.error}" for r, _ in runs if not r.ok]
    return {
        "scenario": pild.name, "kind": pild.kind, "description": pild.scenario.description,
        "paper_source": pild.paper_source, "seeds": seeds, "rows": rows, "orderings": orders, "goals": goals,
        "errors": errors,
    }  # fmt: skip


def _paper(pild: PildScenario, metric: str, label: str, axis: str) -> float | None:
    values = pild.paper.get(PAPER_KEY.get(metric, ""), {}).get(label)
    return None if values is None else float(values[AXES.index(axis)])


def _paper_order(pild: PildScenario, metric: str, other: str, axis: str) -> str | None:
    a, b = _paper(pild, metric, FOCUS, axis), _paper(pild, metric, other, axis)
    if a is None or b is None:
        return None
    return f"{NAMES[FOCUS]} < {NAMES.get(other, other)}" if a < b else f"{NAMES.get(other, other)} < {NAMES[FOCUS]}"


def _cell(row: Mapping[str, Any]) -> str:
    spec = DIGITS.get(row["metric"], ".4g")
    if not math.isfinite(row["mean"]):
        return f"n/a ({row['non_finite']} non-finite)"
    ci = "" if not math.isfinite(row["ci95"]) else f" ± {row['ci95']:{spec}}"
    extra = f", {row['non_finite']} inf" if row["non_finite"] else ""
    return f"{row['mean']:{spec}}{ci}{extra}"


def format_markdown(summary: Mapping[str, Any]) -> str:
    """The results.md text: one table per scenario, the orderings, the goals."""
    lines = [f"# {summary['bench']}: seed 001 (MIMO PI^λ-D) over MAVLink in lockstep", ""]
    lines.append(f"Seeds {summary['seed_values']} (SIM_SEED: sensor-noise draws); {summary['executor']}; "
                 f"wall time {summary['wall_time_s']:.0f} s. Mean ± 95 % CI; paper values in brackets.")  # fmt: skip
    for sc in summary["scenarios"].values():
        lines += ["", f"## {sc['scenario']} ({sc['kind']}): {sc['description']}", ""]
        if sc["paper_source"]:
            lines.append(f"Paper: {sc['paper_source']}.")
            lines.append("")
        labels = list(sc["seeds"])
        lines.append("| metric | axis | " + " | ".join(NAMES.get(x, x) for x in labels) + " | ordering (paired) |")
        lines.append("|" + " --- |" * (3 + len(labels)))
        rows: dict[tuple[str, str], dict[str, Any]] = {}
        for row in sc["rows"]:
            rows.setdefault((row["metric"], row["axis"]), {})[row["controller"]] = row
        order_text: dict[tuple[str, str], list[str]] = {}
        for o in sc["orderings"]:
            paper = f" [paper: {o['paper']}]" if o["paper"] else ""
            order_text.setdefault((o["metric"], o["axis"]), []).append(f"{o['verdict']} (p={o['p_value']:.2g}){paper}")
        for key, cells in rows.items():
            out = []
            for label in labels:
                row = cells.get(label)
                paper = "" if row is None or row["paper"] is None else f" [{row['paper']:{DIGITS.get(key[0], '.4g')}}]"
                out.append("—" if row is None else _cell(row) + paper)
            lines.append(f"| {key[0]} | {key[1]} | " + " | ".join(out) + f" | {'; '.join(order_text.get(key, []))} |")
        met = [g for g in sc["goals"] if g["met"]]
        lines += ["", f"PI^λ-D within 20 % of the paper or better: {len(met)} of {len(sc['goals'])} "
                  + "(" + ", ".join(f"{g['metric']} {g['axis']}: {'met' if g['met'] else 'not met'}"
                                    for g in sc["goals"]) + ")."]  # fmt: skip
        if "gust" in sc:
            gust = sc["gust"]
            gust_cells = ", ".join(
                f"{NAMES.get(k, k)} {c['mean']:.3f} ± {c['ci95']:.3f} m" for k, c in gust["controllers"].items()
            )
            orders = "; ".join(gust["orderings"].values())
            window = gust["window_s"]
            lines.append(f"Largest horizontal error {window[0]:g}-{window[1]:g} s (gust 5-8 s): "
                         f"{gust_cells} ({orders}).")  # fmt: skip
        if sc["errors"]:
            lines.append("Failed runs: " + "; ".join(sc["errors"]))
    return "\n".join(lines) + "\n"


def plot_scenario(folder: Path, pild: PildScenario, runs: Sequence[FlightData]) -> list[Path]:
    """The first seed of every controller: x, y, z, ψ over time against the reference, and the 3-D paths."""
    first = {r.label: r for r in sorted(runs, key=lambda r: r.seed, reverse=True) if r.ok}
    if not first:
        return []
    ref_run = next(iter(first.values()))
    _, ref = signals(ref_run)
    panels = []
    units = ("x [m]", "y [m]", "z up [m]", "psi [rad]")
    for i, unit in enumerate(units):
        lines = [(ref_run.time_s, ref[:, i], "reference", "k--")]
        for label, run in first.items():
            y, _ = signals(run)
            lines.append((run.time_s, y[:, i], NAMES.get(label, label), "-"))
        panels.append((unit, lines))
    seed = ref_run.seed
    paths = [plot_panels(panels, folder / f"{pild.name}_axes.png", f"{pild.name}: seed {seed}")]
    if pild.kind == "tracking":
        shown = {NAMES.get(k, k): r.position_ned_m for k, r in first.items()}
        paths.append(plot_paths_3d(shown, ref_run.reference_ned_m, folder / f"{pild.name}_3d.png", pild.name))
    return paths


def write_report(folder: Path, summary: Mapping[str, Any], plots: Sequence[Path]) -> list[Path]:
    """results.json + results.md in ``folder`` (the plots are already there)."""
    data = {**summary, "plots": [p.name for p in plots]}
    return [*write_results(folder, data, format_markdown(summary)), *plots]


__all__ = ["GOAL_FACTOR", "format_markdown", "plot_scenario", "summarise_scenario", "write_report"]
