"""The dry run of a mission script: ``main(drone)`` against a recording stand-in, no vehicle.

``companion run SCRIPT.py`` (and ``companion check SCRIPT.py``) first call the script's
``main(drone)`` with a :class:`DryDrone`: every call is checked exactly as the real
:class:`companion.runtime.script_api.Drone` would check it — ``fly`` builds the same one-segment
:class:`Mission` through :func:`parse_mission` and :func:`check_mission` (controller, trajectory
name and keys, numbers), ``set_param`` wants a PX4 name (≤ 16 characters) and a finite value,
``takeoff`` a positive finite altitude — and recorded. A bad call raises :class:`ScriptCheckError`
naming the script and its line; any other exception from the script in the dry run is reported
the same way. Only when the whole dry run passes is the link opened and ``main`` called again for
real, so a typo never arms the vehicle.

The stand-in answers what scripts read back: ``drone.vehicle.state`` (hovering where the last
take-off put it), ``drone.vehicle.status`` (armed and mode as the calls left them), and ``fly``
returns a flight with an empty record. ``drone.dry_run`` is True during the check: a script runs
twice, so its side effects should not mind (or test ``drone.dry_run``).
"""

from __future__ import annotations

import math
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from companion.runtime.flight_types import Phase
from companion.runtime.mission_config import Mission, MissionError, parse_mission
from companion.runtime.preflight import check_mission
from companion.runtime.run_record import RunRecord
from mavlink_bridge.types import FlightMode, LandedState, VehicleState, VehicleStatus


class ScriptCheckError(ValueError):
    """A mission script would fail; the message names the script, the line and what was wrong."""


def script_mission(
    controller: str, trajectory: Mapping[str, Any], duration_s: float, origin: str,
    controller_config: Mapping[str, Any] | None, source: str,
) -> Mission:
    """The one-segment mission ``drone.fly`` flies, validated like a mission file (MissionError)."""
    if not isinstance(trajectory, Mapping):
        raise MissionError(f"{source}: trajectory must be a table like {{'name': 'circle'}}, got {trajectory!r}")
    segment: dict[str, Any] = {"controller": controller, "duration_s": duration_s, "trajectory": dict(trajectory),
                               "origin": origin, "controller_config": dict(controller_config or {})}
    name = f"script:{trajectory.get('name')}"
    mission = parse_mission(
        {"mission": {"name": name, "takeoff": "none", "land": False, "hold_s": 0.5}, "segment": [segment]}, source
    )
    check_mission(mission)
    return mission


@dataclass(slots=True)
class DryFlight:
    """What ``DryDrone.fly`` returns: the checked mission and an empty record."""

    mission: Mission
    record: RunRecord = field(default_factory=RunRecord)
    phase: Phase = Phase.DONE
    error: str | None = None

    def controller_fallbacks(self) -> int:
        """No flight, no fallbacks."""
        return 0


@dataclass(slots=True)
class DryVehicle:
    """The parts of a VehicleLink a script reads back, as the recorded calls left them."""

    url: str
    altitude_m: float = 0.0
    armed: bool = False
    mode: FlightMode = FlightMode.HOLD

    @property
    def state(self) -> VehicleState:
        """Hovering at the last take-off altitude, at the origin."""
        return VehicleState(0.0, (0.0, 0.0, -self.altitude_m), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))

    @property
    def status(self) -> VehicleStatus:
        """Armed and mode as recorded."""
        landed = LandedState.IN_AIR if self.altitude_m > 0 else LandedState.ON_GROUND
        return VehicleStatus(0.0, self.armed, self.mode, landed)


class DryDrone:
    """Same methods as :class:`companion.runtime.script_api.Drone`; checks and records, flies nothing."""

    dry_run = True

    def __init__(self, script: Path, url: str = "<dry run>") -> None:
        self.script = script
        self.vehicle = DryVehicle(url)
        self.calls: list[str] = []
        self.flights: list[DryFlight] = []

    def _where(self, what: str) -> str:
        lines = [f.lineno for f in traceback.extract_stack() if _same(f.filename, self.script)]
        return f"{self.script}:{lines[-1]}: {what}" if lines else f"{self.script}: {what}"

    def _record(self, call: str) -> None:
        self.calls.append(call)

    def _number(self, what: str, key: str, value: Any, *, positive: bool = False) -> float:
        ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
        if not ok or (positive and value <= 0):
            need = "a finite number > 0" if positive else "a finite number"
            raise ScriptCheckError(self._where(f"{what}: {key} must be {need}, got {value!r}"))
        return float(value)

    def wait_until_ready(self, timeout_s: float = 15.0) -> None:
        """Checked: the timeout."""
        self._number("drone.wait_until_ready", "timeout_s", timeout_s, positive=True)
        self._record("wait_until_ready")

    def set_param(self, name: str, value: float) -> None:
        """Checked: a PX4 parameter name and a finite value (the vehicle checks that it exists)."""
        if not isinstance(name, str) or not 0 < len(name) <= 16:
            raise ScriptCheckError(self._where(f"drone.set_param: name must be a PX4 parameter name "
                                               f"(1-16 characters), got {name!r}"))
        self._number("drone.set_param", name, value)
        self._record(f"set_param {name}={value}")

    def arm(self) -> None:
        """Recorded."""
        self.vehicle.armed = True
        self._record("arm")

    def disarm(self) -> None:
        """Recorded."""
        self.vehicle.armed = False
        self._record("disarm")

    def takeoff(self, altitude_m: float | None = None, timeout_s: float = 30.0) -> None:
        """Checked: altitude and timeout (arming is not required here: a ground station may have armed)."""
        if altitude_m is not None:
            self._number("drone.takeoff", "altitude_m", altitude_m, positive=True)
        self._number("drone.takeoff", "timeout_s", timeout_s, positive=True)
        self.vehicle.altitude_m = 2.5 if altitude_m is None else float(altitude_m)
        self._record("takeoff")

    def fly(self, controller: str, trajectory: Mapping[str, Any], duration_s: float, *,
            origin: str = "start", controller_config: Mapping[str, Any] | None = None) -> DryFlight:
        """Checked like a mission segment: controller, trajectory, duration, origin, config."""
        try:
            mission = script_mission(controller, trajectory, duration_s, origin, controller_config,
                                     self._where("drone.fly"))
        except MissionError as exc:
            raise ScriptCheckError(str(exc)) from exc
        flight = DryFlight(mission)
        self.flights.append(flight)
        self.vehicle.mode = FlightMode.HOLD
        self._record(f"fly {controller} on {mission.segments[0].trajectory['name']} for {duration_s:g} s")
        return flight

    def land(self, timeout_s: float = 60.0) -> None:
        """Checked: the timeout."""
        self._number("drone.land", "timeout_s", timeout_s, positive=True)
        self.vehicle.altitude_m, self.vehicle.armed = 0.0, False
        self._record("land")


def _same(filename: str, script: Path) -> bool:
    return Path(filename).resolve() == script.resolve()


def dry_run(script: Path, entry: Callable[[Any], object]) -> DryDrone:
    """Call ``entry(DryDrone)``; raises ScriptCheckError naming the script line on any failure."""
    drone = DryDrone(script)
    try:
        entry(drone)
    except ScriptCheckError:
        raise
    except Exception as exc:
        frames = [f for f in traceback.extract_tb(exc.__traceback__) if _same(f.filename, script)]
        where = f"{script}:{frames[-1].lineno}" if frames else str(script)
        raise ScriptCheckError(
            f"{where}: the dry run of main(drone) failed before anything flew: {type(exc).__name__}: {exc}"
        ) from exc
    return drone


__all__ = ["DryDrone", "DryFlight", "DryVehicle", "ScriptCheckError", "dry_run", "script_mission"]
