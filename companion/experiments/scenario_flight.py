"""One lockstep flight of one controller of a scenario, the piece every paper bench's ``fly_run`` shares.

A fresh ``plant-sitl`` in lockstep on free loopback ports (the scenario's airframe and plant parameters, SIM_SEED =
the seed), one :class:`~companion.runtime.flight.Flight` of the scenario's mission with that controller's config,
overrides and its own estimator (rule 1 of :mod:`companion.experiments`), the stream rates the scenario asks for,
and the controller's per-tick log values beside each tracking row. A vehicle that never answers, or a link that
breaks, is a failed flight with its reason (and the vehicle's last stderr), never an exception: a campaign goes on.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import cast

from companion.experiments.scenario_config import Scenario
from companion.runtime.flight import Flight, TickInfo
from companion.runtime.loop import LoopStats, run_lockstep
from companion.runtime.sitl_process import start_sitl
from mavlink_bridge.errors import BridgeError
from mavlink_bridge.vehicle_link import VehicleLink

# Lockstep grant timeout (s): a loaded machine can starve a process that long, and a free-running vehicle would
# make the flight depend on the machine's load.
LOCKSTEP_TIMEOUT_S = 10.0


@dataclass(frozen=True)
class ScenarioFlight:
    """What one flight gave: the flight and loop stats (None if it never flew), the logged values, the wall time."""

    flight: Flight | None
    stats: LoopStats | None
    logs: list[tuple[float, ...]]
    error: str | None
    wall_time_s: float


def fly_scenario(
    scenario: Scenario,
    label: str,
    seed: int,
    logged: Sequence[str],
    progress: Callable[[float], None] | None = None,
    *,
    vehicle_timeout_s: float = 30.0,
    vehicle_params: Mapping[str, float] | None = None,
) -> ScenarioFlight:
    """Fly controller ``label`` of ``scenario`` with SIM_SEED ``seed``; ``logged``: the log keys kept per row.

    ``vehicle_params`` replace the scenario's plant parameters of this run; ``progress`` gets the tracked fraction.
    """
    entry = scenario.controller(label)
    logs: list[tuple[float, ...]] = []

    def on_tick(flight: Flight, now_s: float, info: TickInfo) -> None:
        if len(flight.record) > len(logs):  # this tick added a tracking row: keep its log beside it
            log = info.output.log if info.output is not None else {}
            logs.append(tuple(log.get(k, math.nan) for k in logged))

    def on_progress(flight: Flight, t: float) -> None:
        if progress is not None:
            tracked = flight.tracking_time_s
            progress(0.0 if math.isnan(tracked) else min(1.0, tracked / scenario.mission.tracking_duration_s))

    wall0 = time.perf_counter()
    params = {**scenario.vehicle_params_for(label, seed), **(vehicle_params or {})}
    estimator = cast(str, scenario.estimator_for(label))  # make_estimator takes a name or a table
    grant_timeout = ["--grant-timeout", str(LOCKSTEP_TIMEOUT_S)]
    with start_sitl(lockstep=True, airframe=scenario.airframe, params=params, extra_args=grant_timeout) as sitl:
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
                flight.stream_rates_hz.update(scenario.telemetry_rates_hz)  # e.g. a 120 Hz mocap position feed
                vehicle.wait_for_vehicle(vehicle_timeout_s)
                stats = run_lockstep(vehicle, flight, progress=on_progress, link_timeout_s=LOCKSTEP_TIMEOUT_S)
            finally:
                vehicle.close()
        except BridgeError as exc:
            stderr = sitl.stderr_text().strip()[-500:]
            error = f"{type(exc).__name__}: {exc}" + (f"; plant-sitl: {stderr}" if stderr else "")
            return ScenarioFlight(None, None, logs, error, time.perf_counter() - wall0)
    return ScenarioFlight(flight, stats, logs, None, time.perf_counter() - wall0)


__all__ = ["LOCKSTEP_TIMEOUT_S", "ScenarioFlight", "fly_scenario"]
