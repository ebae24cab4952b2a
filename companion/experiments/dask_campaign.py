"""A campaign's flights on a Dask distributed cluster (``--scheduler tcp://HOST:8786`` or ``--scheduler local``).

The only module that imports ``distributed`` (tests/test_layering.py LIBRARY_OWNERS). Each flight is one Dask task
``work(*task, report)`` submitted to the scheduler (docs: distributed.Client.submit, as_completed); the worker that
runs it starts its own ``plant-sitl`` on its own free loopback ports, exactly as a local worker process does, so
the flight and its numbers do not depend on where it ran. Workers must have this project installed (they import
the work function by reference). A task runs its flight in a forked child of the worker
(:func:`~companion.experiments.forked_call.call_in_child`), not in the worker's thread, so the flight shares its
interpreter lock with neither the worker's event loop nor another flight; a worker's ``--nthreads`` is its flights
at a time (``dask worker tcp://HOST:8786 --nthreads CORES``).

``local`` starts an embedded :class:`distributed.LocalCluster` of ``jobs`` single-threaded worker processes on
127.0.0.1 (no dashboard) for the duration of the campaign: the Dask path without a cluster.
Progress is reported per finished flight (a task cannot report its fraction back without a round trip to the
scheduler). Waits are bounded: :data:`CONNECT_TIMEOUT_S` for the scheduler to answer, :data:`WORKER_TIMEOUT_S`
for a first worker to join; either failing is a :class:`~companion.experiments.runner.CampaignError` naming the
address.
"""

from __future__ import annotations

import contextlib
import logging
import uuid
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

from distributed import Client, LocalCluster, as_completed

from companion.experiments.campaign_options import LOCAL_SCHEDULER, CampaignError
from companion.experiments.forked_call import call_in_child

R = TypeVar("R")
CONNECT_TIMEOUT_S = 10.0
WORKER_TIMEOUT_S = 120.0


def _no_report(fraction: float) -> None:
    """Progress inside a Dask task goes nowhere (the campaign's line counts finished flights)."""


def _in_dask_task(work: Callable[..., R], task: tuple[Any, ...]) -> R:
    """The flight in a forked child of the worker (:mod:`companion.experiments.forked_call`: not in its thread)."""
    return call_in_child(work, *task, _no_report)


@contextlib.contextmanager
def _client(address: str, jobs: int) -> Any:
    """A client of the scheduler at ``address`` (or of an embedded local cluster), closed afterwards."""
    with contextlib.ExitStack() as stack:
        if address == LOCAL_SCHEDULER:
            cluster = LocalCluster(
                n_workers=jobs,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=None,
                silence_logs=logging.ERROR,
            )
            stack.enter_context(cluster)
            target: Any = cluster
        else:
            target = address
        try:
            client = Client(target, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise CampaignError(
                f"--scheduler {address}: no Dask scheduler answered within {CONNECT_TIMEOUT_S:.0f} s ({exc})"
            ) from exc
        stack.enter_context(client)
        try:
            client.wait_for_workers(1, timeout=WORKER_TIMEOUT_S)
        except (OSError, TimeoutError) as exc:
            raise CampaignError(
                f"--scheduler {address}: no Dask worker joined within {WORKER_TIMEOUT_S:.0f} s "
                f"(start one with: dask worker {address})"
            ) from exc
        yield client


def run_on_dask(
    work: Callable[..., R],
    tasks: Sequence[tuple[Any, ...]],
    done: Callable[[int], None],
    *,
    address: str,
    jobs: int,
) -> list[R]:
    """Every ``work(*task, report)`` as a task on the cluster at ``address``; the results in task order.

    ``done(i)`` is called as task ``i`` finishes. A flight that raises cancels the rest and raises its error here.
    """
    out: dict[int, R] = {}
    campaign = uuid.uuid4().hex[:8]
    with _client(address, jobs) as client:
        futures = {
            client.submit(_in_dask_task, work, task, key=f"flight-{campaign}-{i}", pure=False): i
            for i, task in enumerate(tasks)
        }
        try:
            for future in as_completed(futures, loop=client.loop):
                i = futures[future]
                out[i] = future.result()
                done(i)
        finally:
            client.cancel([f for f in futures if not f.done()])
    return [out[i] for i in range(len(tasks))]


__all__ = ["CONNECT_TIMEOUT_S", "WORKER_TIMEOUT_S", "run_on_dask"]
