"""One seed 001 flight: plant-sitl in lockstep over UDP, the companion's pild controller, the scenario's mission.

The path ``companion fly --lockstep`` takes (:func:`~companion.runtime.sitl_process.start_sitl`, a UDP
:class:`~mavlink_bridge.vehicle_link.VehicleLink`, :class:`~companion.runtime.flight.Flight` stepped by
:func:`~companion.runtime.loop.run_lockstep`), plus a tick hook that keeps each tracking row's law outputs
(the u of eq. 32 per axis: tilt rad for x, y, thrust N for z). A vehicle that never answers is a failed run
(``result = "error"``), never an exception out of the campaign.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import cast

import numpy as np

from companion.experiments.pild_001.scenario import PildScenario
from companion.runtime.flight import Flight, TickInfo
from companion.runtime.loop import run_lockstep
from companion.runtime.sitl_process import start_sitl
from mavlink_bridge.errors import BridgeError
from mavlink_bridge.vehicle_link import VehicleLink

LOCKSTEP_TIMEOUT_S = 10.0  # as the seed 003 bench: a busy 2-core machine can starve a process this long
_LOGGED = ("u_x_rad", "u_y_rad", "u_z_n")


@dataclass(frozen=True)
class FlightData:
    """What one flight recorded (tracking rows only), plus how it ended."""

    label: str
    seed: int
    time_s: np.ndarray
    position_ned_m: np.ndarray
    reference_ned_m: np.ndarray
    euler_rad: np.ndarray
    euler_setpoint_rad: np.ndarray
    thrust_setpoint: np.ndarray
    law_output: np.ndarray  # (n, 3): u_x [rad], u_y [rad], u_z [N]
    result: str
    error: str | None
    wall_time_s: float

    @property
    def ok(self) -> bool:
        """The mission completed."""
        return self.result == "ok"


def failed(label: str, seed: int, error: str, wall_s: float) -> FlightData:
    """A run that did not fly."""
    e3, e1 = np.zeros((0, 3)), np.zeros(0)
    return FlightData(label, seed, e1, e3, e3, e3, e3, e1, e3, "error", error, wall_s)


def fly_run(pild: PildScenario, label: str, seed: int, progress: Callable[[float], None] | None = None) -> FlightData:
    """One flight of controller ``label`` with SIM_SEED ``seed``."""
    scenario = pild.scenario
    entry = scenario.controller(label)
    logs: list[tuple[float, ...]] = []

    def on_tick(flight: Flight, now_s: float, info: TickInfo) -> None:
        if len(flight.record) > len(logs):
            log = info.output.log if info.output is not None else {}
            logs.append(tuple(log.get(k, math.nan) for k in _LOGGED))

    def on_progress(flight: Flight, t: float) -> None:
        if progress is not None:
            tracked = flight.tracking_time_s
            progress(0.0 if math.isnan(tracked) else min(1.0, tracked / scenario.mission.tracking_duration_s))

    wall0 = time.perf_counter()
    params = scenario.vehicle_params_for(label, seed)
    estimator = cast(str, dict(scenario.estimator))  # Flight hands the spec to make_estimator (name or table)
    grant = ["--grant-timeout", str(LOCKSTEP_TIMEOUT_S)]
    with start_sitl(lockstep=True, airframe=scenario.airframe, params=params, extra_args=grant) as sitl:
        try:
            vehicle = VehicleLink.connect(sitl.companion_url, lockstep=True)
            try:
                flight = Flight(
                    vehicle,
                    scenario.mission,
                    controller_override=str(entry.config_path),
                    controller_config_overrides=entry.overrides,
                    estimator=estimator,
                    on_tick=on_tick,
                )
                vehicle.wait_for_vehicle(30.0)
                run_lockstep(vehicle, flight, progress=on_progress, link_timeout_s=LOCKSTEP_TIMEOUT_S)
            finally:
                vehicle.close()
        except BridgeError as exc:
            stderr = sitl.stderr_text().strip()[-500:]
            error = f"{type(exc).__name__}: {exc}" + (f"; plant-sitl: {stderr}" if stderr else "")
            return failed(label, seed, error, time.perf_counter() - wall0)
    a = flight.record.arrays()
    n = len(a["time_s"])
    law = np.array(logs[:n], dtype=float).reshape(-1, len(_LOGGED))
    if law.shape[0] < n:
        law = np.vstack([law, np.full((n - law.shape[0], len(_LOGGED)), math.nan)])
    return FlightData(
        label=label,
        seed=seed,
        time_s=a["time_s"],
        position_ned_m=a["position_ned_m"],
        reference_ned_m=a["reference_ned_m"],
        euler_rad=a["euler_rad"],
        euler_setpoint_rad=a["euler_setpoint_rad"],
        thrust_setpoint=a["thrust_setpoint"],
        law_output=law,
        result="ok" if flight.error is None else "aborted",
        error=flight.error,
        wall_time_s=time.perf_counter() - wall0,
    )


__all__ = ["FlightData", "failed", "fly_run"]
