"""``--jobs`` / ``--scheduler`` (companion/experiments/campaign_options.py): a bad value is a named error and exit 2;
the results digest (companion/experiments/digest.py) ignores the timings only; a call in a forked child
(companion/experiments/forked_call.py) returns its result or raises its error, also from a thread."""

from __future__ import annotations

import dataclasses
import math
import os
import signal
import socket
import threading
from pathlib import Path

import numpy as np
import pytest

from companion.cli import build_parser
from companion.experiments import dask_campaign
from companion.experiments.campaign_options import CampaignError, check_jobs, check_scheduler, default_jobs
from companion.experiments.digest import results_digest, timings_removed
from companion.experiments.forked_call import ForkedCallError, call_in_child
from companion.experiments.lbmpc_002.bench_lbmpc import main as lbmpc_main
from companion.experiments.runner import run_flights
from companion.experiments.tube_mpc_003.bench_tube import main as tube_main


def test_default_jobs_is_the_cores_this_process_may_use() -> None:
    assert default_jobs() == len(os.sched_getaffinity(0))
    assert build_parser().parse_args(["bench", "tube_mpc_paper"]).jobs is None  # None: default_jobs() at run time
    args = build_parser().parse_args(["bench", "tube_mpc_paper", "--jobs", "3", "--scheduler", "tcp://10.0.0.5:8786"])
    assert (args.jobs, args.scheduler) == (3, "tcp://10.0.0.5:8786")


@pytest.mark.parametrize("value", ["0", "-2", "two", "1.5", ""])
def test_a_bad_jobs_value_is_named_and_exits_2(value: str, capsys: pytest.CaptureFixture[str]) -> None:
    for argv, parse in ((["bench", "tube_mpc_paper", "--jobs", value], build_parser().parse_args),
                        (["--jobs", value], tube_main), (["--jobs", value], lbmpc_main)):  # fmt: skip
        with pytest.raises(SystemExit) as exit_info:
            parse(argv)
        assert exit_info.value.code == 2
        err = capsys.readouterr().err
        assert "argument --jobs" in err and ("at least 1" in err or "whole number" in err)


@pytest.mark.parametrize(
    "value", ["foo", "http://host:8786", "tcp://host", "tcp://host:0", "tcp://host:99999", "tcp://:8786", "local2"]
)
def test_a_bad_scheduler_address_is_named_and_exits_2(value: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        build_parser().parse_args(["bench", "lbmpc", "--scheduler", value])
    assert exit_info.value.code == 2
    assert "argument --scheduler" in capsys.readouterr().err
    with pytest.raises(CampaignError, match=r"--scheduler .*expected a Dask scheduler address tcp://HOST:PORT"):
        check_scheduler(value)


def test_good_values_pass_and_bad_ones_raise_in_the_api_too() -> None:
    assert check_jobs(1) == 1 and check_scheduler("local") == "local"
    assert check_scheduler("tcp://127.0.0.1:8786") == "tcp://127.0.0.1:8786"
    assert check_scheduler("tls://[::1]:8786") == "tls://[::1]:8786"
    for bad in (0, -1, True, 2.0):
        with pytest.raises(CampaignError, match="--jobs"):
            check_jobs(bad)  # type: ignore[arg-type]
    with pytest.raises(CampaignError, match="--jobs 0"):
        run_flights(_twice, [(1,)], ["a"], jobs=0)
    with pytest.raises(CampaignError, match="--scheduler 'nope'"):
        run_flights(_twice, [(1,)], ["a"], scheduler="nope")


@pytest.mark.sitl
def test_a_scheduler_that_does_not_answer_is_exit_2_before_anything_flies(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(dask_campaign, "CONNECT_TIMEOUT_S", 2.0)
    with socket.socket() as held:  # bound, never listening: a connection there is refused
        held.bind(("127.0.0.1", 0))
        closed = f"tcp://127.0.0.1:{held.getsockname()[1]}"
        _no_scheduler_at(closed, tmp_path / "r", capsys)


def _no_scheduler_at(closed: str, report: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["--seeds", "1", "--controllers", "px4", "--no-progress", "--report", str(report), "--scheduler", closed]
    assert tube_main(argv) == 2
    err = capsys.readouterr().err
    assert f"--scheduler {closed}: no Dask scheduler answered within 2 s" in err
    assert not report.exists()


def _twice(x: int, report: object = None) -> int:
    return 2 * x


def _raise(message: str) -> None:
    raise KeyError(message)


def _die() -> None:
    os.kill(os.getpid(), signal.SIGKILL)


def test_a_forked_call_returns_its_result_or_raises_its_error_also_from_a_thread() -> None:
    assert call_in_child(_twice, 21) == 42
    assert call_in_child(np.arange, 3).tolist() == [0, 1, 2]
    with pytest.raises(KeyError, match="flight 3"):
        call_in_child(_raise, "flight 3")
    with pytest.raises(ForkedCallError, match=r"_die: the child process ended with signal 9 and no result"):
        call_in_child(_die)
    out: list[int] = []
    thread = threading.Thread(target=lambda: out.append(call_in_child(_twice, 5)))
    thread.start()
    thread.join(timeout=60)
    assert out == [10]


@dataclasses.dataclass
class _Run:
    label: str
    position_ned_m: np.ndarray
    solve_time_s: np.ndarray
    wall_time_s: float
    metrics: dict[str, float]


def _run(**change: object) -> _Run:
    base = _Run("tube", np.array([[0.0, 1.0, math.nan]]), np.array([1e-5]), 3.0, {"rmse_m": 0.1, "solve_p99_us": 9.0})
    return dataclasses.replace(base, **change)  # type: ignore[arg-type]


def test_the_digest_ignores_the_timings_and_nothing_else() -> None:
    ref = results_digest([(_run(), {"rmse_m": 0.1})])
    assert len(ref) == 16
    same = [(_run(solve_time_s=np.array([9.0]), wall_time_s=7.0, metrics={"rmse_m": 0.1, "solve_p99_us": 1.0}),
             {"rmse_m": 0.1})]  # fmt: skip
    assert results_digest(same) == ref  # NaN equals NaN, timings do not count
    assert results_digest([(_run(position_ned_m=np.array([[0.0, 1.0 + 1e-15, math.nan]])), {"rmse_m": 0.1})]) != ref
    assert results_digest([(_run(label="pid"), {"rmse_m": 0.1})]) != ref
    assert results_digest([(_run(), {"rmse_m": 0.2})]) != ref
    assert results_digest([(_run(), {"rmse_m": 0.1})] * 2) != ref
    assert "wall_time_s" not in timings_removed(_run()) and "solve_p99_us" not in timings_removed(_run())["metrics"]
