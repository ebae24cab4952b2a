"""Flying a scenario's tuning (rule 2 of :mod:`companion.experiments`) and writing its record.

:func:`tune_scenario` builds one :class:`~companion.experiments.tuning.Search` per tuned controller of the scenario's
``[scenario.tuning]`` (:mod:`~companion.experiments.tuning_config`; candidate 0 = the hand gains of the scenario
loaded with ``tuned=False``), and flies each round of all controllers as one batch of independent flights through
:func:`~companion.experiments.runner.run_flights` (``--jobs`` / ``--scheduler`` as every campaign). One evaluation
is one flight per training seed; its objective is :func:`~companion.experiments.tuning.flight_objective` of the
flights' metrics. A candidate whose controller refuses to build (e.g. a tube gain for which no invariant set
exists) scores the failure penalty on every seed without flying, and still counts against the budget.

The bench's own work function flies one candidate: ``work(source, label, overrides, seed, report) -> metrics``
(a module-level function; the metrics as the table computes them, with ``ok``).

The record (:func:`write_record`, ``configs/tuning/<record>.json``) holds the tuned and the hand gains, every
candidate with its objective per training seed, the procedure, budget, wall and CPU time, the command and a digest
of everything but the timings (:func:`~companion.experiments.digest.results_digest`).
"""

from __future__ import annotations

import json
import math
import resource
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from companion.controller_configs import controller_config
from companion.controllers import make_controller
from companion.controllers.base import ControllerConfigError
from companion.experiments.digest import results_digest
from companion.experiments.runner import describe_executor, run_flights
from companion.experiments.scenario_config import Scenario, ScenarioError, load_scenario
from companion.experiments.tuning import Candidate, LogBox, Search, flight_objective, tune_all
from companion.experiments.tuning_config import TuningSpec, gain_overrides, hand_values, row_limits, spec_json
from companion.reports.report import json_safe

Work = Callable[..., Mapping[str, float]]

PROCEDURE = (
    "log10 coding in each gain's box; candidate 0 = the hand gains; a scrambled Latin hypercube for the rest of the "
    "design; then equal local-refinement rounds (a Latin hypercube in a cube of half-width 1/4, 1/8, ... of the coded "
    "box around the best so far); the best = lowest mean objective over the training seeds, the earliest on a tie "
    "(companion.experiments.tuning)"
)


def _cpu_s() -> float:
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def searches(scenario: Scenario) -> dict[str, Search]:
    """One search per tuned controller, from its hand gains (every controller the same procedure and budget)."""
    t = _spec(scenario)
    out = {}
    for label, specs in t.gains.items():
        c = scenario.controller(label)
        hand = hand_values(c.config_path, c.overrides, specs, f"{scenario.source}: scenario.tuning.controller.{label}")
        box = LogBox(tuple(s.box[0] for s in specs), tuple(s.box[1] for s in specs))
        out[label] = Search(box, hand, t.budget, t.design_size, t.refine_rounds, t.seed)
    return out


def _spec(scenario: Scenario) -> TuningSpec:
    if scenario.tuning is None:
        raise ScenarioError(f"{scenario.source}: no [scenario.tuning] table: nothing to tune")
    return scenario.tuning


def _builds(scenario: Scenario, label: str, overrides: Mapping[str, Any]) -> bool:
    try:
        make_controller(controller_config(str(scenario.controller(label).config_path), overrides))
    except (ControllerConfigError, ValueError):
        return False
    return True


def tune_scenario(
    scenario_name: str,
    work: Work,
    *,
    jobs: int | None = None,
    scheduler: str | None = None,
    progress: bool | None = None,
    command: str = "",
) -> dict[str, Any]:
    """Tune every declared controller of the scenario; returns the record (see the module docstring)."""
    scenario = load_scenario(scenario_name, tuned=False)
    t = _spec(scenario)
    found = searches(scenario)
    wall0, cpu0 = time.perf_counter(), _cpu_s()
    per_seed: dict[tuple[str, int], list[dict[str, float]]] = {}
    flown_count = [0]

    def evaluate(batch: Sequence[tuple[str, Candidate]]) -> list[float]:
        tasks, owners, refused = [], [], set()
        for label, cand in batch:
            c = scenario.controller(label)
            overrides = gain_overrides(c.config_path, c.overrides, t.gains[label], cand.gains)
            if not _builds(scenario, label, overrides):
                refused.add((label, cand.index))
                continue
            for seed in t.training_seeds:
                tasks.append((scenario.source, label, overrides, seed))
                owners.append((label, cand.index, seed))
        names = [f"tune {label} #{i} seed {seed}" for label, i, seed in owners]
        flown = run_flights(work, tasks, names, jobs=jobs, scheduler=scheduler, progress=progress)
        flown_count[0] += len(tasks)
        for (label, i, seed), metrics in zip(owners, flown, strict=True):
            per_seed.setdefault((label, i), []).append({"seed": float(seed), **metrics})
        out = []
        for label, cand in batch:
            if (label, cand.index) in refused:
                per_seed[(label, cand.index)] = [{"seed": float(s), "ok": 0.0} for s in t.training_seeds]
            value, _ = flight_objective(per_seed[(label, cand.index)], t.objective, t.penalised,
                                        t.violation_penalty, t.failure_penalty)  # fmt: skip
            out.append(value)
        return out

    best = tune_all(found, evaluate)
    wall = time.perf_counter() - wall0
    controllers = {}
    for label, search in found.items():
        specs = t.gains[label]
        gains = {s.name: {**spec_json(s), "hand": h, "tuned": v}
                 for s, h, v in zip(specs, search.hand, best[label].gains, strict=True)}  # fmt: skip
        c = scenario.controller(label)
        controllers[label] = {
            "gains": gains,
            "limits": row_limits(c.config_path, c.overrides),  # rule 1: a record tuned under other limits is stale
            "best_candidate": best[label].index,
            "best_objective": best[label].objective,
            "hand_objective": search.candidates[0].objective,
            "candidates": [_candidate(c, specs, per_seed[(label, c.index)], t) for c in search.candidates],
        }
    record: dict[str, Any] = {
        "scenario": scenario.name,
        "source": scenario.source,
        "training_seeds": list(t.training_seeds),
        "budget": t.budget,
        "design_size": t.design_size,
        "refine_rounds": t.refine_rounds,
        "procedure_seed": t.seed,
        "procedure": PROCEDURE,
        "objective": (
            f"mean over the training seeds of {t.objective} (over scenario.rmse_window_s {_window(scenario)}), "
            f"+ {t.violation_penalty:g} for a flight with any of {list(t.penalised)} > 0; a failed flight or a "
            f"controller that will not build scores {t.failure_penalty:g}"
        ),
        "flights": flown_count[0],
        "controllers": controllers,
    }
    record["results_digest"] = results_digest(record)
    record.update(command=command, wall_time_s=wall, cpu_time_s=_cpu_s() - cpu0,
                  executor=describe_executor(jobs, scheduler))  # fmt: skip
    return record


def _window(scenario: Scenario) -> list[float] | None:
    w = scenario.rmse_window
    return None if w is None else [w.start_s, w.end_s]


def _candidate(c: Candidate, specs: Sequence[Any], flights: Sequence[Mapping[str, float]], t: TuningSpec) -> dict:
    keep = ("seed", "ok", t.objective, *t.penalised)
    _, scores = flight_objective(flights, t.objective, t.penalised, t.violation_penalty, t.failure_penalty)
    return {
        "index": c.index,
        "round": c.round,
        "gains": {s.name: g for s, g in zip(specs, c.gains, strict=True)},
        "objective": c.objective if math.isfinite(c.objective) else None,
        "per_seed": [
            {**{k: m.get(k) for k in keep if k in m}, "score": s} for m, s in zip(flights, scores, strict=True)
        ],
    }


def write_record(path: Path, record: Mapping[str, Any]) -> Path:
    """The record as strict JSON (non-finite numbers -> null)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(json_safe(record), indent=1, allow_nan=False) + "\n")
    return path


def summary_lines(record: Mapping[str, Any]) -> list[str]:
    """One line per controller: hand vs tuned gains and objectives (for the console and the tables)."""
    lines = []
    for label, row in record["controllers"].items():
        pairs = ", ".join(
            f"{k} {g['hand']:.3g} -> {g['tuned']:.3g}" + (" (box edge)" if g["tuned"] in g["box"] else "")
            for k, g in row["gains"].items()
        )
        lines.append(
            f"{label}: objective {row['hand_objective']:.4f} (hand) -> {row['best_objective']:.4f} "
            f"(candidate {row['best_candidate']}); {pairs}"
        )
    return lines


__all__ = ["PROCEDURE", "searches", "summary_lines", "tune_scenario", "write_record"]
