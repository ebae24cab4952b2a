"""Tables, orderings, plots and result files of ``companion bench tcmpc_paper`` (seed 000).

Per scenario: every metric of :mod:`.tcmpc_metrics` as mean ± 95 % CI over the seeds per controller
(:func:`~companion.experiments.statistics.mean_ci`), the orderings on the scenario's headline metrics from the
paired test over the same seeds (:func:`~companion.experiments.statistics.ordering`: "A < B" only at p < 0.05,
else "tie"), and the paper's claim next to ours ([paper] rankings from the text and Figs 22-23, which print bars
without numbers, so no number of ours is set against one of the paper's). Plots (first seed): the commanded
channel and its response, the efforts U2..U4 and their rates per 20 ms.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from companion.experiments.report import write_results
from companion.experiments.statistics import mean_ci, ordering, paired_test
from companion.experiments.tcmpc_000.tcmpc_flight import RunData
from companion.experiments.tcmpc_000.tcmpc_metrics import GRID_S, LOG_STEP_S
from companion.experiments.tcmpc_000.tcmpc_scenario import CHANNELS, TcmpcScenario
from companion.reports.plots import plot_panels

HEADLINE = {
    "simulation": ("position_rms_m", "attitude_rms_deg", "rms_yaw_deg"),
    "rig": ("attitude_rms_deg", "rms_yaw_deg", "overshoot_percent", "undershoot_percent", "attitude_rms_wind_deg"),
}
"""The metrics orderings are stated on (the paper's RMS figures and its over/undershoot claim)."""
COUNTS = ("u_violations", "du_violations", "angle_violations", "rate_violations")
FORMATS = {"position_rms_m": ".4f"}


def summarise(ts: TcmpcScenario, metrics: Mapping[str, Sequence[Mapping[str, float]]]) -> dict[str, Any]:
    """Mean ± CI per controller and metric, violation totals, orderings and the paper's claims."""
    labels = [c.label for c in ts.scenario.controllers]
    names = sorted({k for runs in metrics.values() for m in runs for k in m})
    table: dict[str, dict[str, Any]] = {}
    for label in labels:
        runs = metrics.get(label, [])
        row: dict[str, Any] = {}
        for name in names:
            ci = mean_ci([m.get(name, float("nan")) for m in runs])
            row[name] = {"mean": ci.mean, "ci95": ci.half_width, "n": ci.n, "dropped": ci.dropped}
        row["violations_total"] = {c: float(sum(m.get(c, 0.0) for m in runs)) for c in COUNTS}
        table[label] = row
    orderings: dict[str, list[dict[str, Any]]] = {}
    for name in HEADLINE[ts.experiment]:
        if name not in names:
            continue
        rows = []
        for a, b in itertools.combinations(labels, 2):
            va = [m.get(name, float("nan")) for m in metrics.get(a, [])]
            vb = [m.get(name, float("nan")) for m in metrics.get(b, [])]
            test = paired_test(va, vb)
            rows.append({"pair": [a, b], "ordering": ordering(va, vb, (a, b)), "p_value": test.p_value,
                         "mean_difference": test.mean_difference, "n": test.n})  # fmt: skip
        orderings[name] = rows
    return {
        "scenario": ts.name,
        "experiment": ts.experiment,
        "figure": ts.figure,
        "description": ts.scenario.description,
        "controllers": labels,
        "metrics": table,
        "orderings": orderings,
        "paper_ranking": list(ts.paper_ranking),
        "paper_check": paper_check(ts, orderings),
    }


def paper_check(ts: TcmpcScenario, orderings: Mapping[str, Sequence[Mapping[str, Any]]]) -> dict[str, str]:
    """The paper's claim (its first controller below each other one it names, on each of its metrics) against ours."""
    out: dict[str, str] = {}
    if len(ts.paper_ranking) < 2:
        return out
    best = ts.paper_ranking[0]
    for name in ts.paper_metrics:
        for other in ts.paper_ranking[1:]:
            for row in orderings.get(name, []):
                if set(row["pair"]) == {best, other}:
                    said = row["ordering"]
                    verdict = "agrees" if said == f"{best} < {other}" else ("tie" if said == "tie" else "disagrees")
                    out[f"{name}: {best} < {other}"] = verdict
    return out


def _cell(entry: Mapping[str, Any], spec: str) -> str:
    mean, hw = entry["mean"], entry["ci95"]
    if mean != mean:  # NaN
        return "-"
    return f"{mean:{spec}} ± {hw:{spec}}" if hw == hw else f"{mean:{spec}}"


def format_table(summary: Mapping[str, Any], seeds: int) -> str:
    """One scenario's Markdown table (metrics down, controllers across) and its orderings."""
    labels = summary["controllers"]
    metrics = summary["metrics"]
    names = sorted(next(iter(metrics.values())).keys() - {"violations_total", "failed"})
    lines = [
        f"### {summary['scenario']} ({summary['figure']}): {summary['description']}",
        "",
        f"mean ± 95 % CI over {seeds} seeds (the same SIM_SEED draws for every controller)",
        "",
        "| metric | " + " | ".join(labels) + " |",
        "| --- |" + " --- |" * len(labels),
    ]
    for name in names:
        spec = FORMATS.get(name, ".3g" if "violations" not in name else ".1f")
        lines.append(f"| {name} | " + " | ".join(_cell(metrics[lab][name], spec) for lab in labels) + " |")
    failed = " | ".join(f"{metrics[lab]['failed']['mean'] * seeds:.0f}" for lab in labels)
    lines.append(f"| failed runs | {failed} |")
    lines += ["", "Orderings (paired t-test over the seeds, p < 0.05, else tie):", ""]
    for name, rows in summary["orderings"].items():
        said = "; ".join(f"{r['ordering']} (p = {r['p_value']:.2g})" for r in rows)
        lines.append(f"- {name}: {said}")
    if summary["paper_check"]:
        checks = "; ".join(f"{k}: {v}" for k, v in summary["paper_check"].items())
        lines += ["", f"The paper's claim against ours: {checks}"]
    return "\n".join(lines) + "\n"


def plot_runs(ts: TcmpcScenario, runs: Mapping[str, RunData], folder: Path) -> list[Path]:
    """The first seed's responses and efforts of every controller (one PNG per scenario)."""
    ok = {k: r for k, r in runs.items() if r.result == "ok" and r.time_s.size}
    if not ok:
        return []
    channel = ts.pulse.channel if ts.pulse is not None else 0
    step = max(1, round(GRID_S / LOG_STEP_S))
    first = next(iter(ok.values()))
    sp = (first.time_s, np.degrees(first.euler_setpoint_rad[:, channel]), "setpoint", "k--")
    angles = [(r.time_s, np.degrees(r.euler_rad[:, channel]), k, "-") for k, r in ok.items()]
    panels: list[tuple[str, list[tuple[np.ndarray, np.ndarray, str, str]]]] = [
        (f"{CHANNELS[channel]} [deg]", [sp, *angles])
    ]
    if ts.experiment == "simulation":
        panels.append(("altitude [m]", [(r.time_s, -r.position_ned_m[:, 2], k, "-") for k, r in ok.items()]))
    for i, unit in ((1, "N"), (2, "N"), (3, "N m")):
        panels.append((f"U{i + 1} [{unit}]", [(r.time_s, r.effort[:, i], k, "-") for k, r in ok.items()]))
    for i, unit in ((1, "N"), (3, "N m")):
        panels.append((f"dU{i + 1} / 20 ms [{unit}]", [
            (r.time_s[::step][1:], np.diff(r.effort[::step, i]), k, "-") for k, r in ok.items()
        ]))  # fmt: skip
    path = folder / f"{ts.name}.png"
    plot_panels(panels, path, f"seed 000 {ts.name} ({ts.figure}), seed {first.seed}")
    return [path]


def write_report(folder: Path, summaries: Sequence[Mapping[str, Any]], seeds: int, extra: Mapping[str, Any]) -> str:
    """``results.json`` + ``results.md`` in ``folder``; the Markdown."""
    text = "\n".join(format_table(s, seeds) for s in summaries)
    write_results(folder, {"seeds": seeds, **extra, "scenarios": list(summaries)}, text)
    return text


__all__ = ["HEADLINE", "format_table", "paper_check", "plot_runs", "summarise", "write_report"]
