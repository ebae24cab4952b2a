"""GA tuning on ITAE (seed 001, eq. 30-31): the GA, the objective, the config it writes and main(argv)."""

from __future__ import annotations

from pathlib import Path

import pytest

from companion.controllers.fractional.config import load_pild_config
from companion.controllers.fractional.ga import run_ga
from companion.controllers.fractional.pild import PAPER_TABLE2
from companion.controllers.fractional.plant_model import paper_loops
from companion.controllers.fractional.tuning import (
    PENALTY,
    ItaeObjective,
    gene_coding,
    genes_upper,
    initial_population,
    main,
    tune_all,
    tuned_config,
)


def _shifted_sphere(genes: list[float]) -> float:
    return sum((g - c) ** 2 for g, c in zip(genes, (0.3, 0.7, 0.1), strict=True))


def test_ga_finds_a_known_minimum_inside_the_box() -> None:
    upper = (1.0, 1.0, 1.0)
    result = run_ga(_shifted_sphere, [0.0] * 3, upper, initial_population(upper, 30, 3), 40, seed=3)
    assert result.fitness < 1e-4
    assert all(0.0 <= g <= u for g, u in zip(result.best, upper, strict=True))
    assert list(result.history) == sorted(result.history, reverse=True)  # elitism: never worse


def test_ga_is_reproducible_for_a_seed() -> None:
    upper = (1.0, 1.0, 1.0)
    a = run_ga(_shifted_sphere, [0.0] * 3, upper, initial_population(upper, 10, 5), 5, seed=5)
    b = run_ga(_shifted_sphere, [0.0] * 3, upper, initial_population(upper, 10, 5), 5, seed=5)
    assert a == b


def test_ga_refuses_bad_bounds() -> None:
    with pytest.raises(ValueError, match="lower < upper"):
        run_ga(_shifted_sphere, [0.0, 1.0, 0.0], [1.0, 1.0, 1.0], [[0.5] * 3] * 4, 2, seed=1)


def test_objective_scores_table2_and_penalises_an_unstable_point() -> None:
    objective = ItaeObjective("pild", paper_loops()["x"], 10.0)
    g = PAPER_TABLE2["x"]
    assert 0.0 < objective([g.kp, g.ki, g.lam, g.t_df]) < 1.0
    assert objective([33.0, 30.0, 0.5, 0.05]) == PENALTY


def test_initial_population_is_inside_the_table1_box() -> None:
    upper = genes_upper("pild", "z")
    assert upper == pytest.approx((27.8, 29.595, 0.5, 1.39))
    population = initial_population(upper, 50, 1)
    assert all(0.0 <= v <= u for genes in population for v, u in zip(genes, upper, strict=True))


def test_tuning_improves_on_its_start_and_writes_a_config(tmp_path: Path) -> None:
    runs = tune_all(
        paper_loops(),
        ("pild", "pd"),
        ("z",),
        population=8,
        generations=3,
        seed=2,
        workers=2,
        progress=lambda _line: None,
    )
    for run in runs:
        coding = gene_coding(run.kind, "z")
        lower, upper = coding.bounds()
        start = ItaeObjective(run.kind, paper_loops()["z"], 10.0, coding=coding)
        first = min(start(g) for g in initial_population(upper, 8, 2, lower))
        assert run.result.fitness <= first
        assert run.result.evaluations >= 8
        assert all(0.0 <= g <= u for g, u in zip(run.result.best, genes_upper(run.kind, "z"), strict=True))
    config = tuned_config(runs)
    assert set(config.pild) == set(PAPER_TABLE2) and set(config.baselines) == {"pd"}
    assert config.pild["x"] == PAPER_TABLE2["x"]  # untuned loops keep Table 2


def test_main_writes_a_loadable_config(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "tuned.toml"
    code = main(["--out", str(out), "--population", "6", "--generations", "1", "--workers", "1", "--kinds", "pid"])
    assert code == 0
    config = load_pild_config(out)
    assert set(config.baselines["pid"]) == {"x", "y", "z", "roll", "pitch", "yaw"}
    text = capsys.readouterr().out
    assert "GA wall time" in text and "Table 3" in text


@pytest.mark.parametrize("argv", [["--kinds", "lqr"], ["--population", "2"], ["--workers", "0"]])
def test_main_refuses_bad_arguments(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    assert "error:" in capsys.readouterr().err


def test_log_coding_spans_the_box_and_decodes_the_floor_to_zero() -> None:
    coding = gene_coding("pild", "x")
    lower, upper = coding.bounds()
    assert coding.log_genes == (True, True, False, True)  # lambda stays linear
    assert coding.decode(upper) == pytest.approx(list(genes_upper("pild", "x")))
    assert coding.decode(lower) == [0.0, 0.0, 0.0, 0.0]
    mid = coding.decode([0.0, -1.0, 0.25, -2.0])
    assert mid == pytest.approx([1.0, 0.1, 0.25, 0.01])
    assert gene_coding("pid", "z", "linear").bounds() == ([0.0] * 3, list(genes_upper("pid", "z")))
    with pytest.raises(ValueError, match="coding"):
        gene_coding("pid", "z", "cubic")


def test_log_coded_objective_matches_the_gains() -> None:
    coding = gene_coding("pd_y", "z")
    plain = ItaeObjective("pd_y", paper_loops()["z"], 10.0)
    coded = ItaeObjective("pd_y", paper_loops()["z"], 10.0, coding=coding)
    assert coded([0.5, -0.2]) == pytest.approx(plain([10.0**0.5, 10.0**-0.2]))
