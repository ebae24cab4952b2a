"""SitlVehicle: a PX4-like multicopter on MAVLink links, around the C plant.

One object owns the physics (:mod:`plant_sitl.physics.kernel`), the environment, PX4's parameters,
commander, onboard control, and the MAVLink side: streams per link at PX4's rates, commands
with one ACK each, parameter and mission protocols, TIMESYNC/PING answers, setpoint
validation (bad setpoints are counted, announced and never acted on), optional MAVLink 2
signing, and the lockstep grant check (:mod:`mavlink_bridge.lockstep`). Simulated time only
moves in :meth:`advance_to`; the runner decides when (:mod:`plant_sitl.server.runner`).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from time import perf_counter
from typing import Any

from mavlink_bridge import lockstep
from mavlink_bridge.codec import Rejected, decode_attitude_target, decode_position_target, targets_us
from mavlink_bridge.flight_log import FlightLog
from mavlink_bridge.frames import yaw_of
from mavlink_bridge.ingress import IngressScheduler
from mavlink_bridge.link import AdaptiveSpin, Link
from mavlink_bridge.mavlink import mavlink2
from mavlink_bridge.types import Address, FlightMode, Setpoint
from plant_sitl.onboard.commander import Commander
from plant_sitl.onboard.flight_control import ControlOutput, FlightControl
from plant_sitl.onboard.link_loss import DataLinkMonitor
from plant_sitl.onboard.manual_control import ManualControlInput
from plant_sitl.onboard.navigator import MissionEventKind
from plant_sitl.onboard.position_control import NavState
from plant_sitl.onboard.sensor_failures import SensorFailures
from plant_sitl.parameters.param_defaults import default_table
from plant_sitl.physics.airframe import Airframe, load_airframe
from plant_sitl.physics.attitude_rig import AttitudeRig
from plant_sitl.physics.ball import BallSim
from plant_sitl.physics.environment import Environment
from plant_sitl.physics.kernel import PlantState, Quadrotor, mixer_torque_per_unit
from plant_sitl.physics.sim_config import environment_config
from plant_sitl.server.actuator_offboard import ActuatorOffboard
from plant_sitl.server.command_handler import CommandHandler
from plant_sitl.server.link_batch import LinkBatch
from plant_sitl.server.mavlink_ftp import FtpServer, vehicle_files
from plant_sitl.server.mission_protocol import MissionServer
from plant_sitl.server.mission_result import MissionResult
from plant_sitl.server.param_protocol import ParamServer
from plant_sitl.server.signing_setup import SigningSetup, signing_state
from plant_sitl.server.statustext import StatusTextEncoder
from plant_sitl.server.streams import Profile, StreamScheduler
from plant_sitl.server.telemetry_emitter import TelemetryEmitter
from plant_sitl.server.telemetry_messages import VehicleSnapshot, build
from plant_sitl.server.vehicle_commands import VehicleCommands
from plant_sitl.server.vehicle_config import DEFAULT_HOME, VehicleConfig
from plant_sitl.server.vehicle_counters import VehicleCounters, VehicleFault
from plant_sitl.server.vehicle_faults import VehicleFaults
from plant_sitl.server.vehicle_log import log_chunk
from plant_sitl.server.vehicle_params import VehicleParams
from plant_sitl.server.vehicle_snapshot import build_snapshot

log = logging.getLogger(__name__)
M = mavlink2



class SitlVehicle(VehicleParams, VehicleCommands):
    """A simulated PX4 multicopter on one or more MAVLink links."""

    def __init__(
        self, config: VehicleConfig, links: Sequence[tuple[Link, Profile]], airframe: Airframe | None = None
    ) -> None:
        self.config = config
        self.own = Address(config.system_id, config.component_id)
        self.airframe = airframe or load_airframe(config.airframe)
        self.links: list[Link] = [link for link, _ in links]
        self._schedulers = [StreamScheduler(profile) for _, profile in links]
        self.ingress = IngressScheduler(self.links)  # bounded, round-robin reads (issue 12)
        self.counters = VehicleCounters()
        self.params = default_table()
        self._param_broadcast: set[str] = set()  # PX4 send_untransmitted: changed params go out on every link
        self._init_params()
        self.plant = Quadrotor(self.physics_airframe, dt_s=config.physics_dt_s)
        self.plant.reset((0.0, 0.0, 0.0), 0.0)
        self._apply_plant_params()
        self._steps_per_chunk = round(config.control_period_s / config.physics_dt_s)
        self.environment = Environment(environment_config(self.params.get), self.airframe)
        self.rig: AttitudeRig = self._rig_changed()  # SIM_ATT_RIG (seed 000 Fig 14) and its fan
        self.commander = Commander(self._param, self.announce)
        self.commands = CommandHandler(self.own, self, self.announce)
        self.data_link = DataLinkMonitor(self._param, self.announce)  # NAV_DLL_ACT / COM_DL_LOSS_T
        self.sensor_failures = SensorFailures(self.announce)  # INJECT_FAILURE of the sensors and its failsafes
        self.param_server = ParamServer(self.params, self.own)
        self.faults = VehicleFaults(self)  # SIM_* actuator faults -> plant, timed faults, onset records
        self.ftp = FtpServer(self.own, vehicle_files(self.params, self.own))  # MAVLink FTP, read only
        self.mission_server = MissionServer(self.own, plan_checker=self._check_mission_plan)
        self.mission_server.on_change(self._mission_changed)
        self.mission_result = MissionResult()  # PX4 mission_result: MISSION_CURRENT.mission_state, reached repeats
        self.telemetry = TelemetryEmitter(self.links, self._schedulers, self.mission_server, self.mission_result,
                                          lambda: self.counters.count(VehicleFault.TELEMETRY_BUILD))
        self.mission_server.mission_state = lambda: self.mission_result.mission_state(
            self.mission_server.count(), self.commander.mode)
        self.control = FlightControl(self._param)
        self.manual_input = ManualControlInput(self.own, self._param, self.announce)  # MANUAL_CONTROL sticks
        self.control.manual = self.manual_input
        self._env_dirty = False
        self._control_dirty = False
        self._offboard: Setpoint | None = None
        self.actuator_offboard = ActuatorOffboard(self._param)  # SET_ACTUATOR_CONTROL_TARGET (PX4 <= v1.13)
        self._output: ControlOutput | None = None
        self._snapshot_cache: VehicleSnapshot | None = None
        self._estimate: PlantState = self.plant.snapshot()
        self._pending_request_ns: int | None = None
        self._grant_ns: int | None = None
        self._last_text: dict[str, float] = {}
        self._statustext = StatusTextEncoder()
        self._param_dump_link = 0
        self._mode_logged: FlightMode | None = None
        self.flight_log = FlightLog(config.log_path, source="plant-sitl") if config.log_path else None
        self._ball = BallSim(self.params, self.flight_log)  # SIM_BALL_*: thrown ball + mocap feed (seed 002)
        self._log_every = max(1, round(1.0 / (config.log_rate_hz * config.control_period_s)))
        self._chunks = 0
        # In-process seconds: the C plant's advance calls (the compute floor's share), whole advance_to / poll calls.
        self.kernel_s = self.advance_s = self.poll_s = 0.0
        self._batch = LinkBatch(self.links)
        self.signing = SigningSetup(signing_state(config.signing_key, config.signing_key_file), self.links, self.own,
                                    self.announce, lambda: self.commander.armed, lambda: self.time_s)
        self._log_params()

    # Time ----------------------------------------------------------------------------------------
    @property
    def time_s(self) -> float:
        """Simulated time since boot."""
        return self.plant.time_s

    @property
    def chunk_s(self) -> float:
        """The control period the vehicle integrates in."""
        return self._steps_per_chunk * self.config.physics_dt_s

    @property
    def steps_per_chunk(self) -> int:
        """Physics steps per control period."""
        return self._steps_per_chunk

    @property
    def lockstep(self) -> bool:
        """Set by the runner's owner: no 10 Hz TIMESYNC stream beside the step requests."""
        return self.telemetry.lockstep

    @lockstep.setter
    def lockstep(self, value: bool) -> None:
        self.telemetry.lockstep = value

    @property
    def telemetry_s(self) -> float:
        """In-process seconds spent building and packing telemetry."""
        return self.telemetry.seconds

    def batched(self) -> LinkBatch:
        """Sends inside the block leave as one datagram per link (nested blocks join the outer one)."""
        return self._batch

    def advance_to(self, time_s: float, *, defer_secondary: bool = False) -> None:
        """Integrate to time_s in control periods, with control, telemetry and logs on the way.

        ``defer_secondary``: the telemetry due on every link but the first is built and sent later, by
        :meth:`flush_deferred` (lockstep: after the step reply, while the client computes its step). The
        messages and their vehicle times are the same; only the wall time they leave at differs.
        """
        started = perf_counter()
        if defer_secondary:
            self.telemetry.start_deferring()
        with self.batched():
            self._advance_to(time_s)
        self.advance_s += perf_counter() - started

    def flush_deferred(self) -> None:
        """Send the telemetry :meth:`advance_to` deferred, one datagram per link (:mod:`.telemetry_emitter`)."""
        with self.batched():
            self.advance_s += self.telemetry.flush_deferred()

    def _advance_to(self, time_s: float) -> None:
        n_total = round((time_s - self.time_s) / self.config.physics_dt_s)
        if n_total <= 0:
            self._emit_telemetry()
            return
        while n_total > 0:
            n = min(self._steps_per_chunk, n_total)
            self._chunk(n)
            n_total -= n

    def _chunk(self, n_steps: int) -> None:
        plant, commander, control = self.plant, self.commander, self.control  # locals: this runs every 4 ms
        t = plant.time_s
        if self._env_dirty:
            self.environment = Environment(environment_config(self.params.get), self.airframe)
            self.rig = self._rig_changed()
            self._env_dirty = False
        if self._control_dirty:
            control.reload_params()
            self._control_dirty = False
        self.faults.update(t)
        truth = plant.snapshot()
        est = self._estimate
        landed = control.landed
        commander.update(t, landed)
        self.data_link.update(t, commander)
        self.manual_input.update(t, commander)
        self.sensor_failures.update(t, commander, est.position_ned_m, landed=landed)
        nav = NavState(t, est.position_ned_m, est.velocity_ned_m_s, yaw_of(est.attitude_wxyz), landed)
        dt_s = n_steps * self.config.physics_dt_s
        mode, armed = commander.mode, commander.armed
        out = control.update(mode=mode, armed=armed, state=nav, body_rates_frd_rad_s=est.body_rates_frd_rad_s,
                             ground_contact=truth.on_ground, offboard=self._offboard, time_s=t, dt_s=dt_s)
        if out.mode_done:
            commander.auto_mode_done(commander.mode)
        if control.mission_events:
            self._mission_events()
        self._output = out
        started = perf_counter()
        environment = self.environment
        env = environment.inputs(t)
        if plant.attitude_rig or self.rig.params.free_flight_torque:
            env = self.rig.inputs(env, t, truth.attitude_wxyz, truth.velocity_ned_m_s)
        act = self.actuator_offboard.output(commander.mode == FlightMode.OFFBOARD, commander.armed)
        plant.advance(n_steps, out.command if act is None else act, env)
        self.kernel_s += perf_counter() - started
        end = plant.snapshot()
        self._ball.step(end.time_s)
        environment.battery.draw(dt_s, truth.rotor_speeds_rad_s)
        # Telemetry for the end of this chunk reports the state at the end of it.
        self._estimate = environment.sensor_noise.apply(end)
        self._snapshot_cache = None
        self._chunks += 1
        if self.flight_log is not None and not self._chunks % self._log_every:
            a = self.physics_airframe
            log_chunk(self.flight_log, truth, self._estimate, out, commander.mode, plant.inner_loop_status(),
                      mixer_torque_per_unit(a), a.max_collective_thrust_n)
        self._emit_telemetry()
        if self.param_server.dump_active and self.links:
            # PX4 runs one dump per MAVLink instance: the list goes back on the link that asked for it.
            dump_link = self.links[min(self._param_dump_link, len(self.links) - 1)]
            for msg in self.param_server.poll(4):
                dump_link.send(msg)
        mission_msgs = self.mission_server.poll(end.time_s)
        if mission_msgs:
            self._send_all(mission_msgs)
        if self._param_broadcast:  # one chunk (>= PX4's 5 ms) after the change; MAVSDK's param subscriptions see it
            self._send_all([self.param_server.value_message(n) for n in sorted(self._param_broadcast)])
            self._param_broadcast.clear()

    def _mission_events(self) -> None:
        """The navigator's mission events of this chunk, as PX4's MISSION_ITEM_REACHED / MISSION_CURRENT."""
        for event in self.control.mission_events:
            if event.kind is MissionEventKind.ITEM_REACHED:
                self.mission_result.reached(event.seq)
                self._send_all([self.mission_server.item_reached(event.seq)])
            elif event.kind is MissionEventKind.CURRENT_CHANGED:
                self.mission_result.current_changed()
                self._send_all([self.mission_server.set_current(event.seq)])
            elif event.kind is MissionEventKind.FINISHED:
                self.mission_result.finish()
                self._send_all([self.mission_server.mission_current_message()])
        self.control.mission_events.clear()

    # Telemetry -------------------------------------------------------------------------------
    def snapshot(self) -> VehicleSnapshot:
        """What telemetry reports now (estimate with sensor noise); cached until the next chunk."""
        if self._snapshot_cache is None:
            self._snapshot_cache = build_snapshot(
                self.time_s, self._estimate, self._output, self.commander, self.environment.battery.status,
                self.config, self.mission_server, self._offboard, self.sensor_failures,
            )  # fmt: skip
        return self._snapshot_cache

    def _emit_telemetry(self) -> None:
        now = self.time_s
        self.telemetry.emit(now, self.snapshot)
        if self.commander.mode != self._mode_logged:
            self._mode_logged = self.commander.mode
            if self.flight_log is not None:
                self.flight_log.write(
                    "/vehicle/mode", now, {"mode": self.commander.mode.value, "armed": self.commander.armed}
                )

    def send_heartbeat(self) -> None:
        """HEARTBEAT on every link now."""
        self._send_all([build("HEARTBEAT", self.snapshot())])

    def announce(self, severity: int, text: str) -> None:
        """STATUSTEXT on every link (and in the log); texts over 50 bytes go out in id/chunk_seq chunks."""
        msgs = self._statustext.messages(severity, text)
        self._send_all(msgs)
        log.info("STATUSTEXT %d: %s", severity, text)
        if self.flight_log is not None:
            self.flight_log.write("/vehicle/event", self.time_s, {"severity": severity, "text": text})

    def _announce_limited(self, key: str, text: str, severity: int = M.MAV_SEVERITY_WARNING) -> None:
        """STATUSTEXT at most once per simulated second per key; key by a closed category (an Enum)."""
        last = self._last_text.get(key, -math.inf)
        if self.time_s - last >= 1.0:
            self._last_text[key] = self.time_s
            self.announce(severity, text)

    def _send_all(self, msgs: Sequence[Any]) -> None:
        for msg in msgs:
            if msg is None:
                continue
            for link in self.links:
                link.send(msg)

    def flush_log(self) -> None:
        """Flush the flight log to disk."""
        if self.flight_log is not None:
            self.flight_log.flush()

    def close(self) -> None:
        """Close the log and the links."""
        self._ball.close()
        self.signing.close()
        if self.flight_log is not None:
            self.flight_log.close()
        for link in self.links:
            link.close()

    # Ingress ---------------------------------------------------------------------------------
    def poll(self) -> None:
        """Drain every link and act on what arrived (replies go out batched per link)."""
        started = perf_counter()
        with self.batched():
            self._poll()
        self.poll_s += perf_counter() - started

    def _poll(self) -> None:
        # Each link reads at most its budget per tick, links taking turns (mavlink_bridge.ingress):
        # a flood on one port leaves physics, telemetry and the other port their time.
        for index, link, msgs in self.ingress.poll():
            for msg in msgs:
                try:
                    self._handle(msg, index, link)
                except Exception:  # a handler bug must never take the vehicle down
                    log.exception("error handling %s", msg.get_type())
                    self.counters.count(VehicleFault.HANDLER_ERROR)

    def wait_input(self, timeout_s: float, spin: AdaptiveSpin | None = None) -> None:
        """Wait until a link that may still read this tick is readable, or timeout_s (the runner's idle)."""
        self.ingress.wait(timeout_s, spin)

    def _handle(self, msg: Any, index: int, link: Link) -> None:
        kind = msg.get_type()
        if kind in ("SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_LOCAL_NED"):
            self._setpoint(msg, kind)
        elif kind == "SET_ACTUATOR_CONTROL_TARGET":
            if self.actuator_offboard.handle(msg, self.own, self.time_s, self._announce_limited):
                self.commander.offboard_setpoint(self.time_s)
        elif kind in ("COMMAND_LONG", "COMMAND_INT"):
            ack = self.commands.handle(msg, self.time_s, index)
            if ack is not None:
                link.send(ack)
        elif kind == "TIMESYNC":
            self._timesync(msg, index, link)
        elif kind.startswith("PARAM_"):
            list_requests = self.param_server.stats.list_requests
            for reply in self.param_server.handle(msg):
                link.send(reply)
            if self.param_server.stats.list_requests != list_requests:
                self._param_dump_link = index
        elif kind.startswith("MISSION_"):
            for reply in self.mission_server.handle(msg, self.time_s):
                link.send(reply)
        elif kind == "SETUP_SIGNING":
            self.signing.handle(msg)
        elif kind == "FILE_TRANSFER_PROTOCOL":
            for reply in self.ftp.handle(msg):
                link.send(reply)
        elif kind == "MANUAL_CONTROL":
            self.manual_input.handle(msg, self.time_s)
        elif kind == "HEARTBEAT":
            self.data_link.heartbeat(self.time_s, int(msg.type))  # PX4 counts GCS heartbeats for NAV_DLL_ACT
        elif kind == "PING":
            if msg.target_system == 0 and msg.target_component == 0:
                link.send(M.MAVLink_ping_message(msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()))

    def _setpoint(self, msg: Any, kind: str) -> None:
        if not targets_us(msg, self.own):
            self.counters.foreign_target += 1
            return
        result: Setpoint | Rejected
        if kind == "SET_ATTITUDE_TARGET":
            result = decode_attitude_target(msg)
        else:
            result = decode_position_target(msg, self._estimate.attitude_wxyz)
        if isinstance(result, Rejected):
            c = self.counters
            c.setpoints_rejected += 1
            c.count(result.fault)
            # Rate-limited by category: the text carries the first offending value of each second.
            self._announce_limited(result.fault, f"Offboard setpoint rejected: {result.reason}")
            return
        self.counters.setpoints_accepted += 1
        self.actuator_offboard.clear()
        self.commander.offboard_setpoint(self.time_s)
        if self.commander.mode != FlightMode.OFFBOARD:
            # PX4 publishes the setpoint to the controllers only once in OFFBOARD.
            self.counters.setpoints_ignored_not_offboard += 1
        self._offboard = result
        if self.flight_log is not None:
            self.flight_log.write("/vehicle/setpoint_received", self.time_s, {"kind": kind, "value": result})

    def _timesync(self, msg: Any, index: int, link: Link) -> None:
        if int(msg.tc1) == 0:
            link.send(M.MAVLink_timesync_message(lockstep.time_to_ns(self.time_s), int(msg.ts1)))
            return
        if index == 0 and self._pending_request_ns is not None:
            granted = lockstep.granted_until_ns(msg, self._pending_request_ns)
            if granted is not None:
                self._grant_ns = granted
                self._pending_request_ns = None
                self.counters.lockstep_grants += 1

    # Lockstep --------------------------------------------------------------------------------
    def send_step_request(self) -> int:
        """Send the lockstep step request at the current time on the API link."""
        request = lockstep.step_request(self.time_s)
        self._pending_request_ns = int(request.ts1)
        if self.links:
            self.links[0].send(request)
        return self._pending_request_ns

    def take_grant(self) -> int | None:
        """The granted time in ns, once."""
        granted, self._grant_ns = self._grant_ns, None
        return granted


__all__ = ["DEFAULT_HOME", "SitlVehicle", "VehicleConfig", "VehicleCounters"]
