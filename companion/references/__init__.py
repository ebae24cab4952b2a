"""Reference trajectories for the outer-loop controllers, and a factory from config tables.

``from_config({"name": "circle", "radius_m": 2.0})`` (or ``{"name": ..., "params": {...}}``)
builds one of :data:`TRAJECTORIES`; an unknown name or key raises
:class:`TrajectoryConfigError` naming it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any

from companion.references.base import (
    TimeShifted,
    Trajectory,
    TrajectoryConfigError,
    TrajectoryPoint,
    VectorTrajectory,
    evaluate_preview,
    evaluate_stack,
    evaluate_times,
    preview_pieces,
    preview_times,
    sample_preview,
    split_stack,
)
from companion.references.papers import PiLambdaDHelix, PiLambdaDSquare, TubeMpcPaperTrajectory
from companion.references.preview import PreviewGrid, PreviewPiece
from companion.references.shapes import Circle, FigureEight, Helix, Hover, Waypoints
from companion.references.steps import SetpointSteps

TRAJECTORIES: dict[str, type[VectorTrajectory]] = {
    "hover": Hover,
    "waypoints": Waypoints,
    "circle": Circle,
    "helix": Helix,
    "figure_eight": FigureEight,
    "tube_mpc_paper": TubeMpcPaperTrajectory,
    "pilambdad_square": PiLambdaDSquare,
    "pilambdad_helix": PiLambdaDHelix,
    "setpoint_steps": SetpointSteps,
}


def _vec3(name: str, value: Any) -> tuple[float, float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise TrajectoryConfigError(f"{name} must be a list of 3 numbers (NED), got {value!r}")
    return (float(value[0]), float(value[1]), float(value[2]))


def _convert(name: str, value: Any) -> Any:
    if name == "points_ned_m":
        if not isinstance(value, (list, tuple)):
            raise TrajectoryConfigError(f"points_ned_m must be a list of [n, e, d] points, got {value!r}")
        return tuple(_vec3(f"points_ned_m[{i}]", p) for i, p in enumerate(value))
    if name.endswith("_ned_m"):
        return _vec3(name, value)
    if isinstance(value, list):
        return tuple(float(x) for x in value)
    return value


def from_config(
    config: Mapping[str, Any], extra: Mapping[str, type[VectorTrajectory]] | None = None
) -> VectorTrajectory:
    """Build a trajectory from ``{"name": ..., <params>}`` or ``{"name": ..., "params": {...}}``.

    ``extra``: trajectory types of higher layers beside :data:`TRAJECTORIES` (the mission loader passes seed 004's
    ``flatness_004``, :data:`companion.ftc.flatness_reference.FTC_TRAJECTORIES`).
    """
    known = {**TRAJECTORIES, **(extra or {})}
    if "name" not in config:
        raise TrajectoryConfigError(f"trajectory config needs a 'name' (one of {sorted(known)})")
    name = config["name"]
    cls: Callable[..., VectorTrajectory] | None = known.get(name)
    if cls is None:
        raise TrajectoryConfigError(f"unknown trajectory name {name!r}; known: {sorted(known)}")
    params = {k: v for k, v in config.items() if k != "name"}
    if set(params) == {"params"} and isinstance(params["params"], Mapping):
        params = dict(params["params"])
    allowed = {f.name for f in dataclasses.fields(known[name]) if f.init}  # type: ignore[arg-type]
    for key in params:
        if key not in allowed:
            raise TrajectoryConfigError(
                f"unknown key {key!r} for trajectory {name!r}; expected one of {sorted(allowed)}"
            )
    try:
        kwargs = {k: _convert(k, v) for k, v in params.items()}
        return cls(**kwargs)
    except TrajectoryConfigError:
        raise
    except (TypeError, ValueError) as exc:
        raise TrajectoryConfigError(f"trajectory {name!r}: bad parameter value ({exc})") from exc


__all__ = [
    "TRAJECTORIES",
    "Circle",
    "FigureEight",
    "Helix",
    "Hover",
    "PiLambdaDHelix",
    "PiLambdaDSquare",
    "PreviewGrid",
    "PreviewPiece",
    "SetpointSteps",
    "TimeShifted",
    "Trajectory",
    "TrajectoryConfigError",
    "TrajectoryPoint",
    "TubeMpcPaperTrajectory",
    "VectorTrajectory",
    "Waypoints",
    "evaluate_preview",
    "evaluate_stack",
    "evaluate_times",
    "from_config",
    "preview_pieces",
    "preview_times",
    "sample_preview",
    "split_stack",
]
