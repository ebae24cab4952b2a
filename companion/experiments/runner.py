"""The experiments' flight runner: many independent lockstep flights on all cores or on a Dask cluster.

A flight is each bench's ``fly_run``: plant-sitl in lockstep over UDP (:func:`companion.runtime.sitl_process.
start_sitl`, its own process on its own free loopback ports) and the companion's
:class:`~companion.runtime.flight.Flight` stepped by :func:`companion.runtime.loop.run_lockstep`. Flights share
nothing, so :func:`run_flights` runs them

* ``jobs`` at a time in forked worker processes (``--jobs N``, default: the cores this process may use,
  :func:`~companion.experiments.campaign_options.default_jobs`; each flight is two processes taking turns, so one
  flight per core keeps the machine busy), or in this process with ``jobs = 1``;
* or on a Dask distributed cluster (``--scheduler tcp://HOST:8786``, :mod:`companion.experiments.dask_campaign`),
  ``--scheduler local`` for an embedded local cluster of ``jobs`` single-threaded workers.

Without ``--scheduler`` the default is the local process pool, not an embedded Dask cluster: on one machine the pool
does the same work without a scheduler, nanny and worker processes to start (a few seconds and ~100 MB each) and
without opening TCP ports; Dask is worth its cost only when the flights go to other machines.
The results come back in task order whatever the executor, and a lockstep flight depends only on its task (the
seed), so a table does not depend on ``jobs`` or the executor (only the timings do;
:func:`companion.experiments.digest.results_digest` prints a digest of everything else to compare runs).

The work function is a module-level function (workers receive it by reference) called as
``work(*task, report)``, where ``report(fraction)`` tells the progress line how far the flight is.
"""

from __future__ import annotations

import multiprocessing
import queue
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any, TypeVar

from companion.experiments.campaign_options import (
    LOCAL_SCHEDULER,
    CampaignError,
    add_campaign_arguments,
    check_jobs,
    check_scheduler,
    default_jobs,
    describe_executor,
)

R = TypeVar("R")

_QUEUE: Any = None  # a worker's end of the progress queue


class ProgressBar:
    """Overall progress of all flights on one stderr line (a terminal only, unless forced)."""

    def __init__(self, names: Sequence[str], enabled: bool | None) -> None:
        self.names, self.fractions, self.done = list(names), [0.0] * len(names), 0
        self.enabled = sys.stderr.isatty() if enabled is None else enabled

    def draw(self, note: str = "") -> None:
        """Redraw the line."""
        if not self.enabled:
            return
        frac = sum(self.fractions) / max(len(self.names), 1)
        bar = "#" * int(30 * frac) + "." * (30 - int(30 * frac))
        sys.stderr.write(f"\r[{bar}] {100 * frac:5.1f}%  {self.done}/{len(self.names)} flights  {note:<36.36}")
        sys.stderr.flush()

    def finish(self, index: int) -> str:
        """Mark flight ``index`` done; the note to draw."""
        self.fractions[index], self.done = 1.0, self.done + 1
        return f"{self.names[index]} done"

    def close(self) -> None:
        """End the line."""
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()


def _init_worker(progress_queue: Any) -> None:
    global _QUEUE
    _QUEUE = progress_queue


def _in_worker(work: Callable[..., R], index: int, task: tuple[Any, ...]) -> R:
    last = [0.0]

    def report(fraction: float) -> None:
        now = time.monotonic()
        if _QUEUE is not None and now - last[0] > 0.2:
            last[0] = now
            _QUEUE.put((index, fraction))

    return work(*task, report)


def run_flights(
    work: Callable[..., R],
    tasks: Sequence[tuple[Any, ...]],
    names: Sequence[str],
    *,
    jobs: int | None = None,
    scheduler: str | None = None,
    progress: bool | None = None,
) -> list[R]:
    """``work(*task, report)`` for every task; the results in task order.

    ``jobs`` at a time in local processes (None: :func:`default_jobs`), or on the Dask cluster at ``scheduler``
    (``local``: an embedded one of ``jobs`` workers). A bad ``jobs`` or ``scheduler``, or a scheduler that does not
    answer, is a :class:`CampaignError`; a flight that raises raises here (the other flights are cancelled).
    """
    if len(names) != len(tasks):
        raise ValueError(f"run_flights: {len(tasks)} tasks but {len(names)} names")
    jobs = default_jobs() if jobs is None else check_jobs(jobs)
    if scheduler is not None:
        from companion.experiments.dask_campaign import run_on_dask

        bar = ProgressBar(names, progress)

        def done(i: int) -> None:
            bar.draw(bar.finish(i))

        try:
            return run_on_dask(work, tasks, done, address=check_scheduler(scheduler), jobs=jobs)
        finally:
            bar.close()
    jobs = min(jobs, max(len(tasks), 1))
    bar = ProgressBar(names, progress)
    out: dict[int, R] = {}
    try:
        if jobs <= 1:
            for i, task in enumerate(tasks):

                def tick(fraction: float, i: int = i) -> None:
                    bar.fractions[i] = fraction
                    bar.draw(bar.names[i])

                out[i] = work(*task, tick)
                bar.draw(bar.finish(i))
            return [out[i] for i in range(len(tasks))]
        ctx = multiprocessing.get_context("fork")
        progress_queue = ctx.Queue()
        with ProcessPoolExecutor(jobs, mp_context=ctx, initializer=_init_worker, initargs=(progress_queue,)) as pool:
            pending: dict[Future[R], int] = {pool.submit(_in_worker, work, i, task): i for i, task in enumerate(tasks)}
            while pending:
                finished, _ = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                note = ""
                for future in finished:
                    i = pending.pop(future)
                    out[i] = future.result()
                    note = bar.finish(i)
                while True:
                    try:
                        i, fraction = progress_queue.get_nowait()
                    except queue.Empty:
                        break
                    bar.fractions[i] = max(bar.fractions[i], fraction)
                bar.draw(note)
    finally:
        bar.close()
    return [out[i] for i in range(len(tasks))]


__all__ = [
    "LOCAL_SCHEDULER",
    "CampaignError",
    "ProgressBar",
    "add_campaign_arguments",
    "check_jobs",
    "check_scheduler",
    "default_jobs",
    "describe_executor",
    "run_flights",
]
