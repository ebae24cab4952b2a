"""Catch or miss, from the vehicle's flight log (ground truth of the ball and of the vehicle).

The cup (seed 002 §VI-D: "a simple plastic cup, with a circular opening of radius 0.065 m directly
above the main body") is modelled as a disc of radius :data:`CUP_RADIUS_M` centred
:data:`CUP_HEIGHT_M` above the vehicle's centre along body −z, its opening normal to body −z. A
throw is a **catch** when the ball's centre passes down through the plane of the opening at less
than the cup radius from its centre; the **miss distance** is that in-plane distance. Both paths
come from the plant's MCAP log: ``/ball/truth`` at the feed rate (120 Hz) and ``/vehicle/truth``
(position and attitude, ~125 Hz), the vehicle interpolated linearly to the ball's sample times and
the crossing interpolated linearly between the two samples around it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from companion.references.ball_intercept import InterceptTarget
from mavlink_bridge.flight_log import read_log
from mavlink_bridge.types import Vec3

CUP_RADIUS_M = 0.065
CUP_HEIGHT_M = 0.10


@dataclass(frozen=True, slots=True)
class ThrowScore:
    """How one throw ended.

    Attributes:
        index: Throw index (``SIM_BALL_THROW``).
        release_time_s: When the ball left the hand (vehicle time).
        caught: The ball passed through the cup opening.
        miss_distance_m: Distance from the cup centre, in the cup plane, where the ball crossed it
            (inf if it never did).
        crossing_time_s: When it crossed the cup plane (NaN if never).
        ball_crossing_ned_m: The ball's position then.
        cup_crossing_ned_m: The cup centre then.
        tilt_deg: The vehicle's tilt then.
    """

    index: int
    release_time_s: float
    caught: bool
    miss_distance_m: float
    crossing_time_s: float
    ball_crossing_ned_m: tuple[float, float, float]
    cup_crossing_ned_m: tuple[float, float, float]
    tilt_deg: float


@dataclass(frozen=True, slots=True)
class PlantTracks:
    """The truth paths read from a plant log (arrays sorted by time)."""

    throws: dict[int, float]  # index -> release time
    ball_time_s: np.ndarray
    ball_throw: np.ndarray
    ball_ned_m: np.ndarray
    ball_measured_ned_m: np.ndarray
    vehicle_time_s: np.ndarray
    vehicle_ned_m: np.ndarray
    vehicle_wxyz: np.ndarray


def read_tracks(path: Path) -> PlantTracks:
    """Ball and vehicle truth from a plant-sitl MCAP log."""
    return tracks_from_records(read_log(path))


def tracks_from_records(records: Iterable[tuple[str, float, dict[str, Any]]]) -> PlantTracks:
    """:class:`PlantTracks` from (topic, time_s, record) triples."""
    throws: dict[int, float] = {}
    bt: list[float] = []
    bi: list[int] = []
    bp: list[list[float]] = []
    bm: list[list[float]] = []
    vt: list[float] = []
    vp: list[list[float]] = []
    vq: list[list[float]] = []
    for topic, t, rec in records:
        if topic == "/vehicle/truth":
            vt.append(t)
            vp.append(rec["position_ned_m"])
            vq.append(rec["attitude_wxyz"])
        elif topic == "/ball/truth":
            bt.append(t)
            bi.append(int(rec["throw"]))
            bp.append(rec["position_ned_m"])
            bm.append(rec.get("measured_ned_m", rec["position_ned_m"]))
        elif topic == "/ball/throw":
            throws[int(rec["index"])] = float(rec["release_time_s"])

    def arr(x: list[Any], width: int) -> np.ndarray:
        return np.asarray(x, dtype=float).reshape(-1, width)

    return PlantTracks(throws, np.asarray(bt, dtype=float), np.asarray(bi, dtype=int), arr(bp, 3), arr(bm, 3),
                       np.asarray(vt, dtype=float), arr(vp, 3), arr(vq, 4))


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate body (FRD) vectors v (n, 3) into NED by unit quaternions q (n, 4), w first."""
    w, x = q[:, :1], q[:, 1:]
    t = 2.0 * np.cross(x, v)
    return v + w * t + np.cross(x, t)


def cup_pose(tracks: PlantTracks, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cup centre (n, 3) and opening normal (n, 3, body −z in NED) at times t_s."""
    vt = tracks.vehicle_time_s
    pos = np.column_stack([np.interp(t_s, vt, tracks.vehicle_ned_m[:, i]) for i in range(3)])
    q = np.column_stack([np.interp(t_s, vt, tracks.vehicle_wxyz[:, i]) for i in range(4)])
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    up = _rotate(q, np.tile([0.0, 0.0, -1.0], (len(t_s), 1)))
    return pos + CUP_HEIGHT_M * up, up


def score_throw(tracks: PlantTracks, index: int) -> ThrowScore:
    """Catch or miss of one throw (a throw without a crossing is a miss at infinite distance)."""
    release = tracks.throws.get(index, math.nan)
    nan3 = (math.nan, math.nan, math.nan)
    mask = tracks.ball_throw == index
    t = tracks.ball_time_s[mask]
    if t.size < 2 or tracks.vehicle_time_s.size < 2:
        return ThrowScore(index, release, False, math.inf, math.nan, nan3, nan3, math.nan)
    ball = tracks.ball_ned_m[mask]
    cup, up = cup_pose(tracks, t)
    rel = ball - cup
    height = np.einsum("ij,ij->i", rel, up)
    down = np.nonzero((height[:-1] > 0.0) & (height[1:] <= 0.0))[0]
    if down.size == 0:
        return ThrowScore(index, release, False, math.inf, math.nan, nan3, nan3, math.nan)
    k = int(down[0])
    frac = height[k] / (height[k] - height[k + 1])
    r = rel[k] + frac * (rel[k + 1] - rel[k])
    n = up[k] + frac * (up[k + 1] - up[k])
    n /= np.linalg.norm(n)
    miss = float(np.linalg.norm(r - (r @ n) * n))
    when = float(t[k] + frac * (t[k + 1] - t[k]))
    b = ball[k] + frac * (ball[k + 1] - ball[k])
    c = cup[k] + frac * (cup[k + 1] - cup[k])
    tilt = math.degrees(math.acos(max(-1.0, min(1.0, -float(n[2])))))
    return ThrowScore(index, release, miss <= CUP_RADIUS_M, miss, when, (float(b[0]), float(b[1]), float(b[2])),
                      (float(c[0]), float(c[1]), float(c[2])), tilt)


def plane_crossing(tracks: PlantTracks, index: int, plane_down_m: float) -> tuple[float, np.ndarray] | None:
    """When and where the ball of a throw truly passed down through ``down = plane_down_m``."""
    mask = tracks.ball_throw == index
    t, d = tracks.ball_time_s[mask], tracks.ball_ned_m[mask]
    hits = np.nonzero((d[:-1, 2] < plane_down_m) & (d[1:, 2] >= plane_down_m))[0]
    if hits.size == 0:
        return None
    k = int(hits[0])
    frac = (plane_down_m - d[k, 2]) / (d[k + 1, 2] - d[k, 2])
    return float(t[k] + frac * (t[k + 1] - t[k])), d[k] + frac * (d[k + 1] - d[k])


@dataclass(slots=True)
class ThrowTrack:
    """What the companion saw and decided during one throw."""

    index: int
    release_time_s: float
    measurements: list[tuple[float, Vec3]] = field(default_factory=list)
    estimates: list[tuple[float, Vec3]] = field(default_factory=list)
    targets: list[InterceptTarget] = field(default_factory=list)
    wait_timeouts: int = 0
    late_samples: int = 0
    done: bool = False


__all__ = [
    "CUP_HEIGHT_M",
    "CUP_RADIUS_M",
    "PlantTracks",
    "ThrowScore",
    "ThrowTrack",
    "cup_pose",
    "plane_crossing",
    "read_tracks",
    "score_throw",
    "tracks_from_records",
]
