"""The README's seed 000 table is the one generated from the committed ``companion bench tcmpc_paper`` run."""

from __future__ import annotations

import json
from pathlib import Path

from companion.experiments.tcmpc_000 import tcmpc_readme as tr
from companion.reports.readme_block import replace_block


def test_the_readme_table_matches_the_committed_result_file() -> None:
    results = json.loads(tr.RESULTS.read_text())
    readme = tr.README.read_text()
    assert tr.BEGIN in readme and tr.END in readme, "README has no generated seed 000 table"
    assert replace_block(readme, tr.table(results), tr.BEGIN, tr.END, "seed 000") == readme, (
        "README's seed 000 table differs from configs/results/bench_tcmpc_paper/results.json: "
        "run python -m companion.experiments.tcmpc_000.tcmpc_readme"
    )
    assert tr.main(["--check"]) == 0


def test_the_committed_run_is_the_acceptance_run() -> None:
    results = json.loads(tr.RESULTS.read_text())
    assert results["seeds"] >= 10 and not results["errors"]
    names = [s["scenario"] for s in results["scenarios"]]
    assert names == ["tcmpc_sim_calm", "tcmpc_sim_wind", "tcmpc_rig_pulse", "tcmpc_rig_wind", "tcmpc_rig_sine"]
    for s in results["scenarios"]:  # issue 16: the TCMPC keeps eq 12's U and Delta U bounds in every scenario
        v = s["metrics"]["tcmpc"]["violations_total"]
        assert v["u_violations"] == 0 and v["du_violations"] == 0, s["scenario"]
    assert all(Path(tr.RESULTS.parent, Path(f).name).is_file() for f in results["figures"])


def test_check_fails_when_a_figure_changes(tmp_path: Path) -> None:
    results = json.loads(tr.RESULTS.read_text())
    results["scenarios"][0]["metrics"]["tcmpc"]["attitude_rms_deg"]["mean"] += 1.0
    changed = tmp_path / "results.json"
    changed.write_text(json.dumps(results))
    assert tr.main(["--check", "--results", str(changed)]) == 1
