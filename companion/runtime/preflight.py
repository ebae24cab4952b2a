"""Pre-flight checks: everything a mission file names is checked before anything flies.

A mission file is parsed by :mod:`companion.runtime.mission_config` (keys, types, numbers,
trajectory names); :func:`check_mission` then builds every segment's controller from its config
(the same call :class:`companion.runtime.flight.Flight` makes), so an unknown controller, a bad
controller key or a value out of range is a :class:`MissionError` naming the file, the segment
and the allowed values — before the link is opened, before arming. Event times must fall inside
the tracked time (an event after the last segment would never fire).

Parameters that exist only on the vehicle (an ``[[event]]`` on ``SIM_WIND_X``) cannot be checked
offline: :class:`companion.runtime.flight.Flight` reads every event parameter from the vehicle in
its SET_PARAMS phase, before arming, and aborts with the name if the vehicle does not have it
(PX4 answers PARAM_REQUEST_READ for an unknown name with nothing, MAVLink parameter protocol).

``companion check FILE`` runs these checks (for a ``.py`` mission script: the dry run of
:mod:`companion.runtime.script_check`) and prints a summary, exit 0 or 2.
"""

from __future__ import annotations

import math
from pathlib import Path

from companion.controller_configs import controller_config
from companion.controllers import make_controller
from companion.controllers.base import ControllerConfigError
from companion.runtime.mission_config import Mission, MissionError, load_mission

# The loop's rate: PX4 wants offboard setpoints at > 2 Hz (COM_OF_LOSS_T 1 s default, 0.5 s between
# setpoints is the documented minimum); above 1 kHz the timer and the link are the limit, not the MPC.
MIN_RATE_HZ = 2.0
MAX_RATE_HZ = 1000.0


def check_rate_hz(value: float) -> float:
    """A loop rate: a finite number in [MIN_RATE_HZ, MAX_RATE_HZ] Hz, else ValueError naming both."""
    if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
        raise ValueError(f"rate must be a finite number of Hz, got {value!r}")
    if not MIN_RATE_HZ <= value <= MAX_RATE_HZ:
        raise ValueError(f"rate must be between {MIN_RATE_HZ:g} and {MAX_RATE_HZ:g} Hz, got {value:g}")
    return float(value)


def check_mission(mission: Mission, *, controller_override: str | None = None) -> None:
    """Build every segment's controller; check event times. Raises MissionError naming file and key."""
    src = mission.source
    for i, seg in enumerate(mission.segments):
        name = controller_override or seg.controller
        seg_config = seg.controller_config if name == seg.controller else {}
        try:
            make_controller(controller_config(name, seg_config))
        except ControllerConfigError as exc:
            raise MissionError(f"{src}: segment[{i}].controller {name!r}: {exc}") from exc
        except (TypeError, ValueError) as exc:
            raise MissionError(f"{src}: segment[{i}].controller_config for {name!r}: {exc}") from exc
    total = mission.tracking_duration_s
    for i, ev in enumerate(mission.events):
        if ev.time_s >= total:
            raise MissionError(
                f"{src}: event[{i}].time_s = {ev.time_s:g} is after the last segment ends ({total:g} s): it would "
                "never fire (allowed: 0 <= time_s < total segment duration)"
            )


def load_checked_mission(path: str | Path, *, controller_override: str | None = None) -> Mission:
    """:func:`load_mission` then :func:`check_mission`."""
    mission = load_mission(path)
    check_mission(mission, controller_override=controller_override)
    return mission


def mission_summary(mission: Mission) -> list[str]:
    """What ``companion check`` prints for a valid mission file."""
    lines = [f"{mission.source}: ok — mission {mission.name!r}, {mission.tracking_duration_s:g} s tracked"]
    for i, seg in enumerate(mission.segments):
        lines.append(f"  segment[{i}]: {seg.controller} on {seg.trajectory['name']} for {seg.duration_s:g} s")
    for i, ev in enumerate(mission.events):
        lines.append(f"  event[{i}]: {ev.param} = {ev.value:g} at {ev.time_s:g} s (the vehicle is asked before arming)")
    return lines


__all__ = [
    "MAX_RATE_HZ",
    "MIN_RATE_HZ",
    "check_mission",
    "check_rate_hz",
    "load_checked_mission",
    "mission_summary",
]
