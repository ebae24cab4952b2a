"""One reusable ``with`` block that batches every link of the vehicle (PX4 fills a datagram per loop iteration).

The lockstep runner, ``advance_to``, ``flush_deferred`` and ``poll`` all batch, and the runner's block encloses
``advance_to``'s, several times per 20 ms step. A nested block only counts its depth; the outermost one opens
and closes each link's batch (:meth:`mavlink_bridge.link_base.CodecLink.batched`: one datagram per link when it
closes), so the per-step cost is one entry per link, whatever a link's ``batched`` returns.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence

from mavlink_bridge.link import Link


class LinkBatch:
    """Sends inside the block leave as one datagram per link; a nested block joins the outer one."""

    __slots__ = ("_depth", "_links", "_open")

    def __init__(self, links: Sequence[Link]) -> None:
        self._links = links
        self._depth = 0
        self._open: list[contextlib.AbstractContextManager[None]] = []

    @property
    def depth(self) -> int:
        """How many blocks are open (0: sends go out at once)."""
        return self._depth

    def __enter__(self) -> None:
        if self._depth == 0:
            self._open = [link.batched() for link in self._links]
            for cm in self._open:
                cm.__enter__()
        self._depth += 1

    def __exit__(self, *exc: object) -> None:
        self._depth -= 1
        if self._depth == 0:
            opened, self._open = self._open, []
            for cm in reversed(opened):
                cm.__exit__(None, None, None)  # each link sends what it queued, whatever happened inside


__all__ = ["LinkBatch"]
