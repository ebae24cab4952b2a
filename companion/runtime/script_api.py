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

Blocking calls keep the link serviced; ``fly`` streams a fresh controller setpoint on every
tick (never a stale one) and returns when the segment is done. Errors raise BridgeError
subclasses (CommandRejected, CommandTimeout, LinkLost) with a clear message; ``run_script``
turns them into a non-zero exit code.
"""

from __future__ import annotations

import importlib.util
import logging
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from companion.runtime.flight import Flight
from companion.runtime.loop import LoopStats, run_lockstep, run_realtime
from companion.runtime.mission_config import Mission, Segment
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

    def __init__(self, vehicle: VehicleLink, *, lockstep: bool = False, rate_hz: float = 50.0) -> None:
        self.vehicle = vehicle
        self.lockstep = lockstep
        self.rate_hz = rate_hz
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
        mission = Mission(
            name=f"script:{trajectory.get('name')}",
            segments=(Segment(controller, duration_s, dict(trajectory), dict(controller_config or {}), origin),),
            takeoff="none", land=False, hold_s=0.5,
        )
        flight = Flight(self.vehicle, mission, rate_hz=self.rate_hz)
        run = run_lockstep if self.lockstep else run_realtime
        stats = run(self.vehicle, flight, rate_hz=self.rate_hz)
        self.flights.append((flight, stats))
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


def run_script(path: Path, url: str, *, lockstep: bool = False, signing: SigningState | None = None) -> int:
    """Import ``path`` and call its ``main(drone)``; 0 on success, 1 on a flight error.

    ``signing``: sign all traffic and require a signing vehicle (``--signing-key[-file]``).
    """
    if not path.is_file():
        print(f"companion: mission script {path} not found", file=sys.stderr)
        return 2
    spec = importlib.util.spec_from_file_location("companion_mission_script", path)
    if spec is None or spec.loader is None:
        print(f"companion: cannot load {path}", file=sys.stderr)
        return 2
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    entry = getattr(module, "main", None)
    if not callable(entry):
        print(f"companion: {path} has no main(drone) function", file=sys.stderr)
        return 2
    with VehicleLink.connect(url, lockstep=lockstep, signing=signing) as vehicle:
        try:
            if signing is not None:
                vehicle.wait_for_vehicle(15.0)
                require_signed_vehicle(vehicle)
            entry(Drone(vehicle, lockstep=lockstep))
        except LinkError as exc:
            print(f"companion: {exc}", file=sys.stderr)
            return 3
        except BridgeError as exc:
            print(f"companion: {exc}", file=sys.stderr)
            return 1
    return 0


__all__ = ["Drone", "run_script"]
