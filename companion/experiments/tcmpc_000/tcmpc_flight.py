"""One seed 000 flight over MAVLink in lockstep, and what it is measured on: the vehicle's own flight log.

:func:`fly_run` starts ``plant-sitl`` in lockstep on loopback (:func:`~companion.runtime.sitl_process.start_sitl`,
the scenario's airframe and parameters, the controller's ``vehicle_params``: SIM_INNER_LOOP and its options, and
``SIM_SEED``), connects a :class:`~mavlink_bridge.vehicle_link.VehicleLink` and flies the mission with the
companion's :class:`~companion.runtime.flight.Flight` (the path ``companion fly --lockstep`` takes): the rig
scenarios stream the attitude schedule, the simulation the position TCMPC's attitude + thrust. A tick hook fires
the scenario's altitude trigger (section IV.A: the wind starts when the vehicle passes 0.7 m) as PARAM_SETs.

The vehicle writes its MCAP log at 250 Hz (``--log-rate``, every 4 ms control chunk), as a PX4 user reads a ulog
after the flight: the truth (attitude, position), the attitude setpoint it flew and the attitude law's effort
before the mixer (``/vehicle/inner_loop_effort``: U1 [N], the torques [N m]; U2 = tau_x / L, U3 = tau_y / L,
U4 = tau_z, seed 000 eq 1, 3). Times are the segment's (0 = the tracked segment begins).
"""

from __future__ import annotations

import math
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import cast

import numpy as np

from companion.experiments.tcmpc_000.tcmpc_scenario import TcmpcScenario
from companion.runtime.flight import Flight, Phase, TickInfo
from companion.runtime.loop import run_lockstep
from companion.runtime.sitl_process import start_sitl
from mavlink_bridge.errors import BridgeError
from mavlink_bridge.flight_log import read_log
from mavlink_bridge.frames import quat_to_euler
from mavlink_bridge.resources import configs_dir, read_toml
from mavlink_bridge.vehicle_link import VehicleLink

LOG_RATE_HZ = 250.0
LOCKSTEP_TIMEOUT_S = 10.0
Progress = Callable[[float], None]


@dataclass
class RunData:
    """One flight's record on the vehicle log's 4 ms grid (segment time)."""

    label: str
    seed: int
    time_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    euler_rad: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    euler_setpoint_rad: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    position_ned_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    reference_ned_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    effort: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    """U1 [N], U2 [N], U3 [N], U4 [N m]."""
    body_rates_frd_rad_s: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    result: str = "error"
    error: str = ""
    trigger_s: float = math.nan
    wall_time_s: float = 0.0


def arm_length_m(airframe: str) -> float:
    """L of the airframe file (U2 = tau_x / L)."""
    data = read_toml(configs_dir() / "airframes" / f"{airframe}.toml", ValueError, "airframe")
    return float(data["arm_length_m"])


def read_vehicle_log(path: Path, start_s: float, arm_m: float) -> dict[str, np.ndarray]:
    """The log's truth, setpoint and effort rows at or after ``start_s`` (vehicle time), as arrays."""
    truth: dict[float, tuple[list[float], list[float], list[float]]] = {}
    setpoint: dict[float, list[float]] = {}
    effort: dict[float, list[float]] = {}
    for topic, t, rec in read_log(path):
        if t < start_s - 1e-9:
            continue
        if topic == "/vehicle/truth":
            truth[t] = (rec["attitude_wxyz"], rec["position_ned_m"], rec["body_rates_frd_rad_s"])
        elif topic == "/vehicle/inner_loop_command":
            setpoint[t] = rec["attitude_wxyz"]
        elif topic == "/vehicle/inner_loop_effort":
            tau = rec["torque_n_m"]
            effort[t] = [rec["collective_n"], tau[0] / arm_m, tau[1] / arm_m, tau[2]]
    times = sorted(set(truth) & set(setpoint) & set(effort))
    return {
        "time_s": np.array(times) - start_s,
        "euler_rad": np.array([quat_to_euler(tuple(truth[t][0])) for t in times]).reshape(-1, 3),  # type: ignore[arg-type]
        "position_ned_m": np.array([truth[t][1] for t in times]).reshape(-1, 3),
        "body_rates_frd_rad_s": np.array([truth[t][2] for t in times]).reshape(-1, 3),
        "euler_setpoint_rad": np.array([quat_to_euler(tuple(setpoint[t])) for t in times]).reshape(-1, 3),  # type: ignore[arg-type]
        "effort": np.array([effort[t] for t in times]).reshape(-1, 4),
    }


def fly_run(ts: TcmpcScenario, label: str, seed: int, progress: Progress | None = None) -> RunData:
    """One flight of ``label`` with SIM_SEED ``seed``; a vehicle that never answers is a failed run (result error)."""
    scenario = ts.scenario
    entry = scenario.controller(label)
    wall0 = time.perf_counter()
    track_start = [math.nan]
    trigger = {"fired": ts.altitude_trigger_m is None, "at": math.nan}

    def on_tick(flight: Flight, now_s: float, info: TickInfo) -> None:
        if flight.phase is Phase.TRACK and math.isnan(track_start[0]):
            track_start[0] = now_s - flight.tracking_time_s
        state = flight.vehicle.state
        if not trigger["fired"] and flight.phase is Phase.TRACK and state is not None:
            if -state.position_ned_m[2] >= cast(float, ts.altitude_trigger_m):
                for name, value in ts.trigger_params.items():
                    flight.vehicle.set_param(name, value)
                trigger["fired"], trigger["at"] = True, flight.tracking_time_s

    def on_progress(flight: Flight, t: float) -> None:
        if progress is not None:
            tracked = flight.tracking_time_s
            progress(0.0 if math.isnan(tracked) else min(1.0, tracked / scenario.mission.tracking_duration_s))

    params = scenario.vehicle_params_for(label, seed)
    with tempfile.TemporaryDirectory(prefix="tcmpc_000_") as tmp:
        log_path = Path(tmp) / "vehicle.mcap"
        args = ["--grant-timeout", str(LOCKSTEP_TIMEOUT_S), "--log-rate", str(LOG_RATE_HZ)]
        with start_sitl(
            lockstep=True, airframe=scenario.airframe, params=params, log_path=log_path, extra_args=args
        ) as sitl:
            try:
                vehicle = VehicleLink.connect(sitl.companion_url, lockstep=True)
                try:
                    flight = Flight(
                        vehicle, scenario.mission, controller_override=str(entry.config_path),
                        controller_config_overrides=entry.overrides, estimator=cast(str, dict(scenario.estimator)),
                        on_tick=on_tick,
                    )  # fmt: skip
                    vehicle.wait_for_vehicle(30.0)
                    run_lockstep(vehicle, flight, progress=on_progress, link_timeout_s=LOCKSTEP_TIMEOUT_S)
                finally:
                    vehicle.close()
            except BridgeError as exc:
                why = f"{type(exc).__name__}: {exc}"
                return RunData(label, seed, error=why, wall_time_s=time.perf_counter() - wall0)
        if flight.error or math.isnan(track_start[0]):
            return RunData(label, seed, error=flight.error or "never tracked", wall_time_s=time.perf_counter() - wall0)
        logged = read_vehicle_log(log_path, track_start[0], arm_length_m(scenario.airframe))
    rec = flight.record.arrays()
    ref = np.column_stack(
        [np.interp(logged["time_s"], rec["time_s"], rec["reference_ned_m"][:, i]) for i in range(3)]
    ) if len(rec["time_s"]) else np.full((len(logged["time_s"]), 3), np.nan)  # fmt: skip
    duration = scenario.mission.tracking_duration_s
    keep = logged["time_s"] <= duration + 1e-9
    return RunData(
        label=label,
        seed=seed,
        time_s=logged["time_s"][keep],
        euler_rad=logged["euler_rad"][keep],
        euler_setpoint_rad=logged["euler_setpoint_rad"][keep],
        position_ned_m=logged["position_ned_m"][keep],
        reference_ned_m=ref[keep],
        effort=logged["effort"][keep],
        body_rates_frd_rad_s=logged["body_rates_frd_rad_s"][keep],
        result="ok",
        trigger_s=trigger["at"],
        wall_time_s=time.perf_counter() - wall0,
    )


__all__ = ["LOG_RATE_HZ", "RunData", "arm_length_m", "fly_run", "read_vehicle_log"]
