"""What the vehicle's loop measured about itself: real-time chunk lateness and in-process compute.

Real time (:mod:`plant_sitl.server.runner`): the vehicle integrates in control-period chunks
(4 ms, PX4's 250 Hz rate/attitude loop); chunk ``[t, t + 4 ms]`` is due on the wall clock when
simulated time ``t + 4 ms`` is reached. Its *lateness* is how long after that it started;
the physics rate is simulated steps per wall second. Both come from the loop's own clock, so a
benchmark reads them from :meth:`RunTiming.report` (``plant-sitl --timing-report PATH``) instead
of inferring them from telemetry arrival, which would add the client's own wake-up jitter.

Lockstep: ``kernel_s`` (the C plant's ``advance`` calls) and the links' pack/parse times
(:class:`mavlink_bridge.link_base.LinkStats` ``encode_s`` / ``decode_s``) are this process's
part of the compute floor that ``companion bench loop`` compares its wall time with.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

# Lateness histogram: 10 us bins up to 100 ms, then one overflow bin (bounded memory for any run length).
_BIN_S = 1e-5
_BINS = 10_000


class LatenessHistogram:
    """Fixed-bin histogram of non-negative durations (seconds); percentiles to one bin (10 us)."""

    __slots__ = ("count", "counts", "max_s", "sum_s")

    def __init__(self) -> None:
        self.counts = [0] * (_BINS + 1)
        self.count = 0
        self.sum_s = 0.0
        self.max_s = 0.0

    def add(self, value_s: float) -> None:
        """Count one duration (negative values count as 0)."""
        v = max(0.0, value_s)
        self.counts[min(_BINS, int(v / _BIN_S))] += 1
        self.count += 1
        self.sum_s += v
        self.max_s = max(self.max_s, v)

    def percentile_s(self, q: float) -> float:
        """Upper edge of the bin holding the q-th percentile (NaN when empty)."""
        if self.count == 0:
            return math.nan
        rank = max(1, math.ceil(q / 100.0 * self.count))
        seen = 0
        for i, c in enumerate(self.counts):
            seen += c
            if seen >= rank:
                return self.max_s if i == _BINS else min(self.max_s, (i + 1) * _BIN_S)
        return self.max_s


class RunTiming:
    """Counters the runner fills while it runs."""

    def __init__(self) -> None:
        self.started_wall_s = time.monotonic()
        self.realtime_chunks = 0
        self.realtime_steps = 0
        self.realtime_wall_s = 0.0  # wall time spent free-running (excluding lockstep phases)
        self.lateness = LatenessHistogram()
        self.loop_iterations = 0
        self.waits = 0

    def chunk_late(self, lateness_s: float, steps: int) -> None:
        """A real-time chunk of ``steps`` physics steps started ``lateness_s`` after it was due."""
        self.realtime_chunks += 1
        self.realtime_steps += steps
        self.lateness.add(lateness_s)

    def report(self, *, physics_dt_s: float, kernel_s: float, encode_s: float, decode_s: float,
               kernel_steps: int, sim_time_s: float, advance_s: float, poll_s: float,
               telemetry_s: float) -> dict[str, Any]:
        """Everything as a JSON-ready dict."""
        wall = self.realtime_wall_s
        lat = self.lateness
        return {
            "wall_s": time.monotonic() - self.started_wall_s,
            "sim_time_s": sim_time_s,
            "physics_dt_s": physics_dt_s,
            "kernel_steps": kernel_steps,
            "kernel_s": kernel_s,
            "encode_s": encode_s,
            "decode_s": decode_s,
            "advance_s": advance_s,
            "poll_s": poll_s,
            "telemetry_s": telemetry_s,
            "loop_iterations": self.loop_iterations,
            "waits": self.waits,
            "realtime": {
                "wall_s": wall,
                "chunks": self.realtime_chunks,
                "steps": self.realtime_steps,
                "physics_rate_hz": self.realtime_steps / wall if wall > 0 else math.nan,
                "lateness_p50_s": lat.percentile_s(50),
                "lateness_p99_s": lat.percentile_s(99),
                "lateness_max_s": lat.max_s if lat.count else math.nan,
            },
        }


def write_report(path: Path, report: dict[str, Any]) -> None:
    """Write the report as JSON (NaN as null), atomically enough for a reader after exit."""
    def clean(v: Any) -> Any:
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        return v

    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(clean(report), indent=1))
    tmp.replace(path)


__all__ = ["LatenessHistogram", "RunTiming", "write_report"]
