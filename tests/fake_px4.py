"""A minimal scripted PX4 on the far end of a MemoryLink pair, for the MAVLink client tests only.

It answers the way PX4 does where the tests need it (facts file §1, §5, §8): COMMAND_ACK per
command (scriptable per reception: a result, LOST in transit, or SILENT), PARAM_VALUE echoes with
bytewise INT32, TIMESYNC replies, and lockstep step requests. Time comes from a FakeClock.
"""

from __future__ import annotations

import struct
from collections import deque
from typing import Any

from mavlink_bridge import lockstep
from mavlink_bridge.link import MemoryLink
from mavlink_bridge.mavlink import mavlink2, new_codec
from mavlink_bridge.params_client import ParamType, decode_value, encode_value
from mavlink_bridge.px4_mode import base_mode_of, custom_mode_of, mode_from_main_sub
from mavlink_bridge.types import FlightMode, LandedState, Quat, Vec3

M = mavlink2
VEHICLE = (1, 1)
COMPANION = (1, 191)
LOST = "lost"  # the command never reached the vehicle
SILENT = "silent"  # received (and executed) but not ACKed; the test ACKs by hand


class FakeClock:
    """A clock that only moves when told to."""

    def __init__(self, t: float = 0.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t

    def advance(self, dt: float) -> None:
        self.t += dt


def wire(msg: Any, system_id: int = 1, component_id: int = 1) -> Any:
    """The message as a receiver decodes it, sent from (system_id, component_id)."""
    tx, rx = new_codec(system_id, component_id), new_codec(250, 250)
    return rx.parse_buffer(msg.pack(tx))[0]


class _ParamValueRaw(mavlink2.MAVLink_param_value_message):  # type: ignore[misc]
    """PARAM_VALUE packed from raw value bytes (keeps signalling-NaN bit patterns)."""

    def __init__(self, name: str, raw: bytes, ptype: int, count: int, index: int) -> None:
        super().__init__(name.encode(), struct.unpack("<f", raw)[0], ptype, count, index)
        self._raw = raw

    def pack(self, mav: Any, force_mavlink1: bool = False) -> bytes:
        tail = struct.pack("<HH16sB", self.param_count, self.param_index, self._param_id_raw, self.param_type)
        return self._pack(mav, self.crc_extra, self._raw + tail, force_mavlink1=force_mavlink1)


class FakePx4:
    """Scripted vehicle; call :meth:`step` to make it read and answer its inbox."""

    def __init__(self, link: MemoryLink, clock: FakeClock, *, boot_offset_s: float = 0.0) -> None:
        self.link = link
        self.clock = clock
        self.boot_offset_s = boot_offset_s  # vehicle time = clock + boot_offset_s
        self.mode = FlightMode.HOLD
        self.armed = False
        self.landed = LandedState.ON_GROUND
        self.params: dict[str, tuple[int | float, ParamType]] = {
            "MIS_TAKEOFF_ALT": (2.5, ParamType.REAL32),
            "COM_OBL_RC_ACT": (0, ParamType.INT32),
            "SYS_AUTOSTART": (10040, ParamType.INT32),
        }
        self.param_clamp: dict[str, int | float] = {}
        self.ack_plan: dict[int, deque[int | str]] = {}
        self.received: list[Any] = []
        self.commands: list[tuple[int, int]] = []  # (command, confirmation) actually received
        self.executions: list[int] = []
        self._group_executed: dict[int, bool] = {}
        self.heartbeat_period_s: float | None = 1.0
        self._next_heartbeat_s = 0.0
        self.silent = False
        self.answer_timesync = True
        self.pending_request_ns: int | None = None
        self.grants_ns: list[int] = []
        self.log: list[str] = []  # order of setpoints and grants as they arrived

    # Time ------------------------------------------------------------------------------------
    @property
    def time_s(self) -> float:
        return self.clock() + self.boot_offset_s

    def time_ms(self) -> int:
        return int(round(self.time_s * 1000))

    # Sending ---------------------------------------------------------------------------------
    def send(self, msg: Any) -> None:
        if not self.silent:
            self.link.send(msg)

    def heartbeat(self) -> None:
        self.send(
            M.MAVLink_heartbeat_message(
                M.MAV_TYPE_QUADROTOR,
                M.MAV_AUTOPILOT_PX4,
                base_mode_of(self.mode, self.armed),
                custom_mode_of(self.mode),
                M.MAV_STATE_ACTIVE if self.armed else M.MAV_STATE_STANDBY,
                3,
            )
        )
        self.send(M.MAVLink_extended_sys_state_message(0, int(self.landed)))

    def state(self, position: Vec3, velocity: Vec3, q: Quat, rates: Vec3 = (0.0, 0.0, 0.0)) -> None:
        t = self.time_ms()
        self.send(M.MAVLink_local_position_ned_message(t, *position, *velocity))
        self.send(M.MAVLink_attitude_quaternion_message(t, *q, *rates, [0.0, 0.0, 0.0, 0.0]))

    def statustext(self, severity: int, text: str) -> None:
        self.send(M.MAVLink_statustext_message(severity, text.encode(), 0, 0))

    def ack(self, command: int, result: int, progress: int = 0, target: tuple[int, int] = COMPANION) -> None:
        self.send(M.MAVLink_command_ack_message(command, result, progress, 0, target[0], target[1]))

    def param_value(self, name: str) -> None:
        value, ptype = self.params[name]
        index = sorted(self.params).index(name)
        self.send(_ParamValueRaw(name, encode_value(value, ptype), int(ptype), len(self.params), index))

    def request_step(self, time_s: float) -> None:
        msg = lockstep.step_request(time_s)
        self.pending_request_ns = int(msg.ts1)
        self.send(msg)

    def timesync_request(self) -> None:
        self.send(M.MAVLink_timesync_message(0, lockstep.time_to_ns(self.time_s)))

    # Receiving -------------------------------------------------------------------------------
    def step(self) -> int:
        """Handle everything in the inbox; send a heartbeat when due. Returns messages read."""
        if self.heartbeat_period_s is not None and self.clock() >= self._next_heartbeat_s:
            self.heartbeat()
            self._next_heartbeat_s = self.clock() + self.heartbeat_period_s
        n = 0
        for msg in self.link.recv_all():
            n += 1
            self.received.append(msg)
            handler = getattr(self, "_on_" + msg.get_type().lower(), None)
            if handler is not None:
                handler(msg)
        return n

    def of_type(self, name: str) -> list[Any]:
        return [m for m in self.received if m.get_type() == name]

    def _on_command_long(self, msg: Any) -> None:
        command, confirmation = int(msg.command), int(msg.confirmation)
        plan = self.ack_plan.get(command)
        outcome: int | str = plan.popleft() if plan else M.MAV_RESULT_ACCEPTED
        if outcome == LOST:
            self._group_executed[command] = False
            return
        self.commands.append((command, confirmation))
        if confirmation == 0 or not self._group_executed.get(command, False):
            self.executions.append(command)
            self._group_executed[command] = True
            if outcome in (M.MAV_RESULT_ACCEPTED, SILENT):
                self._apply(msg)
        if outcome != SILENT:
            self.ack(command, int(outcome), target=(msg.get_srcSystem(), msg.get_srcComponent()))

    def _on_command_int(self, msg: Any) -> None:
        self.commands.append((int(msg.command), 0))
        self.executions.append(int(msg.command))
        self.ack(int(msg.command), M.MAV_RESULT_ACCEPTED)

    def _apply(self, msg: Any) -> None:
        command = int(msg.command)
        if command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            self.armed = msg.param1 == 1.0
        elif command == M.MAV_CMD_DO_SET_MODE:
            self.mode = mode_from_main_sub(int(msg.param2), int(msg.param3))
        elif command == M.MAV_CMD_NAV_TAKEOFF:
            self.mode = FlightMode.TAKEOFF
        elif command == M.MAV_CMD_NAV_LAND:
            self.mode = FlightMode.LAND

    def _on_param_request_read(self, msg: Any) -> None:
        name = str(msg.param_id)
        if name in self.params:
            self.param_value(name)

    def _on_param_set(self, msg: Any) -> None:
        name = str(msg.param_id)
        if name not in self.params:
            return
        _, ptype = self.params[name]
        if int(msg.param_type) == int(ptype):
            raw = msg.get_msgbuf()[10:14].ljust(4, b"\x00")
            value = decode_value(raw, ptype)
            self.params[name] = (self.param_clamp.get(name, value), ptype)
        # On a type mismatch the echo carries the unchanged value with its real type.
        self.param_value(name)

    def _on_timesync(self, msg: Any) -> None:
        tc1, ts1 = int(msg.tc1), int(msg.ts1)
        if tc1 == 0:
            if self.answer_timesync:
                self.send(M.MAVLink_timesync_message(lockstep.time_to_ns(self.time_s), ts1))
            return
        if self.pending_request_ns is not None:
            granted = lockstep.granted_until_ns(msg, self.pending_request_ns)
            if granted is not None:
                self.grants_ns.append(granted)
                self.log.append("grant")
                self.pending_request_ns = None

    def _on_set_attitude_target(self, msg: Any) -> None:
        self.log.append("setpoint")

    def _on_set_position_target_local_ned(self, msg: Any) -> None:
        self.log.append("setpoint")


def make_pair() -> tuple[MemoryLink, MemoryLink]:
    """(companion end as 1/191, vehicle end as 1/1)."""
    return MemoryLink.pair(COMPANION, VEHICLE)
