"""companion.experiments.runner: results in task order, in process and in forked workers, progress reported."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from companion.experiments.runner import ProgressBar, run_flights


def _square(x: int, offset: int, report: Callable[[float], None]) -> int:
    report(0.5)
    return x * x + offset


def _fail(x: int, report: Callable[[float], None]) -> int:
    raise RuntimeError(f"flight {x} failed")


@pytest.mark.parametrize("jobs", [1, 2])
def test_results_come_back_in_task_order(jobs: int) -> None:
    tasks = [(x, 1) for x in (5, 1, 4, 2, 3)]
    out = run_flights(_square, tasks, [f"t{x}" for x, _ in tasks], jobs=jobs, progress=False)
    assert out == [26, 2, 17, 5, 10]


def test_a_failed_flight_raises_its_error() -> None:
    with pytest.raises(RuntimeError, match=r"flight [12] failed"):
        run_flights(_fail, [(1,), (2,)], ["a", "b"], jobs=2, progress=False)


def test_names_must_match_tasks() -> None:
    with pytest.raises(ValueError, match="2 tasks but 1 names"):
        run_flights(_fail, [(1,), (2,)], ["a"], jobs=1)


def test_the_progress_line(capsys: pytest.CaptureFixture[str]) -> None:
    bar = ProgressBar(["a", "b"], enabled=True)
    bar.fractions[0] = 0.5
    bar.draw("a")
    note = bar.finish(1)
    bar.draw(note)
    bar.close()
    err = capsys.readouterr().err
    assert " 25.0%  0/2 flights  a" in err and " 75.0%  1/2 flights  b done" in err and err.endswith("\n")
