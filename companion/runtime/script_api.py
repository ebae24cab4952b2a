"""A small synchronous API for mission scripts, in the shape of the MAVSDK examples.

``companion run my_mission.py --connect udpin://0.0.0.0:14540`` imports the script and calls
its ``main(drone)``::

    def main(drone):
        drone.wait_until_ready()
        drone.set_param("MIS_TAKEOFF_ALT", 2.0)
        drone.arm()
        drone.takeoff(altitude_m=2.0)
        drone.fly("mpc", {"name": "circle", "radius_m": 1.0}, duration_s=15)
        drone.land()

Before the link opens, ``main(drone)`` runs once against a recording stand-in that checks every call
(:mod:`companion.runtime.script_check`): a typo in a controller or trajectory name stops the run
with the script's line, exit 2, nothing flown. Blocking calls keep the link serviced; ``fly``
streams a fresh controller setpoint on every tick (never a stale one) and returns when the segment
is done. Errors raise BridgeError
subclasses (CommandRejected, CommandTimeout, LinkLost) with a clear message; ``run_script``
turns them into a non-zero exit code.
"""

from __future__ import annotations

import contextlib
import importlib.util
import logging
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, cast

from companion.runtime.flight import Flight
from companion.runtime.loop import LoopStats, ProgressBar, run_lockstep, run_realtime
from companion.runtime.mission_config import MissionError
from companion.runtime.safe_stop import StopSignals, command_safe_mode
from companion.runtime.script_check import ScriptCheckError, dry_run, script_mission
from companion.runtime.signing import require_signed_vehicle
from mavlink_bridge.commands import arm, disarm, land, takeoff
from mavlink_bridge.commands import hold as hold_mode
from mavlink_bridge.errors import BridgeError, LinkError
from mavlink_bridge.signing import SigningState
from mavlink_bridge.types import FlightMode, LandedState
from mavlink_bridge.vehicle_link import VehicleLink

log = logging.getLogger(__name__)


class Drone:
    """What a mission script talks to."""

    dry_run = False  # True on the stand-in of the dry run (script_check.DryDrone)

    def __init__(self, vehicle: VehicleLink, *, lockstep: bool = False, rate_hz: float = 50.0,
                 progress: bool | None = None, stop: StopSignals | None = None, on_interrupt: str = "hold") -> None:
        self.vehicle = vehicle
        self.lockstep = lockstep
        self.rate_hz = rate_hz
        self.progress = progress
        self.stop = stop
        self.on_interrupt = on_interrupt
        self.flights: list[tuple[Flight, LoopStats]] = []

    def wait_until_ready(self, timeout_s: float = 15.0) -> None:
        """Wait for the vehicle, its telemetry and PX4's 'can arm' health bit."""
        self.vehicle.wait_for_vehicle(timeout_s)

        def ready() -> bool:
            h = self.vehicle.telemetry.health
            return self.vehicle.state is not None and h is not None and h.is_armable

        if not self._wait(ready, timeout_s):
            raise LinkError(f"vehicle on {self.vehicle.url} never reported ready to arm")

    def _wait(self, predicate: Any, timeout_s: float) -> bool:
        if self.lockstep:
            # A lockstep vehicle only moves when granted: keep granting while waiting.
            period = 1.0 / self.rate_hz
            deadline = timeout_s / period
            steps = 0
            while not predicate():
                req = self.vehicle.wait_for_step(1.0)
                if req is None:
                    self.vehicle.raise_if_lost()
                    return False
                self.vehicle.lockstep.grant(req.time_s + period)
                steps += 1
                if steps > deadline:
                    return False
            return True
        return self.vehicle.wait_until(predicate, timeout_s)

    def set_param(self, name: str, value: float) -> None:
        """PARAM_SET with echo check."""
        pending = self.vehicle.set_param(name, value)
        if not self._wait(lambda: pending.done, 5.0) or not pending.ok:
            raise BridgeError(f"setting {name}: {pending.describe()}")

    def _get_param(self, name: str) -> float:
        pending = self.vehicle.get_param(name)
        if not self._wait(lambda: pending.done, 5.0) or not pending.ok or pending.value is None:
            raise BridgeError(f"reading {name}: {pending.describe()}")
        return float(pending.value)

    def _command(self, cmd: Any, what: str) -> None:
        pending = self.vehicle.send_command(cmd)
        if not self._wait(lambda: pending.done, 10.0) or not pending.accepted:
            raise BridgeError(f"{what}: {pending.describe()}")

    def arm(self) -> None:
        """Arm."""
        self._command(arm(), "arm")

    def disarm(self) -> None:
        """Disarm (on the ground)."""
        self._command(disarm(), "disarm")

    def takeoff(self, altitude_m: float | None = None, timeout_s: float = 30.0) -> None:
        """NAV_TAKEOFF (MIS_TAKEOFF_ALT unless altitude_m is given) and wait until it holds."""
        if altitude_m is not None:
            self.set_param("MIS_TAKEOFF_ALT", altitude_m)
            target = altitude_m
        else:
            # The vehicle is in Hold before NAV_TAKEOFF too: only the altitude tells the climb is done.
            target = self._get_param("MIS_TAKEOFF_ALT")
        self._command(takeoff(), "takeoff")

        def up() -> bool:
            s, st = self.vehicle.state, self.vehicle.status
            return (s is not None and st is not None and st.mode == FlightMode.HOLD
                    and -s.position_ned_m[2] >= target - 0.15)

        if not self._wait(up, timeout_s):
            raise BridgeError("takeoff did not complete in time")

    def fly(self, controller: str, trajectory: Mapping[str, Any], duration_s: float, *,
            origin: str = "start", controller_config: Mapping[str, Any] | None = None) -> Flight:
        """Prime, OFFBOARD, track ``trajectory`` with ``controller`` for ``duration_s``, then hold."""
        try:  # checked in the dry run already; again here for scripts that call Drone directly
            mission = script_mission(controller, trajectory, duration_s, origin, controller_config, "drone.fly")
        except MissionError as exc:
            raise BridgeError(f"not flown: {exc}") from exc
        flight = Flight(self.vehicle, mission, rate_hz=self.rate_hz)
        run = run_lockstep if self.lockstep else run_realtime
        bar = ProgressBar(mission.tracking_duration_s, enabled=self.progress)
        stop = self.stop

        def tick_done(f: Flight, t: float) -> None:
            bar(f, t)
            if stop is not None and stop.requested is not None:
                f.safe_stop_wanted = True
                f.abort(f"interrupted by {stop.requested}")

        try:
            with stop.in_loop() if stop is not None else contextlib.nullcontext():
                stats = run(self.vehicle, flight, rate_hz=self.rate_hz, progress=tick_done)
        finally:
            bar.close()
        self.flights.append((flight, stats))
        if flight.safe_stop_wanted:
            outcome = command_safe_mode(self.vehicle, self.on_interrupt, lockstep=self.lockstep, rate_hz=self.rate_hz)
            raise BridgeError(f"flight aborted: {flight.error}; commanded {self.on_interrupt}: {outcome}")
        if flight.error is not None:
            raise BridgeError(f"flight aborted: {flight.error}")
        # Hand over to PX4's own Hold at once, instead of letting the offboard-loss failsafe fire.
        self._command(hold_mode(armed=True), "hold")
        return flight

    def land(self, timeout_s: float = 60.0) -> None:
        """NAV_LAND and wait for the auto-disarm."""
        self._command(land(), "land")

        def down() -> bool:
            st = self.vehicle.status
            return st is not None and not st.armed and st.landed_state != LandedState.IN_AIR

        if not self._wait(down, timeout_s):
            raise BridgeError("landing did not finish in time")


def run_script(
    path: Path, url: str, *, lockstep: bool = False, signing: SigningState | None = None,
    progress: bool | None = None, flights: list[tuple[Flight, LoopStats]] | None = None,
    stop: StopSignals | None = None, on_interrupt: str = "hold", rate_hz: float = 50.0,
) -> int:
    """Dry-run then run ``path``'s ``main(drone)``; 0 on success, 1 on a flight error, 2 when the check fails.

    ``signing``: sign all traffic and require a signing vehicle (``--signing-key[-file]``).
    ``flights``: filled with every ``drone.fly`` (flight, stats), for the results table.
    """
    entry = load_script(path)
    if isinstance(entry, str):
        print(f"companion: {entry}", file=sys.stderr)
        return 2
    try:
        dry_run(path, entry)
    except ScriptCheckError as exc:
        print(f"companion: {exc} (nothing flown)", file=sys.stderr)
        return 2
    with VehicleLink.connect(url, lockstep=lockstep, signing=signing) as vehicle:
        drone = Drone(vehicle, lockstep=lockstep, rate_hz=rate_hz, progress=progress, stop=stop,
                      on_interrupt=on_interrupt)
        try:
            if signing is not None:
                vehicle.wait_for_vehicle(15.0)
                require_signed_vehicle(vehicle)
            entry(drone)
        except LinkError as exc:
            print(f"companion: {exc}", file=sys.stderr)
            return 3
        except BridgeError as exc:
            print(f"companion: {exc}", file=sys.stderr)
            return 1
        finally:
            if flights is not None:
                flights.extend(drone.flights)
    return 0


def load_script(path: Path) -> Callable[[Any], object] | str:
    """The script's ``main``, or why it cannot be had (exceptions at import time included)."""
    if not path.is_file():
        return f"mission script {path} not found" + (" (it is a directory)" if path.is_dir() else "")
    spec = importlib.util.spec_from_file_location("companion_mission_script", path)
    if spec is None or spec.loader is None:
        return f"cannot load {path}"
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except Exception as exc:  # a syntax error or a failing import in the user's script
        return f"{path}: the script failed to load: {type(exc).__name__}: {exc}"
    entry = getattr(module, "main", None)
    if not callable(entry):
        return f"{path} has no main(drone) function"
    return cast(Callable[[Any], object], entry)


__all__ = ["Drone", "load_script", "run_script"]
