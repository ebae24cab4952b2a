"""Results of a flight (companion/reports/report.py): metrics from a run record, the text table, and the run
folder (metrics.json is strict JSON: NaN and inf become null; PNG plots when there is data)."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from companion.reports.metrics import tracking_metrics
from companion.reports.report import flight_metrics, results_table, write_run_folder
from companion.runtime.flight import Flight
from companion.runtime.loop import LoopStats
from companion.runtime.mission_config import parse_mission
from mavlink_bridge.link import MemoryLink
from mavlink_bridge.types import AttitudeSetpoint, VehicleState
from mavlink_bridge.vehicle_link import VehicleLink

LEVEL = (1.0, 0.0, 0.0, 0.0)


def mission(**metrics: Any) -> Any:
    data: dict[str, Any] = {
        "mission": {"name": "report_unit", "takeoff": "none", "land": False},
        "segment": [{"controller": "pid", "duration_s": 4.0, "trajectory": {"name": "hover"}}],
    }
    if metrics:
        data["metrics"] = metrics
    return parse_mission(data, "<report test>")


@pytest.fixture
def vehicle() -> Iterator[VehicleLink]:
    ours, _theirs = MemoryLink.pair((1, 191), (1, 1))
    with VehicleLink(ours, url="memory://report") as v:
        yield v


def recorded_flight(vehicle: VehicleLink, m: Any, offset_m: float = 0.1, n: int = 200) -> Flight:
    """A flight whose record has n ticks at 50 Hz, the position offset_m north of a 1 m step at t = 1 s."""
    f = Flight(vehicle, m, controller_override="pid")
    for i in range(n):
        t = i * 0.02
        ref = (1.0 if t >= 1.0 else 0.0, 0.0, -1.0)
        state = VehicleState(t, (ref[0] + offset_m, 0.0, -1.0), (0.0, 0.0, 0.0), LEVEL)
        f.record.append(
            t,
            state,
            ref,
            AttitudeSetpoint(LEVEL, 0.5),
            solve_time_s=1e-4 * (1 + i % 3),
            step_time_s=2e-4,
            fallback=i == 7,
            segment=0,
        )
    return f


def stats() -> LoopStats:
    return LoopStats(ticks=250, setpoints_sent=240, sim_time_s=5.0, wall_time_s=0.5)


def strict_json(text: str) -> Any:
    def refuse(token: str) -> None:
        raise ValueError(f"non-standard JSON constant {token}")

    return json.loads(text, parse_constant=refuse)


def test_flight_metrics_from_record(vehicle: VehicleLink) -> None:
    f = recorded_flight(vehicle, mission(step_windows=[[0.5, 3.0]], wind_window=[2.0, 3.0]))
    m = flight_metrics(f, stats())
    a = f.record.arrays()
    expected = tracking_metrics(a["time_s"], a["position_ned_m"], a["reference_ned_m"])
    assert m["mission"] == "report_unit" and m["result"] == "ok" and m["error"] is None
    assert m["samples"] == 200
    assert m["rmse_m"] == pytest.approx(0.1, abs=1e-12) == expected.rmse_m
    assert m["max_error_m"] == pytest.approx(0.1, abs=1e-12)
    assert m["rmse_xyz_m"] == pytest.approx([0.1, 0.0, 0.0], abs=1e-12)
    # one 1 m step; the position sits 0.1 m past the new reference (10 %), outside the 0.05 m band
    assert len(m["steps"]) == 1 and m["steps"][0]["window_s"] == [0.5, 3.0]
    assert m["overshoot_percent"] == pytest.approx(10.0, abs=1e-9)
    assert math.isnan(m["settling_time_s"])
    assert m["max_wind_error_m"] == pytest.approx(0.1, abs=1e-12)
    assert m["solve_time"]["count"] == 200 and m["solve_time"]["max_us"] == pytest.approx(300.0)
    assert m["step_time"]["p50_us"] == pytest.approx(200.0)
    assert m["real_time_factor"] == pytest.approx(10.0)
    assert (m["ticks"], m["setpoints_sent"], m["deadline_misses"]) == (250, 240, 0)
    assert m["fallbacks"] == 0  # counted by the controllers, not by the record
    assert m["latency"]["count"] == 0 and math.isnan(m["latency"]["p50_us"])
    assert m["stream_stopped"] is None


def test_aborted_flight_metrics(vehicle: VehicleLink) -> None:
    f = Flight(vehicle, mission(), controller_override="pid")
    f.abort("vehicle 1/1 on memory://report silent for 1.00 s", 3.0)
    m = flight_metrics(f, LoopStats())
    assert m["result"] == "aborted" and "memory://report" in m["error"]
    assert m["samples"] == 0 and math.isnan(m["rmse_m"])
    assert math.isnan(m["overshoot_percent"]) and math.isnan(m["settling_time_s"])
    assert math.isnan(m["real_time_factor"])


@pytest.mark.parametrize("order", [[[0.0, 0.9], [0.5, 3.0]], [[0.5, 3.0], [0.0, 0.9]]])
def test_worst_step_whatever_the_window_order(vehicle: VehicleLink, order: list[list[float]]) -> None:
    # [0, 0.9] has no step (overshoot 0, settled at once); [0.5, 3] never settles (NaN)
    m = flight_metrics(recorded_flight(vehicle, mission(step_windows=order)), stats())
    assert m["overshoot_percent"] == pytest.approx(10.0, abs=1e-9)
    assert math.isnan(m["settling_time_s"])  # one window never settled: so neither did the mission


def test_results_table_layout() -> None:
    good = {
        "rmse_m": 0.12345,
        "max_error_m": 0.3,
        "overshoot_percent": 4.26,
        "settling_time_s": math.nan,
        "solve_time": {"p50_us": 13.4, "p99_us": 88.0, "max_us": 199.0},
        "step_time": {"p99_us": 643.0},
        "fallbacks": 2,
        "deadline_misses": 0,
        "real_time_factor": 6.04,
        "result": "ok",
    }
    bad = {**good, "rmse_m": math.nan, "result": "aborted", "max_wind_error_m": 0.5}
    table = results_table({"mpc": good, "pid_long_name": bad})
    lines = table.splitlines()
    assert lines[0].split() == ["metric", "mpc", "pid_long_name"]
    assert set(lines[1]) == {"-"}
    assert len({len(line) for line in lines}) == 1  # fixed width
    rows = {line[:18].strip(): line[18:].split() for line in lines[2:]}
    assert rows["RMSE"] == ["0.123", "m", "—"]  # not measured: a dash, the reason goes in the notes
    assert rows["max overshoot"] == ["4.3", "%", "4.3", "%"]
    assert rows["settling time"] == ["—", "—"]
    assert rows["max wind error"] == ["—", "0.500", "m"]  # None (no wind window) vs a number
    assert rows["solve p50"] == ["13", "us", "13", "us"]
    assert rows["fallbacks"] == ["2", "2"]
    assert rows["real-time factor"] == ["6.0x", "6.0x"]
    assert rows["result"] == ["ok", "aborted"]


def test_run_folder_json_is_strict_and_plots_written(vehicle: VehicleLink, tmp_path: Path) -> None:
    f = recorded_flight(vehicle, mission(step_windows=[[0.5, 3.0]]))
    metrics = {"pid": flight_metrics(f, stats())}
    metrics["pid"]["extra"] = {"inf": math.inf, "list": [1.0, math.nan, -math.inf], "tuple": (math.nan, 2)}
    files = write_run_folder(tmp_path / "run", {"pid": f}, metrics)
    names = {p.name for p in files}
    assert names == {"metrics.json", "path_3d.png", "error.png", "attitude_thrust.png", "solve_time.png"}
    for p in files:
        assert p.parent == tmp_path / "run" and p.stat().st_size > 0
        if p.suffix == ".png":
            assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    data = strict_json((tmp_path / "run" / "metrics.json").read_text())
    pid = data["pid"]
    assert pid["settling_time_s"] is None  # NaN -> null
    assert pid["latency"]["p50_us"] is None
    assert pid["extra"] == {"inf": None, "list": [1.0, None, None], "tuple": [None, 2]}
    assert pid["rmse_m"] == pytest.approx(0.1, abs=1e-12)
    assert pid["error"] is None and pid["stream_stopped"] is None


def test_run_folder_without_record_has_only_metrics(vehicle: VehicleLink, tmp_path: Path) -> None:
    f = Flight(vehicle, mission(), controller_override="pid")
    files = write_run_folder(tmp_path, {"pid": f}, {"pid": flight_metrics(f, LoopStats())})
    assert [p.name for p in files] == ["metrics.json"]
    data = strict_json(files[0].read_text())
    assert data["pid"]["rmse_m"] is None and data["pid"]["samples"] == 0


def test_record_arrays_shapes(vehicle: VehicleLink) -> None:
    a = recorded_flight(vehicle, mission(), n=10).record.arrays()
    assert a["position_ned_m"].shape == (10, 3) and a["euler_setpoint_rad"].shape == (10, 3)
    assert a["fallback"].dtype == bool and int(a["fallback"].sum()) == 1
    assert np.allclose(a["thrust_setpoint"], 0.5)
