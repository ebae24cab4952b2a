"""``companion bench tube_mpc_wind``: seed 003's wind test as a sweep of wind force, every controller, with CIs.

The paper's simulation wind (sec. 4.2, 60-70 s) has no magnitude, so the table's 3.5 m/s is [chosen]; this bench
flies ``configs/scenarios/tube_mpc_paper_wind.toml`` (a hover, then a fan-like wind ramp) once per force of its
``[wind_sweep]`` table, controller and seed, and reports the max wind error against force: mean ± 95 % CI per
controller and force, and at each force the paired test of the scenario's goal controller (else the first) against
every other (:mod:`~companion.experiments.tube_mpc_003.bench_tube_stats`; "tie" unless p < 0.05).

``[wind_sweep]``: ``forces_n`` (N, each > 0), ``onset_s``, ``ramp_s`` and ``ramp_steps`` (the wind rises in
``ramp_steps`` equal steps over ``ramp_s`` from ``onset_s``), ``off_s`` (the wind stops), ``axis`` ("N" or "E").
The wind speed of a force F is F / K1 with K1 the airframe file's linear drag along that axis (the plant applies
D = -K1 (V - V_wind), seed 003 eq. Pi_1), so a hovering vehicle feels F. Flights run on
:func:`companion.experiments.runner.run_flights` (``--jobs``, ``--scheduler``) through the table bench's
:func:`~companion.experiments.tube_mpc_003.bench_tube.fly_run`; results and a Markdown table go to ``--report``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from companion.controllers.base import ControllerConfigError
from companion.experiments.digest import results_digest
from companion.experiments.report import write_results
from companion.experiments.runner import CampaignError, add_campaign_arguments, describe_executor, run_flights
from companion.experiments.scenario_config import Scenario, parse_scenario, read_scenario_toml
from companion.experiments.tube_mpc_003.bench_tube import campaign_cpu_s, check_controllers, fly_run, measure
from companion.experiments.tube_mpc_003.bench_tube_stats import comparisons, confidence
from companion.experiments.tube_mpc_003.bench_tube_wind_bound import airframe_wind_limits
from companion.experiments.tuning_config import check_held_out, tuning_summary
from companion.experiments.validate import ScenarioError, as_int, as_number, as_string, check_keys
from companion.runtime.mission_config import MissionError

DEFAULT_SCENARIO = "tube_mpc_paper_wind"
_SWEEP_KEYS = {"forces_n", "onset_s", "ramp_s", "ramp_steps", "off_s", "axis"}


@dataclass(frozen=True, slots=True)
class WindSweep:
    """The ``[wind_sweep]`` table (module docstring)."""

    forces_n: tuple[float, ...]
    onset_s: float
    ramp_s: float
    ramp_steps: int
    off_s: float
    axis: str

    def events(self, speed_m_s: float) -> list[dict[str, Any]]:
        """The mission's ``[[event]]`` list for one wind speed: the ramp's steps, then the wind off."""
        param = f"SIM_WIND_{self.axis}"
        dt = self.ramp_s / self.ramp_steps
        out = [
            {"time_s": self.onset_s + i * dt, "param": param, "value": speed_m_s * (i + 1) / self.ramp_steps}
            for i in range(self.ramp_steps)
        ]
        return [*out, {"time_s": self.off_s, "param": param, "value": 0.0}]


def parse_sweep(source: str, table: Any) -> WindSweep:
    """Validate ``[wind_sweep]``; every mistake is a :class:`ScenarioError` naming the key."""
    check_keys(source, "wind_sweep", table, _SWEEP_KEYS)
    forces = table.get("forces_n")
    if not isinstance(forces, list) or not forces:
        raise ScenarioError(f"{source}: wind_sweep.forces_n must be a non-empty list of forces in N")
    values = tuple(as_number(source, "wind_sweep.forces_n", f, positive=True) for f in forces)
    onset = as_number(source, "wind_sweep.onset_s", table.get("onset_s"), positive=True)
    ramp = as_number(source, "wind_sweep.ramp_s", table.get("ramp_s", 0.0))
    off = as_number(source, "wind_sweep.off_s", table.get("off_s"))
    axis = as_string(source, "wind_sweep.axis", table.get("axis", "N"))
    if axis not in ("N", "E"):
        raise ScenarioError(f"{source}: wind_sweep.axis must be 'N' or 'E', got {axis!r}")
    if ramp < 0.0 or off <= onset + ramp:
        raise ScenarioError(f"{source}: wind_sweep needs ramp_s >= 0 and off_s after onset_s + ramp_s")
    steps = as_int(source, "wind_sweep.ramp_steps", table.get("ramp_steps", 1), minimum=1)
    return WindSweep(values, onset, ramp, steps, off, axis)


def load_sweep(name_or_path: str) -> tuple[Scenario, WindSweep, dict[str, Any], str]:
    """The scenario (its own events), its sweep, the raw tables without ``[wind_sweep]`` and the file."""
    data, source = read_scenario_toml(name_or_path)
    if "wind_sweep" not in data:
        raise ScenarioError(f"{source}: a wind-sweep scenario needs a [wind_sweep] table")
    sweep = parse_sweep(source, data["wind_sweep"])
    rest = {k: v for k, v in data.items() if k != "wind_sweep"}
    return parse_scenario(rest, source), sweep, rest, source


def at_force(name_or_path: str, force_n: float) -> tuple[Scenario, float]:
    """The scenario with the sweep's events for ``force_n`` and the wind speed (m/s) that gives that force."""
    scenario, sweep, rest, source = load_sweep(name_or_path)
    drag = airframe_wind_limits(scenario.airframe, sweep.axis).drag_n_s_m
    speed = force_n / drag
    return parse_scenario({**rest, "event": sweep.events(speed)}, source), speed


def _flight(
    source: str, force_n: float, label: str, seed: int, report: Callable[[float], None]
) -> tuple[str, int, float, dict[str, float]]:
    scenario, _ = at_force(source, force_n)
    run = fly_run(scenario, label, seed, report)
    return label, seed, force_n, {**measure(scenario, run), "error": math.nan if run.error is None else 1.0}


def summarise(
    scenario: Scenario, sweep: WindSweep, speeds: Mapping[float, float], flown: Sequence[tuple[Any, ...]]
) -> dict[str, Any]:
    """Per controller and force: the per-seed max wind errors, mean ± CI; per force the paired tests."""
    labels = list(dict.fromkeys(label for label, *_ in flown))
    forces: list[dict[str, Any]] = []
    for force in sweep.forces_n:
        rows: dict[str, dict[str, Any]] = {
            label: {"per_seed": [dict(m, seed=float(s)) for lb, s, f, m in flown if lb == label and f == force]}
            for label in labels
        }
        for row in rows.values():
            row["ci"] = confidence(row["per_seed"], ("max_wind_error_m", "rmse_m"))
        goal = scenario.goals.controller or labels[0]
        found = comparisons(rows, goal, (), metrics=("max_wind_error_m",))
        forces.append({"force_n": force, "wind_m_s": speeds[force], "results": rows, "comparisons": found})
    return {
        "scenario": scenario.name,
        "source": scenario.source,
        "paper_source": scenario.paper_source,
        "paper": {label: dict(p.values) for label, p in scenario.paper.items()},
        "sweep": {"forces_n": list(sweep.forces_n), "onset_s": sweep.onset_s, "ramp_s": sweep.ramp_s,
                  "ramp_steps": sweep.ramp_steps, "off_s": sweep.off_s, "axis": sweep.axis},
        "controllers": labels,
        "gains": {label: scenario.gains.get(label, "not tuned") for label in labels},
        "seeds": sorted({s for _, s, *_ in flown}),
        "forces": forces,
    }  # fmt: skip


def format_markdown(summary: Mapping[str, Any]) -> str:
    """Rows: controllers; columns: forces; cells: max wind error mean ± CI (m); then the paired tests."""
    forces = summary["forces"]
    head = ["controller"] + [f"{f['force_n']:g} N ({f['wind_m_s']:.2f} m/s)" for f in forces] + ["paper"]
    lines = [
        f"# {summary['scenario']}: max wind error [m] against wind force",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for label in summary["controllers"]:
        cells = []
        for f in forces:
            ci = f["results"][label]["ci"]["max_wind_error_m"]
            mean, half = ci["mean"], ci["half_width"]
            cells.append(
                "n/a" if not math.isfinite(mean) else f"{mean:.3f}" + (f" ± {half:.3f}" if math.isfinite(half) else "")
            )
        paper = summary["paper"].get(label, {}).get("max_wind_error_m")
        lines.append("| " + " | ".join([label, *cells, "-" if paper is None else f"{paper:g}"]) + " |")
    sw = summary["sweep"]
    lines += [
        "",
        f"mean ± 95 % CI half-width (Student t) over {len(summary['seeds'])} seeds {summary['seeds']}; wind along "
        f"{sw['axis']}, force / K1, ramped in {sw['ramp_steps']} steps over {sw['ramp_s']:g} s from "
        f"{sw['onset_s']:g} s, off at {sw['off_s']:g} s; every force is [chosen] (the paper's simulation wind has "
        f"no magnitude). Paper: {summary['paper_source']}.",
        "",
        "gains: " + "; ".join(f"{k} {v}" for k, v in summary.get("gains", {}).items()),
        "",
    ]
    for f in forces:
        parts = [f"{c['a']} vs {c['b']}: {c['verdict']} (p {c['p_value']:.3g})" for c in f["comparisons"]]
        lines.append(f"- {f['force_n']:g} N, paired test: " + "; ".join(parts))
    return "\n".join(lines) + "\n"


def run(
    scenario_name: str = DEFAULT_SCENARIO,
    *,
    seeds: int | None = None,
    report: Path | None = None,
    jobs: int | None = None,
    scheduler: str | None = None,
    controllers: Sequence[str] | None = None,
    progress: bool | None = None,
) -> dict[str, Any]:
    """Fly the sweep, print and write its table; returns the summary (checked before anything flies)."""
    scenario, sweep, _, source = load_sweep(scenario_name)
    labels = list(controllers) if controllers else [c.label for c in scenario.controllers]
    check_controllers(scenario, labels)
    check_held_out(source, scenario.tuning, scenario.seed_values(seeds))  # rule 2: held-out seeds only
    speeds = {f: at_force(source, f)[1] for f in sweep.forces_n}
    tasks = [(source, f, label, s) for f in sweep.forces_n for s in scenario.seed_values(seeds) for label in labels]
    wall0, cpu0 = time.perf_counter(), campaign_cpu_s()
    names = [f"{f:g} N {label} seed {s}" for _, f, label, s in tasks]
    flown = run_flights(_flight, tasks, names, jobs=jobs, scheduler=scheduler, progress=progress)
    wall = time.perf_counter() - wall0
    summary = summarise(scenario, sweep, speeds, flown)
    summary["wall_time_s"], summary["executor"] = wall, describe_executor(jobs, scheduler)
    summary["flights"], summary["cpu_time_s"] = len(tasks), campaign_cpu_s() - cpu0
    n = len(scenario.seed_values(seeds))
    summary["command"] = "companion bench tube_mpc_wind" + f" --seeds {n}" + (f" --jobs {jobs}" if jobs else "")
    summary["results_digest"] = results_digest(flown)
    summary["tuning"] = tuning_summary(scenario.tuning, source)
    md = format_markdown(summary)
    print(md)
    if report is not None:
        write_results(report, summary, md)
        print(f"report: {report} (results.json, results.md)")
    print(f"wall time {wall:.1f} s for {len(tasks)} flights ({summary['executor']}), {len(tasks) / wall:.3f} flights/s")
    print(f"results digest (all but the timings): {summary['results_digest']}")
    return summary


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m companion.experiments.tube_mpc_003.bench_tube_wind_sweep [SCENARIO] [--seeds N] [--jobs J] ...``."""
    p = argparse.ArgumentParser(prog="companion.experiments.tube_mpc_003.bench_tube_wind_sweep",
                                description=__doc__.splitlines()[0])  # fmt: skip
    p.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO, help="name in configs/scenarios or a path")
    p.add_argument("--seeds", type=int, default=None, help="seeds per force and controller (default: the scenario's)")
    p.add_argument("--report", type=Path, default=Path("runs/bench_tube_mpc_wind"), help="output folder")
    p.add_argument("--controllers", default=None, help="comma-separated labels (default: all of the scenario)")
    p.add_argument("--no-progress", action="store_true")
    add_campaign_arguments(p)
    args = p.parse_args(list(argv) if argv is not None else None)
    labels = [x for x in args.controllers.split(",") if x] if args.controllers else None
    try:
        run(args.scenario, seeds=args.seeds, report=args.report, jobs=args.jobs, scheduler=args.scheduler,
            controllers=labels, progress=False if args.no_progress else None)  # fmt: skip
    except (MissionError, ControllerConfigError, CampaignError, KeyError, ValueError) as exc:
        message = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"{p.prog}: error: {message}", file=sys.stderr)
        return 2
    return 0


__all__ = ["DEFAULT_SCENARIO", "WindSweep", "at_force", "format_markdown", "load_sweep", "main", "parse_sweep", "run"]


if __name__ == "__main__":
    raise SystemExit(main())
