"""The README's LBMPC tables are the ones generated from the committed ``companion bench lbmpc`` result files.

``configs/results/bench_lbmpc/`` is a real 20-seed run; ``companion.experiments.lbmpc_002.lbmpc_readme`` renders the
README block from it (through :mod:`companion.experiments.readme_block`). These tests fail when the README and
those files disagree (regenerate with ``python -m companion.experiments.lbmpc_002.lbmpc_readme``), and check that
the generator really compares.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from companion.experiments.lbmpc_002 import lbmpc_readme as lr
from companion.reports import readme_block


def test_the_readme_block_matches_the_committed_result_files() -> None:
    body = lr.block(*lr.load_tables(lr.RESULTS))
    readme = lr.README.read_text()
    assert readme_block.replace_named_block(readme, lr.NAME, lr.COMMAND, body) == readme, (
        "README's LBMPC tables differ from configs/results/bench_lbmpc/: "
        "run python -m companion.experiments.lbmpc_002.lbmpc_readme"
    )
    assert lr.main(["--check"]) == 0


def test_the_committed_result_files_are_a_full_run() -> None:
    run, tables = lr.load_tables(lr.RESULTS)
    assert run["command"].startswith("companion bench lbmpc") and run["wall_time_s"] > 0
    assert set(tables) == set(lr.ORDER)
    for name in ("ground_effect", "step_response", "mislearning"):
        assert len(tables[name]["seeds"]) >= 20, name  # issue 13: >= 20 seeds per table
    ball = tables["ball_catching"]
    assert len(ball["test_seeds"]) >= 20 and ball["tuning_seed"] not in ball["test_seeds"]
    md = (lr.RESULTS / "step_response" / "results.md").read_text()
    assert md == lr.bench_lbmpc_seeds.markdown(tables["step_response"])  # the Markdown and the JSON are one run


def test_check_fails_when_a_figure_changes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    results = tmp_path / "results"
    shutil.copytree(lr.RESULTS, results)
    readme = tmp_path / "README.md"
    readme.write_text(lr.README.read_text())
    path = results / "ball_catching" / "results.json"
    data = json.loads(path.read_text())
    data["table"]["catches"] -= 1
    path.write_text(json.dumps(data))
    args = ["--results", str(results), "--readme", str(readme)]
    assert lr.main(["--check", *args]) == 1
    assert "differs" in capsys.readouterr().err
    assert lr.main(args) == 0  # regenerate
    assert f"({data['table']['catches']}/{data['table']['throws']})" in readme.read_text()
    assert lr.main(["--check", *args]) == 0


def test_a_readme_without_markers_is_a_named_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    readme = tmp_path / "README.md"
    readme.write_text("# no tables here\n")
    assert lr.main(["--check", "--readme", str(readme)]) == 2
    assert "no lbmpc-tables block markers" in capsys.readouterr().err


def test_replace_block_keeps_the_text_around_it() -> None:
    begin, end = readme_block.markers("x", "make x")
    text = f"before\n{begin}\nold\n{end}\nafter\n"
    assert readme_block.replace_named_block(text, "x", "make x", "new") == f"before\n{begin}\n\nnew\n\n{end}\nafter\n"
    with pytest.raises(ValueError, match="no y block markers"):
        readme_block.replace_named_block(text, "y", "make y", "new")
