"""companion.experiments.lbmpc_002.ball_scoring: catch or miss from synthetic ball and vehicle truth."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from companion.experiments.lbmpc_002.ball_scoring import (
    CUP_HEIGHT_M,
    CUP_RADIUS_M,
    plane_crossing,
    read_tracks,
    score_throw,
    tracks_from_records,
)
from mavlink_bridge.flight_log import FlightLog
from mavlink_bridge.frames import euler_to_quat

LEVEL = (1.0, 0.0, 0.0, 0.0)


def records(ball_offset_ne: tuple[float, float], attitude: tuple[float, float, float, float] = LEVEL,
            vehicle_ned: tuple[float, float, float] = (0.0, 0.0, -0.5)) -> list[tuple[str, float, dict[str, Any]]]:
    """A ball falling straight down at 5 m/s past a hovering vehicle; vehicle truth at 125 Hz."""
    out: list[tuple[str, float, dict[str, Any]]] = [("/ball/throw", 1.0, {"index": 0, "release_time_s": 1.0})]
    for k in range(250):
        t = 1.0 + k * 0.008
        out.append(("/vehicle/truth", t, {"position_ned_m": list(vehicle_ned), "attitude_wxyz": list(attitude)}))
    for k in range(120):
        t = 1.0 + k / 120
        down = -1.5 + 5.0 * (t - 1.0)
        out.append(("/ball/truth", t, {"throw": 0, "position_ned_m": [ball_offset_ne[0], ball_offset_ne[1], down]}))
    return out


def test_straight_into_the_cup_is_a_catch() -> None:
    s = score_throw(tracks_from_records(records((0.01, -0.02))), 0)
    assert s.caught and s.miss_distance_m == pytest.approx(math.hypot(0.01, 0.02), abs=1e-9)
    assert s.cup_crossing_ned_m == pytest.approx((0.0, 0.0, -0.5 - CUP_HEIGHT_M))
    assert s.crossing_time_s == pytest.approx(1.0 + (1.5 - 0.5 - CUP_HEIGHT_M) / 5.0, abs=1e-9)
    assert s.tilt_deg == pytest.approx(0.0, abs=1e-9) and s.release_time_s == 1.0


def test_beyond_the_rim_is_a_miss() -> None:
    s = score_throw(tracks_from_records(records((CUP_RADIUS_M + 0.005, 0.0))), 0)
    assert not s.caught and s.miss_distance_m == pytest.approx(CUP_RADIUS_M + 0.005)


def test_a_tilted_vehicle_moves_its_cup() -> None:
    roll = math.radians(20.0)
    q = euler_to_quat(roll, 0.0, 0.0)  # right (east) side down: the top of the body leans east
    s = score_throw(tracks_from_records(records((0.0, 0.0), attitude=q)), 0)
    cup_east = CUP_HEIGHT_M * math.sin(roll)
    assert s.cup_crossing_ned_m[1] == pytest.approx(cup_east, abs=1e-9)
    assert s.tilt_deg == pytest.approx(20.0, abs=1e-6)
    assert s.miss_distance_m == pytest.approx(abs(cup_east) / math.cos(roll), rel=1e-6)  # in the tilted plane
    assert s.caught


def test_no_crossing_is_an_infinite_miss_and_the_plane_crossing_is_interpolated() -> None:
    tracks = tracks_from_records(records((0.0, 0.0), vehicle_ned=(0.0, 0.0, -5.0)))  # cup far above the ball
    s = score_throw(tracks, 0)
    assert not s.caught and s.miss_distance_m == math.inf and math.isnan(s.crossing_time_s)
    assert score_throw(tracks, 7).miss_distance_m == math.inf  # unknown throw
    hit = plane_crossing(tracks, 0, -0.6)
    assert hit is not None and hit[0] == pytest.approx(1.18, abs=1e-9)
    np.testing.assert_allclose(hit[1], (0.0, 0.0, -0.6), atol=1e-12)


def test_tracks_read_back_from_an_mcap_log(tmp_path: Path) -> None:
    path = tmp_path / "plant.mcap"
    with FlightLog(path) as log:
        for topic, t, rec in records((0.02, 0.0)):
            log.write(topic, t, rec)
    s = score_throw(read_tracks(path), 0)
    assert s.caught and s.miss_distance_m == pytest.approx(0.02, abs=1e-9)
