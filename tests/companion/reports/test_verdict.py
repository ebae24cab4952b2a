"""Per-mission pass criteria and the reasons behind a dash (companion/reports/verdict.py, mission [criteria]).

A recorded flight 0.1 m off its reference, with a 1 m error spike in the first second: without criteria it is
"ok" with a note saying that only means "completed"; with criteria judged after ``skip_s`` the spike does not
decide; a limit below the error makes it "fail" naming the figure and the limit.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest

from companion.reports.report import flight_metrics, results_table
from companion.runtime.flight import Flight
from companion.runtime.loop import LoopStats
from companion.runtime.mission_config import MissionError, parse_mission
from mavlink_bridge.link import MemoryLink
from mavlink_bridge.types import AttitudeSetpoint, VehicleState
from mavlink_bridge.vehicle_link import VehicleLink

LEVEL = (1.0, 0.0, 0.0, 0.0)


def mission(criteria: dict[str, float] | None = None, **metrics: Any) -> Any:
    data: dict[str, Any] = {
        "mission": {"name": "verdict", "takeoff": "none", "land": False},
        "segment": [{"controller": "pid", "duration_s": 4.0, "trajectory": {"name": "hover"}}],
    }
    if criteria is not None:
        data["criteria"] = criteria
    if metrics:
        data["metrics"] = metrics
    return parse_mission(data, "<verdict test>")


@pytest.fixture
def vehicle() -> Iterator[VehicleLink]:
    ours, _theirs = MemoryLink.pair((1, 191), (1, 1))
    with VehicleLink(ours, url="memory://verdict") as v:
        yield v


def flown(vehicle: VehicleLink, m: Any) -> Flight:
    """200 ticks at 50 Hz: 1 m off during the first second, then 0.1 m off."""
    f = Flight(vehicle, m, controller_override="pid")
    for i in range(200):
        t = i * 0.02
        off = 1.0 if t < 1.0 else 0.1
        f.record.append(t, VehicleState(t, (off, 0.0, -1.0), (0.0, 0.0, 0.0), LEVEL), (0.0, 0.0, -1.0),
                        AttitudeSetpoint(LEVEL, 0.5), solve_time_s=1e-4, step_time_s=2e-4, fallback=False, segment=0)
    return f


STATS = LoopStats(ticks=200, setpoints_sent=200, sim_time_s=4.0, wall_time_s=1.0)


def test_without_criteria_ok_only_means_completed(vehicle: VehicleLink) -> None:
    m = flight_metrics(flown(vehicle, mission()), STATS)
    assert m["result"] == "ok" and m["criteria"] == {}
    table = results_table({"pid": m})
    assert "'ok' only means it completed" in table
    assert "overshoot, settling time: — the mission has no step window" in table
    assert "max wind error: — the mission has no wind window" in table


def test_criteria_are_judged_after_the_start_transient(vehicle: VehicleLink) -> None:
    m = flight_metrics(flown(vehicle, mission({"skip_s": 1.0, "max_rmse_m": 0.15, "max_error_m": 0.2})), STATS)
    assert m["max_error_m"] == pytest.approx(1.0)  # the whole run still shows the spike
    assert m["judged_rmse_m"] == pytest.approx(0.1) and m["judged_max_error_m"] == pytest.approx(0.1)
    assert m["result"] == "ok" and m["criteria_failed"] == []
    rows = {line[:18].strip(): line[18:].split() for line in results_table({"pid": m}).splitlines()[2:]}
    assert rows["judged RMSE"] == ["0.100", "m"]


def test_a_missed_criterion_fails_and_says_which(vehicle: VehicleLink) -> None:
    m = flight_metrics(flown(vehicle, mission({"max_error_m": 0.5, "max_rmse_m": 1.0})), STATS)
    assert m["result"] == "fail"
    assert m["criteria_failed"] == ["max error 1 m > 0.5 m"]
    assert "pid: FAIL max error 1 m > 0.5 m" in results_table({"pid": m})


def test_an_aborted_flight_is_aborted_whatever_the_criteria(vehicle: VehicleLink) -> None:
    f = flown(vehicle, mission({"max_rmse_m": 1.0}))
    f.abort("interrupted by SIGINT", 4.0)
    assert flight_metrics(f, STATS)["result"] == "aborted"


def test_settling_note_when_the_error_never_left_the_band(vehicle: VehicleLink) -> None:
    m = flight_metrics(flown(vehicle, mission(step_windows=[[1.5, 3.5]])), STATS)
    assert m["settling_time_s"] == 0.0
    assert "settling time 0.00 s: the error never left the settling band" in results_table({"pid": m})


@pytest.mark.parametrize(
    ("criteria", "message"),
    [
        ({"max_rmse": 0.1}, r"unknown key criteria\.max_rmse \(allowed: .*max_rmse_m"),
        ({"max_rmse_m": -1.0}, r"criteria\.max_rmse_m must be >= 0"),
        ({"max_rmse_m": float("nan")}, r"criteria\.max_rmse_m must be a finite number"),
        ({"skip_s": 4.0}, r"criteria\.skip_s must be shorter than the tracked time \(4 s\)"),
        ({"max_overshoot_percent": 10.0}, r"criteria\.max_overshoot_percent needs \[metrics\] step_windows"),
    ],
)
def test_bad_criteria_are_named(criteria: dict[str, float], message: str) -> None:
    with pytest.raises(MissionError, match=message):
        mission(criteria)
