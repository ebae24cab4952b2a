"""The one object the companion uses to talk to a PX4 vehicle (our SITL or a real PX4).

:class:`VehicleLink` owns a :class:`~mavlink_bridge.link.Link` and feeds everything it reads to
:class:`~mavlink_bridge.telemetry.Telemetry`, :class:`~mavlink_bridge.commands.CommandClient`,
:class:`~mavlink_bridge.params_client.ParamClient` and, depending on the mode,
:class:`~mavlink_bridge.timesync.Timesync` (real time) or
:class:`~mavlink_bridge.lockstep_client.LockstepClient` (lockstep SITL).

Identity: by default we are system = the vehicle's system id, component 191
(MAV_COMP_ID_ONBOARD_COMPUTER), HEARTBEAT type ONBOARD_CONTROLLER / autopilot INVALID. PX4 only
counts an onboard-controller heartbeat from its *own* system id (``mavlink_receiver.cpp``
``handle_message_heartbeat``: ``same_system || type == GCS``), which drives COM_OBC_LOSS_T.
The heartbeat is sent from :meth:`VehicleLink.poll`, i.e. from the caller's loop, never from a
thread that could outlive it (mavlink.io heartbeat guidance; ecosystem_reliability.md §C.3).

Peer lock (MAVSDK ``udpin`` semantics): on a UDP link, the first valid HEARTBEAT from the expected
vehicle (its system and component id, through the link's CRC and signature checks) pins the link to
the address that datagram came from (:meth:`~mavlink_bridge.link.UdpLink.lock_peer`). From then on
datagrams from any other address are dropped and counted (``foreign_dropped``) and nothing is sent
to them, so a junk or spoofing sender on another port can neither feed us nor draw replies (issue 12
hole 7). Before the lock, a ``udpin`` link answers the last sender, as MAVSDK and PX4 do. Text the
vehicle sends (STATUSTEXT) is passed through :func:`~mavlink_bridge.peer_text.printable` before it
reaches a log.

Two layers, kept apart:

* the **non-blocking core** (``poll``, properties, commands returning ``PendingCommand``,
  params returning ``PendingParam``, ``make_streamer``) for the control loop;
* a **blocking layer** (``wait_for_vehicle``, ``wait_until``, ``run_command``, ``run_get_param``,
  ``run_set_param``, ``wait_for_step``) for set-up and mission scripts, which keeps polling
  while it waits and raises the exceptions of :mod:`mavlink_bridge.errors`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Any

from mavlink_bridge import commands
from mavlink_bridge.commands import Command, CommandClient, FailureType, FailureUnit, PendingCommand
from mavlink_bridge.errors import CommandRejected, CommandTimeout, LinkError, LinkLost, ParameterError
from mavlink_bridge.link import AdaptiveSpin, Link, LinkStats, UdpLink, open_link, wait_any
from mavlink_bridge.lockstep import StepRequest
from mavlink_bridge.lockstep_client import LockstepClient
from mavlink_bridge.mavlink import mavlink2
from mavlink_bridge.params_client import ParamClient, ParamType, PendingParam
from mavlink_bridge.peer_text import printable
from mavlink_bridge.signing import UNSIGNED_ALLOWLIST, SigningState
from mavlink_bridge.streamer import SetpointStreamer
from mavlink_bridge.telemetry import DEFAULT_VEHICLE, Heartbeat, Telemetry
from mavlink_bridge.timesync import Timesync
from mavlink_bridge.types import Address, BatteryState, FlightMode, VehicleState, VehicleStatus

_log = logging.getLogger(__name__)
_M = mavlink2
ONBOARD_COMPUTER_COMPONENT = _M.MAV_COMP_ID_ONBOARD_COMPUTER  # 191
_MAX_DRAIN = 10_000  # messages per poll, so a flood cannot starve the caller's loop
_MAX_HEARD = 16


class VehicleLink:
    """A connection to one PX4 vehicle.

    Args:
        link: An open link whose own identity is ``own``.
        vehicle: The autopilot's address (PX4: MAV_SYS_ID / component 1).
        own: Our address (default: the link codec's identity, else vehicle sysid / 191).
        url: Shown in error messages.
        clock: Our clock in seconds; every time in this object is on it.
        lockstep: Lockstep SITL: TIMESYNC goes to the lockstep client, not to timesync.
        timesync: Answer PX4's TIMESYNC requests and estimate its clock offset (real time only).
        liveness_timeout_s: Silence after which the vehicle is reported lost.
        heartbeat_period_s: Period of our HEARTBEAT.
        idle: How the blocking layer waits ``dt`` seconds (default: select on the link).
    """

    def __init__(
        self,
        link: Link,
        *,
        vehicle: Address = DEFAULT_VEHICLE,
        own: Address | None = None,
        url: str = "<link>",
        clock: Callable[[], float] = time.monotonic,
        lockstep: bool = False,
        timesync: bool = True,
        liveness_timeout_s: float = 1.0,
        heartbeat_period_s: float = 1.0,
        idle: Callable[[float], None] | None = None,
    ) -> None:
        self.link = link
        self.vehicle = vehicle
        self.own = own if own is not None else _identity_of(link, vehicle)
        self.url = url
        self.clock = clock
        self.lockstep_mode = lockstep
        self.liveness_timeout_s = liveness_timeout_s
        self.heartbeat_period_s = heartbeat_period_s
        self._idle = idle if idle is not None else (lambda dt: wait_any([self.link], dt))
        self.telemetry = Telemetry(vehicle)
        self.commands = CommandClient(link, vehicle, own=self.own)
        self.params = ParamClient(link, vehicle)
        use_timesync = timesync and not lockstep
        self.timesync = Timesync(link, vehicle, respond=use_timesync, request_period_s=0.1 if use_timesync else None)
        self.lockstep = LockstepClient(link, vehicle)
        self._use_timesync = use_timesync
        self._next_heartbeat_s: float | None = None
        self._started_s = clock()
        self.heard: dict[Address, int] = {}  # heartbeat sources -> autopilot, for diagnostics
        self.taps: list[Callable[[Any], None]] = []  # called with every message read (e.g. SERVO_OUTPUT_RAW readers)
        self.heartbeats_sent = 0

    @classmethod
    def connect(
        cls,
        url: str,
        *,
        vehicle_system_id: int = 1,
        system_id: int | None = None,
        component_id: int = ONBOARD_COMPUTER_COMPONENT,
        remote: tuple[str, int] | None = None,
        signing: SigningState | None = None,
        **options: Any,
    ) -> VehicleLink:
        """Open ``url`` (MAVSDK form, e.g. ``udpin://0.0.0.0:14540``) and wrap it.

        ``system_id`` defaults to ``vehicle_system_id`` (see the module docstring). ``signing``:
        sign everything we send and drop input without a valid signature (HEARTBEAT and
        RADIO_STATUS excepted, PX4's allowlist), as a vehicle with a key requires. Other keyword
        arguments go to the constructor. Raises UrlError / LinkError naming the URL.
        """
        own = Address(vehicle_system_id if system_id is None else system_id, component_id)
        link = open_link(url, system_id=own.system_id, component_id=own.component_id, remote=remote)
        if signing is not None:
            link.attach_signing(signing, allow_unsigned=lambda msg_id: msg_id in UNSIGNED_ALLOWLIST)
        return cls(link, vehicle=Address(vehicle_system_id, 1), own=own, url=url, **options)

    # Non-blocking core -----------------------------------------------------------------------
    def poll(self, now_s: float | None = None) -> int:
        """Drain the link into every consumer, run retries/timeouts, send our heartbeat when due.

        Returns the number of messages read. Call once per loop iteration.
        """
        now = self.clock() if now_s is None else now_s
        count = 0
        while count < _MAX_DRAIN:
            msg = self.link.recv(0.0)
            if msg is None:
                break
            self._dispatch(msg, now)
            count += 1
        self.commands.poll(now)
        self.params.poll(now)
        if self._use_timesync:
            self.timesync.poll(now)
        if self._next_heartbeat_s is None or now >= self._next_heartbeat_s:
            self._send_heartbeat()
            self._next_heartbeat_s = now + self.heartbeat_period_s
        return count

    def _dispatch(self, msg: Any, now_s: float) -> None:
        self.telemetry.handle(msg, now_s)
        for tap in self.taps:
            tap(msg)
        self.commands.handle(msg, now_s)
        self.params.handle(msg, now_s)
        if self.lockstep_mode:
            self.lockstep.handle(msg)
        elif self._use_timesync:
            self.timesync.handle(msg, now_s)
        name = msg.get_type()
        if name == "HEARTBEAT" and (len(self.heard) < _MAX_HEARD or self._source(msg) in self.heard):
            self.heard[self._source(msg)] = int(msg.autopilot)
        if name == "HEARTBEAT" and self._source(msg) == self.vehicle:
            self._lock_onto_vehicle()
        elif name == "STATUSTEXT" and msg.get_srcSystem() == self.vehicle.system_id:
            level = logging.WARNING if int(msg.severity) <= _M.MAV_SEVERITY_WARNING else logging.INFO
            _log.log(level, "vehicle %d: %s", self.vehicle.system_id, printable(msg.text))

    def _lock_onto_vehicle(self) -> None:
        """Pin a UDP link to the address the vehicle's HEARTBEAT just came from (see the module docstring)."""
        link = self.link
        if isinstance(link, UdpLink) and link.peer_lock is None and link.last_sender is not None:
            link.lock_peer(link.last_sender)
            _log.info("%s: locked onto vehicle %d at %s:%d", self.url, self.vehicle.system_id, *link.last_sender)

    @property
    def foreign_dropped(self) -> int:
        """Datagrams dropped because they came from another address than the locked vehicle."""
        return self.link.foreign_dropped if isinstance(self.link, UdpLink) else 0

    @staticmethod
    def _source(msg: Any) -> Address:
        return Address(msg.get_srcSystem(), msg.get_srcComponent())

    def _send_heartbeat(self) -> None:
        self.link.send(
            _M.MAVLink_heartbeat_message(
                _M.MAV_TYPE_ONBOARD_CONTROLLER, _M.MAV_AUTOPILOT_INVALID, 0, 0, _M.MAV_STATE_ACTIVE, 3
            )
        )
        self.heartbeats_sent += 1

    def time_boot_ms(self, now_s: float | None = None) -> int:
        """Milliseconds since this object was made (our ``time_boot_ms`` for setpoints)."""
        now = self.clock() if now_s is None else now_s
        return max(0, int((now - self._started_s) * 1000.0))

    def vehicle_alive(self, now_s: float | None = None) -> bool:
        """The vehicle sent something within ``liveness_timeout_s``."""
        last = self.telemetry.last_message_s
        now = self.clock() if now_s is None else now_s
        return last is not None and now - last <= self.liveness_timeout_s

    def link_lost_reason(self, now_s: float | None = None) -> str | None:
        """None while alive; otherwise why, with the vehicle's last known mode."""
        now = self.clock() if now_s is None else now_s
        if self.vehicle_alive(now):
            return None
        who = f"vehicle {self.vehicle.system_id}/{self.vehicle.component_id} on {self.url}"
        last = self.telemetry.last_message_s
        if last is None:
            return f"no message yet from {who}"
        status = self.telemetry.status
        mode = f"last mode {status.mode.name}, {'armed' if status.armed else 'disarmed'}" if status else "no heartbeat"
        return f"{who} silent for {now - last:.2f} s ({mode})"

    @property
    def state(self) -> VehicleState | None:
        """Latest kinematic state (vehicle time)."""
        return self.telemetry.state

    @property
    def status(self) -> VehicleStatus | None:
        """Armed / mode / landed state."""
        return self.telemetry.status

    @property
    def battery(self) -> BatteryState | None:
        """Latest battery state."""
        return self.telemetry.battery

    @property
    def stats(self) -> LinkStats:
        """The link's counters."""
        return self.link.stats

    def _armed(self) -> bool:
        status = self.telemetry.status
        return status is not None and status.armed

    def send_command(self, cmd: Command, *, timeout_s: float = 0.5, retries: int = 3) -> PendingCommand:
        """Send any command (see :mod:`mavlink_bridge.commands` builders); never blocks."""
        return self.commands.submit(cmd, timeout_s=timeout_s, retries=retries, now_s=self.clock())

    def arm(self, *, force: bool = False) -> PendingCommand:
        """Arm."""
        return self.send_command(commands.arm(force=force))

    def disarm(self, *, force: bool = False) -> PendingCommand:
        """Disarm; ``force`` disarms in flight."""
        return self.send_command(commands.disarm(force=force))

    def set_mode(self, mode: FlightMode) -> PendingCommand:
        """DO_SET_MODE with the armed flag from the latest heartbeat."""
        return self.send_command(commands.set_mode(mode, armed=self._armed()))

    def hold(self) -> PendingCommand:
        """Switch to Hold."""
        return self.set_mode(FlightMode.HOLD)

    def rtl(self) -> PendingCommand:
        """Return to launch (DO_SET_MODE AUTO/RTL)."""
        return self.set_mode(FlightMode.RTL)

    def takeoff(self, altitude_amsl_m: float | None = None) -> PendingCommand:
        """NAV_TAKEOFF (NaN altitude: MIS_TAKEOFF_ALT above the current one)."""
        return self.send_command(commands.takeoff(altitude_amsl_m))

    def land(self) -> PendingCommand:
        """NAV_LAND here."""
        return self.send_command(commands.land())

    def request_message(self, message_id: int, *params: float) -> PendingCommand:
        """REQUEST_MESSAGE."""
        return self.send_command(commands.request_message(message_id, *params))

    def set_message_interval(self, message_id: int, rate_hz: float | None) -> PendingCommand:
        """SET_MESSAGE_INTERVAL (None: default rate; 0: stop)."""
        return self.send_command(commands.set_message_interval(message_id, rate_hz))

    def inject_failure(
        self, unit: FailureUnit | int, failure_type: FailureType | int, instance: int = 0
    ) -> PendingCommand:
        """INJECT_FAILURE (PX4 needs SYS_FAILURE_EN = 1)."""
        return self.send_command(commands.inject_failure(unit, failure_type, instance))

    def get_param(self, name: str, *, param_type: ParamType | None = None) -> PendingParam:
        """Read a parameter; never blocks."""
        return self.params.get(name, param_type=param_type, now_s=self.clock())

    def set_param(self, name: str, value: float, *, param_type: ParamType | None = None) -> PendingParam:
        """Write a parameter; never blocks."""
        return self.params.set(name, value, param_type=param_type, now_s=self.clock())

    def make_streamer(self, *, max_consecutive_failures: int = 3) -> SetpointStreamer:
        """A setpoint streamer to this vehicle on this link and clock."""
        return SetpointStreamer(self.link, self.vehicle, self.clock, max_consecutive_failures=max_consecutive_failures)

    def close(self) -> None:
        """Close the link."""
        self.link.close()

    def __enter__(self) -> VehicleLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # Blocking layer: set-up and mission scripts only -----------------------------------------
    def wait_until(self, predicate: Callable[[], bool], timeout_s: float, *, step_s: float = 0.02) -> bool:
        """Poll until ``predicate()`` holds or ``timeout_s`` of our clock passes."""
        deadline = self.clock() + timeout_s
        while True:
            self.poll()
            if predicate():
                return True
            remaining = deadline - self.clock()
            if remaining <= 0.0:
                return False
            self._idle(min(step_s, remaining))

    def wait_for_vehicle(self, timeout_s: float = 10.0) -> Heartbeat:
        """Block until the PX4 autopilot's HEARTBEAT arrives; raises LinkError naming the URL."""

        def found() -> bool:
            hb = self.telemetry.heartbeat
            return hb is not None and hb.autopilot == _M.MAV_AUTOPILOT_PX4

        if self.wait_until(found, timeout_s):
            hb = self.telemetry.heartbeat
            assert hb is not None  # guaranteed by found()
            return hb
        heard = ", ".join(f"{a.system_id}/{a.component_id} (autopilot {ap})" for a, ap in self.heard.items())
        raise LinkError(
            f"no PX4 HEARTBEAT from system {self.vehicle.system_id} component {self.vehicle.component_id} "
            f"on {self.url} within {timeout_s:g} s; "
            + (
                f"heard heartbeats from {heard}"
                if heard
                else "heard no heartbeat at all (is the vehicle sending here?)"
            )
        )

    def raise_if_lost(self) -> None:
        """Raise LinkLost if the vehicle has gone silent."""
        reason = self.link_lost_reason()
        if reason is not None:
            raise LinkLost(reason)

    def run_command(
        self, cmd: Command, *, timeout_s: float = 10.0, ack_timeout_s: float = 0.5, retries: int = 3
    ) -> PendingCommand:
        """Send a command and wait for its final ACK.

        Raises:
            CommandRejected: the vehicle answered with a result other than ACCEPTED.
            CommandTimeout: no final ACK after all retransmissions (or within ``timeout_s``).
        """
        pending = self.send_command(cmd, timeout_s=ack_timeout_s, retries=retries)
        self.wait_until(lambda: pending.done, timeout_s)
        if not pending.done or pending.timed_out:
            late = "" if pending.done else f", no final ACK within {timeout_s:g} s"
            raise CommandTimeout(
                f"{pending.describe()} to {self.vehicle.system_id}/{self.vehicle.component_id} on {self.url}{late}"
            )
        if not pending.accepted:
            raise CommandRejected(pending.command, pending.result if pending.result is not None else -1, pending.text)
        return pending

    def run_get_param(self, name: str, *, param_type: ParamType | None = None, timeout_s: float = 5.0) -> int | float:
        """Read a parameter, blocking; raises ParameterError."""
        return self._run_param(self.get_param(name, param_type=param_type), timeout_s)

    def run_set_param(
        self, name: str, value: float, *, param_type: ParamType | None = None, timeout_s: float = 5.0
    ) -> int | float:
        """Write a parameter and wait for its echo, blocking; raises ParameterError."""
        return self._run_param(self.set_param(name, value, param_type=param_type), timeout_s)

    def _run_param(self, pending: PendingParam, timeout_s: float) -> int | float:
        self.wait_until(lambda: pending.done, timeout_s)
        if not pending.ok or pending.value is None:
            raise ParameterError(f"{pending.describe()} on {self.url}")
        return pending.value

    def wait_for_step(self, timeout_s: float, *, spin: AdaptiveSpin | None = None) -> StepRequest | None:
        """Lockstep: block (bounded) until the vehicle's next step request; None on timeout.

        ``spin``: poll before sleeping (see :class:`~mavlink_bridge.link.AdaptiveSpin`).
        """
        self.poll()
        request = self.lockstep.pending_request
        if request is None:
            request = self.lockstep.wait_for_request(
                timeout_s, on_message=lambda msg: self._dispatch(msg, self.clock()), clock=self.clock, spin=spin
            )
        self.poll()
        return request


def _identity_of(link: Link, vehicle: Address) -> Address:
    codec = getattr(link, "codec", None)
    if codec is not None and hasattr(codec, "srcSystem"):
        return Address(int(codec.srcSystem), int(codec.srcComponent))
    return Address(vehicle.system_id, ONBOARD_COMPUTER_COMPONENT)


__all__ = ["ONBOARD_COMPUTER_COMPONENT", "VehicleLink"]
