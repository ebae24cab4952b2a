"""The mission state machine: PX4 offboard flight as the PX4 docs and MAVSDK examples do it.

connect → wait for the vehicle and its health → set mission parameters (and read
MPC_THR_HOVER) → arm → take off (PX4 NAV_TAKEOFF, or the controller from the ground) → prime
the setpoint stream for ≥ 1 s (PX4 wants proof of life before OFFBOARD) → OFFBOARD →
trajectory segments → hold → NAV_LAND → landed and disarmed.

:meth:`Flight.tick` is one non-blocking step; it returns the setpoint to stream on this tick
(or None when nothing should be streamed). Every wait has a timeout; a refused command, a
timeout or a lost link ends in ``Phase.ABORT`` with a message — never an exception, so the
loop can stop streaming and let the vehicle's failsafe act.

Phases, ticks and the estimator's ``applied_input`` choices: :mod:`companion.runtime.flight_types`.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable, Mapping
from typing import Any

from companion.controller_configs import controller_config
from companion.controllers import make_controller
from companion.controllers.base import ControlContext, Controller, ControllerConfigError
from companion.estimators import EstimatorConfigError, make_estimator
from companion.references import Hover, Trajectory
from companion.runtime.flight_params import mission_parameter_requests
from companion.runtime.flight_types import (
    APPLIED_INPUTS,
    PHASE_TIMEOUT_S,
    Phase,
    TickInfo,
    place_trajectory,
    realised_acceleration_ned,
)
from companion.runtime.mission_config import Mission
from companion.runtime.run_record import RunRecord
from companion.runtime.telemetry_guard import TelemetryGuard
from mavlink_bridge.commands import PendingCommand
from mavlink_bridge.frames import yaw_of
from mavlink_bridge.mavlink import message_id
from mavlink_bridge.params_client import PendingParam
from mavlink_bridge.types import AttitudeSetpoint, FlightMode, LandedState, Vec3, VehicleState
from mavlink_bridge.vehicle_link import VehicleLink

log = logging.getLogger(__name__)


class Flight:
    """Runs one mission on a VehicleLink; time is the vehicle's (simulated or real) time.

    Args:
        vehicle: The link to the vehicle.
        mission: A validated mission.
        controller_override: Fly every segment with this controller instead.
        estimator: Estimator name ("kalman" or "passthrough") or table; its ``applied_input`` key
            ("commanded", the default, or "attitude") is Flight's (module docstring).
        wall_clock: Monotonic wall clock (timing statistics only).
    """

    def __init__(
        self,
        vehicle: VehicleLink,
        mission: Mission,
        *,
        controller_override: str | None = None,
        estimator: str | Mapping[str, Any] = "kalman",
        controller_config_overrides: Mapping[str, Any] | None = None,
        wall_clock: Callable[[], float] = time.perf_counter,
        on_tick: Callable[[Flight, float, TickInfo], None] | None = None,
        rate_hz: float = 50.0,
    ) -> None:
        self.vehicle = vehicle
        self.mission = mission
        self.phase = Phase.WAIT_VEHICLE
        self.error: str | None = None
        self.record = RunRecord()
        self.hover_thrust = 0.5
        self._wall = wall_clock
        self._on_tick = on_tick
        est_table: dict[str, Any] = {"estimator": estimator} if isinstance(estimator, str) else dict(estimator)
        self._applied_input = est_table.pop("applied_input", "commanded")
        if self._applied_input not in APPLIED_INPUTS:
            raise EstimatorConfigError(f"applied_input must be one of {APPLIED_INPUTS}, got {self._applied_input!r}")
        self._estimator = make_estimator(est_table)
        self._controllers: list[Controller] = []
        previous_cfg: object = None
        for i, seg in enumerate(mission.segments):
            name = controller_override or seg.controller
            # A segment's controller_config is written for its own controller, not for an override.
            seg_config = seg.controller_config if name == seg.controller else {}
            try:
                cfg = controller_config(name, {**seg_config, **(controller_config_overrides or {})})
                if cfg == previous_cfg:
                    # Consecutive segments flown by the same controller share it: plans, warm
                    # starts and whatever it learned carry over the boundary (no reset there).
                    self._controllers.append(self._controllers[-1])
                else:
                    self._controllers.append(make_controller(cfg))
                previous_cfg = cfg
            except ControllerConfigError as exc:
                raise ControllerConfigError(f"{mission.source}: segment[{i}] controller {name!r}: {exc}") from exc
        self._phase_started_s = math.nan
        self._pending: PendingCommand | None = None
        self._pending_params: list[PendingParam] = []
        self._pending_rates: list[tuple[str, PendingCommand]] = []
        self._rates_to_send: list[tuple[str, float]] = []
        # MAVSDK-style set_rate_*: fresh position and attitude on every controller tick, less of
        # what the controller does not read (PX4 honours SET_MESSAGE_INTERVAL per link).
        self.stream_rates_hz: dict[str, float] = {
            "LOCAL_POSITION_NED": rate_hz,
            "ATTITUDE_QUATERNION": rate_hz,
            "ATTITUDE": 10.0,
            "HIGHRES_IMU": 10.0,
            "GLOBAL_POSITION_INT": 10.0,
            "ODOMETRY": 0.0,
        }
        self._segment_index = 0
        self._segment_start_s = math.nan
        self._track_start_s = math.nan
        self._track_start_wall_s = math.inf
        self._reference: Trajectory | None = None
        self._hold_reference: Trajectory | None = None
        self._events_done = 0
        self._last_accel: Vec3 | None = None  # None: the last setpoint was not flown (priming)
        self._last_thrust: float | None = None  # its collective thrust (attitude setpoints only)
        self._takeoff_sent = False
        self._land_accepted = False
        self.fallbacks = 0
        self.compute_s = {"estimator": 0.0, "controller": 0.0}  # in-process seconds (the loop's compute floor)
        self.guard = TelemetryGuard()
        self.safe_stop_wanted = False  # an abort the vehicle should meet in Hold, not in a failsafe

    # Helpers ---------------------------------------------------------------------------------
    def _enter(self, phase: Phase, now_s: float) -> None:
        log.info("phase %s -> %s at t=%.3f", self.phase.name, phase.name, now_s)
        self.phase = phase
        self._phase_started_s = now_s
        self._pending = None

    def _abort(self, reason: str, now_s: float) -> None:
        if self.phase is not Phase.ABORT:
            log.error("mission aborted: %s", reason)
            self.error = reason
            self._enter(Phase.ABORT, now_s)

    def abort(self, reason: str, now_s: float | None = None) -> None:
        """End the mission from outside a tick (lost link, time limit); the tick logger sees ABORT."""
        if self.done:
            return
        now = self._now if now_s is None else now_s
        self._abort(reason, now)
        self._notify(now, TickInfo(self.phase, None, None, None))

    def _timed_out(self, now_s: float) -> bool:
        limit = PHASE_TIMEOUT_S.get(self.phase)
        return limit is not None and now_s - self._phase_started_s > limit

    def _command(self, make: Callable[[], PendingCommand], now_s: float, what: str) -> bool | None:
        """Send once, then poll: True accepted, False refused (aborts), None still waiting."""
        if self._pending is None:
            self._pending = make()
            return None
        p = self._pending
        if not p.done:
            return None
        if p.accepted:
            self._pending = None
            return True
        self._abort(f"{what} refused: {p.describe()}", now_s)
        return False

    @property
    def done(self) -> bool:
        """DONE or ABORT."""
        return self.phase in (Phase.DONE, Phase.ABORT)

    @property
    def controllers(self) -> tuple[Controller, ...]:
        """One controller per mission segment (tests reach fault hooks such as MPC fail_next_solve)."""
        return tuple(self._controllers)

    @property
    def segment_index(self) -> int:
        """Index of the segment being flown."""
        return self._segment_index

    @property
    def tracking_time_s(self) -> float:
        """Seconds since tracking started (NaN before)."""
        return self._now - self._track_start_s if math.isfinite(self._track_start_s) else math.nan

    _now = 0.0

    # The tick --------------------------------------------------------------------------------
    def tick(self, now_s: float) -> TickInfo:
        """Advance the mission; never raises."""
        self._now = now_s
        try:
            info = self._tick(now_s)
        except Exception as exc:  # in flight: stop streaming, let the vehicle's failsafe act
            log.exception("mission tick failed")
            self._abort(f"internal error: {type(exc).__name__}: {exc}", now_s)
            info = TickInfo(self.phase, None, None, None)
        if info.phase is not self.phase:
            # Report the phase the tick ended in (e.g. TRACK after the OFFBOARD ACK), so the log
            # shows a transition at the tick that made it, not one tick later.
            info = dataclasses.replace(info, phase=self.phase)
        self._notify(now_s, info)
        return info

    def _notify(self, now_s: float, info: TickInfo) -> None:
        if self._on_tick is not None:
            try:
                self._on_tick(self, now_s, info)
            except Exception:  # logging must never break the flight
                log.exception("tick logger failed")

    def _tick(self, now_s: float) -> TickInfo:
        v = self.vehicle
        if math.isnan(self._phase_started_s):
            self._phase_started_s = now_s
        if self.phase not in (Phase.WAIT_VEHICLE, Phase.DONE, Phase.ABORT) and not v.vehicle_alive():
            self._abort(v.link_lost_reason() or "vehicle link lost", now_s)
        if self._timed_out(now_s):
            self._abort(f"{self.phase.name} timed out after {PHASE_TIMEOUT_S[self.phase]:.0f} s", now_s)
        state, status = self.guard.state(v.state, now_s), v.status  # telemetry_guard: no NaN, no time jump
        if (why := self.guard.untrusted_reason(now_s)) and not self.done and self.phase is not Phase.WAIT_VEHICLE:
            self.safe_stop_wanted = True
            self._abort(why, now_s)
        if self.phase is Phase.WAIT_VEHICLE:
            health = v.telemetry.health
            if state is not None and status is not None and health is not None and health.is_armable:
                self._enter(Phase.SET_PARAMS, now_s)
            return TickInfo(self.phase, None, None, None)
        assert state is not None and status is not None
        self._estimated = self._estimate(now_s, state)
        self._last_accel = None  # set again only if this tick streams a setpoint that is flown
        if self.phase is Phase.SET_PARAMS:
            return self._set_params(now_s)
        if self.phase is Phase.ARM:
            if self.mission.takeoff == "offboard":
                # Arming in OFFBOARD on the ground: the stream must already be alive.
                return self._stream_hold(now_s, state, arm=True)
            result = self._command(v.arm, now_s, "arm")
            if result:
                self._enter(Phase.TAKEOFF, now_s)
            return TickInfo(self.phase, None, None, None)
        if self.phase is Phase.TAKEOFF:
            # NAV_TAKEOFF goes out once, on the first TAKEOFF tick, whatever the loop rate.
            if not self._takeoff_sent or self._pending is not None:
                self._takeoff_sent = True
                self._command(v.takeoff, now_s, "takeoff")
                return TickInfo(self.phase, None, None, None)
            altitude = -state.position_ned_m[2]
            if status.mode == FlightMode.HOLD and altitude >= self.mission.takeoff_altitude_m - 0.15:
                self._enter(Phase.PRIME, now_s)
            return TickInfo(self.phase, None, None, None)
        if self.phase is Phase.PRIME:
            info = self._stream_hold(now_s, state)
            if now_s - self._phase_started_s >= self.mission.prime_s:
                self._enter(Phase.ENTER_OFFBOARD, now_s)
            return info
        if self.phase is Phase.ENTER_OFFBOARD:
            info = self._stream_hold(now_s, state)
            if status.mode == FlightMode.OFFBOARD and self._pending is None:
                if self.mission.takeoff == "offboard" and not status.armed:
                    self._enter(Phase.ARM, now_s)
                else:
                    self._start_tracking(now_s, state)
                return info
            result = self._command(lambda: v.set_mode(FlightMode.OFFBOARD), now_s, "OFFBOARD")
            if result and self.mission.takeoff == "offboard" and not status.armed:
                self._enter(Phase.ARM, now_s)
            elif result:
                self._start_tracking(now_s, state)
            return info
        if self.phase is Phase.TRACK:
            return self._track(now_s, state, status.mode)
        if self.phase is Phase.HOLD:
            assert self._hold_reference is not None
            info = self._control(now_s, self._hold_reference, now_s - self._phase_started_s, record=False)
            if now_s - self._phase_started_s >= self.mission.hold_s:
                self._enter(Phase.LAND if self.mission.land else Phase.DONE, now_s)
            return info
        if self.phase is Phase.LAND:
            # NAV_LAND goes out once: re-sent after the auto-disarm it would put a disarmed PX4 back in Land.
            if not self._land_accepted:
                result = self._command(v.land, now_s, "land")
                if not result:
                    return TickInfo(self.phase, None, None, None)
                self._land_accepted = True
            if not status.armed and status.landed_state in (LandedState.ON_GROUND, LandedState.UNDEFINED):
                self._enter(Phase.DONE, now_s)
            return TickInfo(self.phase, None, None, None)
        return TickInfo(self.phase, None, None, None)

    def _set_params(self, now_s: float) -> TickInfo:
        v = self.vehicle
        if not self._pending_params:
            self._pending_params = mission_parameter_requests(v, self.mission)  # MPC_THR_HOVER last
            self._rates_to_send = list(self.stream_rates_hz.items())
        # SET_MESSAGE_INTERVAL commands share one id, so the client would queue them and send the
        # next on the previous ACK, between two lockstep steps (racing the vehicle: same seed,
        # different flight). One at a time, each sent from a tick.
        if not self._pending_rates or self._pending_rates[-1][1].done:
            if self._rates_to_send:
                name, hz = self._rates_to_send.pop(0)
                self._pending_rates.append((name, v.set_message_interval(message_id(name), hz)))
                return TickInfo(self.phase, None, None, None)
        if not all(p.done for p in self._pending_params) or not all(c.done for _, c in self._pending_rates):
            return TickInfo(self.phase, None, None, None)
        for name, cmd in self._pending_rates:
            if not cmd.accepted:
                log.warning("vehicle refused the %s rate (%s); flying with its default", name, cmd.describe())
        failed = [p for p in self._pending_params if not p.ok]
        if failed:
            self._abort("parameter " + "; ".join(p.describe() for p in failed), now_s)
            return TickInfo(self.phase, None, None, None)
        hover = float(self._pending_params[-1].value)  # type: ignore[arg-type]
        if not 0.05 < hover < 0.95:
            self._abort(f"MPC_THR_HOVER = {hover} is not a usable hover thrust", now_s)
            return TickInfo(self.phase, None, None, None)
        self.hover_thrust = hover
        self._enter(Phase.ARM if self.mission.takeoff == "px4" else Phase.PRIME, now_s)
        return TickInfo(self.phase, None, None, None)

    # Control ---------------------------------------------------------------------------------
    def _estimate(self, now_s: float, measured: VehicleState) -> Any:
        applied = self._last_accel
        if applied is not None and self._applied_input == "attitude" and self._last_thrust is not None:
            applied = realised_acceleration_ned(self._last_thrust, self.hover_thrust, measured.attitude_wxyz)
        start = self._wall()
        estimate = self._estimator.update(now_s, measured, applied)
        self.compute_s["estimator"] += self._wall() - start
        return estimate

    def _stream_hold(self, now_s: float, state: VehicleState, *, arm: bool = False) -> TickInfo:
        if self._hold_reference is None or (self.phase is Phase.PRIME and now_s == self._phase_started_s):
            self._hold_reference = Hover(
                origin_ned_m=state.position_ned_m, yaw_rad=yaw_of(state.attitude_wxyz), hold_s=1e6
            )
        info = self._control(now_s, self._hold_reference, 0.0, record=False)
        if arm:
            result = self._command(self.vehicle.arm, now_s, "arm")
            if result:
                self._start_tracking(now_s, state)
        return info

    def _start_tracking(self, now_s: float, state: VehicleState) -> None:
        self._enter(Phase.TRACK, now_s)
        self._track_start_s = now_s
        self._track_start_wall_s = self.vehicle.clock()
        self._segment_index = 0
        self._begin_segment(now_s, state)

    def _begin_segment(self, now_s: float, state: VehicleState) -> None:
        seg = self.mission.segments[self._segment_index]
        self._segment_start_s = now_s
        self._reference = place_trajectory(seg, state.position_ned_m)
        i = self._segment_index
        if i == 0 or self._controllers[i] is not self._controllers[i - 1]:
            self._controllers[i].reset()
        log.info("segment %d: %s on %s for %.1f s", i, seg.controller, seg.trajectory["name"], seg.duration_s)

    def _track(self, now_s: float, state: VehicleState, mode: FlightMode) -> TickInfo:
        status = self.vehicle.status
        # HEARTBEAT comes at 1 Hz: only a heartbeat received after tracking began tells the mode.
        if (
            mode != FlightMode.OFFBOARD
            and status is not None
            and status.time_s > self._track_start_wall_s
        ):
            self._abort(f"vehicle left OFFBOARD (now {mode.value}) during tracking", now_s)
            return TickInfo(self.phase, None, None, None)
        seg = self.mission.segments[self._segment_index]
        t_seg = now_s - self._segment_start_s
        if t_seg >= seg.duration_s - 1e-9:
            if self._segment_index + 1 < len(self.mission.segments):
                self._segment_index += 1
                self._begin_segment(now_s, state)
                t_seg = 0.0
            else:
                assert self._reference is not None
                end = self._reference.sample(seg.duration_s)
                self._hold_reference = Hover(origin_ned_m=end.position_ned_m, yaw_rad=end.yaw_rad, hold_s=1e6)
                self._enter(Phase.HOLD, now_s)
                return self._control(now_s, self._hold_reference, 0.0, record=False)
        self._fire_events(now_s)
        assert self._reference is not None
        return self._control(now_s, self._reference, t_seg, record=True)

    def _fire_events(self, now_s: float) -> None:
        t = now_s - self._track_start_s
        events = self.mission.events
        while self._events_done < len(events) and events[self._events_done].time_s <= t + 1e-9:
            ev = events[self._events_done]
            log.info("event at %.2f s: %s = %g", t, ev.param, ev.value)
            self.vehicle.set_param(ev.param, ev.value)
            self._events_done += 1

    def _control(self, now_s: float, reference: Trajectory, t_ref: float, *, record: bool) -> TickInfo:
        est = self._estimated
        index = self._segment_index if self.phase is Phase.TRACK else max(0, len(self._controllers) - 1)
        if self.phase in (Phase.PRIME, Phase.ENTER_OFFBOARD, Phase.ARM):
            index = 0
        controller = self._controllers[index]
        # Only TRACK and HOLD fly our setpoints: before that they prime the stream while PX4's
        # own mode (or the ground) holds the vehicle.
        applied = self.phase in (Phase.TRACK, Phase.HOLD)
        ctx = ControlContext(
            time_s=t_ref,
            state=est.state,
            reference=reference,
            hover_thrust_normalized=self.hover_thrust,
            disturbance_accel_ned_m_s2=est.disturbance_accel_ned_m_s2,
            setpoint_applied=applied,
        )
        start = self._wall()
        out = controller.step(ctx)
        step_time = self._wall() - start
        self.compute_s["controller"] += step_time
        self._last_accel = out.acceleration_ned_m_s2 if applied else None
        sp = out.setpoint
        self._last_thrust = sp.thrust_normalized if isinstance(sp, AttitudeSetpoint) else None
        if out.fallback is not None:
            self.fallbacks += 1
        ref = reference.sample(t_ref).position_ned_m
        if record:
            self.record.append(
                self.tracking_time_s,
                self.guard.trusted_state or est.state,
                ref,
                out.setpoint,
                solve_time_s=float(out.log.get("solve_time_s", math.nan)),
                step_time_s=step_time,
                fallback=out.fallback is not None,
                segment=self._segment_index,
            )
        return TickInfo(self.phase, out.setpoint, out, ref)

    def controller_fallbacks(self) -> int:
        """Fallbacks counted by all controllers (a controller shared by segments once)."""
        return sum(c.fallback_count for c in {id(c): c for c in self._controllers}.values())


__all__ = ["PHASE_TIMEOUT_S", "Flight", "Phase", "TickInfo"]
