"""The README's seed 001 block is the one generated from the committed ``companion bench pild_paper`` run.

``configs/results/bench_pild_paper/results.json`` is a real run; ``companion.benches.pild_readme`` renders the
README block from it. These tests fail when the README and the file disagree (regenerate with
``python -m companion.benches.pild_readme``), and check that the generator really compares.
"""

from __future__ import annotations

import json
from pathlib import Path

from companion.benches import pild_readme as pr


def test_the_readme_block_matches_the_committed_result_file() -> None:
    results = json.loads(pr.RESULTS.read_text())
    readme = pr.README.read_text()
    assert pr.BEGIN in readme and pr.END in readme, "README has no generated seed 001 block"
    assert pr.main(["--check"]) == 0, "README's seed 001 block differs: run python -m companion.benches.pild_readme"
    assert results["command"].startswith("companion bench pild_paper")
    assert len(results["seed_values"]) >= 10 and set(results["scenarios"]) == {
        "pild_steps", "pild_square", "pild_helix", "pild_circle_gust"
    }  # fmt: skip


def test_check_fails_when_a_figure_changes(tmp_path: Path) -> None:
    results = json.loads(pr.RESULTS.read_text())
    readme = tmp_path / "README.md"
    readme.write_text("intro\n" + pr.block(results) + "\noutro\n")
    changed = tmp_path / "results.json"
    row = next(r for r in results["scenarios"]["pild_steps"]["rows"] if r["metric"] == "overshoot_percent")
    row["mean"] += 1.0
    changed.write_text(json.dumps(results))
    assert pr.main(["--check", "--readme", str(readme), "--results", str(pr.RESULTS)]) == 0
    assert pr.main(["--check", "--readme", str(readme), "--results", str(changed)]) == 1
