"""The README's seed 002 (LBMPC) tables, generated from the committed results of ``companion bench lbmpc``.

``configs/results/bench_lbmpc/`` holds one ``<scenario>/results.json`` per scenario (the ``table`` that
:mod:`~companion.experiments.lbmpc_002.bench_lbmpc_seeds` / :mod:`~companion.experiments.lbmpc_002.ball_campaign`
made over the seeds, without the per-seed detail) and ``run.json`` (the command, its wall time, the machine's load).
The Markdown is rendered from those tables by the bench's own formatters, so the README, the run folder's
``results.md`` and the JSON cannot drift apart::

    python -m companion.experiments.lbmpc_002.lbmpc_readme --from-run runs/bench_lbmpc   # import a run, rewrite
    python -m companion.experiments.lbmpc_002.lbmpc_readme                               # rewrite the README block
    python -m companion.experiments.lbmpc_002.lbmpc_readme --check                       # exit 1 if it disagrees

``tests/companion/experiments/lbmpc_002/test_lbmpc_readme.py`` fails when the README block is not the one made
from the committed files. The block's markers and writing: :mod:`companion.reports.readme_block`.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from companion.experiments.lbmpc_002 import ball_campaign, bench_lbmpc_seeds
from companion.reports import readme_block
from companion.reports.report import json_safe

ROOT = Path(__file__).resolve().parents[3]
RESULTS = ROOT / "configs" / "results" / "bench_lbmpc"
README = ROOT / "README.md"
NAME = "lbmpc-tables"
COMMAND = "python -m companion.experiments.lbmpc_002.lbmpc_readme"
ORDER = ("ground_effect", "step_response", "mislearning", "ball_catching")
RUN_JSON = "run.json"


def load_tables(folder: Path) -> tuple[dict[str, Any], dict[str, Mapping[str, Any]]]:
    """``run.json`` and each scenario's table found in ``folder`` (a results folder or a run folder)."""
    run = json.loads((folder / RUN_JSON).read_text())
    tables = {}
    for name in ORDER:
        path = folder / name / "results.json"
        if path.is_file():
            tables[name] = json.loads(path.read_text())["table"]
    if not tables:
        raise ValueError(f"{folder}: no <scenario>/results.json of companion bench lbmpc")
    return run, tables


def block(run: Mapping[str, Any], tables: Mapping[str, Mapping[str, Any]]) -> str:
    """The README block body: how it was measured, then every scenario's tables."""
    load = run.get("load_average_1min") or []
    cpu = run.get("cpu_time_s")
    lines = [
        f"Measured with `{run['command']}`: {run['wall_time_s']:.0f} s wall on {run.get('cpus')} cores "
        f"(`--jobs {run.get('jobs')}`; 1-min load average at start / end "
        + " / ".join(f"{x:.1f}" for x in load)
        + ": the machine was shared with other benches"
        + ("" if cpu is None else f"; {cpu:.0f} s of CPU in all the flights' processes")
        + f"); result files `configs/results/bench_lbmpc/` ({run.get('date')}).",
        "",
    ]
    for name in ORDER:
        table = tables.get(name)
        if table is None:
            continue
        text = ball_campaign.markdown(table) if name == "ball_catching" else bench_lbmpc_seeds.markdown(table)
        # The README nests the tables under its seed 002 heading (###): their headings go one level down.
        text = "\n".join("#" + line if line.startswith("### ") else line for line in text.strip("\n").splitlines())
        lines += [text, ""]
    return "\n".join(lines)


def import_run(run_folder: Path, results: Path) -> None:
    """Copy a run folder's tables (not the per-seed detail) and ``run.json`` into ``results``."""
    run, tables = load_tables(run_folder)
    results.mkdir(parents=True, exist_ok=True)
    (results / RUN_JSON).write_text(json.dumps(json_safe(run), indent=1, allow_nan=False) + "\n")
    for name, table in tables.items():
        (results / name).mkdir(exist_ok=True)
        data = json.dumps(json_safe({"table": table}), indent=1, allow_nan=False)
        (results / name / "results.json").write_text(data + "\n")
        body = ball_campaign.markdown(table) if name == "ball_catching" else bench_lbmpc_seeds.markdown(table)
        (results / name / "results.md").write_text(body)


def main(argv: Sequence[str] | None = None) -> int:
    """Rewrite (or with --check, verify) the README's LBMPC block; --from-run imports a run folder first."""
    p = argparse.ArgumentParser(prog=COMMAND, description=__doc__.split("\n")[0])
    p.add_argument("--results", type=Path, default=RESULTS)
    p.add_argument("--readme", type=Path, default=README)
    p.add_argument("--from-run", type=Path, default=None, help="a companion bench lbmpc --report folder to import")
    p.add_argument("--check", action="store_true", help="exit 1 if the README block differs from the result files")
    args = p.parse_args(argv)
    try:
        if args.from_run is not None:
            import_run(args.from_run, args.results)
        body = block(*load_tables(args.results))
    except (OSError, ValueError, KeyError) as exc:
        print(f"lbmpc_readme: {exc}", file=sys.stderr)
        return 2
    return readme_block.sync(args.readme, NAME, COMMAND, body, check=args.check)


__all__ = ["COMMAND", "NAME", "ORDER", "RESULTS", "block", "import_run", "load_tables", "main"]


if __name__ == "__main__":
    raise SystemExit(main())
