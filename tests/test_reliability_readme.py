"""The README's reliability table is the one generated from the committed bench result file.

``configs/results/bench_reliability/results.json`` is a real ``companion bench reliability`` run;
``companion.benches.reliability_readme`` renders issue 12's acceptance table from it. These tests
fail when the README and that file disagree (edit one, regenerate with
``python -m companion.benches.reliability_readme``), and check that the generator really compares.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from companion.benches import reliability_readme as rr


def test_the_readme_table_matches_the_committed_result_file() -> None:
    results = json.loads(rr.RESULTS.read_text())
    readme = rr.README.read_text()
    assert rr.BEGIN in readme and rr.END in readme, "README has no generated reliability table"
    assert rr.replace_block(readme, rr.table(results)) == readme, (
        "README's reliability table differs from configs/results/bench_reliability/results.json: "
        "run python -m companion.benches.reliability_readme"
    )
    assert rr.main(["--check"]) == 0


def test_the_committed_result_file_is_a_full_run() -> None:
    results = json.loads(rr.RESULTS.read_text())
    assert results["command"].startswith("companion bench reliability")
    fuzzed = results["fuzz"]["inputs_sent"] + results["fuzz_signed"]["inputs_sent"]
    assert fuzzed >= 1_000_000
    assert {"floods", "proxy_flight", "flood_flight", "flood_flight_api", "soak"} <= set(results)
    md = (rr.RESULTS.parent / "results.md").read_text()
    assert results["command"] in md  # the Markdown and the JSON are the same run


def test_check_fails_when_a_figure_changes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    results = json.loads(rr.RESULTS.read_text())
    readme = tmp_path / "README.md"
    readme.write_text(rr.README.read_text())
    changed = tmp_path / "results.json"
    results["totals"]["statustext_max_per_s_per_category"] = 7
    changed.write_text(json.dumps(results))
    assert rr.main(["--check", "--results", str(changed), "--readme", str(readme)]) == 1
    assert "differs" in capsys.readouterr().err
    assert rr.main(["--results", str(changed), "--readme", str(readme)]) == 0  # regenerate
    assert "| STATUSTEXT, max per second in one category | 7 | <= 1 | **no** |" in readme.read_text()
    assert rr.main(["--check", "--results", str(changed), "--readme", str(readme)]) == 0


def test_a_readme_without_markers_is_a_named_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    readme = tmp_path / "README.md"
    readme.write_text("# no table here\n")
    assert rr.main(["--check", "--readme", str(readme)]) == 2
    assert "no reliability table markers" in capsys.readouterr().err


def test_a_flood_below_its_target_rate_is_not_met() -> None:
    results = json.loads(rr.RESULTS.read_text())
    flood = results["floods"]["floods"]["api"]
    flood["achieved"]["rate_per_s"] = 0.5 * flood["target_rate_per_s"]
    rows = {r[0]: r for r in rr.acceptance_rows(results)}
    row = next(r for k, r in rows.items() if k.startswith("API port flood: datagrams/s"))
    assert row[3] == "**no**"
