"""Missions as TOML files (``configs/missions/*.toml``), validated before anything flies.

A mission is: connect → wait for health → (optionally set parameters) → take off → prime the
setpoint stream (≥ 1 s, PX4 wants proof of life before OFFBOARD) → OFFBOARD → trajectory
segments (each with its controller, trajectory and duration) → hold → land → disarm. Timed
events set vehicle parameters (wind gusts, motor faults) during the flight::

    [mission]
    name = "figure_eight"
    takeoff = "px4"            # "px4": NAV_TAKEOFF; "offboard": the controller lifts off; "none": airborne
    takeoff_altitude_m = 1.5
    prime_s = 1.2
    hold_s = 2.0
    land = true

    [[segment]]
    controller = "mpc"          # registry name; [segment.controller_config] overrides its config
    duration_s = 20.0
    origin = "start"            # trajectory origin: "start" (position at segment start) or "home"
    [segment.trajectory]
    name = "figure_eight"
    radius_m = 1.0

    [[event]]
    time_s = 10.0               # seconds after the first segment starts
    param = "SIM_WIND_N"
    value = 3.5

    [criteria]                 # what "result ok" means for this mission (all optional)
    skip_s = 2.0               # judge from this time after tracking starts (the start transient)
    max_rmse_m = 0.15
    max_error_m = 0.5
    max_overshoot_percent = 20.0   # needs [metrics] step_windows
    max_settling_time_s = 3.0      # needs [metrics] step_windows

Without ``[criteria]`` "ok" only means the mission completed (the results say so).

Unknown keys, wrong types and missing required keys raise :class:`MissionError` naming the file
and the key.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from companion.references import TrajectoryConfigError, from_config


class MissionError(ValueError):
    """A mission file is invalid; the message names the file and the key."""


@dataclass(frozen=True, slots=True)
class Segment:
    """One tracked segment of a mission."""

    controller: str
    duration_s: float
    trajectory: Mapping[str, Any]
    controller_config: Mapping[str, Any] = field(default_factory=dict)
    origin: str = "start"


@dataclass(frozen=True, slots=True)
class ParamEvent:
    """Set a vehicle parameter at a time after tracking starts."""

    time_s: float
    param: str
    value: float


@dataclass(frozen=True, slots=True)
class StepWindow:
    """A window in which overshoot and settling time are measured (seconds after tracking starts)."""

    start_s: float
    end_s: float


@dataclass(frozen=True, slots=True)
class Mission:
    """A validated mission."""

    name: str
    segments: tuple[Segment, ...]
    events: tuple[ParamEvent, ...] = ()
    params: Mapping[str, float] = field(default_factory=dict)
    takeoff: str = "px4"
    takeoff_altitude_m: float = 1.5
    prime_s: float = 1.2
    hold_s: float = 2.0
    land: bool = True
    step_windows: tuple[StepWindow, ...] = ()
    wind_window: StepWindow | None = None
    source: str = "<mission>"
    criteria: Mapping[str, float] = field(default_factory=dict)

    @property
    def tracking_duration_s(self) -> float:
        """Total duration of all segments."""
        return sum(s.duration_s for s in self.segments)


_MISSION_KEYS = {"name", "takeoff", "takeoff_altitude_m", "prime_s", "hold_s", "land", "params", "description"}
_SEGMENT_KEYS = {"controller", "duration_s", "trajectory", "controller_config", "origin"}
_EVENT_KEYS = {"time_s", "param", "value"}
_TOP_KEYS = {"mission", "segment", "event", "metrics", "criteria"}
CRITERIA_KEYS = {"skip_s", "max_rmse_m", "max_error_m", "max_overshoot_percent", "max_settling_time_s"}
_METRICS_KEYS = {"step_windows", "wind_window"}


def _num(source: str, key: str, value: Any, *, positive: bool = False, minimum: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise MissionError(f"{source}: {key} must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise MissionError(f"{source}: {key} must be > 0, got {value!r}")
    if minimum is not None and value < minimum:
        raise MissionError(f"{source}: {key} must be >= {minimum}, got {value!r}")
    return float(value)


def _check_keys(source: str, where: str, table: Mapping[str, Any], allowed: set[str]) -> None:
    if not isinstance(table, Mapping):
        raise MissionError(f"{source}: {where} must be a table")
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise MissionError(f"{source}: unknown key {where}.{unknown[0]} (allowed: {', '.join(sorted(allowed))})")


def _window(source: str, key: str, value: Any) -> StepWindow:
    if not isinstance(value, list) or len(value) != 2:
        raise MissionError(f"{source}: {key} must be [start_s, end_s], got {value!r}")
    a, b = _num(source, key, value[0]), _num(source, key, value[1])
    if b <= a:
        raise MissionError(f"{source}: {key} end must be after start, got {value!r}")
    return StepWindow(a, b)


def parse_mission(data: Mapping[str, Any], source: str = "<mission>") -> Mission:
    """Validate a mission table (as read from TOML)."""
    _check_keys(source, "(top level)", data, _TOP_KEYS)
    m = data.get("mission", {})
    _check_keys(source, "mission", m, _MISSION_KEYS)
    name = m.get("name", Path(source).stem)
    if not isinstance(name, str) or not name:
        raise MissionError(f"{source}: mission.name must be a non-empty string")
    if not isinstance(m.get("description", ""), str):
        raise MissionError(f"{source}: mission.description must be a string")
    land = m.get("land", True)
    if not isinstance(land, bool):
        raise MissionError(f"{source}: mission.land must be true or false, got {land!r}")
    takeoff = m.get("takeoff", "px4")
    if takeoff not in ("px4", "offboard", "none"):
        raise MissionError(f"{source}: mission.takeoff must be 'px4', 'offboard' or 'none', got {takeoff!r}")
    params = m.get("params", {})
    if not isinstance(params, Mapping):
        raise MissionError(f"{source}: mission.params must be a table of NAME = value")
    clean_params = {str(k): _num(source, f"mission.params.{k}", v) for k, v in params.items()}
    raw_segments = data.get("segment")
    if not isinstance(raw_segments, list) or not raw_segments:
        raise MissionError(f"{source}: a mission needs at least one [[segment]]")
    segments = []
    for i, seg in enumerate(raw_segments):
        where = f"segment[{i}]"
        _check_keys(source, where, seg, _SEGMENT_KEYS)
        for req in ("controller", "duration_s", "trajectory"):
            if req not in seg:
                raise MissionError(f"{source}: {where}.{req} is required")
        if not isinstance(seg["controller"], str):
            raise MissionError(f"{source}: {where}.controller must be a controller name")
        if not isinstance(seg["trajectory"], Mapping) or "name" not in seg["trajectory"]:
            raise MissionError(f"{source}: {where}.trajectory must be a table with a 'name'")
        origin = seg.get("origin", "start")
        if origin not in ("start", "home"):
            raise MissionError(f"{source}: {where}.origin must be 'start' or 'home', got {origin!r}")
        cc = seg.get("controller_config", {})
        if not isinstance(cc, Mapping):
            raise MissionError(f"{source}: {where}.controller_config must be a table")
        try:  # built again at segment start; checked here so a typo fails before take-off
            from_config(seg["trajectory"])
        except TrajectoryConfigError as exc:
            raise MissionError(f"{source}: {where}.trajectory: {exc}") from exc
        segments.append(
            Segment(
                controller=seg["controller"],
                duration_s=_num(source, f"{where}.duration_s", seg["duration_s"], positive=True),
                trajectory=dict(seg["trajectory"]),
                controller_config=dict(cc),
                origin=origin,
            )
        )
    events = []
    raw_events = data.get("event", [])
    if not isinstance(raw_events, list):
        raise MissionError(f"{source}: event must be an array of [[event]] tables")
    for i, ev in enumerate(raw_events):
        where = f"event[{i}]"
        _check_keys(source, where, ev, _EVENT_KEYS)
        for req in ("time_s", "param", "value"):
            if req not in ev:
                raise MissionError(f"{source}: {where}.{req} is required")
        if not isinstance(ev["param"], str) or not 0 < len(ev["param"]) <= 16:
            raise MissionError(f"{source}: {where}.param must be a PX4 parameter name (≤ 16 chars)")
        events.append(
            ParamEvent(
                _num(source, f"{where}.time_s", ev["time_s"], minimum=0.0),
                ev["param"],
                _num(source, f"{where}.value", ev["value"]),
            )
        )
    metrics = data.get("metrics", {})
    _check_keys(source, "metrics", metrics, _METRICS_KEYS)
    raw_windows = metrics.get("step_windows", [])
    if not isinstance(raw_windows, list):
        raise MissionError(f"{source}: metrics.step_windows must be a list of [start_s, end_s], got {raw_windows!r}")
    windows = tuple(_window(source, "metrics.step_windows", w) for w in raw_windows)
    wind = _window(source, "metrics.wind_window", metrics["wind_window"]) if "wind_window" in metrics else None
    criteria = _criteria(source, data.get("criteria", {}), sum(s.duration_s for s in segments), bool(windows))
    return Mission(
        name=name,
        segments=tuple(segments),
        events=tuple(sorted(events, key=lambda e: e.time_s)),
        params=clean_params,
        takeoff=takeoff,
        takeoff_altitude_m=_num(source, "mission.takeoff_altitude_m", m.get("takeoff_altitude_m", 1.5), positive=True),
        prime_s=_num(source, "mission.prime_s", m.get("prime_s", 1.2), minimum=1.0),
        hold_s=_num(source, "mission.hold_s", m.get("hold_s", 2.0), minimum=0.0),
        land=land,
        step_windows=windows,
        wind_window=wind,
        source=source,
        criteria=criteria,
    )


def _criteria(source: str, table: Any, tracked_s: float, has_windows: bool) -> dict[str, float]:
    _check_keys(source, "criteria", table, CRITERIA_KEYS)
    out = {k: _num(source, f"criteria.{k}", v, minimum=0.0) for k, v in table.items()}
    if out.get("skip_s", 0.0) >= tracked_s:
        raise MissionError(f"{source}: criteria.skip_s must be shorter than the tracked time ({tracked_s:g} s)")
    for key in ("max_overshoot_percent", "max_settling_time_s"):
        if key in out and not has_windows:
            raise MissionError(f"{source}: criteria.{key} needs [metrics] step_windows to measure it")
    return out


def load_mission(path: str | Path) -> Mission:
    """Read and validate a mission file; errors name the file (and the key)."""
    p = Path(path)
    try:
        with open(p, "rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError as exc:
        raise MissionError(f"{p}: mission file not found") from exc
    except IsADirectoryError as exc:
        raise MissionError(f"{p}: is a directory, not a mission file (give a .toml file)") from exc
    except OSError as exc:
        raise MissionError(f"{p}: cannot read the mission file: {exc.strerror or exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise MissionError(f"{p}: not valid TOML: {exc}") from exc
    return parse_mission(data, str(p))


__all__ = [
    "CRITERIA_KEYS", "Mission", "MissionError", "ParamEvent", "Segment", "StepWindow", "load_mission", "parse_mission",
]
