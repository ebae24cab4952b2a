"""The mission state machine (companion/runtime/flight.py) against an in-process SitlVehicle in simulated time.

The vehicle runs on MemoryLinks (conftest ``SimRig``); :func:`fly` is the lockstep loop in miniature:
read telemetry, tick the flight, stream its setpoint, advance the vehicle one period. Outcomes are
physical (altitude reached, tracking error, landed and disarmed) and about what went over the wire
(each command sent once; refusals and losses end in ABORT with a message, never an exception).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from conftest import GCS_CLIENT, SimRig

from companion.controllers import MpcController
from companion.estimators import EstimatorConfigError
from companion.physics import GRAVITY_M_S2
from companion.runtime.flight import PHASE_TIMEOUT_S, Flight, Phase, TickInfo, realised_acceleration_ned
from companion.runtime.mission_config import Mission, parse_mission
from mavlink_bridge import commands
from mavlink_bridge.commands import CommandClient
from mavlink_bridge.frames import euler_to_quat
from mavlink_bridge.link import MemoryLink
from mavlink_bridge.mavlink import mavlink2 as M
from mavlink_bridge.types import Address, FlightMode, Vec3, VehicleState
from mavlink_bridge.vehicle_link import VehicleLink

# Loose for now: the controllers are still being tuned. The lead tightens this after tuning.
TRACKING_RMSE_BOUND_M = 0.15

CIRCLE = {"name": "circle", "radius_m": 0.5, "angular_speed_rad_s": 0.8}


def mission(segments: list[dict[str, Any]] | None = None, **fields: Any) -> Mission:
    m = {"name": "flight_unit", "takeoff": "px4", "takeoff_altitude_m": 1.0, "prime_s": 1.0, "hold_s": 0.5}
    m.update(fields)
    segs = segments or [{"controller": "mpc", "duration_s": 4.0, "trajectory": CIRCLE}]
    return parse_mission({"mission": m, "segment": segs}, "<flight test>")


class Trace:
    """on_tick recorder: phase changes and the vehicle's true altitude when each phase began."""

    def __init__(self, rig: SimRig) -> None:
        self.rig = rig
        self.phases: list[tuple[float, Phase, float]] = []

    def __call__(self, flight: Flight, now_s: float, info: TickInfo) -> None:
        if not self.phases or self.phases[-1][1] is not info.phase:
            self.phases.append((now_s, info.phase, self.rig.altitude_m))

    def names(self) -> list[str]:
        return [p.name for _, p, _ in self.phases]

    def started(self, phase: Phase) -> tuple[float, float]:
        return next((t, alt) for t, p, alt in self.phases if p is phase)


def fly(
    rig: SimRig,
    flight: Flight,
    *,
    rate_hz: float = 50.0,
    max_s: float = 60.0,
    before_tick: Callable[[Flight], None] | None = None,
) -> None:
    """Run the flight to DONE/ABORT (bounded by max_s of simulated time)."""
    period = 1.0 / rate_hz
    end = rig.now + max_s
    while not flight.done and rig.now < end:
        if before_tick is not None:
            before_tick(flight)
        rig.api.poll()
        info = flight.tick(rig.now)
        if info.setpoint is not None:
            rig.streamer.publish(info.setpoint, int(rig.now * 1000))
        rig.step(period)
    rig.api.poll()
    assert flight.done, f"flight still in {flight.phase.name} after {max_s} s"


def acks(rig: SimRig, command: int) -> list[Any]:
    return [m for m in rig.api_messages("COMMAND_ACK") if int(m.command) == command]


def rmse(flight: Flight) -> float:
    a = flight.record.arrays()
    return float(np.sqrt(np.mean(np.sum((a["position_ned_m"] - a["reference_ned_m"]) ** 2, axis=1))))


def gcs_set_mode(rig: SimRig, mode: FlightMode) -> None:
    """A ground station (255/190 on the GCS link) switches the mode, as a pilot in QGC would."""
    client = CommandClient(rig.gcs_link, Address(1, 1), own=Address(*GCS_CLIENT))
    pending = client.submit(commands.set_mode(mode, armed=rig.vehicle.commander.armed), now_s=rig.now)
    for _ in range(50):
        rig.step(0.02)
        for msg in rig.drain_gcs():
            client.handle(msg, rig.now)
        if pending.done:
            break
    assert pending.accepted, pending.describe()


# Whole missions --------------------------------------------------------------------------------
def test_px4_takeoff_mission(make_rig: Callable[..., SimRig]) -> None:
    rig = make_rig({"SIM_SEED": 3})
    trace = Trace(rig)
    f = Flight(rig.api, mission(), on_tick=trace)
    fly(rig, f)
    assert f.phase is Phase.DONE and f.error is None
    assert trace.names() == [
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
    _, alt_at_prime = trace.started(Phase.PRIME)
    assert alt_at_prime == pytest.approx(1.0, abs=0.2)  # NAV_TAKEOFF reached MIS_TAKEOFF_ALT
    assert 0.05 < f.hover_thrust < 0.95  # read from MPC_THR_HOVER
    assert len(f.record) == pytest.approx(4.0 * 50, abs=2)
    assert rmse(f) < TRACKING_RMSE_BOUND_M
    assert f.controller_fallbacks() == 0
    # landed and disarmed, on the ground
    assert not rig.vehicle.commander.armed and rig.altitude_m < 0.05
    # each command went out once; after the auto-disarm the vehicle is back in Hold, not in Land
    assert len(acks(rig, M.MAV_CMD_NAV_TAKEOFF)) == 1
    assert len(acks(rig, M.MAV_CMD_NAV_LAND)) == 1
    assert len(acks(rig, M.MAV_CMD_COMPONENT_ARM_DISARM)) == 1
    assert rig.mode() is FlightMode.HOLD


def test_low_loop_rate_still_takes_off(make_rig: Callable[..., SimRig]) -> None:
    """At 10 Hz the first TAKEOFF tick is 0.1 s after ARM; NAV_TAKEOFF must still go out (once)."""
    rig = make_rig({"SIM_SEED": 3})
    f = Flight(
        rig.api, mission([{"controller": "pid", "duration_s": 2.0, "trajectory": {"name": "hover"}}]), rate_hz=10.0
    )
    fly(rig, f, rate_hz=10.0)
    assert f.phase is Phase.DONE, f.error
    assert len(acks(rig, M.MAV_CMD_NAV_TAKEOFF)) == 1
    assert len(f.record) == pytest.approx(2.0 * 10, abs=1)


def test_offboard_takeoff_arms_in_offboard(make_rig: Callable[..., SimRig]) -> None:
    """takeoff = "offboard": stream, OFFBOARD on the ground, arm in OFFBOARD, the trajectory lifts off."""
    rig = make_rig({"SIM_SEED": 3})
    trace = Trace(rig)
    climb = {"name": "waypoints", "points_ned_m": [[0, 0, 0], [0, 0, -1.0]], "max_speed_m_s": 1.0, "dwell_s": 1.0}
    f = Flight(
        rig.api,
        mission([{"controller": "mpc", "duration_s": 4.0, "trajectory": climb}], takeoff="offboard"),
        on_tick=trace,
    )
    fly(rig, f)
    assert f.phase is Phase.DONE, f.error
    assert trace.names() == [
        "WAIT_VEHICLE",
        "SET_PARAMS",
        "PRIME",
        "ENTER_OFFBOARD",
        "ARM",
        "TRACK",
        "HOLD",
        "LAND",
        "DONE",
    ]
    assert trace.started(Phase.ARM)[1] < 0.05  # armed on the ground
    _, alt_at_hold = trace.started(Phase.HOLD)
    assert alt_at_hold == pytest.approx(1.0, abs=0.2)
    assert rmse(f) < TRACKING_RMSE_BOUND_M
    assert not rig.vehicle.commander.armed and rig.mode() is FlightMode.HOLD
    assert len(acks(rig, M.MAV_CMD_NAV_TAKEOFF)) == 0


def test_segments_and_events_airborne(make_rig: Callable[..., SimRig]) -> None:
    """takeoff = "none" from a hover: two segments with their own controllers, a timed parameter event."""
    rig = make_rig({"SIM_SEED": 3})
    rig.takeoff(1.5, settle=False)
    segments = [
        {"controller": "pid", "duration_s": 1.5, "trajectory": {"name": "hover"}},
        {"controller": "lqr", "duration_s": 2.0, "trajectory": CIRCLE},
    ]
    m = parse_mission(
        {
            "mission": {"takeoff": "none", "prime_s": 1.0, "hold_s": 0.5, "land": False},
            "segment": segments,
            "event": [{"time_s": 1.0, "param": "SIM_WIND_N", "value": 0.5}],
        },
        "<events>",
    )
    f = Flight(rig.api, m)
    start = rig.truth.position_ned_m
    fly(rig, f)
    assert f.phase is Phase.DONE, f.error
    seg = f.record.arrays()["segment"]
    assert (seg == 0).sum() == pytest.approx(75, abs=1) and (seg == 1).sum() == pytest.approx(100, abs=1)
    assert float(rig.vehicle.params.get("SIM_WIND_N")) == 0.5
    # origin "start": the hover holds where tracking began, the circle begins where the vehicle was
    ref = f.record.arrays()["reference_ned_m"]
    assert np.allclose(ref[0], start, atol=0.3)
    assert type(f.controllers[0]).__name__ == "PidController" and type(f.controllers[1]).__name__ == "LqrController"
    assert rmse(f) < TRACKING_RMSE_BOUND_M
    assert rig.vehicle.commander.armed  # land = false: the mission ends airborne


def test_realised_acceleration_is_thrust_along_the_measured_body_z() -> None:
    g = GRAVITY_M_S2  # the companion's model gravity
    assert realised_acceleration_ned(0.4, 0.4, (1.0, 0.0, 0.0, 0.0)) == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    assert realised_acceleration_ned(0.0, 0.4, (1.0, 0.0, 0.0, 0.0)) == pytest.approx((0.0, 0.0, g))  # free fall
    # rolled right by 20 deg at hover / cos 20: holds altitude and accelerates east by g tan 20 (yaw 90: south)
    roll = math.radians(20.0)
    a = realised_acceleration_ned(0.4 / math.cos(roll), 0.4, euler_to_quat(roll, 0.0, 0.0))
    assert a == pytest.approx((0.0, g * math.tan(roll), 0.0), abs=1e-9)
    a = realised_acceleration_ned(0.4 / math.cos(roll), 0.4, euler_to_quat(roll, 0.0, math.pi / 2))
    assert a == pytest.approx((-g * math.tan(roll), 0.0, 0.0), abs=1e-9)


def test_attitude_applied_input_feeds_the_realised_acceleration(make_rig: Callable[..., SimRig]) -> None:
    """applied_input = "attitude": the estimator sees thrust along the measured attitude, not the command."""
    with pytest.raises(EstimatorConfigError, match="applied_input"):
        lonely_flight(estimator={"estimator": "kalman", "applied_input": "measured"})
    rig = make_rig({"SIM_SEED": 4})
    rig.takeoff(1.5, settle=False)
    m = mission([{"controller": "mpc", "duration_s": 3.0, "trajectory": CIRCLE}], takeoff="none", land=False)
    f = Flight(rig.api, m, estimator={"estimator": "kalman", "applied_input": "attitude"})
    seen: list[tuple[Vec3 | None, Vec3 | None]] = []  # (what the estimator got, the command)
    inner = f._estimator

    class Spy:
        def reset(self) -> None:
            inner.reset()

        def update(self, t_s: float, measured: VehicleState, applied: Vec3 | None) -> Any:
            seen.append((applied, f._last_accel))
            return inner.update(t_s, measured, applied)

    f._estimator = Spy()
    fly(rig, f)
    assert f.phase is Phase.DONE, f.error
    flown = [(a, c) for a, c in seen if a is not None and c is not None]
    assert len(flown) > 100 and all((a is None) == (c is None) for a, c in seen)
    # the realised acceleration follows the command (within the attitude loop's lag) but is not the command
    diff = np.array([np.subtract(a, c) for a, c in flown])
    assert 1e-3 < float(np.sqrt(np.mean(diff**2))) < 1.0
    assert rmse(f) < TRACKING_RMSE_BOUND_M


# Faults ------------------------------------------------------------------------------------------
def test_forced_solver_failure_falls_back(make_rig: Callable[..., SimRig]) -> None:
    """25 failed MPC solves mid-tracking: shifted plan, then LQR; no exception, every fallback counted."""
    rig = make_rig({"SIM_SEED": 3})
    f = Flight(rig.api, mission())
    mpc = f.controllers[0]
    assert isinstance(mpc, MpcController)
    forced: list[float] = []

    def force(flight: Flight) -> None:
        if not forced and flight.phase is Phase.TRACK and flight.tracking_time_s >= 1.0:
            mpc.fail_next_solve(25)
            forced.append(flight.tracking_time_s)

    fly(rig, f, before_tick=force)
    assert forced and f.phase is Phase.DONE, f.error
    assert f.controller_fallbacks() == 25 == f.fallbacks
    assert int(f.record.arrays()["fallback"].sum()) == 25
    assert mpc.fallback_counts == {"solver_failed:shifted_plan": 10, "solver_failed:lqr": 15}
    assert rig.vehicle.counters.setpoints_rejected == 0  # every fallback setpoint was valid
    assert rmse(f) < TRACKING_RMSE_BOUND_M


def test_refused_arm_aborts(make_rig: Callable[..., SimRig]) -> None:
    """A GCS left the vehicle in Land: PX4 refuses to arm there; the mission aborts and says why."""
    rig = make_rig({"SIM_SEED": 3})
    gcs_set_mode(rig, FlightMode.LAND)
    f = Flight(rig.api, mission())
    fly(rig, f, max_s=10.0)
    assert f.phase is Phase.ABORT
    assert f.error is not None and "arm refused" in f.error and "Arming denied" in f.error
    assert rig.vehicle.counters.setpoints_accepted == 0 and not rig.vehicle.commander.armed


def test_refused_offboard_aborts(make_rig: Callable[..., SimRig]) -> None:
    """COM_OF_LOSS_T shorter than the stream period: OFFBOARD is refused (no offboard signal)."""
    rig = make_rig({"SIM_SEED": 3, "COM_OF_LOSS_T": 0.01})
    f = Flight(rig.api, mission(takeoff="offboard"))
    fly(rig, f, max_s=10.0)
    assert f.phase is Phase.ABORT
    assert f.error is not None and "OFFBOARD refused" in f.error and "TEMPORARILY_REJECTED" in f.error


def test_refusal_text_is_whole(make_rig: Callable[..., SimRig]) -> None:
    rig = make_rig({"SIM_SEED": 3, "COM_OF_LOSS_T": 0.01})
    f = Flight(rig.api, mission(takeoff="offboard"))
    fly(rig, f, max_s=10.0)
    assert f.error is not None and "Switching to Offboard is currently not possible: No offboard signal" in f.error


def test_leaving_offboard_during_tracking_aborts(make_rig: Callable[..., SimRig]) -> None:
    rig = make_rig({"SIM_SEED": 3})
    f = Flight(rig.api, mission())
    switched: list[float] = []

    def pilot(flight: Flight) -> None:
        if not switched and flight.phase is Phase.TRACK and flight.tracking_time_s >= 1.5:
            gcs_set_mode(rig, FlightMode.HOLD)
            switched.append(rig.now)

    fly(rig, f, before_tick=pilot)
    assert f.phase is Phase.ABORT and f.error == "vehicle left OFFBOARD (now hold) during tracking"
    # noticed on the next HEARTBEAT (1 Hz)
    assert rig.now - switched[0] <= 1.1
    assert rig.altitude_m > 0.5 and rig.mode() is FlightMode.HOLD


def test_lost_link_aborts_and_vehicle_fails_safe(make_rig: Callable[..., SimRig]) -> None:
    """Telemetry stops reaching the companion mid-track: ABORT naming the link; the stream stops, so
    the vehicle's offboard-loss failsafe takes over."""
    rig = make_rig({"SIM_SEED": 3, "COM_FAIL_ACT_T": 0.0, "COM_OBL_RC_ACT": 4})
    f = Flight(rig.api, mission())
    cut: list[float] = []

    def cable(flight: Flight) -> None:
        if not cut and flight.phase is Phase.TRACK and flight.tracking_time_s >= 1.0:
            cut.append(rig.now)
        if cut:
            rig.api_link.recv_all()  # everything the vehicle sends is lost

    fly(rig, f, before_tick=cable)
    assert f.phase is Phase.ABORT and f.error is not None
    assert "memory://sitl-api" in f.error and "silent" in f.error and "OFFBOARD" in f.error
    assert 1.0 <= rig.now - cut[0] <= 1.1  # liveness timeout 1 s of (simulated) link time
    assert rig.wait_until(lambda: rig.mode() is FlightMode.LAND, 2.0)
    assert rig.altitude_m > 0.3


def test_unknown_mission_parameter_aborts(make_rig: Callable[..., SimRig]) -> None:
    rig = make_rig({"SIM_SEED": 3})
    f = Flight(rig.api, mission(params={"NO_SUCH_PARAM": 1.0}))
    fly(rig, f, max_s=15.0)
    assert f.phase is Phase.ABORT and f.error is not None
    assert f.error.startswith("parameter") and "NO_SUCH_PARAM" in f.error


def test_internal_error_aborts_without_raising(make_rig: Callable[..., SimRig]) -> None:
    rig = make_rig({"SIM_SEED": 3})
    f = Flight(rig.api, mission(takeoff="offboard"))

    def boom(ctx: Any) -> Any:
        raise RuntimeError("boom")

    f.controllers[0].step = boom  # type: ignore[method-assign]
    fly(rig, f, max_s=5.0)
    assert f.phase is Phase.ABORT and f.error == "internal error: RuntimeError: boom"
    assert rig.vehicle.counters.setpoints_accepted == 0


# Without a vehicle -----------------------------------------------------------------------------
class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def lonely_flight(**kw: Any) -> tuple[Flight, Clock]:
    clock = Clock()
    ours, _ = MemoryLink.pair((1, 191), (1, 1))
    return Flight(VehicleLink(ours, url="memory://nobody", clock=clock), mission(), **kw), clock


def test_no_vehicle_times_out() -> None:
    f, clock = lonely_flight()
    while not f.done and clock.t < 30.0:
        f.tick(clock.t)
        clock.t += 0.5
    limit = PHASE_TIMEOUT_S[Phase.WAIT_VEHICLE]
    assert f.phase is Phase.ABORT and f.error == f"WAIT_VEHICLE timed out after {limit:.0f} s"
    assert clock.t == pytest.approx(limit + 1.0, abs=0.6)


def test_tick_logger_failure_never_breaks_the_flight() -> None:
    calls: list[Phase] = []

    def bad_logger(flight: Flight, now_s: float, info: TickInfo) -> None:
        calls.append(info.phase)
        raise OSError("disk full")

    f, clock = lonely_flight(on_tick=bad_logger)
    for _ in range(3):
        info = f.tick(clock.t)
        clock.t += 0.02
    assert info.phase is Phase.WAIT_VEHICLE and f.error is None and len(calls) == 3


def test_abort_from_outside_is_logged_once() -> None:
    seen: list[tuple[float, Phase, str | None]] = []
    f, _ = lonely_flight(on_tick=lambda fl, t, info: seen.append((t, info.phase, fl.error)))
    f.tick(0.0)
    f.abort("no lockstep step request from memory://nobody for 1.0 s: vehicle lost", 2.5)
    f.abort("second reason", 3.0)
    assert f.done and f.error is not None and f.error.startswith("no lockstep step request")
    assert seen[-1] == (2.5, Phase.ABORT, f.error) and len(seen) == 2
    assert math.isnan(f.tracking_time_s)
