"""Same seeds, same numbers whatever runs the flights (issue 15): a four-flight campaign of the seed 003 bench
(two seeds x tube MPC and the PX4 baseline, 3 s each) in this process (``jobs=1``), in two local worker processes
(``jobs=2``), on a Dask scheduler and worker started as separate processes on 127.0.0.1 (``dask scheduler`` +
``dask worker``, stopped at the end) and on an embedded local Dask cluster (``scheduler="local"``).
Compared: every result but the timings (companion/experiments/digest.py), value by value and as the digest."""

from __future__ import annotations

import contextlib
import json
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from companion.experiments.digest import timings_removed
from companion.experiments.scenario_config import scenario_path
from companion.experiments.tube_mpc_003.bench_tube import run

FLIGHT_S = 3.0
LABELS = ["tube_mpc", "px4"]
START_TIMEOUT_S = 120.0  # a loaded 2-core machine imports dask slowly


@pytest.fixture(scope="module")
def tiny_scenario(tmp_path_factory: pytest.TempPathFactory) -> Path:
    text = scenario_path("tube_mpc_paper").read_text()
    assert text.count("duration_s = 70.0") == 1
    path = tmp_path_factory.mktemp("campaign") / "tube_mpc_paper_tiny.toml"
    path.write_text(text.replace("duration_s = 70.0", f"duration_s = {FLIGHT_S}"))
    return path


def _free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)


@contextlib.contextmanager
def dask_cluster(folder: Path) -> Iterator[str]:
    """``dask scheduler`` and one ``dask worker`` (2 threads) on 127.0.0.1, as separate processes; its address."""
    address = f"tcp://127.0.0.1:{_free_tcp_port()}"
    info = folder / "scheduler.json"
    port = address.rsplit(":", 1)[1]
    dask = [sys.executable, "-m", "dask"]
    logs = [(folder / "scheduler.log").open("wb"), (folder / "worker.log").open("wb")]
    procs = [subprocess.Popen([*dask, "scheduler", "--host", "127.0.0.1", "--port", port, "--no-dashboard",
                               "--scheduler-file", str(info)], stdout=logs[0], stderr=subprocess.STDOUT)]  # fmt: skip
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while not info.exists() and procs[0].poll() is None and time.monotonic() < deadline:
            with contextlib.suppress(subprocess.TimeoutExpired):  # bounded: until the scheduler writes its file
                procs[0].wait(timeout=0.2)
        assert info.exists(), f"dask scheduler did not start: {(folder / 'scheduler.log').read_text()[-800:]}"
        assert json.loads(info.read_text())["address"] == address
        procs.append(subprocess.Popen([*dask, "worker", address, "--host", "127.0.0.1", "--nworkers", "1",
                                       "--nthreads", "2", "--no-dashboard", "--death-timeout", "60"],
                                      stdout=logs[1], stderr=subprocess.STDOUT))  # fmt: skip
        yield address
    finally:
        for proc in reversed(procs):
            _stop(proc)
        for log in logs:
            log.close()


def _same(a: object, b: object, where: str = "") -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            _same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list | tuple) and isinstance(b, list | tuple):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f"{where}[{i}]")
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and np.array_equal(a, b, equal_nan=True), where
    elif isinstance(a, float) and isinstance(b, float) and a != a:
        assert b != b, where
    else:
        assert a == b, where


@pytest.mark.sitl
@pytest.mark.slow
@pytest.mark.timeout(900)
def test_the_same_seeds_give_the_same_numbers_on_every_executor(tiny_scenario: Path, tmp_path: Path) -> None:
    runs: dict[str, dict] = {}

    def campaign(name: str, **executor: object) -> None:
        summary = run(str(tiny_scenario), seeds=2, report=None, controllers=LABELS, progress=False, **executor)
        runs[name] = summary

    campaign("jobs=1", jobs=1)
    campaign("jobs=2", jobs=2)
    with dask_cluster(tmp_path) as address:
        campaign("dask scheduler process", scheduler=address)
    campaign("embedded local cluster", jobs=2, scheduler="local")
    reference = runs["jobs=1"]
    for label in LABELS:
        rows = reference["results"][label]["per_seed"]
        assert [r["seed"] for r in rows] == [1.0, 2.0] and all(r["ok"] == 1.0 for r in rows)
    assert reference["results"]["tube_mpc"]["per_seed"][0]["rmse_m"] != reference["results"]["tube_mpc"]["per_seed"][
        1
    ]["rmse_m"]  # two seeds, two disturbances: the comparison below is not between constants
    for name, summary in runs.items():
        assert summary["results_digest"] == reference["results_digest"], name
        _same(timings_removed(summary["results"]), timings_removed(reference["results"]), name)
