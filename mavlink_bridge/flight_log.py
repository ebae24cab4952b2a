"""Flight logs in MCAP (Foxglove Studio, PlotJuggler and ``mcap`` CLI open them).

The vehicle and the companion write the same format: one JSON-encoded channel per topic, log
time = the vehicle's simulated or real time in nanoseconds, so both logs line up on time.
Records are written unchunked and the file is flushed every ``flush_interval_s`` of wall time,
so a killed process leaves a log that :func:`read_log` reads up to the last flush.
(No maintained Python ULog *writer* exists; pyulog only reads.) The only importer of ``mcap``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import struct
import time
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import IO, Any

from mcap.exceptions import McapError
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

_SCHEMA = json.dumps({"type": "object"}).encode()


def _clean(value: Any) -> Any:
    """JSON has no NaN/Inf: write them as null so every reader accepts the record."""
    kind = type(value)
    if kind is float:
        return value if math.isfinite(value) else None
    if kind is tuple or kind is list:
        return [_clean(v) for v in value]
    if kind is dict:
        return {str(k): _clean(v) for k, v in value.items()}
    if kind is int or kind is str or kind is bool or value is None:
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    return value


_ENCODE = json.JSONEncoder(separators=(",", ":"), allow_nan=False).encode


def _json_default(value: Any) -> Any:
    """Dataclasses (shallow fields), numpy scalars/arrays: a plain equivalent; else their text."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return _clean({f.name: getattr(value, f.name) for f in dataclasses.fields(value)})
    if hasattr(value, "tolist"):
        return _clean(value.tolist())
    return str(value)


class FlightLog:
    """Append-only MCAP log of JSON records by topic."""

    def __init__(self, path: str | Path, *, flush_interval_s: float = 0.5, source: str = "") -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: IO[bytes] = open(self.path, "wb")  # closed in close()
        self._writer = Writer(self._file, use_chunking=False, compression=CompressionType.NONE)
        self._writer.start(profile="", library=f"mpc-companion {source}".strip())
        self._schema_id = self._writer.register_schema(name="record", encoding="jsonschema", data=_SCHEMA)
        self._channels: dict[str, int] = {}
        self._sequence = 0
        self._flush_interval_s = flush_interval_s
        self._last_flush = time.monotonic()
        self._closed = False
        self.records = 0

    def write(self, topic: str, time_s: float, record: Mapping[str, Any]) -> None:
        """Append one record; never raises on odd values (dataclasses, numpy, NaN are made JSON-safe)."""
        if self._closed:
            return
        channel = self._channels.get(topic)
        if channel is None:
            channel = self._writer.register_channel(topic=topic, message_encoding="json", schema_id=self._schema_id)
            self._channels[topic] = channel
        stamp = max(0, int(time_s * 1e9)) if math.isfinite(time_s) else 0
        try:
            # Fast path: most records are plain finite numbers.
            data = _ENCODE(record).encode()
        except (ValueError, TypeError):
            data = json.dumps(_clean(record), separators=(",", ":"), default=_json_default).encode()
        self._sequence += 1
        self._writer.add_message(channel, log_time=stamp, data=data, publish_time=stamp, sequence=self._sequence)
        self.records += 1
        now = time.monotonic()
        if now - self._last_flush >= self._flush_interval_s:
            self.flush()
            self._last_flush = now

    def flush(self) -> None:
        """Push buffered records to the OS."""
        if not self._closed:
            self._file.flush()

    def close(self) -> None:
        """Write the MCAP footer and close."""
        if self._closed:
            return
        try:
            self._writer.finish()
        finally:
            self._file.close()
            self._closed = True

    def __enter__(self) -> FlightLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_log(path: str | Path) -> Iterator[tuple[str, float, dict[str, Any]]]:
    """Yield (topic, time_s, record) in file order; stops cleanly at a truncated end."""
    topics: dict[int, str] = {}
    with open(path, "rb") as f:
        reader = StreamReader(f, skip_magic=False)
        try:
            for record in reader.records:
                if isinstance(record, Channel):
                    topics[record.id] = record.topic
                elif isinstance(record, Message):
                    yield topics.get(record.channel_id, "?"), record.log_time / 1e9, json.loads(record.data)
        # mcap raises struct.error when a record header is cut short.
        except (McapError, EOFError, ValueError, json.JSONDecodeError, struct.error):
            return


__all__ = ["FlightLog", "read_log"]
