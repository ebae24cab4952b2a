"""``companion tune tube_mpc_paper`` / ``tube_mpc_flight``: rule 2's tuning of seed 003's rows, on training seeds.

The free gains, boxes, budget and training seeds are the scenario's ``[scenario.tuning]``
(``configs/scenarios/tube_mpc_paper.toml``; :mod:`companion.experiments.tuning_config`); the procedure is the
experiments layer's (:mod:`companion.experiments.tuning`, flown by :mod:`companion.experiments.tuning_run`), the same
for every controller. One evaluation flies the table's mission (seed 003 sec. 4.2 reference, [chosen] wind) once per
training seed, exactly as ``companion bench tube_mpc_paper`` flies it (:func:`~companion.experiments.tube_mpc_003.
bench_tube.fly_run`), and scores the table's headline metric: the tracking RMSE over ``rmse_window_s``, our
[reading] of the paper's criterion (its sec. 4.2 compares the controllers by that RMSE), with penalties for box
violations before the wind and for failed flights. The tuned gains and the whole record go to
``configs/tuning/tube_mpc_paper.json``, which the bench reads (held-out seeds 1..20). The real-flight table
(``tube_mpc_flight.toml``, the ZY-X150-like airframe) declares its own ``[scenario.tuning]`` with the same
procedure, budget and training seeds: ``companion tune tube_mpc_flight`` writes ``configs/tuning/tube_mpc_flight.json``.

``companion tune {tube_mpc_paper|tube_mpc_flight|SCENARIO.toml} [--jobs N] [--scheduler ADDRESS] [--out FILE]``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from companion.experiments.runner import CampaignError, add_campaign_arguments
from companion.experiments.scenario_config import load_scenario
from companion.experiments.tube_mpc_003.bench_tube import fly_run, measure
from companion.experiments.tuning_run import summary_lines, tune_scenario, write_record
from companion.runtime.mission_config import MissionError

DEFAULT_SCENARIO = "tube_mpc_paper"


def fly_candidate(
    source: str, label: str, overrides: Mapping[str, Any], seed: int, report: Callable[[float], None]
) -> dict[str, float]:
    """One training flight of controller ``label`` with candidate ``overrides`` (over the hand-set scenario)."""
    scenario = load_scenario(source, tuned=False)
    controllers = tuple(replace(c, overrides=dict(overrides)) if c.label == label else c for c in scenario.controllers)
    scenario = replace(scenario, controllers=controllers)
    run = fly_run(scenario, label, seed, report)
    return measure(scenario, run)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the tuning, write the record, print the hand -> tuned summary."""
    p = argparse.ArgumentParser(prog="companion tune", description=__doc__.splitlines()[0])
    p.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO, help="scenario name or path with [scenario.tuning]")
    p.add_argument("--out", type=Path, default=None, help="record file (default: the scenario's tuning.record)")
    p.add_argument("--no-progress", action="store_true")
    add_campaign_arguments(p)
    args = p.parse_args(list(argv) if argv is not None else None)
    command = f"companion tune {args.scenario}" + (f" --jobs {args.jobs}" if args.jobs else "")
    command += f" --scheduler {args.scheduler}" if args.scheduler else ""
    try:
        scenario = load_scenario(args.scenario, tuned=False)
        record = tune_scenario(args.scenario, fly_candidate, jobs=args.jobs, scheduler=args.scheduler,
                               progress=False if args.no_progress else None, command=command)  # fmt: skip
    except (MissionError, CampaignError) as exc:
        print(f"companion tune {args.scenario}: error: {exc}", file=sys.stderr)
        return 2
    assert scenario.tuning is not None  # tune_scenario refuses a scenario without one
    out = args.out or scenario.tuning.record_path()
    write_record(out, record)
    print("\n".join(summary_lines(record)))
    print(
        f"{record['flights']} flights in {record['wall_time_s']:.1f} s wall, {record['cpu_time_s']:.1f} s CPU "
        f"({record['executor']}); digest {record['results_digest']}; record: {out}"
    )
    return 0


__all__ = ["DEFAULT_SCENARIO", "fly_candidate", "main"]


if __name__ == "__main__":
    raise SystemExit(main())
