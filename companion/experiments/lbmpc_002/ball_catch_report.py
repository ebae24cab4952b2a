"""The ball-catching figure (seed 002 Fig. 5) from the companion's records and the plant's truth.

Side view of one throw (the caught one for which the vehicle moved furthest): the measurements and observer
estimates of the ball, the predicted catch points as they were updated, the ball's true path, the
vehicle's path and a cartoon of the vehicle and cup at the crossing; beside it, where every ball
crossed the cup plane relative to the cup centre. The side view is the vertical plane through
the throw's horizontal direction, with the origin below the cup at the crossing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from companion.experiments.lbmpc_002.ball_scoring import (
    CUP_HEIGHT_M,
    CUP_RADIUS_M,
    PlantTracks,
    ThrowScore,
    ThrowTrack,
    cup_pose,
    score_throw,
)
from companion.reports.plots import plot_ball_catch

ARM_LENGTH_M = 0.21  # AscTec Pelican arm (configs/airframes/asctec_pelican.toml)


def _project(points_ned: np.ndarray, origin: np.ndarray, direction: np.ndarray) -> np.ndarray:
    p = np.asarray(points_ned, dtype=float).reshape(-1, 3) - origin
    return np.column_stack([p[:, :2] @ direction, -p[:, 2]])


def _cartoon(centre: np.ndarray, up: np.ndarray, origin: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Body (rotor to rotor), cup post and cup opening in the side plane, as one polyline."""
    c = _project(centre[None], origin, direction)[0]
    n = np.array([up[:2] @ direction, -up[2]])
    n /= np.linalg.norm(n) or 1.0
    side = np.array([n[1], -n[0]])
    cup = c + CUP_HEIGHT_M * n
    return np.array([c - ARM_LENGTH_M * side, c + ARM_LENGTH_M * side, c, cup, cup - CUP_RADIUS_M * side,
                     cup + CUP_RADIUS_M * side])


def _most_travelled(throws: Sequence[ThrowTrack], scores: Sequence[ThrowScore], tracks: PlantTracks) -> int | None:
    """The caught throw (else any) for which the vehicle moved furthest: the most telling side view."""
    best, best_key = None, (False, -1.0)
    for i, (track, score) in enumerate(zip(throws, scores, strict=True)):
        if not math.isfinite(score.crossing_time_s) or tracks.vehicle_time_s.size == 0:
            continue
        start = [float(np.interp(track.release_time_s, tracks.vehicle_time_s, tracks.vehicle_ned_m[:, k]))
                 for k in range(2)]
        travel = math.dist(start, score.cup_crossing_ned_m[:2])
        if (score.caught, travel) > best_key:
            best, best_key = i, (score.caught, travel)
    return best


def write_report(
    folder: Path, result: dict[str, Any], throws: Sequence[ThrowTrack], tracks: PlantTracks
) -> dict[str, str]:
    """Write ``ball_catching.png``; returns the file paths written."""
    scores = [score_throw(tracks, t.index) for t in throws]
    shown = _most_travelled(throws, scores, tracks)
    side: dict[str, tuple[np.ndarray, str]] = {}
    if shown is not None and math.isfinite(scores[shown].crossing_time_s):
        track, score = throws[shown], scores[shown]
        cross = np.array(score.cup_crossing_ned_m)
        origin = np.array([cross[0], cross[1], 0.0])
        meas = np.array([p for _, p in track.measurements]).reshape(-1, 3)
        heading = cross[:2] - meas[0, :2] if len(meas) else np.array([1.0, 0.0])
        direction = heading / (np.linalg.norm(heading) or 1.0)
        mask = tracks.ball_throw == track.index
        vmask = (tracks.vehicle_time_s >= track.release_time_s) & (tracks.vehicle_time_s <= score.crossing_time_s)
        centre, up = cup_pose(tracks, np.array([score.crossing_time_s]))
        side = {
            "ball measurements": (_project(meas, origin, direction), "."),
            "ball estimates (observer)": (_project(np.array([p for _, p in track.estimates]), origin, direction),
                                          "-"),
            "ball truth": (_project(tracks.ball_ned_m[mask], origin, direction), ":"),
            "predicted catch point": (
                _project(np.array([t.crossing_ned_m for t in track.targets]), origin, direction), "x"),
            "vehicle body path": (_project(tracks.vehicle_ned_m[vmask], origin, direction), "m-"),
            "vehicle at the crossing": (
                _cartoon(centre[0] - CUP_HEIGHT_M * up[0], up[0], origin, direction), "k-"),
        }
        title = (f"throw {track.index}: {'caught' if score.caught else 'missed'}, "
                 f"miss {100 * score.miss_distance_m:.1f} cm, tilt {score.tilt_deg:.1f} deg")
    else:
        title = "no throw crossed the cup plane"
    rel = [np.subtract(s.ball_crossing_ned_m, s.cup_crossing_ned_m)[:2] for s in scores
           if math.isfinite(s.miss_distance_m)]
    caught = [s.caught for s in scores if math.isfinite(s.miss_distance_m)]
    title = f"{result['controller']}: {result['catches']}/{result['throws']} caught. " + title
    png = plot_ball_catch(side, np.array(rel).reshape(-1, 2), np.array(caught, dtype=bool), CUP_RADIUS_M,
                          folder / "ball_catching.png", title)
    return {"json": str(folder / "ball_catching.json"), "png": str(png)}


__all__ = ["write_report"]
