"""Run one call in a forked child process and return its result: a flight away from its host's threads.

A Dask worker runs tasks in threads beside its event loop and its sampling profiler; a lockstep flight in such a
thread shares one interpreter lock with them, so every return from a socket wait can queue behind them. Seen once on
this 2-core machine at load ~13: two 4 s flights took 39 s in ``dask worker`` threads (3.5 s in local processes a
minute before) and one stalled past the vehicle's grant timeout, so the vehicle free-ran and the numbers changed.
:func:`call_in_child` forks (``os.fork``: a Dask worker is a daemonic process, which ``multiprocessing`` forbids to
have children), runs the call in the single-threaded child, sends the pickled result or exception back through a
pipe and ``os._exit``s; the calling thread only waits on the pipe, with the interpreter lock released. The child
starts from the parent's imported modules, as a local pool worker does (POSIX only, like the flights' sockets).
"""

from __future__ import annotations

import os
import pickle
from collections.abc import Callable
from typing import Any, TypeVar

R = TypeVar("R")


class ForkedCallError(RuntimeError):
    """The child died without sending a result (killed, or crashed in C)."""


def _child(fn: Callable[..., Any], args: tuple[Any, ...], write_fd: int) -> None:
    status = 0
    try:
        try:
            payload = pickle.dumps(("ok", fn(*args)), protocol=pickle.HIGHEST_PROTOCOL)
        except BaseException as exc:  # the parent re-raises it
            status = 1
            try:
                payload = pickle.dumps(("error", exc), protocol=pickle.HIGHEST_PROTOCOL)
            except Exception:
                payload = pickle.dumps(("error", RuntimeError(f"{type(exc).__name__}: {exc}")))
        with os.fdopen(write_fd, "wb") as out:
            out.write(payload)
    finally:
        os._exit(status)


def call_in_child(fn: Callable[..., R], *args: Any) -> R:
    """``fn(*args)`` in a forked child; its result, or its exception raised here."""
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: never returns
        os.close(read_fd)
        _child(fn, args, write_fd)
    os.close(write_fd)
    try:
        with os.fdopen(read_fd, "rb") as inp:
            data = inp.read()  # until the child closes its end (it has written everything or died)
    finally:
        _, wait_status = os.waitpid(pid, 0)
    if not data:
        code = os.waitstatus_to_exitcode(wait_status)
        how = f"signal {-code}" if code < 0 else f"exit code {code}"
        raise ForkedCallError(f"{getattr(fn, '__name__', fn)}: the child process ended with {how} and no result")
    kind, value = pickle.loads(data)
    if kind == "error":
        raise value
    return value  # type: ignore[no-any-return]


__all__ = ["ForkedCallError", "call_in_child"]
