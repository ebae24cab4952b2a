"""STATUSTEXT encoding as PX4's ``mavlink_log`` sends it: one message, or MAVLink 2 chunks for long texts.

MAVLink 2 long STATUSTEXT: texts over 50 bytes go out in chunks that share a non-zero ``id``, ``chunk_seq`` from 0;
a NUL ends the text, so a last chunk of exactly 50 bytes is followed by an empty one.
"""

from __future__ import annotations

from typing import Any

from mavlink_bridge.mavlink import mavlink2

STATUSTEXT_LEN = 50


class StatusTextEncoder:
    """Numbers the chunked texts (``id`` 1..65535, wrapping)."""

    def __init__(self) -> None:
        self._text_id = 0

    def messages(self, severity: int, text: str) -> list[Any]:
        """The STATUSTEXT message(s) carrying ``text`` (UTF-8, undecodable characters replaced)."""
        data = text.encode("utf-8", "replace")
        if len(data) <= STATUSTEXT_LEN:
            return [mavlink2.MAVLink_statustext_message(severity, data, 0, 0)]
        self._text_id = self._text_id % 0xFFFF + 1
        chunks = [data[i : i + STATUSTEXT_LEN] for i in range(0, len(data), STATUSTEXT_LEN)]
        if len(chunks[-1]) == STATUSTEXT_LEN:
            chunks.append(b"")
        return [mavlink2.MAVLink_statustext_message(severity, c, self._text_id, i) for i, c in enumerate(chunks)]


__all__ = ["STATUSTEXT_LEN", "StatusTextEncoder"]
