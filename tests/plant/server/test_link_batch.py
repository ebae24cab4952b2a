from __future__ import annotations

import contextlib
from collections.abc import Iterator

import pytest

from plant_sitl.server.link_batch import LinkBatch


class _Link:
    """Records when its batch opens and closes (a real link sends its queued datagram at the close)."""

    def __init__(self) -> None:
        self.events: list[str] = []

    @contextlib.contextmanager
    def batched(self) -> Iterator[None]:
        self.events.append("open")
        try:
            yield
        finally:
            self.events.append("send")


def test_nested_blocks_open_each_link_once_and_send_when_the_outer_one_closes() -> None:
    links = [_Link(), _Link()]
    batch = LinkBatch(links)  # type: ignore[arg-type]
    with batch:
        with batch:
            assert batch.depth == 2
        assert [link.events for link in links] == [["open"], ["open"]]  # the inner close sends nothing
    assert batch.depth == 0 and [link.events for link in links] == [["open", "send"], ["open", "send"]]
    with batch:  # reusable
        pass
    assert links[0].events == ["open", "send", "open", "send"]


def test_an_exception_inside_still_sends_what_was_queued() -> None:
    link = _Link()
    batch = LinkBatch([link])  # type: ignore[list-item]
    with pytest.raises(RuntimeError, match="boom"), batch:
        raise RuntimeError("boom")
    assert link.events == ["open", "send"] and batch.depth == 0
