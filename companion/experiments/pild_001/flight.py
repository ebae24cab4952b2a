"""One seed 001 flight: plant-sitl in lockstep over UDP, the companion's pild controller, the scenario's mission.

The path ``companion fly --lockstep`` takes (:func:`~companion.runtime.sitl_process.start_sitl`, a UDP
:class:`~mavlink_bridge.vehicle_link.VehicleLink`, :class:`~companion.runtime.flight.Flight` stepped by
:func:`~companion.runtime.loop.run_lockstep`), plus a tick hook that keeps each tracking row's law outputs
(the u of eq. 32 per axis: tilt rad for x, y, thrust N for z). A vehicle that never answers is a failed run
(``result = "error"``), never an exception out of the campaign.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from companion.experiments.pild_001.scenario import PildScenario
from companion.experiments.scenario_flight import fly_scenario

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
    run = fly_scenario(pild.scenario, label, seed, _LOGGED, progress)
    flight, logs = run.flight, run.logs
    if flight is None:
        return failed(label, seed, run.error or "no flight", run.wall_time_s)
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
        wall_time_s=run.wall_time_s,
    )


__all__ = ["FlightData", "failed", "fly_run"]
