"""Ball catching (seed 002 §VI-D): throws from the plant, caught by the companion over MAVLink + zenoh.

``run_ball_catching(scenario)`` (``companion bench lbmpc`` uses it):

1. opens the companion's zenoh subscriber (listening on a free ``tcp/127.0.0.1`` port) to
   ``mocap/ball/position_ned`` — the noisy 120 Hz feed only; the truth key is never read here;
2. starts ``plant-sitl`` in lockstep (Pelican airframe, SIM_BALL_* from the scenario, the plant
   connecting to that port) with an MCAP log;
3. takes off to the hover altitude (0.5 m, PX4 NAV_TAKEOFF), enters OFFBOARD and flies one long
   segment with the scenario's controller on an :class:`~companion.references.ball_reference.InterceptReference`
   (the controller as :meth:`~companion.experiments.lbmpc_002.ball_scenario.BallCatchScenario.flown_by` resolves it: a
   ``[controllers.<label>]`` entry brings its own loop rate, estimator, reference limits and overrides);
4. every ``throw_period_s`` sets ``SIM_BALL_THROW = n``; each tick it feeds every new sample to the
   :class:`~companion.estimators.ball_observer.BallObserver`, the estimate to the
   :class:`~companion.references.ball_intercept.BallInterceptor`, and re-targets the reference to the
   predicted catch point; after the crossing the reference returns to the hover point;
5. lands, then scores each throw from the plant's log (:mod:`companion.experiments.lbmpc_002.ball_scoring`) and writes
   ``ball_catching.json`` and the Fig. 5-style ``ball_catching.png``.

Determinism (lockstep): the throws and their noise are a pure function of (seed, throw index,
release instant); the release is the tick that sets the parameter (it reaches the vehicle with
that tick's grant) rounded up to the next 1/120 s. The vehicle publishes every sample stamped
``<= t`` before it asks for the step at ``t``, but zenoh (TCP) and the lockstep (UDP) race, so at
each tick ``t`` of the catch window (release to the predicted crossing) the catcher waits (bounded,
:data:`FEED_WAIT_S` of wall time) until the newest sample due by ``t`` has arrived, and uses only
samples stamped ``<= t``; samples after the window are recorded, never acted on. The lockstep
timeouts are raised to :data:`LOCKSTEP_TIMEOUT_S` so a stalled process does not make the vehicle
free-run. Then the same seed gives the same flight to the last bit (50 throws, checked twice);
a sample later than the bound (``feed.wait_timeouts``) or handled a tick late
(``feed.late_samples``) makes a run valid but possibly different from a rerun. Wall times, and
anything measured in wall time, are not deterministic.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import math
import socket
import tempfile
from pathlib import Path
from typing import Any, cast

from companion.estimators.ball_observer import BallModel, BallObserver, ObserverConfig
from companion.experiments.lbmpc_002.ball_catch_report import write_report
from companion.experiments.lbmpc_002.ball_scenario import BallCatchScenario, load_scenario
from companion.experiments.lbmpc_002.ball_scoring import CUP_HEIGHT_M, ThrowTrack, read_tracks, score_throw
from companion.references.ball_intercept import BallInterceptor, InterceptConfig, InterceptTarget
from companion.references.ball_reference import InterceptReference, ReferenceLimits
from companion.reports.report import flight_metrics
from companion.runtime.flight import Flight, Phase, TickInfo
from companion.runtime.loop import run_lockstep
from companion.runtime.mission_config import Mission, Segment
from companion.runtime.sitl_process import start_sitl
from mavlink_bridge.types import Vec3, VehicleState
from mavlink_bridge.vehicle_link import VehicleLink
from mavlink_bridge.zenoh_bridge import MocapSubscriber, ZenohEndpoints, position_key

log = logging.getLogger(__name__)

FEED_KEY = position_key("ball")
FEED_RATE_HZ = 120.0
FEED_WAIT_S = 0.2  # well inside the vehicle link's 1 s liveness timeout (nothing is polled while waiting)
# A loaded machine can stall either process for longer than the default 0.5 s lockstep timeouts; a vehicle
# that free-runs meanwhile makes the run irreproducible, so the bench waits longer (wall time).
LOCKSTEP_TIMEOUT_S = 5.0
AFTER_CROSSING_S = 0.3
GIVE_UP_S = 3.0


class BallCatcher:
    """Companion-side catching logic, run before each flight tick while tracking."""

    def __init__(self, scenario: BallCatchScenario, vehicle: VehicleLink, feed: MocapSubscriber) -> None:
        self.scenario = scenario
        self.vehicle = vehicle
        self.feed = feed
        hover_down = -scenario.hover_altitude_m
        self.hover_ned_m: Vec3 = (0.0, 0.0, hover_down)
        model = BallModel.shipped(drag_coefficient=scenario.observer.drag_coefficient)
        self.observer = BallObserver(ObserverConfig.shipped(model=model, noise_std_m=max(scenario.ball.noise_m, 1e-4),
                                                    accel_std_m_s2=scenario.observer.accel_std_m_s2,
                                                    min_measurements=scenario.observer.min_measurements))
        self.interceptor = BallInterceptor(
            InterceptConfig(plane_down_m=hover_down - CUP_HEIGHT_M, cup_height_m=CUP_HEIGHT_M,
                            smoothing=scenario.intercept.smoothing),
            model,
        )
        self.limits = ReferenceLimits(scenario.reference.max_speed_m_s, scenario.reference.max_accel_m_s2)
        self.reference: InterceptReference | None = None
        self.tracks: list[ThrowTrack] = []
        self.param_failures = 0
        self._segment_start_s = math.nan
        self._throw_times = [scenario.first_throw_s + i * scenario.throw_period_s for i in range(scenario.throws)]
        self._active: ThrowTrack | None = None
        self._stale = False
        self._last_tick_s = -math.inf

    def start(self, now_s: float, state: VehicleState) -> InterceptReference:
        """The live reference for the tracking segment, starting where the vehicle is."""
        self._segment_start_s = now_s
        self.reference = InterceptReference(state.position_ned_m, self.limits)
        self.reference.retarget(0.0, self.hover_ned_m)
        return self.reference

    def before_tick(self, now_s: float) -> None:
        """Release due throws, read the feed up to ``now_s``, update the target. Never raises."""
        if self.reference is None:
            return
        try:
            self._before_tick(now_s)
        except Exception:  # the catch logic must never take the flight down
            log.exception("ball catcher failed at t=%.3f", now_s)

    def _before_tick(self, now_s: float) -> None:
        t_track = now_s - self._segment_start_s
        n = len(self.tracks)
        if n < len(self._throw_times) and self._throw_times[n] <= t_track + 1e-9:
            self._release(n, now_s)
        track = self._active
        if track is None:
            return
        # the newest sample the vehicle published before asking for the step at now_s
        due = math.floor(now_s * FEED_RATE_HZ + 1e-6) / FEED_RATE_HZ
        first = math.ceil(track.release_time_s * FEED_RATE_HZ - 1e-6) / FEED_RATE_HZ
        target = self.interceptor.target
        in_flight = target is None or due <= target.crossing_time_s + 0.01
        # nothing is due on the release tick itself: the vehicle releases on receiving this tick's grant
        if now_s > track.release_time_s + 1e-9 and due >= first - 1e-9 and in_flight and not self._stale:
            if not self.feed.wait_for_time(FEED_KEY, due - 1e-6, FEED_WAIT_S):
                track.wait_timeouts += 1
                log.warning("throw %d: no sample stamped %.4f s by t=%.4f s (newest %.4f s) within %.2f s of wall time",
                            track.index, due, now_s, self.feed.newest_time_s(FEED_KEY), FEED_WAIT_S)
                self._stale = True  # do not wait again until a sample arrives
        for sample in self.feed.take(FEED_KEY, now_s + 1e-9):
            self._stale = False
            if sample.time_s < track.release_time_s - 1e-9:
                continue
            track.measurements.append((sample.time_s, sample.position_ned_m))
            if not in_flight:
                continue  # past the catch: recorded for the figure, never acted on (they were not waited for)
            if track.release_time_s + 1e-9 < self._last_tick_s and sample.time_s <= self._last_tick_s + 1e-9:
                track.late_samples += 1  # due at an earlier tick: this run may differ from a rerun
            est = self.observer.update(sample.time_s, sample.position_ned_m)
            if est is not None:
                track.estimates.append((est.time_s, est.position_ned_m))
                new = self.interceptor.update(est, self._cup_plane_down_m())
                if new is not None and (not track.targets or new is not track.targets[-1]):
                    track.targets.append(new)
        self._last_tick_s = now_s
        target = self.interceptor.target
        assert self.reference is not None
        t_ref = now_s - self._segment_start_s
        if target is not None and now_s <= target.crossing_time_s:
            self.reference.retarget(t_ref, target.vehicle_ned_m)
        end = target.crossing_time_s + AFTER_CROSSING_S if target is not None else track.release_time_s + GIVE_UP_S
        if now_s >= end:
            track.done = True
            self._active = None
            self.reference.retarget(t_ref, self.hover_ned_m)

    def _cup_plane_down_m(self) -> float | None:
        """The cup's height now (measured vehicle altitude, level cup), None without telemetry."""
        state = self.vehicle.state
        return None if state is None else state.position_ned_m[2] - CUP_HEIGHT_M

    def _release(self, index: int, now_s: float) -> None:
        if self._active is not None:
            self._active.done = True
        self.feed.take(FEED_KEY)  # anything older belongs to no throw
        self.observer.reset()
        self.interceptor.reset()
        self._stale = False
        pending = self.vehicle.set_param("SIM_BALL_THROW", index)
        if pending.done and not pending.ok:
            self.param_failures += 1
        track = ThrowTrack(index, now_s)
        self.tracks.append(track)
        self._active = track


class BallCatchFlight(Flight):
    """A :class:`~companion.runtime.flight.Flight` whose tracking reference is the catcher's live reference."""

    def __init__(self, vehicle: VehicleLink, mission: Mission, catcher: BallCatcher, **kwargs: Any) -> None:
        super().__init__(vehicle, mission, **kwargs)
        self.catcher = catcher

    def tick(self, now_s: float) -> TickInfo:
        """The catcher's update, then the normal tick."""
        if self.phase is Phase.TRACK:
            self.catcher.before_tick(now_s)
        return super().tick(now_s)

    def _begin_segment(self, now_s: float, state: VehicleState) -> None:
        super()._begin_segment(now_s, state)
        self._reference = self.catcher.start(now_s, state)


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that is free right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def plant_params(scenario: BallCatchScenario, zenoh_port: int) -> dict[str, float | int]:
    """The vehicle parameters of a scenario (SIM_BALL_* and the seed)."""
    b = scenario.ball
    return {
        "SIM_SEED": scenario.seed,
        "SIM_BALL_EN": 1,
        "SIM_BALL_SEED": scenario.seed,
        "SIM_BALL_NOISE": b.noise_m,
        "SIM_BALL_CD": b.drag_coefficient,
        "SIM_BALL_CL": b.max_lift_coefficient,
        "SIM_BALL_REACH": b.reach_m,
        "SIM_BALL_AIM_D": -(scenario.hover_altitude_m + CUP_HEIGHT_M),
        "SIM_BALL_ZPORT": zenoh_port,
        "SIM_BALL_ZLISTEN": 0,
    }


def catch_mission(scenario: BallCatchScenario, controller: str) -> Mission:
    """Take off to the hover altitude, one tracking segment long enough for every throw, land."""
    duration = scenario.first_throw_s + scenario.throws * scenario.throw_period_s
    segment = Segment(controller, duration, {"name": "hover"}, dict(scenario.controller_config), "start")
    return Mission(name=scenario.name, segments=(segment,), takeoff="px4", takeoff_altitude_m=scenario.hover_altitude_m,
                   prime_s=1.0, hold_s=0.5, land=True, source=scenario.source)


def run_ball_catching(
    scenario_path: str | Path,
    *,
    throws: int | None = None,
    report_dir: Path | None = None,
    controller: str | None = None,
) -> dict[str, Any]:
    """Fly a ball-catching scenario and score it: catch rate, per-throw miss distance and more.

    Args:
        scenario_path: The scenario TOML.
        throws: Override the scenario's throw count.
        report_dir: Where the JSON, the PNG and the vehicle log go (default: a temporary folder,
            deleted afterwards; the returned dict then has no file paths).
        controller: Fly another controller than the scenario's: a label of its ``[controllers]`` (with that
            entry's loop rate, estimator, reference limits and overrides) or a
            :data:`companion.controllers.CONTROLLERS` name without an entry (its own config, no overrides).
    """
    scenario = load_scenario(scenario_path)
    if throws is not None:
        if throws < 1:
            raise ValueError(f"throws must be >= 1, got {throws}")
        scenario = _with(scenario, throws=throws)
    scenario = scenario.flown_by(controller)
    with contextlib.ExitStack() as stack:
        folder = report_dir if report_dir is not None else Path(stack.enter_context(tempfile.TemporaryDirectory()))
        folder.mkdir(parents=True, exist_ok=True)
        plant_log = folder / "plant.mcap"
        port = free_tcp_port()
        feed = stack.enter_context(MocapSubscriber(ZenohEndpoints.listen_on(port), [FEED_KEY]))
        mission = catch_mission(scenario, scenario.controller)
        sitl = stack.enter_context(start_sitl(lockstep=True, airframe=scenario.airframe,
                                              params=plant_params(scenario, port), log_path=plant_log,
                                              extra_args=["--grant-timeout", str(LOCKSTEP_TIMEOUT_S)]))
        vehicle = stack.enter_context(VehicleLink.connect(sitl.companion_url, lockstep=True))
        catcher = BallCatcher(scenario, vehicle, feed)
        # Flight hands ``estimator`` to make_estimator, which takes a name or a table with options.
        estimator = cast(str, scenario.estimator_table())
        flight = BallCatchFlight(vehicle, mission, catcher, estimator=estimator, rate_hz=scenario.rate_hz)
        vehicle.wait_for_vehicle(20.0)
        stats = run_lockstep(vehicle, flight, rate_hz=scenario.rate_hz, link_timeout_s=LOCKSTEP_TIMEOUT_S)
        sitl.stop()  # the log is complete once the vehicle has closed it
        result = _score(scenario, catcher, flight_metrics(flight, stats), plant_log, feed)
        if report_dir is not None:
            result["files"] = write_report(folder, result, catcher.tracks, read_tracks(plant_log))
            result["files"]["plant_log"] = str(plant_log)
            (folder / "ball_catching.json").write_text(json.dumps(result, indent=2, default=str))
    return result


def _with(scenario: BallCatchScenario, **changes: Any) -> BallCatchScenario:
    return dataclasses.replace(scenario, **changes)


def _score(
    scenario: BallCatchScenario, catcher: BallCatcher, metrics: dict[str, Any], plant_log: Path, feed: MocapSubscriber
) -> dict[str, Any]:
    tracks = read_tracks(plant_log)
    per_throw: list[dict[str, Any]] = []
    for track in catcher.tracks:
        s = score_throw(tracks, track.index)
        first = track.targets[0] if track.targets else None
        last = track.targets[-1] if track.targets else None
        truth = s.ball_crossing_ned_m

        def error(t: InterceptTarget | None, truth: Vec3 = truth) -> float:
            if t is None or not math.isfinite(truth[0]):
                return math.nan
            return math.hypot(t.crossing_ned_m[0] - truth[0], t.crossing_ned_m[1] - truth[1])

        per_throw.append({
            "index": track.index,
            "caught": s.caught,
            "miss_distance_m": s.miss_distance_m,
            "crossing_time_s": s.crossing_time_s,
            "tilt_deg": s.tilt_deg,
            "measurements": len(track.measurements),
            "first_prediction_lead_s": (s.crossing_time_s - first.time_s) if first else math.nan,
            "first_prediction_error_m": error(first),
            "final_prediction_error_m": error(last),
            "feed_wait_timeouts": track.wait_timeouts,
            "feed_late_samples": track.late_samples,
        })
    n = len(per_throw)
    catches = sum(1 for p in per_throw if p["caught"])
    misses = [p["miss_distance_m"] for p in per_throw]
    finite = sorted(m for m in misses if math.isfinite(m))
    return {
        "scenario": scenario.name,
        "controller": scenario.controller,
        "controller_label": scenario.label or scenario.controller,
        "rate_hz": scenario.rate_hz,
        "reference_limits": dataclasses.asdict(scenario.reference),
        "seed": scenario.seed,
        "throws": n,
        "throws_planned": scenario.throws,
        "catches": catches,
        "catch_rate": catches / n if n else math.nan,
        "paper_catch_rate": "> 0.90",
        "target_catch_rate": 0.95,
        "miss_distance_m": misses,
        "median_miss_m": finite[len(finite) // 2] if finite else math.nan,
        "max_miss_m": max(misses) if misses else math.nan,
        "per_throw": per_throw,
        "flight": {k: metrics[k] for k in ("result", "error", "sim_time_s", "wall_time_s", "real_time_factor",
                                           "fallbacks", "deadline_misses", "rmse_m", "solve_time")},
        "feed": {"received": feed.counters.received, "decode_errors": feed.counters.decode_errors,
                 "late": feed.counters.late, "wait_timeouts": sum(t.wait_timeouts for t in catcher.tracks),
                 "late_samples": sum(t.late_samples for t in catcher.tracks),
                 "param_failures": catcher.param_failures},
    }


__all__ = [
    "FEED_KEY",
    "BallCatchFlight",
    "BallCatcher",
    "ThrowTrack",
    "catch_mission",
    "free_tcp_port",
    "plant_params",
    "run_ball_catching",
]
