"""Real-time runner: whole 4 ms chunks on the control-period grid, one wait per chunk (no spinning)."""

from __future__ import annotations

import contextlib
import math
import time
from typing import Any

import pytest

from mavlink_bridge.link import AdaptiveSpin, Link
from mavlink_bridge.realtime import realtime_priority, set_realtime_priority
from plant_sitl.server.run_timing import LatenessHistogram, RunTiming
from plant_sitl.server.runner import RunConfig, run


class _FakeVehicle:
    """A SteppableVehicle that records what the runner asks of it."""

    def __init__(self) -> None:
        self.links: list[Link] = []
        self.steps = 0
        self.targets: list[float] = []
        self.waits: list[float] = []
        self.polls = 0

    @property
    def time_s(self) -> float:
        return self.steps * 0.001

    @property
    def chunk_s(self) -> float:
        return 0.004

    @property
    def steps_per_chunk(self) -> int:
        return 4

    def batched(self) -> contextlib.AbstractContextManager[Any]:
        return contextlib.nullcontext()

    def poll(self) -> None:
        self.polls += 1

    def wait_input(self, timeout_s: float, spin: AdaptiveSpin | None = None) -> None:
        self.waits.append(timeout_s)
        time.sleep(timeout_s)  # the fake has no descriptors: the runner's deadline is all it waits for

    def advance_to(self, time_s: float) -> None:
        self.targets.append(time_s)
        self.steps = round(time_s / 0.001)

    def send_step_request(self) -> int:
        return 0

    def take_grant(self) -> int | None:
        return None

    def send_heartbeat(self) -> None:
        pass

    def announce(self, severity: int, text: str) -> None:
        pass

    def flush_log(self) -> None:
        pass


def test_real_time_advances_in_whole_chunks_and_waits_once_per_chunk() -> None:
    vehicle = _FakeVehicle()
    timing = RunTiming()
    run(vehicle, RunConfig(duration_s=0.2), timing=timing)  # type: ignore[arg-type]
    assert vehicle.time_s == pytest.approx(0.2)
    # every target is on the 4 ms grid: no partial chunks
    assert all(abs(t / 0.004 - round(t / 0.004)) < 1e-9 for t in vehicle.targets)
    assert timing.realtime_steps == 200 and timing.realtime_chunks == 50
    # one wait per chunk plus catch-up slack (a loaded machine merges late chunks): no spinning loop
    assert timing.loop_iterations <= 3 * 50 + 5
    assert all(0.0 < w <= 0.004 + 1e-9 for w in vehicle.waits)
    report = timing.report(physics_dt_s=0.001, kernel_s=0.0, encode_s=0.0, decode_s=0.0, kernel_steps=200,
                           sim_time_s=0.2, advance_s=0.0, poll_s=0.0, telemetry_s=0.0)
    assert report["realtime"]["steps"] == 200
    assert math.isfinite(report["realtime"]["physics_rate_hz"])


def test_lateness_histogram_percentiles_to_a_bin() -> None:
    h = LatenessHistogram()
    assert math.isnan(h.percentile_s(99))
    for i in range(100):
        h.add(i * 1e-5 + 5e-6)  # one sample in each 10 us bin, 0..990 us
    assert h.percentile_s(50) == pytest.approx(50e-5)
    assert h.percentile_s(99) == pytest.approx(99e-5)
    h.add(-1.0)  # negative counts as 0
    h.add(10.0)  # past the last bin: the overflow bin reports the maximum
    assert h.percentile_s(100) == 10.0
    assert h.count == 102


def test_realtime_priority_rejects_out_of_range_and_none_is_a_no_op() -> None:
    with pytest.raises(ValueError, match=r"1\.\.99"):
        set_realtime_priority(0)
    with pytest.raises(ValueError, match=r"1\.\.99"):
        set_realtime_priority(100)
    with realtime_priority(None):
        pass
