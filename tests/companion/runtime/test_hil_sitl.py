"""Hardware-in-the-loop style: ``plant-sitl`` as its own process on free loopback ports, the companion
flying over UDP MAVLink in lockstep (faster than real time), and faults injected the way they happen:
a SIGKILLed companion, a SIGKILLed vehicle, a failing QP solver.

Assertions are flight outcomes (take-off altitude, tracking error, landed and disarmed, failsafe
mode and timing in simulated time from the vehicle's own log), never wall-clock speed — except the
issue's bound on how fast a dead vehicle is noticed, which has a 2x margin over the configured timeout.
Measured numbers are printed (``pytest -s``).
"""

from __future__ import annotations

import dataclasses
import math
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import GCS_CLIENT, udp_vehicle_link

from companion.commands_fly import fly_mission
from companion.controllers import MpcController
from companion.reports.report import flight_metrics
from companion.runtime.flight import Flight, Phase
from companion.runtime.loop import LOCKSTEP_LINK_TIMEOUT_S, run_lockstep
from companion.runtime.mission_config import Mission, load_mission
from companion.runtime.sitl_process import SitlProcess, start_sitl
from mavlink_bridge.flight_log import read_log
from mavlink_bridge.types import Address, FlightMode
from mavlink_bridge.vehicle_link import VehicleLink

pytestmark = pytest.mark.sitl

# Loose for now: the controllers are still being tuned. The lead tightens this after tuning.
HIL_RMSE_BOUND_M = 0.15
SEED = 3
TAKEOFF_ALT_M = 1.0
TRACK_S = 8.0
COMPANION = str(Path(sys.executable).with_name("companion"))
MCAP_MAGIC = b"\x89MCAP0\r\n"

MISSION_TOML = f"""
[mission]
name = "hil_short"
takeoff = "px4"
takeoff_altitude_m = {TAKEOFF_ALT_M}
prime_s = 1.0
hold_s = 0.5
land = true

[[segment]]
controller = "mpc"
duration_s = {TRACK_S}
[segment.trajectory]
name = "circle"
radius_m = 0.5
angular_speed_rad_s = 0.8
"""


@dataclass
class HilRun:
    flight: Flight
    metrics: dict[str, Any]
    folder: Path


@pytest.fixture(scope="module")
def mission_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("hil") / "hil_short.toml"
    path.write_text(MISSION_TOML)
    return path


@pytest.fixture(scope="module")
def mission(mission_file: Path) -> Mission:
    return load_mission(mission_file)


def fly_logged(mission: Mission, folder: Path, seed: int = SEED) -> HilRun:
    folder.mkdir(parents=True, exist_ok=True)
    with start_sitl(lockstep=True, params={"SIM_SEED": seed}, log_path=folder / "vehicle.mcap") as sitl:
        flight, stats = fly_mission(
            sitl.companion_url,
            mission,
            lockstep=True,
            progress=False,
            log_path=folder / "companion.mcap",
            vehicle_timeout_s=20.0,
        )
        assert flight.error is None, f"{flight.error}\n{sitl.stderr_text()}"
    return HilRun(flight, flight_metrics(flight, stats), folder)


@pytest.fixture(scope="module")
def reference_run(mission: Mission, tmp_path_factory: pytest.TempPathFactory) -> HilRun:
    return fly_logged(mission, tmp_path_factory.mktemp("hil_ref"))


def topic(path: Path, name: str) -> list[tuple[float, dict[str, Any]]]:
    return [(t, r) for tp, t, r in read_log(path) if tp == name]


def wait_for(
    predicate: Callable[[], bool],
    timeout_s: float,
    what: str,
    poll: Callable[[], object] | None = None,
    step_s: float = 0.01,
    detail: Callable[[], str] = lambda: "",
) -> float:
    """Bounded wait (wall); returns when it became true."""
    deadline = time.perf_counter() + timeout_s
    while True:
        if poll is not None:
            poll()
        if predicate():
            return time.perf_counter()
        if time.perf_counter() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}\n{detail()}")
        time.sleep(step_s)  # bounded wait on another process


def gcs_of(sitl: SitlProcess) -> VehicleLink:
    assert sitl.gcs_port is not None and sitl.gcs_remote_port is not None
    return udp_vehicle_link(sitl.gcs_remote_port, sitl.gcs_port, own=Address(*GCS_CLIENT), timesync=False)


# Outcomes --------------------------------------------------------------------------------------
def test_mission_outcomes(reference_run: HilRun) -> None:
    f, m, folder = reference_run.flight, reference_run.metrics, reference_run.folder
    assert f.phase is Phase.DONE and m["result"] == "ok" and m["error"] is None
    # take-off reached: tracking began at the take-off altitude
    first = f.record.arrays()["position_ned_m"][0]
    assert -first[2] == pytest.approx(TAKEOFF_ALT_M, abs=0.2)
    # tracked
    assert m["samples"] == pytest.approx(TRACK_S * 50, abs=2)
    assert m["rmse_m"] < HIL_RMSE_BOUND_M
    assert m["max_error_m"] < 2 * HIL_RMSE_BOUND_M
    for key in ("rmse_m", "max_error_m", "sim_time_s", "wall_time_s", "real_time_factor"):
        assert math.isfinite(m[key]), key
    assert m["solve_time"]["count"] == m["samples"] and math.isfinite(m["solve_time"]["p99_us"])
    assert m["fallbacks"] == 0 and m["deadline_misses"] == 0 and m["stream_stopped"] is None
    # landed and disarmed: the vehicle's own log (ground truth) at its end of the mission
    modes = topic(folder / "vehicle.mcap", "/vehicle/mode")
    assert modes[-1][1] == {"mode": "hold", "armed": False}  # auto-disarm on land, NAV_LAND not re-sent
    assert [r["mode"] for _, r in modes].count("land") == 1
    truth = [r for t, r in topic(folder / "vehicle.mcap", "/vehicle/truth") if t <= f._now]
    assert truth[-1]["on_ground"] and -truth[-1]["position_ned_m"][2] < 0.05
    print(
        f"\nHIL short mission: RMSE {m['rmse_m']:.4f} m, {m['sim_time_s']:.1f} s simulated in "
        f"{m['wall_time_s']:.2f} s wall (x{m['real_time_factor']:.1f})"
    )


def test_companion_log_lines_up_with_vehicle_log(reference_run: HilRun) -> None:
    clog = reference_run.folder / "companion.mcap"
    assert clog.read_bytes().endswith(MCAP_MAGIC)  # finished file
    phases = [r["phase"] for _, r in topic(clog, "/companion/phase")]
    assert phases == [
        "WAIT_VEHICLE",
        "SET_PARAMS",
        "ARM",
        "TAKEOFF",
        "PRIME",
        "ENTER_OFFBOARD",
        "TRACK",
        "HOLD",
        "LAND",
        "DONE",
    ]
    sent = topic(clog, "/companion/setpoint")
    received = topic(reference_run.folder / "vehicle.mcap", "/vehicle/setpoint_received")
    assert len(sent) == len(received) == reference_run.metrics["setpoints_sent"]
    # lockstep: each setpoint reaches the vehicle at the simulated time it was computed for
    assert [round(t, 6) for t, _ in sent] == [round(t, 6) for t, _ in received]


def test_same_seed_same_flight(reference_run: HilRun, mission: Mission, tmp_path: Path) -> None:
    again = fly_logged(mission, tmp_path / "again")
    a, b = reference_run.flight.record.arrays(), again.flight.record.arrays()
    assert again.metrics["rmse_m"] == reference_run.metrics["rmse_m"]  # to the last bit
    assert again.metrics["max_error_m"] == reference_run.metrics["max_error_m"]
    for key in ("time_s", "position_ned_m", "reference_ned_m", "euler_setpoint_rad", "thrust_setpoint"):
        assert np.array_equal(a[key], b[key]), key
    other = fly_logged(mission, tmp_path / "other_seed", seed=SEED + 1)
    assert other.metrics["rmse_m"] != reference_run.metrics["rmse_m"]  # the seed drives the sensor noise
    assert other.metrics["rmse_m"] < HIL_RMSE_BOUND_M


def test_solver_failure_falls_back(mission: Mission) -> None:
    """25 forced QP failures mid-circle, over UDP: fallback setpoints, no exception, counted."""
    with (
        start_sitl(lockstep=True, params={"SIM_SEED": SEED}) as sitl,
        VehicleLink.connect(sitl.companion_url, lockstep=True) as vehicle,
    ):
        flight = Flight(vehicle, mission)
        mpc = flight.controllers[0]
        assert isinstance(mpc, MpcController)
        forced: list[float] = []

        def inject(f: Flight, t: float) -> None:
            if not forced and f.phase is Phase.TRACK and f.tracking_time_s >= 3.0:
                mpc.fail_next_solve(25)
                forced.append(t)

        vehicle.wait_for_vehicle(20.0)
        stats = run_lockstep(vehicle, flight, progress=inject)
    m = flight_metrics(flight, stats)
    assert forced and flight.phase is Phase.DONE, flight.error
    assert m["fallbacks"] == 25 and int(flight.record.arrays()["fallback"].sum()) == 25
    assert mpc.fallback_counts == {"solver_failed:shifted_plan": 10, "solver_failed:lqr": 15}
    assert m["rmse_m"] < HIL_RMSE_BOUND_M and m["stream_stopped"] is None


@pytest.mark.slow
def test_realtime_flight(mission: Mission) -> None:
    """The real-time loop (speed factor 1, ticks on fresh ATTITUDE_QUATERNION): a 2 s segment, no landing."""
    short = dataclasses.replace(mission, segments=(dataclasses.replace(mission.segments[0], duration_s=2.0),),
                                land=False, hold_s=0.3)
    with start_sitl(lockstep=False, params={"SIM_SEED": SEED}) as sitl:
        flight, stats = fly_mission(sitl.companion_url, short, lockstep=False, progress=False, vehicle_timeout_s=20.0)
        assert flight.error is None, f"{flight.error}\n{sitl.stderr_text()}"
    m = flight_metrics(flight, stats)
    assert flight.phase is Phase.DONE
    assert m["samples"] == pytest.approx(100, abs=10) and m["rmse_m"] < HIL_RMSE_BOUND_M
    assert m["latency"]["count"] > 0
    print(f"\nreal time: telemetry -> setpoint p50 {m['latency']['p50_us'] / 1e3:.2f} ms, "
          f"p99 {m['latency']['p99_us'] / 1e3:.2f} ms, {m['deadline_misses']} deadline misses, "
          f"RMSE {m['rmse_m']:.3f} m")


# Companion killed ------------------------------------------------------------------------------
@dataclass
class Sample:
    vehicle_time_s: float
    mode: FlightMode
    armed: bool
    altitude_m: float


FAILSAFE_CASES = {
    # PX4 defaults: Hold at once, then (no RC in SITL: NAV_RCL_ACT) Return after COM_FAIL_ACT_T
    "default_hold_then_rtl": ({"COM_OF_LOSS_T": 1.0}, ["hold", "rtl"], 5.0),
    # quick: Land at once
    "land_now": ({"COM_OF_LOSS_T": 1.0, "COM_FAIL_ACT_T": 0.0, "COM_OBL_RC_ACT": 4}, ["land"], 0.0),
}


@pytest.mark.parametrize("case", list(FAILSAFE_CASES))
def test_companion_killed_vehicle_fails_safe(case: str, mission_file: Path, tmp_path: Path) -> None:
    params, expected_modes, action_delay_s = FAILSAFE_CASES[case]
    loss_s = params["COM_OF_LOSS_T"]
    vlog = tmp_path / "vehicle.mcap"
    samples: list[Sample] = []
    # speed factor: how fast the vehicle free-runs once its lockstep client is gone
    with (
        start_sitl(
            lockstep=True, gcs=True, params={"SIM_SEED": SEED, **params}, log_path=vlog, speed_factor=5.0
        ) as sitl,
        gcs_of(sitl) as gcs,
    ):

        def observe() -> None:
            gcs.poll()
            s, st, t = gcs.state, gcs.status, gcs.telemetry.vehicle_time_s
            if s is not None and st is not None and t is not None:
                samples.append(Sample(t, st.mode, st.armed, -s.position_ned_m[2]))

        err_path = tmp_path / "companion.stderr"
        with open(err_path, "wb") as err:
            companion = subprocess.Popen(
                [COMPANION, "fly", "--mission", str(mission_file), "--connect", sitl.companion_url, "--lockstep"],
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=err,
            )

        def why() -> str:
            return f"companion exit {companion.poll()}:\n{err_path.read_text()}\nvehicle:\n{sitl.stderr_text()}"

        try:
            in_offboard = lambda: bool(samples) and samples[-1].mode is FlightMode.OFFBOARD  # noqa: E731
            wait_for(lambda: companion.poll() is not None or in_offboard(), 30.0, "OFFBOARD", observe, detail=why)
            assert companion.poll() is None, why()
            t_offboard = samples[-1].vehicle_time_s
            wait_for(lambda: samples[-1].vehicle_time_s >= t_offboard + 2.0, 10.0, "2 s of tracking", observe)
            companion.send_signal(signal.SIGKILL)
            assert companion.wait(5.0) == -signal.SIGKILL
            final = expected_modes[-1]
            wait_for(lambda: samples[-1].mode.value == final, 30.0, f"failsafe {final}", observe)
            t_seen = samples[-1].vehicle_time_s
            if final == "land":
                wait_for(lambda: not samples[-1].armed, 30.0, "landed and disarmed", observe)
        finally:
            if companion.poll() is None:
                companion.kill()
                companion.wait(5.0)
    # exact timing from the vehicle's own log (simulated time)
    t_last = topic(vlog, "/vehicle/setpoint_received")[-1][0]
    after = [(t, r["mode"]) for t, r in topic(vlog, "/vehicle/mode") if t > t_last]
    assert [m for _, m in after][: len(expected_modes)] == expected_modes, after
    t_failsafe = after[0][0]
    assert loss_s <= t_failsafe - t_last <= loss_s + 0.02  # PX4 offboardCheck: setpoint older than COM_OF_LOSS_T
    t_action = after[len(expected_modes) - 1][0]
    assert t_action - t_last <= loss_s + action_delay_s + 0.02
    # seen from the ground station too, within one (1 Hz) heartbeat of that. Measured from the
    # last setpoint in the vehicle's log: the observer's own last sample before the kill can lag
    # behind the vehicle when this process gets little CPU.
    assert t_seen - t_last <= loss_s + action_delay_s + 1.0 + 0.1
    # no crash: no NaN, above 0.3 m until the landing (or to the end of the observation)
    truth = [(t, r) for t, r in topic(vlog, "/vehicle/truth") if t >= t_last]
    for _, r in truth:
        assert all(math.isfinite(x) for x in (*r["position_ned_m"], *r["velocity_ned_m_s"], *r["attitude_wxyz"]))
    t_land = next((t for t, m in after if m == "land"), math.inf)
    before_land = [-r["position_ned_m"][2] for t, r in truth if t < t_land]
    assert min(before_land) > 0.3
    if final == "land":
        touchdown = next(r for _, r in truth if r["on_ground"])
        assert abs(touchdown["velocity_ned_m_s"][2]) < 1.0  # a landing, not a fall
        assert not samples[-1].armed and samples[-1].altitude_m < 0.3
    print(
        f"\n[{case}] last setpoint t={t_last:.3f} s -> {after[0][1]} after {t_failsafe - t_last:.3f} s, "
        f"{expected_modes[-1]} after {t_action - t_last:.3f} s (simulated); GCS saw {final} "
        f"{t_seen - t_last:.2f} s after the last setpoint"
    )


# Vehicle killed --------------------------------------------------------------------------------
def test_vehicle_killed_companion_reports_link_loss(mission_file: Path, tmp_path: Path) -> None:
    report = tmp_path / "run"
    err_path = tmp_path / "companion.stderr"
    with start_sitl(lockstep=True, params={"SIM_SEED": SEED}) as sitl, open(err_path, "wb") as err:
        companion = subprocess.Popen(
            [
                COMPANION,
                "-v",
                "fly",
                "--mission",
                str(mission_file),
                "--connect",
                sitl.companion_url,
                "--lockstep",
                "--report",
                str(report),
            ],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=err,
        )
        try:
            wait_for(
                lambda: "-> TRACK" in err_path.read_text(errors="replace") or companion.poll() is not None,
                30.0,
                "tracking",
                detail=lambda: f"companion:\n{err_path.read_text()}\nvehicle:\n{sitl.stderr_text()}",
            )
            assert companion.poll() is None, err_path.read_text()
            sitl.kill()
            killed = time.perf_counter()
            noticed = wait_for(
                lambda: "mission aborted" in err_path.read_text(errors="replace"),
                5.0,
                "the companion to report the loss",
            )
            rc = companion.wait(30.0)
        finally:
            if companion.poll() is None:
                companion.kill()
                companion.wait(5.0)
    text = err_path.read_text(errors="replace")
    assert rc == 1, text
    reason = f"no lockstep step request from {sitl.companion_url} for {LOCKSTEP_LINK_TIMEOUT_S:.1f} s: vehicle lost"
    assert f"companion: mission aborted: {reason}" in text
    detection_s = noticed - killed
    assert detection_s < 1.0, f"link loss reported {detection_s:.2f} s after the vehicle died"
    # the log is complete (MCAP footer) and ends with the tracking and the abort, and why
    clog = report / "companion.mcap"
    assert clog.read_bytes().endswith(MCAP_MAGIC)
    phases = topic(clog, "/companion/phase")
    assert [r["phase"] for _, r in phases][-2:] == ["TRACK", "ABORT"]
    assert phases[-1][1]["error"] == reason
    assert len(topic(clog, "/companion/setpoint")) > 0
    metrics = (report / "metrics.json").read_text()
    assert '"result": "aborted"' in metrics and sitl.companion_url in metrics
    print(
        f"\nvehicle SIGKILL -> companion reported link loss after {detection_s:.3f} s wall "
        f"(timeout {LOCKSTEP_LINK_TIMEOUT_S} s)"
    )
