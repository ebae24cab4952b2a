"""One flight of ``companion bench lbmpc``: a seed 002 scenario flown by one controller over MAVLink in lockstep.

``plant-sitl`` is started as its own process on loopback (:func:`~companion.runtime.sitl_process.start_sitl`, lockstep,
the scenario's airframe and parameters plus ``SIM_SEED``, an MCAP log for the vehicle's true position), the
companion's :class:`~companion.runtime.flight.Flight` runs on a UDP :class:`~mavlink_bridge.vehicle_link.VehicleLink`
under :func:`~companion.runtime.loop.run_lockstep` at the controller's rate (LBMPC: 40 Hz, seed 002) — the path of
``companion fly --lockstep`` — and a tick hook keeps the controller's per-tick ``ControlOutput.log`` entries
the flight record does not (β̂, thrust ratio, slack, fallback) beside each record row.
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from companion.config_schema import merge_tables
from companion.controller_configs import configs_dir
from companion.experiments.lbmpc_002.bench_lbmpc_scenario import LbmpcScenario
from companion.runtime.flight import Flight, TickInfo
from companion.runtime.loop import run_lockstep
from companion.runtime.mission_config import Mission
from companion.runtime.sitl_process import start_sitl
from mavlink_bridge.errors import BridgeError
from mavlink_bridge.flight_log import read_log
from mavlink_bridge.vehicle_link import VehicleLink

# A loaded machine can stall either process longer than the default 0.5 s lockstep timeouts (the vehicle would
# then free-run, or the companion call it lost): both wait this long (wall time) instead.
LOCKSTEP_TIMEOUT_S = 5.0
BETA_KEYS = tuple(f"beta_{i}" for i in range(1, 13))
LOG_KEYS = (
    *BETA_KEYS, "thrust_gain_ratio", "slack", "fallback", "held", "solve_time_s", "lbmpc_time_s",
    "covariance_restarts", "ekf_restarts", "x_hat_down_m",
)  # fmt: skip
"""ControlOutput.log entries kept per tracking tick (NaN where a controller does not log them)."""

Progress = Callable[[float], None]


@dataclass
class LbmpcRun:
    """One flight: the flight record, the controller's per-tick log and the vehicle's true path.

    Times are seconds after tracking started (the flight record's clock); ``truth_*`` come from the
    vehicle's own log (100 Hz), ``log`` maps each of :data:`LOG_KEYS` to one value per tick.
    """

    scenario: str
    label: str
    seed: int
    rate_hz: float
    time_s: np.ndarray
    segment: np.ndarray
    position_ned_m: np.ndarray
    reference_ned_m: np.ndarray
    thrust_setpoint: np.ndarray
    step_time_s: np.ndarray
    log: dict[str, np.ndarray]
    truth_time_s: np.ndarray
    truth_position_ned_m: np.ndarray
    truth_on_ground: np.ndarray
    fallbacks: int = 0
    fallback_kinds: dict[str, int] = field(default_factory=dict)
    result: str = "ok"
    error: str | None = None
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0


def mission_for(lb: LbmpcScenario, label: str) -> tuple[Mission, str, Mapping[str, Any]]:
    """The mission, controller override and config overrides that fly controller ``label``.

    When the entry uses its controller's own config file, every segment is flown by that controller with
    the segment's ``controller_config`` (if written for it) and the entry's overrides merged in key by key
    — so a segment that switches learning on keeps doing so under an entry that changes Υ. Otherwise
    the entry's config file and overrides fly every segment.
    """
    entry = lb.scenario.controller(label)
    mission = lb.scenario.mission
    default = configs_dir() / "controllers" / f"{entry.controller}.toml"
    if entry.config_path.resolve() != default.resolve():
        return mission, str(entry.config_path), entry.overrides
    name = entry.controller
    segments = tuple(
        dataclasses.replace(
            seg,
            controller=name,
            controller_config=merge_tables(seg.controller_config if seg.controller == name else {}, entry.overrides),
        )
        for seg in mission.segments
    )
    return dataclasses.replace(mission, segments=segments), name, {}


def fly_run(lb: LbmpcScenario, label: str, seed: int, progress: Progress | None = None) -> LbmpcRun:
    """One flight of controller ``label`` with ``SIM_SEED = seed``; a failed flight is returned, not raised."""
    mission, override, overrides = mission_for(lb, label)
    rate = lb.rate_for(label)
    rows: list[tuple[float, ...]] = []
    kinds: dict[str, int] = {}

    def on_tick(flight: Flight, now_s: float, info: TickInfo) -> None:
        if len(flight.record) > len(rows):  # this tick added a tracking row: keep its log beside it
            out = info.output
            log = out.log if out is not None else {}
            rows.append((now_s, *(float(log.get(k, math.nan)) for k in LOG_KEYS)))
            if out is not None and out.fallback is not None:
                kinds[out.fallback] = kinds.get(out.fallback, 0) + 1

    def on_progress(flight: Flight, t: float) -> None:
        if progress is not None:
            tracked = flight.tracking_time_s
            progress(0.0 if math.isnan(tracked) else min(1.0, tracked / mission.tracking_duration_s))

    wall0 = time.perf_counter()
    params = lb.scenario.vehicle_params_for(label, seed)
    estimator = dict(lb.scenario.estimator)
    with tempfile.TemporaryDirectory(prefix="bench-lbmpc-") as tmp:
        plant_log = Path(tmp) / "plant.mcap"
        extra = ["--grant-timeout", str(LOCKSTEP_TIMEOUT_S)]
        with start_sitl(
            lockstep=True, airframe=lb.scenario.airframe, params=params, log_path=plant_log, extra_args=extra
        ) as sitl:
            try:
                vehicle = VehicleLink.connect(sitl.companion_url, lockstep=True)
                try:
                    flight = Flight(
                        vehicle,
                        mission,
                        controller_override=override,
                        controller_config_overrides=overrides,
                        estimator=estimator,
                        on_tick=on_tick,
                        rate_hz=rate,
                    )
                    vehicle.wait_for_vehicle(30.0)
                    stats = run_lockstep(
                        vehicle, flight, rate_hz=rate, progress=on_progress, link_timeout_s=LOCKSTEP_TIMEOUT_S
                    )
                finally:
                    vehicle.close()
            except BridgeError as exc:
                stderr = sitl.stderr_text().strip()[-500:]
                error = f"{type(exc).__name__}: {exc}" + (f"; plant-sitl: {stderr}" if stderr else "")
                return _failed(lb, label, seed, rate, error, time.perf_counter() - wall0)
        truth = _read_truth(plant_log)
    a = flight.record.arrays()
    n = len(a["time_s"])
    logs = np.array(rows[:n], dtype=float).reshape(-1, 1 + len(LOG_KEYS))
    track_start = float(logs[0, 0] - a["time_s"][0]) if n else 0.0
    return LbmpcRun(
        scenario=lb.name,
        label=label,
        seed=seed,
        rate_hz=rate,
        time_s=a["time_s"],
        segment=a["segment"],
        position_ned_m=a["position_ned_m"],
        reference_ned_m=a["reference_ned_m"],
        thrust_setpoint=a["thrust_setpoint"],
        step_time_s=a["step_time_s"],
        log={k: logs[:, 1 + i] for i, k in enumerate(LOG_KEYS)},
        truth_time_s=truth[0] - track_start,
        truth_position_ned_m=truth[1],
        truth_on_ground=truth[2],
        fallbacks=flight.controller_fallbacks(),
        fallback_kinds=kinds,
        result="ok" if flight.error is None else "aborted",
        error=flight.error,
        sim_time_s=stats.sim_time_s,
        wall_time_s=time.perf_counter() - wall0,
    )


def _read_truth(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time, position (n, 3), on_ground) of the vehicle's ``/vehicle/truth`` topic."""
    t: list[float] = []
    p: list[list[float]] = []
    g: list[bool] = []
    if path.exists():
        for topic, time_s, record in read_log(path):
            if topic == "/vehicle/truth":
                t.append(time_s)
                p.append(record["position_ned_m"])
                g.append(bool(record.get("on_ground", False)))
    return np.array(t, dtype=float), np.array(p, dtype=float).reshape(-1, 3), np.array(g, dtype=bool)


def _failed(lb: LbmpcScenario, label: str, seed: int, rate: float, error: str, wall_s: float) -> LbmpcRun:
    e1, e3 = np.zeros(0), np.zeros((0, 3))
    log = {k: e1 for k in LOG_KEYS}
    return LbmpcRun(lb.name, label, seed, rate, e1, e1.astype(int), e3, e3, e1, e1, log, e1, e3,
                    e1.astype(bool), result="error", error=error, wall_time_s=wall_s)  # fmt: skip


__all__ = ["BETA_KEYS", "LOCKSTEP_TIMEOUT_S", "LOG_KEYS", "LbmpcRun", "Progress", "fly_run", "mission_for"]
