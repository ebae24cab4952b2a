"""The README's seed 004 part 2 tables are the ones generated from the committed ``companion bench ftmpc_paper`` run.

``configs/results/bench_ftmpc_paper/results.json`` is a real run; ``companion.experiments.ftmpc_004.ftmpc_readme``
renders the README block from it. These tests fail when the README, results.md and results.json disagree
(regenerate with ``python -m companion.experiments.ftmpc_004.ftmpc_readme``), and check that the check can fail.
"""

from __future__ import annotations

import json
from pathlib import Path

from companion.experiments.ftmpc_004 import ftmpc_readme as fr
from companion.experiments.ftmpc_004.bench_ftmpc_report import markdown


def test_the_readme_block_matches_the_committed_result_file() -> None:
    results = json.loads(fr.RESULTS.read_text())
    assert fr.main(["--check"]) == 0, "run python -m companion.experiments.ftmpc_004.ftmpc_readme"
    assert (fr.RESULTS.parent / "results.md").read_text() == markdown(results)  # the Markdown is the same run


def test_the_committed_run_meets_what_issue_19_asks_of_it() -> None:
    r = json.loads(fr.RESULTS.read_text())
    assert r["command"].startswith("companion bench ftmpc_paper")
    s1 = r["scenario1"]
    assert s1["plain_mpc"]["seeds"] >= 10 and r["mhe_draws"]["draws"] >= 20
    assert all(not v["errors"] for s in ("scenario1", "scenario2") for v in r[s].values())
    assert s1["ft_mpc_mhe"]["reduction_vs_plain"]["mean"] - s1["ft_mpc_mhe"]["reduction_vs_plain"]["ci95"] >= 0.5
    assert r["mhe_draws"]["all_converged"] and r["mhe_draws"]["convergence_s_max"] <= 1.0  # the stated time: 1 s
    assert (fr.RESULTS.parent / "scenario1_errors_alpha.png").is_file()


def test_check_fails_when_a_figure_changes(tmp_path: Path) -> None:
    results = json.loads(fr.RESULTS.read_text())
    results["scenario1"]["plain_mpc"]["steady_position_error_m"]["mean"] += 1.0
    changed = tmp_path / "results.json"
    changed.write_text(json.dumps(results))
    readme = tmp_path / "README.md"
    readme.write_text(fr.README.read_text())
    assert fr.main(["--check", "--results", str(changed), "--readme", str(readme)]) == 1
    assert fr.main(["--results", str(changed), "--readme", str(readme)]) == 0
    assert fr.main(["--check", "--results", str(changed), "--readme", str(readme)]) == 0
    readme.write_text("no markers")
    assert fr.main(["--check", "--results", str(changed), "--readme", str(readme)]) == 2
