"""Opt-in real-time scheduling (``SCHED_FIFO``) for a loop that sleeps between datagrams.

PX4 on Linux runs its work queues and MAVLink threads under ``SCHED_FIFO`` when it may
(``platforms/posix``: ``px4_task_spawn_cmd`` sets the policy, falling back to the default one when
the OS refuses), and the ROS 2 real-time guides recommend the same (``chrt -f``) for control
loops. A ``SCHED_OTHER`` process woken by a datagram on a machine with more runnable processes
than cores waits for the scheduler (measured here: lockstep hand-overs of 0.4–1.4 ms each at load
7–10 on 2 cores); a ``SCHED_FIFO`` one preempts at once. It is only safe for loops that sleep
instead of spinning: a ``SCHED_FIFO`` spinner keeps ordinary processes off its core, so callers
turn spinning off with it. Never on by default; Linux only (others get a clear error).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

RT_PRIORITY_MAX = 99


def set_realtime_priority(priority: int) -> None:
    """Put this process under ``SCHED_FIFO`` at ``priority`` (1..99); children inherit it.

    Raises ValueError for a priority out of range, OSError naming the cause when the OS refuses
    (no CAP_SYS_NICE / RLIMIT_RTPRIO, or no SCHED_FIFO on this platform).
    """
    if not 1 <= priority <= RT_PRIORITY_MAX:
        raise ValueError(f"real-time priority must be in 1..{RT_PRIORITY_MAX}, got {priority}")
    policy = getattr(os, "SCHED_FIFO", None)
    setter = getattr(os, "sched_setscheduler", None)
    if policy is None or setter is None:
        raise OSError("SCHED_FIFO is not available on this platform")
    try:
        setter(0, policy, os.sched_param(priority))
    except PermissionError as exc:
        raise OSError(
            f"SCHED_FIFO priority {priority} refused ({exc.strerror}): needs CAP_SYS_NICE or an RLIMIT_RTPRIO "
            f">= {priority} (ulimit -r)"
        ) from exc


@contextlib.contextmanager
def realtime_priority(priority: int | None) -> Iterator[None]:
    """``SCHED_FIFO`` at ``priority`` inside the block (nothing for None); the previous policy after it."""
    if priority is None:
        yield
        return
    previous = (os.sched_getscheduler(0), os.sched_getparam(0))
    set_realtime_priority(priority)
    try:
        yield
    finally:
        os.sched_setscheduler(0, *previous)


__all__ = ["RT_PRIORITY_MAX", "realtime_priority", "set_realtime_priority"]
