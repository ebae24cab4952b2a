"""The README's seed 003 tables are the ones generated from the committed bench result files (rule 6).

``configs/results/bench_tube_mpc_paper/results.json`` and ``.../bench_tube_mpc_flight/results.json`` are real runs of
``companion bench tube_mpc_paper`` / ``tube_mpc_flight``; ``companion.experiments.tube_mpc_003.bench_tube_readme``
renders the README block from them. These tests fail when the README and the files disagree (regenerate with
``python -m companion.experiments.tube_mpc_003.bench_tube_readme``), and check that the generator really compares.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from companion.experiments.tube_mpc_003 import bench_tube_readme as br


def test_the_readme_tables_match_the_committed_result_files() -> None:
    readme = br.README.read_text()
    assert br.BEGIN in readme and br.END in readme, "README has no generated seed 003 tables"
    assert br.replace_block(readme, br.block(br.load())) == readme, (
        "README's seed 003 tables seed 003 block differs from its result files*: "
        "run python -m companion.experiments.tube_mpc_003.bench_tube_readme"
    )
    assert br.main(["--check"]) == 0


def test_the_committed_result_files_are_whole_runs_of_their_command() -> None:
    found = br.load()
    paper, flight = found["paper"], found["flight"]
    assert paper is not None and flight is not None
    for summary, bench in ((paper, "tube_mpc_paper"), (flight, "tube_mpc_flight")):
        n = len(summary["seeds"])
        assert summary["command"].startswith(f"companion bench {bench} --seeds {n}")
        assert all(r["ci"]["rmse_m"]["n"] == n for r in summary["results"].values())
        if n < br.MIN_SEEDS:  # a short run says so where the table is
            assert f"**{n} seeds, fewer than the 20 of rule 3**" in br.block(found)
    assert paper["step"]["seeds"] == paper["seeds"] and paper["step_scenario"] == "tube_mpc_paper_step"
    assert paper["controllers"] == ["tube_mpc", "mpc", "lqr", "lqr_ff", "pid", "px4"]
    assert flight["controllers"] == ["tube_mpc", "mpc", "px4"]
    for name in ("bench_tube_mpc_paper", "bench_tube_mpc_flight"):
        md = (br.RESULTS / name / "results.md").read_text()
        assert json.loads((br.RESULTS / name / "results.json").read_text())["scenario"] in md  # the same run


def test_check_fails_when_a_figure_changes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                           capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    readme = tmp_path / "README.md"
    shutil.copy(br.README, readme)
    results = json.loads(br.FILES["paper"].read_text())
    results["results"]["tube_mpc"]["ci"]["rmse_m"]["mean"] += 0.5  # a figure moves, the README does not
    changed = tmp_path / "results.json"
    changed.write_text(json.dumps(results))
    monkeypatch.setitem(br.FILES, "paper", changed)
    assert br.main(["--check", "--readme", str(readme)]) == 1
    assert "seed 003 block differs from its result files" in capsys.readouterr().err
    assert br.main(["--readme", str(readme)]) == 0 and br.main(["--check", "--readme", str(readme)]) == 0
    readme.write_text("no markers here\n")
    assert br.main(["--check", "--readme", str(readme)]) == 2
