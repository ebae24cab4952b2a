"""The README's seed 004 part 1 block is the one generated from the committed ftc_paper result file.

``configs/results/bench_ftc_paper/results.json`` is a real ``companion bench ftc_paper`` run;
``companion.benches.ftc_readme`` renders the FDD acceptance, the chapter's claims and the step times from it.
These tests fail when the README and the file disagree (regenerate with ``python -m companion.benches.ftc_readme``).
"""

from __future__ import annotations

import json
from pathlib import Path

from companion.benches import ftc_readme as fr


def test_the_readme_block_matches_the_committed_result_file() -> None:
    readme = fr.README.read_text()
    assert fr.BEGIN in readme and fr.END in readme, "README has no generated ftc_paper block"
    assert fr.main(["--check"]) == 0


def test_the_committed_file_is_a_full_run_with_its_markdown() -> None:
    results = json.loads(fr.RESULTS.read_text())
    assert results["command"].startswith("companion bench ftc_paper")
    assert len(results["seeds"]) >= 10
    assert results["fdd_trials"]["fault_free_flights"] >= 20
    assert set(results["scenarios"]) == {"gs_pid", "mrac", "smc", "backstepping"}
    assert results["command"] in (fr.RESULTS.parent / "results.md").read_text()


def test_check_fails_when_a_figure_changes(tmp_path: Path) -> None:
    results = json.loads(fr.RESULTS.read_text())
    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{fr.BEGIN}\n{fr.END}\nrest\n")
    changed = tmp_path / "results.json"
    changed.write_text(json.dumps(results))
    assert fr.main(["--results", str(changed), "--readme", str(readme)]) == 0
    assert fr.main(["--results", str(changed), "--readme", str(readme), "--check"]) == 0
    results["fdd_trials"]["isolation_correct"] -= 1
    changed.write_text(json.dumps(results))
    assert fr.main(["--results", str(changed), "--readme", str(readme), "--check"]) == 1
    assert "intro" in readme.read_text() and "rest" in readme.read_text()
