"""``companion bench lbmpc`` over many seeds: mean ± 95 % CI and the paired test behind every ordering (issue 13).

Each seed is one flight per controller (``SIM_SEED``: the plant's sensor noise); each flight is analysed by
:mod:`~companion.experiments.lbmpc_002.bench_lbmpc_metrics` as before, and this module folds the per-seed summaries
into one JSON-able table per scenario (rule 3 of :mod:`companion.experiments`, via
:mod:`companion.experiments.statistics`):

* every numeric metric of every controller: mean ± Student-t 95 % CI over the seeds (``metrics``);
* step response (seed 002 Fig. 3): for each (LBMPC, linear MPC) pair and each step, the 1st included, the
  overshoot of both (mm, mean ± CI), the paper's metric "overshoot reduction" 1 − OS_LBMPC / OS_MPC (per seed, %,
  mean ± CI over the seeds whose MPC overshoot exceeds the noise floor; ``n`` says how many), and the paired
  t-test on the overshoots, which alone decides the ordering (``"tie"`` unless p < 0.05). Each pair carries the
  plant's model error (roll/pitch inertia ratio and total-thrust effectiveness against the airframe file).

The Markdown of :func:`markdown` reads only this table, so the README can be regenerated from ``results.json``.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping, Sequence
from typing import Any

from companion.controller_configs import configs_dir, controller_config
from companion.experiments.lbmpc_002.bench_lbmpc_metrics import NOISE_FLOOR_M
from companion.experiments.lbmpc_002.bench_lbmpc_scenario import LbmpcScenario
from companion.experiments.statistics import MeanCi, mean_ci, ordering, paired_test

PAPER_MODEL = "asctec_pelican_paper"
"""configs/models/asctec_pelican_paper.toml: seed 002's printed A_r, B_r (§III-A)."""


def ci_dict(ci: MeanCi) -> dict[str, Any]:
    """A :class:`MeanCi` as JSON (NaN -> None)."""

    def num(x: float) -> float | None:
        return x if math.isfinite(x) else None

    return {"mean": num(ci.mean), "half_width": num(ci.half_width), "n": ci.n, "dropped": ci.dropped}


def _values(per_seed: Sequence[Mapping[str, Any]], get: Any) -> list[float]:
    out = []
    for s in per_seed:
        try:
            v = get(s)
        except (KeyError, IndexError, TypeError):
            v = None
        out.append(math.nan if v is None or isinstance(v, bool) else float(v))
    return out


def _numeric_keys(per_seed: Sequence[Mapping[str, Any]], label: str) -> list[str]:
    keys: dict[str, None] = {}
    for s in per_seed:
        for k, v in s.get("controllers", {}).get(label, {}).items():
            if isinstance(v, int | float) and not isinstance(v, bool):
                keys[k] = None
    return list(keys)


def model_error(lb: LbmpcScenario, label: str) -> dict[str, Any]:
    """The controller's model file, the plant's roll/pitch inertia ratio and thrust effectiveness for ``label``.

    Ratio and effectiveness are against the airframe file (``SIH_IXX``, ``SIM_THR_EFF`` of the label's plant).
    """
    with open(configs_dir() / "airframes" / f"{lb.scenario.airframe}.toml", "rb") as f:
        inertia = float(tomllib.load(f)["inertia_kg_m2"][0])
    entry = lb.scenario.controller(label)
    params = {**lb.scenario.vehicle_params, **entry.vehicle_params}
    return {
        "model": str(controller_config(str(entry.config_path), entry.overrides).get("model", "")),
        "inertia_ratio": float(params.get("SIH_IXX", inertia)) / inertia,
        "thrust_effectiveness": float(params.get("SIM_THR_EFF", 1.0)),
    }


def _pair_steps(per_seed: Sequence[Mapping[str, Any]], learner: str, baseline: str) -> list[dict[str, Any]]:
    def steps(s: Mapping[str, Any], label: str) -> list[dict[str, Any]]:
        out: list[dict[str, Any]] = s["controllers"].get(label, {}).get("steps", [])
        return out

    n_steps = max((len(steps(s, learner)) for s in per_seed), default=0)
    rows = []
    for i in range(n_steps):

        def get(label: str, key: str, i: int = i) -> list[float]:
            return _values(per_seed, lambda row, label=label, key=key, i=i: steps(row, label)[i][key])

        a, b = get(learner, "overshoot_m"), get(baseline, "overshoot_m")
        reduction = [
            100.0 * (1.0 - x / y) if math.isfinite(x) and math.isfinite(y) and y >= NOISE_FLOOR_M else math.nan
            for x, y in zip(a, b, strict=True)
        ]
        test = paired_test(a, b)
        first = next((steps(s, learner)[i] for s in per_seed if len(steps(s, learner)) > i), {})
        rows.append(
            {
                "step": i + 1,
                "to_m": first.get("to_m"),
                "learner_overshoot_mm": ci_dict(mean_ci([1000.0 * x for x in a])),
                "baseline_overshoot_mm": ci_dict(mean_ci([1000.0 * x for x in b])),
                "reduction_percent": ci_dict(mean_ci(reduction)),
                "difference_mm": 1000.0 * test.mean_difference if math.isfinite(test.mean_difference) else None,
                "p_value": test.p_value if math.isfinite(test.p_value) else None,
                "ordering": ordering(a, b, (learner, baseline)),
                "learner_settling_s": ci_dict(mean_ci(get(learner, "settling_time_s"))),
                "baseline_settling_s": ci_dict(mean_ci(get(baseline, "settling_time_s"))),
                "learner_rise_s": ci_dict(mean_ci(get(learner, "rise_time_s"))),
                "baseline_rise_s": ci_dict(mean_ci(get(baseline, "rise_time_s"))),
            }
        )
    return rows


def aggregate(lb: LbmpcScenario, per_seed: Mapping[int, Mapping[str, Any]]) -> dict[str, Any]:
    """The scenario's table over the seeds (see the module docstring)."""
    seeds = sorted(per_seed)
    summaries = [per_seed[s] for s in seeds]
    out: dict[str, Any] = {
        "scenario": lb.name,
        "kind": lb.kind,
        "description": lb.scenario.description,
        "paper": dict(lb.paper),
        "paper_source": lb.paper_source,
        "settings": dict(lb.settings),
        "seeds": seeds,
        "metrics": {},
        "errors": [e for s in summaries for e in s.get("errors", [])],
    }
    for label in lb.labels:
        out["metrics"][label] = {
            key: ci_dict(mean_ci(_values(summaries, lambda s, k=key, lab=label: s["controllers"][lab][k])))
            for key in _numeric_keys(summaries, label)
        }
    if lb.kind == "step_response":
        out["pairs"] = [
            {
                "learner": learner,
                "baseline": baseline,
                **model_error(lb, learner),
                "steps": _pair_steps(summaries, learner, baseline),
            }
            for learner, baseline in lb.settings["pairs"]
        ]
    if lb.kind == "mislearning":
        floor = float(lb.settings["floor_m"])
        out["floor_m"] = floor
        out["floor"] = {}
        for label in lb.labels:
            mins = [m for m in _values(summaries, lambda s, lab=label: s["controllers"][lab]["min_altitude_m"])
                    if math.isfinite(m)]  # fmt: skip
            rows = [s["controllers"].get(label, {}) for s in summaries]
            out["floor"][label] = {
                "worst_min_altitude_m": min(mins) if mins else None,
                "seeds_below_floor": sum(1 for m in mins if m < floor),
                "seeds_with_ground_contact": sum(1 for r in rows if (r.get("ground_contacts") or 0) > 0),
                "infeasible_solves_total": sum(int(r.get("infeasible_solves") or 0) for r in rows),
            }
    return out


# Markdown -------------------------------------------------------------------------------------------
def fmt_ci(ci: Mapping[str, Any] | None, spec: str = ".1f") -> str:
    """``"12.3 ± 0.4"`` (``"-"`` for no value; the half-width left out for a single value)."""
    if not ci or ci.get("mean") is None:
        return "-"
    text = format(ci["mean"], spec)
    if ci.get("half_width") is not None:
        text += " ± " + format(ci["half_width"], spec)
    return text


def _p(p: float | None) -> str:
    return "-" if p is None else ("< 0.001" if p < 0.001 else f"{p:.3f}")


def step_markdown(table: Mapping[str, Any]) -> list[str]:
    """One Markdown table per (LBMPC, linear MPC) pair: every step, both overshoots, the reduction, the test."""
    k = table["settings"]["compare_step"]
    paper = table["paper"].get("overshoot_reduction_percent")
    n = len(table["seeds"])
    lines = []
    for pair in table["pairs"]:
        model = pair["model"]
        where = "[paper]" if model == PAPER_MODEL else "[chosen]"
        lines += [
            "",
            f"**{pair['learner']} vs {pair['baseline']}** — plant roll/pitch inertia × {pair['inertia_ratio']:g}, "
            f"thrust effectiveness {pair['thrust_effectiveness']:g} [chosen], model "
            f"`configs/models/{model}.toml` {where}; mean ± 95 % CI over "
            f"{n} seeds; reduction = 1 − OS_LBMPC / OS_MPC per seed, over the seeds where MPC overshoots ≥ "
            f"{1000 * NOISE_FLOOR_M:.0f} mm (n); ordering by the paired t-test (p < 0.05) on the overshoots",
            "",
            "| step | to | LBMPC overshoot [mm] | MPC overshoot [mm] | reduction [%] (paper) | n | "
            "paired p | ordering | settle 5 cm LBMPC / MPC [s] (ours) |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for row in pair["steps"]:
            red = row["reduction_percent"]
            mark = f" ({paper:g})" if row["step"] == k and paper is not None else ""
            lines.append(
                f"| {row['step']} | {row['to_m']:+.0f} m | {fmt_ci(row['learner_overshoot_mm'])} | "
                f"{fmt_ci(row['baseline_overshoot_mm'])} | {fmt_ci(red, '.0f')}{mark} | {red['n']} | "
                f"{_p(row['p_value'])} | {row['ordering']} | {fmt_ci(row['learner_settling_s'], '.2f')} / "
                f"{fmt_ci(row['baseline_settling_s'], '.2f')} |"
            )
    return lines


def sweep_markdown(table: Mapping[str, Any]) -> list[str]:
    """The model-error sweep in one table: step 1 and the paper's step per pair."""
    k = table["settings"]["compare_step"]
    paper = table["paper"].get("overshoot_reduction_percent")
    models = sorted({p["model"] for p in table["pairs"]})
    lines = [
        "",
        f"Model-error sweep (model {', '.join(f'`{m}`' for m in models)} on the plant, {len(table['seeds'])} seeds; "
        "MPC / LBMPC overshoot in mm, reduction in %, mean ± 95 % CI; ordering by the paired test):",
        "",
        f"| inertia × | thrust eff. | step 1 MPC / LBMPC [mm] | step 1 reduction | step 1 ordering | "
        f"step {k} MPC / LBMPC [mm] | step {k} reduction (paper {paper:g}) | step {k} ordering |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for pair in table["pairs"]:
        rows = {r["step"]: r for r in pair["steps"]}
        cells = []
        for step in (1, k):
            r = rows.get(step)
            if r is None:
                cells += ["-", "-", "-"]
                continue
            cells += [
                f"{fmt_ci(r['baseline_overshoot_mm'])} / {fmt_ci(r['learner_overshoot_mm'])}",
                f"{fmt_ci(r['reduction_percent'], '.0f')} (n = {r['reduction_percent']['n']})",
                r["ordering"].replace(pair["learner"], "LBMPC").replace(pair["baseline"], "MPC"),
            ]
        lines.append(f"| {pair['inertia_ratio']:g} | {pair['thrust_effectiveness']:g} | " + " | ".join(cells) + " |")
    return lines


def metrics_markdown(table: Mapping[str, Any], rows: Sequence[tuple[str, str, str, str]]) -> list[str]:
    """(label, key, paper, spec) rows of per-controller means ± CI."""
    labels = list(table["metrics"])
    lines = [
        "",
        f"| metric ({len(table['seeds'])} seeds, mean ± 95 % CI) | paper | " + " | ".join(labels) + " |",
        "|---|---|" + "---|" * len(labels),
    ]
    for name, key, paper, spec in rows:
        cells = [fmt_ci(table["metrics"][lab].get(key), spec) for lab in labels]
        lines.append(f"| {name} | {paper} | " + " | ".join(cells) + " |")
    return lines


GROUND_EFFECT_ROWS = (
    ("hold altitude [m] (cmd 0.03)", "hold_altitude_m", "0.03 cmd", ".3f"),
    ("hold error [m]", "hold_error_m", "-", ".3f"),
    ("learned ratio rise [%]", "ratio_increase_percent", "~6", ".2f"),
    ("learned (1 %) after the command [s]", "learn_time_s", "~1", ".2f"),
    ("reverted (1 %) after the climb command [s]", "revert_time_s", "~2", ".2f"),
    ("ground contacts (true, ticks) (ours)", "ground_contacts", "-", ".1f"),
)
MISLEARNING_ROWS = (
    ("min true altitude [m]", "min_altitude_m", "≈ 0.1, no contact", ".3f"),
    ("min altitude of the EKF estimate x̂ (ours) [m]", "min_estimated_altitude_m", "-", ".3f"),
    ("x̂ − true altitude, last 4 s (ours) [m]", "estimate_bias_low_hover_m", "-", ".3f"),
    ("hover reference [m]", "low_hover_reference_m", "0.85", ".2f"),
    ("hover altitude, last 4 s of the hover [m]", "low_hover_altitude_m", "≈ 0.1", ".3f"),
    ("failed QPs", "infeasible_solves", "0", ".1f"),
    ("softened-constraint ticks (ours)", "softened_ticks", "-", ".1f"),
    ("betas at a bound (ours)", "betas_at_bound", "diverged", ".1f"),
    ("ground contacts (true, ticks) (ours)", "ground_contacts", "0", ".1f"),
)


def markdown(table: Mapping[str, Any]) -> str:
    """The scenario's Markdown (header, tables) from its :func:`aggregate` table only."""
    head = [f"### {table['scenario']}: {table['description']}", "", f"Paper: {table['paper_source']}."]
    kind = table["kind"]
    if kind == "step_response":
        body = sweep_markdown(table) + step_markdown(table)
    elif kind == "mislearning":
        body = metrics_markdown(table, MISLEARNING_ROWS)
        body += ["", f"Floor {table['floor_m']:g} m (constraints.min_altitude_m, on the nominal prediction from x̂):"]
        for label, f in table["floor"].items():
            worst = "-" if f["worst_min_altitude_m"] is None else f"{f['worst_min_altitude_m']:.3f} m"
            body.append(
                f"- {label}: worst true minimum over the seeds {worst}; seeds below the floor "
                f"{f['seeds_below_floor']}/{len(table['seeds'])}, with ground contact "
                f"{f['seeds_with_ground_contact']}; failed QPs in all {f['infeasible_solves_total']}."
            )
    else:
        body = metrics_markdown(table, GROUND_EFFECT_ROWS)
    errors = [f"- flight error: {e}" for e in table.get("errors", [])]
    return "\n".join(head + body + (["", *errors] if errors else [])) + "\n"


__all__ = [
    "GROUND_EFFECT_ROWS",
    "MISLEARNING_ROWS",
    "PAPER_MODEL",
    "aggregate",
    "ci_dict",
    "fmt_ci",
    "markdown",
    "metrics_markdown",
    "model_error",
    "step_markdown",
    "sweep_markdown",
]
