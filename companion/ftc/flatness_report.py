"""Seed 004 §4.6 figures per constraint reading: t_f fault-free and re-planned vs the chapter's 6.81 / 13.3 s.

Scenario (§4.6): (x, y) from (0, 0) to (20, 30) m at constant altitude and ψ = 0, T_max = 8 N per motor,
ρ = 0.1; fault: rotor 4 loses 25 % effectiveness at t = 2 s, the re-plan runs at t = 2.5 s (0.5 s FDD)
from the state of the nominal plan there (perfect tracking up to the re-plan) with α_4 = 0.75.

Each reading re-plans from two nominal plans: its own minimal-time plan, and the chapter's 6.81 s plan
(the same polynomials with t_f = 6.81 s), in the strict form (the bound holds from t_rep on) and with
``allow_initial_excess``. Run: ``python -m companion.ftc.flatness_report``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from companion.ftc.flatness import (
    READINGS,
    FlatPlan,
    PlanInfeasible,
    RotorLimits,
    make_plan,
    minimal_time_plan,
    replan,
    rest_state,
)
from companion.ftc.qball_model import QballParams, load_qball_airframe

CHAPTER_T_F_S = 6.81
CHAPTER_REPLANNED_T_F_S = 13.3
GOAL = (20.0, 30.0, 0.0, 0.0)
FAULT_ALPHA = (1.0, 1.0, 1.0, 0.75)
T_REPLAN_S = 2.5


@dataclass(frozen=True)
class ReadingFigures:
    """t_f figures of one reading (None = infeasible, with the reason in ``notes``)."""

    name: str
    t_f_s: float | None
    search_ms: float
    replan_own_strict_s: float | None
    replan_own_relaxed_s: float | None
    replan_chapter_strict_s: float | None
    replan_chapter_relaxed_s: float | None
    notes: tuple[str, ...]


def _replan(plan: FlatPlan, params: QballParams, relaxed: bool, notes: list[str], label: str) -> float | None:
    try:
        return replan(plan, T_REPLAN_S, params, RotorLimits(8.0, 0.1, FAULT_ALPHA), allow_initial_excess=relaxed).t_f_s
    except PlanInfeasible as exc:
        notes.append(f"{label}: {exc}")
        return None


def reading_figures(params: QballParams, name: str) -> ReadingFigures:
    """Fault-free minimal t_f and the four re-plan variants for reading ``name``."""
    r = READINGS[name]
    notes: list[str] = []
    t0 = time.perf_counter()
    try:
        own: FlatPlan | None = minimal_time_plan(params, RotorLimits(8.0, 0.1), r, rest_state(0, 0), GOAL).plan
    except PlanInfeasible as exc:
        notes.append(f"fault-free: {exc}")
        own = None
    search_ms = (time.perf_counter() - t0) * 1e3
    chapter = make_plan(rest_state(0, 0), GOAL, 0.0, CHAPTER_T_F_S, r)
    own_s = own_r = None
    if own is not None:
        own_s = _replan(own, params, False, notes, "re-plan of own plan")
        own_r = _replan(own, params, True, notes, "re-plan of own plan, relaxed")
    return ReadingFigures(
        name,
        None if own is None else own.t_f_s,
        search_ms,
        own_s,
        own_r,
        _replan(chapter, params, False, notes, "re-plan of the 6.81 s plan"),
        _replan(chapter, params, True, notes, "re-plan of the 6.81 s plan, relaxed"),
        tuple(notes),
    )


def _fmt(v: float | None) -> str:
    return "infeasible" if v is None else f"{v:7.3f}"


def _pct(v: float | None, ref: float) -> str:
    return "" if v is None else f"({100 * (v / ref - 1):+.1f} %)"


def main() -> None:
    """Print the table (the lead wires it into `make bench` / the paper bench)."""
    params = load_qball_airframe()
    print(f"seed 004 §4.6: chapter t_f {CHAPTER_T_F_S} s fault-free, {CHAPTER_REPLANNED_T_F_S} s re-planned")
    head = f"{'reading':14s} {'t_f [s]':>18s} {'search':>8s}"
    print(f"{head}  re-plan own strict / relaxed | of 6.81 s plan strict / relaxed")
    for name in READINGS:
        f = reading_figures(params, name)
        row = f"{name:14s} {_fmt(f.t_f_s)} {_pct(f.t_f_s, CHAPTER_T_F_S):10s} {f.search_ms:6.0f} ms  "
        row += f"{_fmt(f.replan_own_strict_s)} / {_fmt(f.replan_own_relaxed_s)} | "
        row += f"{_fmt(f.replan_chapter_strict_s)} / {_fmt(f.replan_chapter_relaxed_s)}"
        print(row)
        for note in f.notes:
            print(f"    {note}")


if __name__ == "__main__":
    main()
