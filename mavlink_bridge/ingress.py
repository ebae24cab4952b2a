"""Bounded, fair ingress over several links: a flood on one cannot freeze the loop or the others.

Each link is guaranteed ``reads_per_tick`` datagrams (or reads) and about ``bytes_per_tick`` bytes
per wall-clock tick of ``tick_s``, however often :meth:`IngressScheduler.poll` is called. Links
that still have input waiting may then go on reading, round-robin, for ``spare_share`` of each
tick (measured: reading plus handling), so a flooded link's genuine traffic gets more of the
leftover time while physics and telemetry keep theirs.
Within a poll links are served round-robin in quanta of ``quantum`` reads, starting from a
different link each poll, so a flooded link gets its share and no more while a quiet link is
read at once. What a budget leaves unread stays in the socket queue; once the kernel's buffer is
full the kernel drops it (``LinkStats.rx_kernel_drops``). A link whose guaranteed share ran out
with input waiting counts one ``rx_budget_cutoffs`` per tick. Links with ``rx_budgeted = False``
(in-process queues that the reading thread fills itself, :class:`~mavlink_bridge.link.MemoryLink`)
are read in full.

This is how PX4 keeps its loop rates: each ``MavlinkReceiver`` reads its own port in its own
thread, so one flooded port cannot take the control loop's time (``mavlink_receiver.cpp``); here
one thread serves all links, so the share is enforced by budget instead. The defaults (32
datagrams and 32 KiB per link per 4 ms, i.e. 8 000 datagrams/s per link guaranteed, plus a quarter
of each tick shared) are far above what a companion or a GCS sends (a few hundred messages per
second) and far below what a flood offers.
"""

from __future__ import annotations

import select
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

from mavlink_bridge.link import AdaptiveSpin, Link
from mavlink_bridge.mavlink import MAVLinkMessage


@dataclass(frozen=True, slots=True)
class IngressBudget:
    """How much each link may read per tick."""

    reads_per_tick: int = 32
    bytes_per_tick: int = 32 * 1024
    tick_s: float = 0.004
    quantum: int = 4
    # Beyond the guaranteed share, links with input waiting may go on reading (round-robin) for this
    # fraction of each tick, counted in the time reading and handling take: ingress gets what is left.
    spare_share: float = 0.25

    def __post_init__(self) -> None:
        if not (self.reads_per_tick >= 1 and self.bytes_per_tick >= 1 and self.quantum >= 1):
            raise ValueError(
                f"ingress budget needs reads_per_tick, bytes_per_tick and quantum >= 1, got {self.reads_per_tick}, "
                f"{self.bytes_per_tick}, {self.quantum}"
            )
        if not self.tick_s > 0:
            raise ValueError(f"ingress tick must be > 0 s, got {self.tick_s}")
        if not 0.0 <= self.spare_share <= 0.9:
            raise ValueError(f"ingress spare share must be in [0, 0.9] of a tick, got {self.spare_share}")


class _Allowance:
    """One link's budget in the current tick."""

    __slots__ = ("bytes", "cut", "reads", "tick", "waiting")

    def __init__(self) -> None:
        self.tick = -1
        self.reads = 0
        self.bytes = 0
        self.cut = False  # the guaranteed share ran out this tick with input waiting
        self.waiting = False  # input was left waiting at the last read

    def refill(self, tick: int, budget: IngressBudget) -> None:
        if tick != self.tick:
            self.tick = tick
            self.reads = budget.reads_per_tick
            self.bytes = budget.bytes_per_tick
            self.cut = False
            self.waiting = False

    @property
    def left(self) -> bool:
        return self.reads > 0 and self.bytes > 0


class IngressScheduler:
    """Round-robin, per-tick-budgeted reading of a fixed list of links.

    Args:
        links: The links, in a fixed order (their index is reported with the messages).
        budget: Per-link allowance per tick.
        clock: Wall clock in seconds (monotonic); the tick grid is ``floor(clock() / tick_s)``.
        timer: What spare time is measured with (``time.perf_counter``).
    """

    def __init__(
        self,
        links: Sequence[Link],
        budget: IngressBudget | None = None,
        clock: Callable[[], float] = time.monotonic,
        timer: Callable[[], float] = time.perf_counter,
    ) -> None:
        self.links = list(links)
        self.budget = budget or IngressBudget()
        self._clock = clock
        self._timer = timer
        self._allowance = [_Allowance() for _ in self.links]
        self._start = 0
        self._spare_tick = -1
        self._spare_used_s = 0.0
        self.spare_reads = 0  # reads done in spare time (beyond the guaranteed shares)

    def _tick(self) -> int:
        return int(self._clock() / self.budget.tick_s)

    def poll(self) -> Iterator[tuple[int, Link, list[MAVLinkMessage]]]:
        """Read what the budgets allow now: (link index, link, messages) per quantum read, in order."""
        budget = self.budget
        tick = self._tick()
        n = len(self.links)
        order = [(self._start + k) % n for k in range(n)]
        self._start = (self._start + 1) % max(1, n)
        active = []
        for i in order:
            if not getattr(self.links[i], "rx_budgeted", True):
                # An in-process queue filled by this thread (MemoryLink): read it all.
                msgs = self.links[i].recv_all()
                if msgs:
                    yield i, self.links[i], msgs
                continue
            allowance = self._allowance[i]
            allowance.refill(tick, budget)
            if allowance.left:
                active.append(i)
        while active:
            still = []
            for i in active:
                link, allowance = self.links[i], self._allowance[i]
                msgs, reads, size, more = link.recv_some(min(budget.quantum, allowance.reads), allowance.bytes)
                allowance.reads -= reads
                allowance.bytes -= size
                allowance.waiting = more
                if msgs:
                    yield i, link, msgs
                if not more:
                    continue
                if allowance.left:
                    still.append(i)
                elif not allowance.cut:
                    allowance.cut = True
                    link.stats.rx_budget_cutoffs += 1
            active = still
        yield from self._spare(tick, order)

    def _spare(self, tick: int, order: list[int]) -> Iterator[tuple[int, Link, list[MAVLinkMessage]]]:
        """Go on reading links whose share is spent, round-robin, while this tick's spare time lasts."""
        spare_s = self.budget.spare_share * self.budget.tick_s
        if tick != self._spare_tick:
            self._spare_tick, self._spare_used_s = tick, 0.0
        quantum = self.budget.quantum
        for _round in range(1024):  # a bound even if the timer stood still
            if self._spare_used_s >= spare_s:
                return
            behind = [i for i in order if self._allowance[i].tick == tick and self._allowance[i].waiting]
            if not behind:
                return
            for i in behind:
                link, allowance = self.links[i], self._allowance[i]
                started = self._timer()
                msgs, reads, _size, allowance.waiting = link.recv_some(quantum, 1 << 30)
                self.spare_reads += reads
                if msgs:
                    yield i, link, msgs  # the caller handles them now: that time counts too
                self._spare_used_s += self._timer() - started
                if self._spare_used_s >= spare_s:
                    return

    def waitable(self) -> list[Link]:
        """Links that may still read in the current tick (a spent link's fd must not end a wait)."""
        tick = self._tick()
        return [link for link, a in zip(self.links, self._allowance, strict=True) if a.tick != tick or a.left]

    def wait(self, timeout_s: float, spin: AdaptiveSpin | None = None) -> None:
        """Sleep until a link with budget left is readable, the next tick refills a spent one, or timeout_s."""
        if timeout_s <= 0.0:
            return
        links = self.waitable()
        if len(links) < len(self.links):
            tick_end = (self._tick() + 1) * self.budget.tick_s
            timeout_s = min(timeout_s, max(0.0, tick_end - self._clock()) + 1e-5)
        fds = [fd for fd in (link.fileno() for link in links) if fd >= 0]
        if not fds:
            time.sleep(timeout_s)
        elif spin is not None:
            spin.wait(links, timeout_s)
        else:
            select.select(fds, [], [], timeout_s)


__all__ = ["IngressBudget", "IngressScheduler"]
