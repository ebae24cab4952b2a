"""A campaign's executor options: ``--jobs N`` and ``--scheduler ADDRESS``, checked before anything flies.

:func:`companion.experiments.runner.run_flights` takes them; a bad value is a :class:`CampaignError` naming the
option (argparse turns it into ``argument --jobs: ...`` and exit 2).
"""

from __future__ import annotations

import argparse
import os
import re

LOCAL_SCHEDULER = "local"
_SCHEDULER_RE = re.compile(r"^(tcp|tls)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9][A-Za-z0-9.-]*):(\d{1,5})$")


class CampaignError(ValueError):
    """A campaign that cannot start: a bad ``--jobs`` / ``--scheduler`` or a scheduler that does not answer."""


def default_jobs() -> int:
    """Flights at a time by default: the cores this process may run on (its CPU affinity, else ``os.cpu_count``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def check_jobs(jobs: int) -> int:
    """``jobs`` if it is a whole number >= 1, else a :class:`CampaignError` naming it."""
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise CampaignError(f"--jobs {jobs!r}: expected a whole number of flights at a time, at least 1")
    return jobs


def check_scheduler(address: str) -> str:
    """``address`` if it is ``local`` or ``tcp://HOST:PORT`` / ``tls://HOST:PORT``, else a :class:`CampaignError`."""
    text = address.strip() if isinstance(address, str) else address
    if text == LOCAL_SCHEDULER:
        return text
    m = _SCHEDULER_RE.match(text) if isinstance(text, str) else None
    if m is None or not 1 <= int(m.group(3)) <= 65535:
        raise CampaignError(
            f"--scheduler {address!r}: expected a Dask scheduler address tcp://HOST:PORT (e.g. tcp://10.0.0.5:8786) "
            f"or {LOCAL_SCHEDULER!r} for an embedded local cluster"
        )
    return text


def _jobs_arg(text: str) -> int:
    try:
        return check_jobs(int(text))
    except ValueError as exc:
        message = str(exc) if isinstance(exc, CampaignError) else f"--jobs {text!r}: expected a whole number >= 1"
        raise argparse.ArgumentTypeError(message.removeprefix(f"--jobs {text!r}: ")) from exc


def _scheduler_arg(text: str) -> str:
    try:
        return check_scheduler(text)
    except CampaignError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix(f"--scheduler {text!r}: ")) from exc


def add_campaign_arguments(parser: argparse.ArgumentParser) -> None:
    """``--jobs N`` and ``--scheduler ADDRESS`` (argparse names the option and exits 2 on a bad value)."""
    parser.add_argument(
        "--jobs", type=_jobs_arg, default=None, metavar="N",
        help=f"flights at a time in local worker processes (default: the cores, {default_jobs()} here); "
        "with --scheduler local the number of Dask workers",
    )  # fmt: skip
    parser.add_argument(
        "--scheduler", type=_scheduler_arg, default=None, metavar="ADDRESS",
        help="run the flights on a Dask cluster: tcp://HOST:8786 (workers need this project installed; a "
        "worker runs --nthreads flights at a time), or 'local' for an embedded local cluster "
        "(default: the local process pool)",
    )  # fmt: skip


def describe_executor(jobs: int | None, scheduler: str | None) -> str:
    """How the flights ran, for the bench's closing line."""
    if scheduler is None:
        n = default_jobs() if jobs is None else jobs
        return f"{n} at a time" + (" in this process" if n == 1 else " in local worker processes")
    if scheduler == LOCAL_SCHEDULER:
        return f"on an embedded local Dask cluster of {default_jobs() if jobs is None else jobs} workers"
    return f"on the Dask scheduler {scheduler}"


__all__ = [
    "LOCAL_SCHEDULER",
    "CampaignError",
    "add_campaign_arguments",
    "check_jobs",
    "check_scheduler",
    "default_jobs",
    "describe_executor",
]
