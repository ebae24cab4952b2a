"""The ftc_paper bench's claims (paired tests / CI bounds), Markdown tables and PNG plots (seed 004 Figs. 6-10).

A comparison claim "better < worse on metric" *holds* when the paired t-test over the seeds separates them at
p < 0.05 with the better one lower, is *reversed* when it separates them the other way, else *not separated*.
A bound claim holds when the 95 % CI lies on the claimed side of the bound, fails when it lies on the other.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from companion.experiments.ftc_004.ftc_scenario import FtcScenario
from companion.experiments.statistics import ALPHA, mean_ci, paired_test
from companion.reports.plots import plot_panels

COLUMNS = (
    ("rms_before_m", "RMS before [m]", ".3f"), ("peak_before_m", "peak before [m]", ".3f"),
    ("rms_after_m", "RMS after [m]", ".3f"), ("peak_after_m", "peak after [m]", ".3f"),
    ("altitude_loss_m", "alt. loss [m]", ".3f"), ("recovery_time_s", "recovery [s]", ".2f"),
    ("saturation_s", "saturated [s]", ".2f"), ("fdd_detection_s", "FDD detect [s]", ".3f"),
    ("fdd_identification_s", "FDD identify [s]", ".2f"),
)  # fmt: skip


def _fmt(ci: dict[str, Any] | None, spec: str) -> str:
    if not ci or ci["n"] == 0:
        return "n/a"
    hw = ci["half_width"]
    text = f"{ci['mean']:{spec}}" + ("" if hw is None or not math.isfinite(hw) else f" ± {hw:{spec}}")
    return text + (f" ({ci['dropped']} n/a)" if ci.get("dropped") else "")


def claim_verdicts(sc: FtcScenario, entry: dict[str, Any]) -> list[dict[str, Any]]:
    """Each claim of ``sc`` measured on the per-seed values in ``entry``."""
    out = []
    for c in sc.claims:
        label = sc.faults[c.fault].label
        a = entry["controllers"][c.better][label]["per_seed"][c.metric]
        row: dict[str, Any] = {"text": c.text, "metric": c.metric, "fault": label, "better": c.better}
        ma = mean_ci(a)
        row["better_value"] = {"mean": ma.mean, "half_width": ma.half_width, "n": ma.n}
        if c.worse is not None:
            b = entry["controllers"][c.worse][label]["per_seed"][c.metric]
            mb, test = mean_ci(b), paired_test(a, b)
            row |= {"worse": c.worse, "worse_value": {"mean": mb.mean, "half_width": mb.half_width, "n": mb.n},
                    "mean_difference": test.mean_difference, "p_value": test.p_value}  # fmt: skip
            separated = test.p_value < ALPHA
            row["verdict"] = "not separated" if not separated else "holds" if test.mean_difference < 0 else "reversed"
        else:
            bound = c.below if c.below is not None else c.above
            row["bound"] = {"below" if c.below is not None else "above": bound}
            if not math.isfinite(ma.half_width):
                row["verdict"] = "not separated"
            elif c.below is not None:
                row["verdict"] = "holds" if ma.high < c.below else "fails" if ma.low > c.below else "not separated"
            else:
                assert c.above is not None
                row["verdict"] = "holds" if ma.low > c.above else "fails" if ma.high < c.above else "not separated"
        out.append(row)
    return out


def _claim_line(c: dict[str, Any]) -> str:
    v = c["better_value"]
    left = f"{c['better']} {v['mean']:.3f} ± {v['half_width']:.3f}"
    if "worse" in c:
        w = c["worse_value"]
        how = f"{left} vs {c['worse']} {w['mean']:.3f} ± {w['half_width']:.3f}, paired p = {c['p_value']:.2g}"
    else:
        ((side, bound),) = c["bound"].items()
        how = f"{left}, {side} {bound}"
    return f"- **{c['verdict']}**: {c['text']} ({c['fault']}; {c['metric']}: {how})"


def markdown(results: dict[str, Any]) -> str:
    """results.md: one table per scenario, its claims, the FDD trials."""
    lines = [f"# ftc_paper: {results['source']}", "", f"Command: `{results['command']}`; seeds {results['seeds']};",
             f"wall time {results['wall_time_s']:.0f} s. Mean ± 95 % CI over the seeds."]  # fmt: skip
    if "flown" in results:
        errors = results["flight_errors"]
        lines += [
            f"Every flight {results['flown']}: {results['flights']} flights, {results['sim_time_s']:.0f} vehicle "
            f"seconds in {results['flown_wall_time_s']:.0f} s wall; {len(errors)} failed"
            + (f" ({'; '.join(errors[:3])})" if errors else "") + f"; {results['fallbacks']} level-hover fallbacks. "
            f"Per seed a [chosen] force disturbance of up to {results['disturbance_n']:g} N (SIM_DIST_*) besides "
            "the plant's sensor noise. The FDD's report reaches the vehicle as a STATUSTEXT from the companion "
            f"(e.g. `{(results['fdd_statustexts'] or ['none'])[0]}`) and, for GS-PID, PARAM_SET FTC_GS_ALPHA.",
        ]  # fmt: skip
    lines += [""]
    for name, sc in results["scenarios"].items():
        lines += [f"## §{sc['section']} {sc['title']} (`{name}`, fault at {sc['fault_time_s']:g} s)", ""]
        heads = " | ".join(h for _, h, _ in COLUMNS)
        lines += [f"| controller | run | {heads} | crashed / flipped / FDD false alarms |"]
        lines += ["|" + " --- |" * (len(COLUMNS) + 3)]
        for ctl, cols in sc["controllers"].items():
            for run, col in cols.items():
                cells = [_fmt(col.get(k), spec) for k, _, spec in COLUMNS]
                counts = f"{col.get('crashed', 0)} / {col['diverged']} / {col['fdd_false_alarms']}"
                lines.append(f"| {ctl} | {run} | " + " | ".join(cells) + f" | {counts} |")
        lines += ["", "Claims:", *[_claim_line(c) for c in sc["claims"]], "", f"![{name}]({sc['plot']})", ""]
    t = results["fdd_trials"]
    lines += [
        "## FDD (two-stage Kalman filter) on random fault draws", "",
        f"- detected within {t['detection_time_s']} s: {t['detected_within_time']} / {t['draws']} "
        f"(delay {_fmt(t['detection_delay_s'], '.3f')} s, max {t['detection_delay_max_s']:.3f} s)",
        f"- isolated correctly: {t['isolation_correct']} / {t['draws']}",
        f"- identified within {t['identification_tolerance']}: {t['identified_within_tolerance']} / {t['draws']} "
        f"(max error {t['identification_error_max']:.4f}; identification delay "
        f"{_fmt(t['identification_delay_s'], '.2f')} s, max {t['identification_delay_max_s']:.2f} s)",
        f"- false alarms: {t['false_alarms_fault_free']} in {t['fault_free_flights']} fault-free flights, "
        f"{t['false_alarms_before_onset']} before the onset in the {t['draws']} faulty ones", "",
    ]  # fmt: skip
    steps = results.get("step_times")
    if steps:
        lines += [
            "## Step times (µs, mean / p99; inner = onboard 200 Hz part, outer = companion 50 Hz part)",
            "",
            "| controller | inner mean | inner p99 | outer mean | outer p99 |",
            "| --- | --- | --- | --- | --- |",
        ]
        for name, v in steps.items():
            if isinstance(v, dict) and "inner" in v:
                i, o = v["inner"], v["outer"]
                lines.append(
                    f"| {name} | {i['mean_us']:.1f} | {i['p99_us']:.1f} | {o['mean_us']:.1f} | {o['p99_us']:.1f} |"
                )
        f = steps["fdd"]
        lines += [f"| FDD update (50 Hz) | | | {f['mean_us']:.1f} | {f['p99_us']:.1f} |", ""]
    return "\n".join(lines)


def plot_scenario(sc: FtcScenario, traces: dict[tuple[str, str, int], dict[str, Any]], folder: Path) -> Path:
    """PNG of the first seed: error norm per controller (fault-free and each fault), and z under the first fault."""
    panels: list[tuple[str, list[tuple[np.ndarray, np.ndarray, str, str]]]] = []
    styles = ["k-", "r-", "b-", "g-", "m-"]
    for spec in sc.controllers:
        lines = []
        for j, fault in enumerate((-1, *range(len(sc.faults)))):
            tr = traces.get((sc.name, spec.label, fault))
            if tr is None:
                continue
            e = np.linalg.norm(np.asarray(tr["position_m"]) - np.asarray(tr["reference_m"]), axis=1)
            label = "fault-free" if fault == -1 else sc.faults[fault].label
            lines.append((np.asarray(tr["t_s"]), e, label, styles[j % len(styles)]))
        panels.append((f"|e| {spec.label} [m]", lines))
    zl = []
    for j, spec in enumerate(sc.controllers):
        tr = traces.get((sc.name, spec.label, 0))
        if tr is not None:
            zl.append((np.asarray(tr["t_s"]), np.asarray(tr["position_m"])[:, 2], spec.label, styles[(j + 1) % 5]))
    ref = traces.get((sc.name, sc.controllers[0].label, 0))
    if ref is not None:
        zl.append((np.asarray(ref["t_s"]), np.asarray(ref["reference_m"])[:, 2], "z ref", "k--"))
    panels.append((f"z [m], {sc.faults[0].label}", zl))
    path = folder / f"{sc.name}.png"
    return plot_panels(panels, path, f"seed 004 §{sc.section}: {sc.title} (fault at {sc.fault_time_s:g} s)")


__all__ = ["COLUMNS", "claim_verdicts", "markdown", "plot_scenario"]
