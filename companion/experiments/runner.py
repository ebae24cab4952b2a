"""The experiments' flight runner: many independent lockstep flights, ``jobs`` at a time, one progress line.

A flight is each bench's ``fly_run``: plant-sitl in lockstep over UDP (:func:`companion.runtime.sitl_process.
start_sitl`) and the companion's :class:`~companion.runtime.flight.Flight` stepped by
:func:`companion.runtime.loop.run_lockstep`. Flights share nothing, so :func:`run_flights` runs them in forked worker
processes (each flight is two processes taking turns, so two jobs keep a 2-core machine busy), or in this process
with ``jobs = 1``; the results come back in task order either way, so a table does not depend on ``jobs``.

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
    jobs: int,
    progress: bool | None = None,
) -> list[R]:
    """``work(*task, report)`` for every task, ``jobs`` at a time; the results in task order."""
    if len(names) != len(tasks):
        raise ValueError(f"run_flights: {len(tasks)} tasks but {len(names)} names")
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


__all__ = ["ProgressBar", "run_flights"]
