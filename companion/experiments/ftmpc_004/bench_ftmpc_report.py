"""Tables (Markdown) and PNGs of ``companion bench ftmpc_paper`` (:mod:`.bench_ftmpc`); numbers only from the runs."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from companion.reports.plots import plot_panels

CHAPTER_T_F_S, CHAPTER_REPLANNED_T_F_S = 6.81, 13.3


def _ci(d: dict[str, Any], fmt: str = ".4f") -> str:
    m, h = d["mean"], d["ci95"]
    if m is None or (isinstance(m, float) and not math.isfinite(m)):
        return "n/a"
    half = "" if h is None or (isinstance(h, float) and not math.isfinite(h)) else f" ± {h:{fmt}}"
    return f"{m:{fmt}}{half}"


def _s(v: Any, fmt: str = ".3f") -> str:
    return "infeasible" if v is None else f"{v:{fmt}}"


def markdown(summary: dict[str, Any]) -> str:
    """The results.md text: scenario 1, MHE draws, scenario 2, the ρ readings."""
    lines = ["# companion bench ftmpc_paper (seed 004 §4.5-4.6)", "", f"Command: `{summary['command']}`; "
             f"{summary['flights']} flights over MAVLink in lockstep, {summary['wall_time_s']:.0f} s wall "
             f"({summary['executor']}). Mean ± 95 % CI over seeds.", "",
             "## Scenario 1: hover at (2, 3, 4) m, α = (0.9, 0.7, 0.8, 1.0) at 5 s", "",
             "| controller | steady position error [m] | steady attitude error [rad] | α̂ within 0.05 after [s] "
             "| final max abs α error | reduction vs plain MPC | paired test | step p50 / p99 [ms] |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]  # fmt: skip
    for kind, e in summary["scenario1"].items():
        red = e.get("reduction_vs_plain")
        red_s = f"{100 * red['mean']:.1f} ± {100 * red['ci95']:.1f} %" if red else "—"
        test = f"{e['ordering_vs_plain']} (p = {e['paired_p_vs_plain']:.2g})" if red else "—"
        conv = _ci(e["alpha_convergence_s"], ".2f") if kind == "ft_mpc_mhe" else "—"
        lines.append(f"| {kind} | {_ci(e['steady_position_error_m'])} | {_ci(e['steady_attitude_error_rad'])} | {conv} "
                     f"| {_ci(e['alpha_final_error'], '.3f') if kind == 'ft_mpc_mhe' else '—'} | {red_s} | {test} "
                     f"| {e['step_ms_p50']:.2f} / {e['step_ms_p99']:.2f} |")  # fmt: skip
    m = summary["mhe_draws"]
    lines += ["", f"MHE acceptance (in-process, {m['draws']} draws α_i ~ U[0.6, 1] at t = 2 s in hover): every draw "
              f"within {m['tolerance']} at most {m['convergence_s_max']:.2f} s after the fault (median "
              f"{m['convergence_s_p50']:.2f} s; all converged: {m['all_converged']}); max error from 1 s after the "
              f"fault {m['max_error_from_1s']:.4f}.", "",
              "## Scenario 2: flatness plan (0, 0) → (20, 30) m, rotor 4 loses 25 % at 2 s, FDD 0.5 s", "",
              f"Plan t_f {_s(summary['scenario2_t_f']['plan_s'])} s (chapter {CHAPTER_T_F_S}), re-planned t_f "
              f"{_s(summary['scenario2_t_f']['replanned_s'])} s (chapter {CHAPTER_REPLANNED_T_F_S}) with the true "
              f"α at 2.5 s; with the MHE as the FDD: α̂ {summary['scenario2_t_f']['mhe_fdd_alpha']}, t_f "
              f"{[round(v, 3) for v in summary['scenario2_t_f']['replanned_mhe_s']]} s.", "",
              "| flight | distance to goal at its t_f [m] | at the nominal t_f [m] | peak tracking error [m] "
              "| arrival (within 0.1 m to the end) [s] | plan ticks at the usable bound: any rotor / rotor 4 |",
              "| --- | --- | --- | --- | --- | --- |"]  # fmt: skip
    for kind, e in summary["scenario2"].items():
        lines.append(f"| {kind} | {_ci(e['distance_at_t_f_m'], '.3f')} | {_ci(e['nominal_t_f_distance_m'], '.3f')} "
                     f"| {_ci(e['peak_tracking_error_m'], '.3f')} | {_ci(e['arrival_s'], '.2f')} "
                     f"| {_ci(e['saturated_fraction_plan'], '.3f')} / "
                     f"{_ci(e['rotor4_saturated_fraction_plan'], '.3f')} |")  # fmt: skip
    lines += ["", "## ρ T_max readings (§4.6: ρ T_max = 0.8 N < m g / 4 = 3.43 N as printed)", "",
              "| reading | t_f fault-free [s] | vs 6.81 s | re-planned at 2.5 s, strict / relaxed [s] | search [ms] |",
              "| --- | --- | --- | --- | --- |"]  # fmt: skip
    for r in summary["rho_readings"]:
        pct = "" if r["t_f_s"] is None else f"{100 * (r['t_f_s'] / CHAPTER_T_F_S - 1):+.1f} %"
        lines.append(f"| {r['reading']} | {_s(r['t_f_s'])} | {pct} | {_s(r['replan_strict_s'])} / "
                     f"{_s(r['replan_relaxed_s'])} | {r['search_ms']:.0f} |")  # fmt: skip
    notes = [f"* {r['reading']}: {n}" for r in summary["rho_readings"] for n in r["notes"] if "own plan" in n]
    if notes:
        lines += ["", "Why a strict re-plan (the bound holding from 2.5 s on) is infeasible:", "", *notes]
    return "\n".join(lines) + "\n"


def plots(folder: Path, r1: list[dict[str, Any]], r2: list[dict[str, Any]]) -> list[Path]:
    """Fig. 11-like (position error, α̂) and Fig. 13-like (rotor 4 vs its bound, tracking error, distance) of seed 1."""
    folder.mkdir(parents=True, exist_ok=True)
    first = min((r["seed"] for r in r1 + r2), default=1)
    out: list[Path] = []
    s1 = [r for r in r1 if r["seed"] == first and not r["error"]]
    if s1:
        err = [(np.asarray(r["trace"]["t_s"]), np.asarray(r["trace"]["position_error_m"]), r["controller"], "-")
               for r in s1]  # fmt: skip
        mhe = next((r for r in s1 if r["controller"] == "ft_mpc_mhe"), None)
        alpha = [] if mhe is None else [(np.asarray(mhe["trace"]["t_s"]), np.asarray(mhe["trace"]["alpha_hat"])[:, i],
                                          f"α̂{i + 1}", "-") for i in range(4)]  # fmt: skip
        out.append(plot_panels([("|position error| [m]", err), ("FT-MPC + MHE α̂", alpha)],
                               folder / "scenario1_errors_alpha.png", "seed 004 Fig. 11 over MAVLink (seed "
                               f"{first})"))  # fmt: skip
    s2 = [r for r in r2 if r["seed"] == first and not r["error"]]
    if s2:
        tr = {r["controller"]: {k: np.asarray(v) for k, v in r["trace"].items()} for r in s2}
        track = [(v["t_s"], v["tracking_error_m"], k, "-") for k, v in tr.items()]
        rotor4 = [(v["t_s"], v["rotor4_command"], k, "-") for k, v in tr.items() if k != "replanned_mhe"]
        bound = tr.get("nominal_with_fault")
        if bound is not None:
            rotor4.append((bound["t_s"], bound["rotor4_bound"], "rotor 4 usable bound (damaged from 2 s)", "k--"))
        out.append(plot_panels([("|x − plan| [m]", track), ("rotor 4 command u / u_max", rotor4)],
                               folder / "scenario2_rotor4.png", "seed 004 Fig. 13: rotor 4 against its bound, "
                               "tracking error (plan time)"))  # fmt: skip
        dist = [(np.asarray(r["trace"]["t_s"]), np.asarray(r["trace"]["distance_m"]), r["controller"], "-") for r in s2]
        out.append(plot_panels([("distance to goal [m]", dist)], folder / "scenario2_distance.png",
                               "seed 004 §4.6: distance to (20, 30) m, plan time"))  # fmt: skip
    return out


__all__ = ["markdown", "plots"]
