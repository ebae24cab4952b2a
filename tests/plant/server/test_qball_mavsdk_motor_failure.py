"""MAVSDK's Failure plugin against ``plant-sitl --airframe qball_x4``: a motor off in a hover brings the Qball down.

Real time (``--speed-factor 2``), MAVSDK as a companion computer: take off to 2 m (Takeoff -> Hold), check the hover,
``failure.inject(SYSTEM_MOTOR, OFF, 1)`` (ACCEPTED or MAVSDK raises), then the altitude falls; a motor instance
that does not exist is DENIED (MAVSDK raises FailureError with that result) and leaves the flight alone.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import pytest
from conftest import free_udp_port, start_sitl

pytestmark = pytest.mark.sitl
SPEED = 2.0


def _wait(predicate: Callable[[], bool], timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
        time.sleep(0.02)  # real-time subprocess under test: wall time is inherent here


def test_mavsdk_failure_plugin_motor_off_brings_the_qball_down() -> None:
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.failure import Failure, FailureError, FailureResult, FailureType, FailureUnit
    from mavsdk.plugins.telemetry import Telemetry

    port = free_udp_port()
    args = ("--speed-factor", str(SPEED), "--seed", "7", "--airframe", "qball_x4", "--param", "SYS_FAILURE_EN=1")
    with start_sitl(*args, api_remote_port=port):
        mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER))
        failure: Failure | None = None
        try:
            assert int(mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")) == 0
            system = mavsdk.first_autopilot(10.0)
            assert system is not None, "MAVSDK found no autopilot"
            action, telemetry = Action(system), Telemetry(system)
            failure = Failure(system)  # reads SYS_FAILURE_EN (1 from --param)

            def altitude_m() -> float:
                return float(-telemetry.position_velocity_ned().position.down_m)

            _wait(lambda: telemetry.health().is_armable, 10.0, "armable")
            action.set_takeoff_altitude(2.0)
            action.arm()
            action.takeoff()
            _wait(lambda: telemetry.flight_mode().name == "HOLD" and abs(altitude_m() - 2.0) < 0.1, 40.0 / SPEED,
                  "Hold at 2 m")  # fmt: skip
            with pytest.raises(FailureError) as refused:
                failure.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF, 9)
            assert refused.value.result == FailureResult.DENIED
            time.sleep(1.0 / SPEED)  # one simulated second of hover: the refused command changed nothing
            hover = altitude_m()
            assert abs(hover - 2.0) < 0.15, hover
            failure.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF, 1)  # raises unless ACCEPTED
            fell: list[float] = []
            _wait(lambda: fell.append(altitude_m()) or fell[-1] < hover - 1.0, 3.0 / SPEED, "the fall")
            print(f"\nMAVSDK Failure plugin, Qball motor 1 off: {hover:.2f} m -> {fell[-1]:.2f} m")
        finally:
            if failure is not None:
                failure.destroy()
            mavsdk.destroy()
