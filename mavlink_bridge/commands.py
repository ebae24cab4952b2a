"""Non-blocking MAVLink command client (COMMAND_LONG / COMMAND_INT with ACK, retries, timeout).

Semantics follow MAVSDK ``core/mavlink_command_sender.cpp`` and the MAVLink command protocol:

* Unset parameters go out as NaN (PX4 reads NaN as "unset"; facts file §5).
* No ACK within ``timeout_s`` -> retransmit, up to ``retries`` times, with ``confirmation``
  incremented (COMMAND_LONG); then the command times out (0.5 s x 4 sends ~ 2 s by default).
* An ACK matches on command id and the vehicle's system/component id; ACKs addressed to another
  sender (target_system/target_component set and not us) are ignored, as MAVSDK does.
* IN_PROGRESS stops retransmission (the command arrived) and extends the wait; every further
  IN_PROGRESS restarts ``in_progress_timeout_s``.
* Only one command per command id is in flight; later ones wait in a queue (MAVSDK ``do_work``),
  so each ACK completes exactly one :class:`PendingCommand`.

Time is injected: ``poll(now_s)`` / ``handle(msg, now_s)``; nothing here reads a clock.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

from mavlink_bridge.link import Link
from mavlink_bridge.mavlink import (
    MAV_RESULT_CANCELLED,
    MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME,
    MAVLinkMessage,
    mavlink2,
)
from mavlink_bridge.peer_text import printable
from mavlink_bridge.px4_mode import main_sub_of
from mavlink_bridge.types import Address, FlightMode

_M = mavlink2
MAV_RESULT_ACCEPTED = _M.MAV_RESULT_ACCEPTED
MAV_RESULT_IN_PROGRESS = _M.MAV_RESULT_IN_PROGRESS
FORCE_MAGIC = 21196.0  # COMPONENT_ARM_DISARM param2: force (PX4: only a forced *disarm* skips checks)
_TEXT_WINDOW_S = 0.5  # STATUSTEXT this soon after an ACK is attributed to the command
_MAX_RECENT = 16


class FailureUnit(IntEnum):
    """FAILURE_UNIT for MAV_CMD_INJECT_FAILURE (PX4 needs SYS_FAILURE_EN = 1)."""

    SENSOR_GYRO = _M.FAILURE_UNIT_SENSOR_GYRO
    SENSOR_ACCEL = _M.FAILURE_UNIT_SENSOR_ACCEL
    SENSOR_MAG = _M.FAILURE_UNIT_SENSOR_MAG
    SENSOR_BARO = _M.FAILURE_UNIT_SENSOR_BARO
    SENSOR_GPS = _M.FAILURE_UNIT_SENSOR_GPS
    SENSOR_OPTICAL_FLOW = _M.FAILURE_UNIT_SENSOR_OPTICAL_FLOW
    SENSOR_VIO = _M.FAILURE_UNIT_SENSOR_VIO
    SENSOR_DISTANCE_SENSOR = _M.FAILURE_UNIT_SENSOR_DISTANCE_SENSOR
    SENSOR_AIRSPEED = _M.FAILURE_UNIT_SENSOR_AIRSPEED
    SYSTEM_BATTERY = _M.FAILURE_UNIT_SYSTEM_BATTERY
    SYSTEM_MOTOR = _M.FAILURE_UNIT_SYSTEM_MOTOR
    SYSTEM_SERVO = _M.FAILURE_UNIT_SYSTEM_SERVO
    SYSTEM_AVOIDANCE = _M.FAILURE_UNIT_SYSTEM_AVOIDANCE
    SYSTEM_RC_SIGNAL = _M.FAILURE_UNIT_SYSTEM_RC_SIGNAL
    SYSTEM_MAVLINK_SIGNAL = _M.FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL


class FailureType(IntEnum):
    """FAILURE_TYPE for MAV_CMD_INJECT_FAILURE."""

    OK = _M.FAILURE_TYPE_OK
    OFF = _M.FAILURE_TYPE_OFF
    STUCK = _M.FAILURE_TYPE_STUCK
    GARBAGE = _M.FAILURE_TYPE_GARBAGE
    WRONG = _M.FAILURE_TYPE_WRONG
    SLOW = _M.FAILURE_TYPE_SLOW
    DELAYED = _M.FAILURE_TYPE_DELAYED
    INTERMITTENT = _M.FAILURE_TYPE_INTERMITTENT


Params7 = tuple[float, float, float, float, float, float, float]


@dataclass(frozen=True, slots=True)
class Command:
    """A command to send: id, seven params (NaN = unset), and whether it goes as COMMAND_INT.

    For COMMAND_INT, params 5 and 6 are the integer x / y (e.g. lat, lon in 1e-7 degrees).
    """

    command: int
    params: Params7
    use_int: bool = False
    frame: int = _M.MAV_FRAME_GLOBAL


def make_command(
    command: int, params: Sequence[float | None] = (), *, use_int: bool = False, frame: int = _M.MAV_FRAME_GLOBAL
) -> Command:
    """A :class:`Command`, padding to seven params with NaN and mapping None to NaN."""
    if len(params) > 7:
        raise ValueError(f"command {command}: {len(params)} params given, at most 7")
    values = [math.nan if p is None else float(p) for p in params] + [math.nan] * (7 - len(params))
    return Command(
        int(command), (values[0], values[1], values[2], values[3], values[4], values[5], values[6]), use_int, int(frame)
    )


def command_name(command: int) -> str:
    """``MAV_CMD_*`` name of a command id, or its number."""
    entry = _M.enums["MAV_CMD"].get(command)
    return str(entry.name) if entry is not None else f"MAV_CMD {command}"


def result_name(result: int | None) -> str:
    """``MAV_RESULT_*`` name (values the bundled dialect lacks included)."""
    if result is None:
        return "NO_RESULT"
    entry = _M.enums["MAV_RESULT"].get(result)
    if entry is not None and not str(entry.name).endswith("ENUM_END"):
        return str(entry.name)
    missing = {
        MAV_RESULT_CANCELLED: "MAV_RESULT_CANCELLED",
        MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME: "MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME",
    }
    return missing.get(result, f"MAV_RESULT {result}")


# Builders for the commands the companion uses ---------------------------------------------------
def arm(*, force: bool = False) -> Command:
    """COMPONENT_ARM_DISARM p1 = 1 (PX4 runs its arming checks even when forced over MAVLink)."""
    return make_command(_M.MAV_CMD_COMPONENT_ARM_DISARM, [1.0, FORCE_MAGIC if force else 0.0])


def disarm(*, force: bool = False) -> Command:
    """COMPONENT_ARM_DISARM p1 = 0; ``force`` (p2 = 21196) disarms in flight (kill)."""
    return make_command(_M.MAV_CMD_COMPONENT_ARM_DISARM, [0.0, FORCE_MAGIC if force else 0.0])


def set_mode(mode: FlightMode, *, armed: bool) -> Command:
    """DO_SET_MODE as MAVSDK sends it: p1 = CUSTOM_MODE_ENABLED (| SAFETY_ARMED if armed), main, sub."""
    main, sub = main_sub_of(mode)
    base = _M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (_M.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return make_command(_M.MAV_CMD_DO_SET_MODE, [float(base), float(main), float(sub)])


def hold(*, armed: bool) -> Command:
    """DO_SET_MODE AUTO/LOITER (MAVSDK ``hold()``)."""
    return set_mode(FlightMode.HOLD, armed=armed)


def rtl(*, armed: bool) -> Command:
    """DO_SET_MODE AUTO/RTL, as MAVSDK's ``return_to_launch()`` (not NAV_RETURN_TO_LAUNCH)."""
    return set_mode(FlightMode.RTL, armed=armed)


def takeoff(altitude_amsl_m: float | None = None, *, yaw_rad: float | None = None) -> Command:
    """NAV_TAKEOFF; all NaN makes PX4 climb MIS_TAKEOFF_ALT above the current altitude."""
    return make_command(_M.MAV_CMD_NAV_TAKEOFF, [None, None, None, yaw_rad, None, None, altitude_amsl_m])


def land() -> Command:
    """NAV_LAND at the current position (all params NaN)."""
    return make_command(_M.MAV_CMD_NAV_LAND)


def request_message(message_id: int, *params: float) -> Command:
    """REQUEST_MESSAGE (512): p1 = message id, p2.. = message-specific params."""
    return make_command(_M.MAV_CMD_REQUEST_MESSAGE, [float(message_id), *params])


def set_message_interval(message_id: int, rate_hz: float | None) -> Command:
    """SET_MESSAGE_INTERVAL (511): rate > 0 -> 1e6 / rate us; 0 -> stop (-1); None -> default rate (0)."""
    if rate_hz is None:
        interval_us = 0.0
    elif rate_hz <= 0.0:
        interval_us = -1.0
    else:
        interval_us = 1e6 / rate_hz
    return make_command(_M.MAV_CMD_SET_MESSAGE_INTERVAL, [float(message_id), interval_us])


def inject_failure(unit: FailureUnit | int, failure_type: FailureType | int, instance: int = 0) -> Command:
    """INJECT_FAILURE (420): p1 unit (e.g. SYSTEM_MOTOR = 101), p2 type, p3 instance (0 = all)."""
    return make_command(_M.MAV_CMD_INJECT_FAILURE, [float(unit), float(failure_type), float(instance)])


class PendingCommand:
    """Handle of one sent command; the client updates it from ACKs and :meth:`CommandClient.poll`.

    Attributes:
        done: True once an ACK with a final result arrived or it timed out.
        result: Latest MAV_RESULT (IN_PROGRESS = 5 while running), None if no ACK yet.
        timed_out: True if it ended without a final ACK.
        text: The latest STATUSTEXT seen while it ran or just after (e.g. why arming failed).
    """

    __slots__ = (
        "attempts", "cmd", "confirmation", "deadline_s", "done", "done_at_s", "progress", "result",
        "retries", "sent_at_s", "text", "timed_out", "timeout_s",
    )  # fmt: skip

    def __init__(self, cmd: Command, timeout_s: float, retries: int) -> None:
        self.cmd = cmd
        self.timeout_s = timeout_s
        self.retries = retries
        self.attempts = 0
        self.confirmation = 0
        self.sent_at_s: float | None = None
        self.deadline_s: float | None = None
        self.done = False
        self.done_at_s: float | None = None
        self.result: int | None = None
        self.progress: int | None = None
        self.timed_out = False
        self.text = ""

    @property
    def command(self) -> int:
        """MAV_CMD id."""
        return self.cmd.command

    @property
    def accepted(self) -> bool:
        """Finished with MAV_RESULT_ACCEPTED."""
        return self.done and self.result == MAV_RESULT_ACCEPTED

    @property
    def in_progress(self) -> bool:
        """The vehicle said IN_PROGRESS and no final result has come yet."""
        return not self.done and self.result == MAV_RESULT_IN_PROGRESS

    def describe(self) -> str:
        """One line for logs and errors."""
        state = "timed out" if self.timed_out else result_name(self.result) if self.done else "pending"
        text = f" ({self.text})" if self.text else ""
        return f"{command_name(self.command)}: {state} after {self.attempts} transmission(s){text}"


class CommandClient:
    """Sends commands to one target and tracks their ACKs without blocking.

    Args:
        link: Where to send.
        target: The vehicle's autopilot address (PX4: component 1).
        own: Our address, to drop ACKs meant for other senders; None accepts any.
        in_progress_timeout_s: How long an IN_PROGRESS command may stay silent.
    """

    def __init__(
        self, link: Link, target: Address, *, own: Address | None = None, in_progress_timeout_s: float = 3.0
    ) -> None:
        self.link = link
        self.target = target
        self.own = own
        self.in_progress_timeout_s = in_progress_timeout_s
        self.sent = 0
        self.retransmitted = 0
        self.timeouts = 0
        self.ignored_acks = 0
        self._inflight: dict[int, PendingCommand] = {}
        self._text_chunks: dict[int, str] = {}
        self._queue: deque[PendingCommand] = deque()
        self._recent: deque[PendingCommand] = deque(maxlen=_MAX_RECENT)

    def send(
        self,
        command: int,
        params7: Sequence[float | None] = (),
        *,
        use_int: bool = False,
        frame: int = _M.MAV_FRAME_GLOBAL,
        timeout_s: float = 0.5,
        retries: int = 3,
        now_s: float | None = None,
    ) -> PendingCommand:
        """Send a command now (or queue it behind one with the same id); never blocks.

        Args:
            command: MAV_CMD id.
            params7: Up to seven params; missing or None ones are sent as NaN.
            use_int: Send COMMAND_INT (params 5/6 are the integer x/y).
            frame: COMMAND_INT frame.
            timeout_s: Wait per transmission for an ACK.
            retries: Retransmissions after the first send.
            now_s: Send time; if None the ACK timer starts at the next poll/handle.
        """
        cmd = make_command(command, params7, use_int=use_int, frame=frame)
        return self.submit(cmd, timeout_s=timeout_s, retries=retries, now_s=now_s)

    def submit(
        self, cmd: Command, *, timeout_s: float = 0.5, retries: int = 3, now_s: float | None = None
    ) -> PendingCommand:
        """Send a prepared :class:`Command` (see :meth:`send`)."""
        pending = PendingCommand(cmd, timeout_s, max(0, retries))
        if cmd.command in self._inflight:
            self._queue.append(pending)
        else:
            self._start(pending, now_s)
        return pending

    @property
    def pending(self) -> list[PendingCommand]:
        """Commands in flight and queued."""
        return [*self._inflight.values(), *self._queue]

    def handle(self, msg: Any, now_s: float) -> bool:
        """Feed a received message; returns True if it was a COMMAND_ACK for one of ours."""
        if msg.get_srcSystem() != self.target.system_id:
            return False
        name = msg.get_type()
        if name == "STATUSTEXT":
            self._attach_text(printable(self._reassemble(msg)), now_s)
            return False
        if name != "COMMAND_ACK" or msg.get_srcComponent() != self.target.component_id:
            return False
        self._start_timers(now_s)
        if not self._addressed_to_us(msg):
            return False
        pending = self._inflight.get(int(msg.command))
        if pending is None:
            self.ignored_acks += 1  # late duplicate, or someone else's command
            return False
        result = int(msg.result)
        pending.result = result
        pending.progress = int(getattr(msg, "progress", 0) or 0)
        if result == MAV_RESULT_IN_PROGRESS:
            pending.deadline_s = now_s + self.in_progress_timeout_s
            return True
        self._finish(pending, now_s, timed_out=False)
        return True

    def poll(self, now_s: float) -> None:
        """Retransmit commands whose ACK is late and expire those out of retries."""
        self._start_timers(now_s)
        for pending in list(self._inflight.values()):
            if pending.deadline_s is None or now_s < pending.deadline_s:
                continue
            if pending.result != MAV_RESULT_IN_PROGRESS and pending.attempts <= pending.retries:
                pending.confirmation = min(pending.confirmation + 1, 255)
                self._transmit(pending)
                self.retransmitted += 1
                pending.deadline_s = now_s + pending.timeout_s
            else:
                self.timeouts += 1
                self._finish(pending, now_s, timed_out=True)

    # Internals -------------------------------------------------------------------------------
    def _addressed_to_us(self, msg: Any) -> bool:
        if self.own is None:
            return True
        ts, tc = int(getattr(msg, "target_system", 0) or 0), int(getattr(msg, "target_component", 0) or 0)
        return ts in (0, self.own.system_id) and tc in (0, self.own.component_id)

    def _start(self, pending: PendingCommand, now_s: float | None) -> None:
        self._inflight[pending.command] = pending
        self._transmit(pending)
        if now_s is not None:
            pending.sent_at_s = now_s
            pending.deadline_s = now_s + pending.timeout_s

    def _start_timers(self, now_s: float) -> None:
        for pending in self._inflight.values():
            if pending.deadline_s is None:
                pending.sent_at_s = now_s
                pending.deadline_s = now_s + pending.timeout_s

    def _finish(self, pending: PendingCommand, now_s: float, *, timed_out: bool) -> None:
        pending.done = True
        pending.timed_out = timed_out
        pending.done_at_s = now_s
        del self._inflight[pending.command]
        self._recent.append(pending)
        for queued in list(self._queue):
            if queued.command == pending.command:
                self._queue.remove(queued)
                self._start(queued, now_s)
                break

    def _reassemble(self, msg: Any) -> str:
        """Whole text of a (MAVLink 2 chunked) STATUSTEXT: chunks share a non-zero ``id``."""
        text = str(msg.text).rstrip("\x00")
        text_id = int(getattr(msg, "id", 0) or 0)
        if text_id == 0:
            return text
        whole = self._text_chunks.get(text_id, "") + text
        if len(text) < 50:
            self._text_chunks.pop(text_id, None)  # a short chunk ends the text
        else:
            self._text_chunks[text_id] = whole
            while len(self._text_chunks) > 8:
                self._text_chunks.pop(next(iter(self._text_chunks)))
        return whole

    def _attach_text(self, text: str, now_s: float) -> None:
        for pending in self._inflight.values():
            pending.text = text
        for pending in self._recent:
            if pending.done_at_s is not None and now_s - pending.done_at_s <= _TEXT_WINDOW_S:
                pending.text = text

    def _transmit(self, pending: PendingCommand) -> None:
        self.link.send(self._encode(pending))
        pending.attempts += 1
        self.sent += 1

    def _encode(self, pending: PendingCommand) -> MAVLinkMessage:
        cmd, t = pending.cmd, self.target
        p = cmd.params
        if cmd.use_int:
            x = 0 if math.isnan(p[4]) else round(p[4])
            y = 0 if math.isnan(p[5]) else round(p[5])
            return _M.MAVLink_command_int_message(
                t.system_id, t.component_id, cmd.frame, cmd.command, 0, 0, p[0], p[1], p[2], p[3], x, y, p[6]
            )
        return _M.MAVLink_command_long_message(t.system_id, t.component_id, cmd.command, pending.confirmation, *p)


__all__ = [
    "FORCE_MAGIC",
    "MAV_RESULT_ACCEPTED",
    "MAV_RESULT_IN_PROGRESS",
    "Command",
    "CommandClient",
    "FailureType",
    "FailureUnit",
    "PendingCommand",
    "arm",
    "command_name",
    "disarm",
    "hold",
    "inject_failure",
    "land",
    "make_command",
    "request_message",
    "result_name",
    "rtl",
    "set_message_interval",
    "set_mode",
    "takeoff",
]
