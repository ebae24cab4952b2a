"""COMMAND_LONG / COMMAND_INT handling with exactly one COMMAND_ACK per command.

Semantics follow PX4 ``mavlink_receiver.cpp`` and ``Commander::handle_command`` (facts §5):
targets must be ours or 0 (else no ACK); NaN params mean "unset". Unknown commands get UNSUPPORTED.

Retransmissions (MAVLink command protocol, https://mavlink.io/en/services/command.html: a sender
that gets no ACK resends the command with ``confirmation`` incremented) are answered with the first
ACK again and **not executed twice**. A message is a retransmission only if it is the *last*
command this sender (system, component **and link**) sent, with the same id and params (NaN equal
to NaN), a ``confirmation`` higher than the one seen last, within RETRANSMIT_WINDOW_S of its
execution. Anything else is a new command and is executed: HOLD (confirmation 0), RTL, HOLD
(confirmation 1) ends in HOLD, because RTL came from the same sender in between (issue 12 hole 5).
COMMAND_INT has no confirmation field, so it is always a new command.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from mavlink_bridge.mavlink import MAV_CMD_REQUEST_PROTOCOL_VERSION, mavlink2
from mavlink_bridge.px4_mode import mode_from_main_sub
from mavlink_bridge.types import Address, FlightMode
from plant_sitl.onboard.commander import ACCEPTED, DENIED, TEMPORARILY_REJECTED, UNSUPPORTED, Decision

M = mavlink2
FORCE_MAGIC = 21196
RETRANSMIT_WINDOW_S = 3.0
TEXT_INTERVAL_S = 1.0  # at most one STATUSTEXT per category per second of vehicle time
_KNOWN_COMMANDS = frozenset(M.enums["MAV_CMD"])
_FAILED = M.MAV_RESULT_FAILED


class VehicleActions(Protocol):
    """What commands can ask of the vehicle (implemented by SitlVehicle)."""

    def cmd_arm(self, arm: bool, forced: bool) -> Decision:
        """Arm or disarm."""

    def cmd_set_mode(self, mode: FlightMode) -> Decision:
        """Switch flight mode."""

    def cmd_takeoff(self, altitude_amsl_m: float) -> Decision:
        """NAV_TAKEOFF; NaN altitude: MIS_TAKEOFF_ALT above the current altitude."""

    def cmd_land(self) -> Decision:
        """NAV_LAND at the current position."""

    def cmd_rtl(self) -> Decision:
        """NAV_RETURN_TO_LAUNCH."""

    def cmd_reposition(
        self, latitude_deg: float, longitude_deg: float, altitude_amsl_m: float, yaw_rad: float
    ) -> Decision:
        """DO_REPOSITION (NaN fields keep the current value)."""

    def cmd_mission_start(self, first_item: int) -> Decision:
        """MISSION_START."""

    def cmd_land_start(self) -> Decision:
        """DO_LAND_START: fly the mission from its landing sequence."""

    def cmd_terminate(self) -> Decision:
        """DO_FLIGHTTERMINATION."""

    def cmd_inject_failure(self, unit: int, failure_type: int, instance: int) -> Decision:
        """INJECT_FAILURE (behind SYS_FAILURE_EN)."""

    def cmd_set_message_interval(self, link_index: int, msg_id: int, interval_us: float) -> Decision:
        """SET_MESSAGE_INTERVAL on the link the command came from."""

    def cmd_request_message(self, link_index: int, msg_id: int) -> Decision:
        """REQUEST_MESSAGE: send it on that link, then ACK."""

    def cmd_set_home(self, use_current: bool, latitude_deg: float, longitude_deg: float, altitude_m: float) -> Decision:
        """DO_SET_HOME."""


@dataclass(slots=True)
class _LastCommand:
    """The last command one sender (system, component, link) sent, and what it got."""

    command: int
    params: tuple[float, ...]
    confirmation: int
    result: int
    time_s: float

    def is_retransmitted_by(self, command: int, params: tuple[float, ...], confirmation: int, now_s: float) -> bool:
        """Same command and params, a higher confirmation, within the window of the execution."""
        return (
            command == self.command
            and confirmation > self.confirmation
            and now_s - self.time_s <= RETRANSMIT_WINDOW_S
            and _nan_eq(self.params, params)
        )


def _nan_eq(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
    return all((x == y) or (math.isnan(x) and math.isnan(y)) for x, y in zip(a, b, strict=True))


class CommandHandler:
    """Turns command messages into vehicle actions and COMMAND_ACKs."""

    def __init__(self, own: Address, actions: VehicleActions, announce: Callable[[int, str], None]) -> None:
        self.own = own
        self.actions = actions
        self.announce = announce
        # (system, component, link index) -> that sender's last command; bounded LRU.
        self._last: OrderedDict[tuple[int, int, int], _LastCommand] = OrderedDict()
        self.executed = 0
        self.duplicates = 0
        self.ignored = 0
        self.texts_suppressed = 0  # command STATUSTEXTs held back by the per-category rate limit
        self._last_text: dict[tuple[str, int], float] = {}  # keys: closed categories (see _say)

    def handle(self, msg: Any, now_s: float, link_index: int) -> Any | None:
        """Execute (or recognise a retransmission of) a command; return its COMMAND_ACK or None."""
        command = int(msg.command)
        is_int = msg.get_type() == "COMMAND_INT"
        target_ok_any_component = command in (
            M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
            MAV_CMD_REQUEST_PROTOCOL_VERSION,
        )
        if msg.target_system not in (0, self.own.system_id) or (
            msg.target_component not in (0, self.own.component_id) and not target_ok_any_component
        ):
            self.ignored += 1
            return None
        params: tuple[float, ...]
        if is_int:
            params = (
                float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4),
                float(msg.x), float(msg.y), float(msg.z),
            )
            confirmation = 0
        else:
            params = tuple(float(getattr(msg, f"param{i}")) for i in range(1, 8))
            confirmation = int(msg.confirmation)
        sender = (msg.get_srcSystem(), msg.get_srcComponent(), link_index)
        last = self._last.get(sender)
        if last is not None and last.is_retransmitted_by(command, params, confirmation, now_s):
            last.confirmation = confirmation
            self.duplicates += 1
            return self._ack(msg, command, last.result)
        decision = self._execute(command, params, is_int, msg, link_index)
        if decision.text:
            self._say(command, decision, now_s)
        self._last[sender] = _LastCommand(command, params, confirmation, decision.result, now_s)
        self._last.move_to_end(sender)
        while len(self._last) > 64:
            self._last.popitem(last=False)
        self.executed += 1
        return self._ack(msg, command, decision.result)

    def _say(self, command: int, decision: Decision, now_s: float) -> None:
        """The decision's STATUSTEXT, at most once per TEXT_INTERVAL_S per closed category.

        Refusals share one category per MAV_RESULT (their reason is also in the COMMAND_ACK's
        result), an accepted command's text one per command id of the dialect: a stream of
        refused commands, whatever their ids and values, gives at most one text per second per
        result (issue 12: STATUSTEXT <= 1/s per category). PX4 rate-limits its command feedback
        the same way (``mavlink_log_*`` / events with a fixed id).
        """
        if decision.accepted:
            key: tuple[str, int] = ("accepted", command if command in _KNOWN_COMMANDS else -1)
            severity = M.MAV_SEVERITY_INFO
        else:
            key, severity = ("refused", int(decision.result)), M.MAV_SEVERITY_CRITICAL
        if now_s - self._last_text.get(key, -math.inf) < TEXT_INTERVAL_S:
            self.texts_suppressed += 1
            return
        self._last_text[key] = now_s
        self.announce(severity, decision.text)

    def _ack(self, msg: Any, command: int, result: int) -> Any:
        return M.MAVLink_command_ack_message(command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())

    def _execute(self, command: int, p: tuple[float, ...], is_int: bool, msg: Any, link_index: int) -> Decision:
        a = self.actions
        try:
            if command == M.MAV_CMD_COMPONENT_ARM_DISARM:
                if p[0] == 1.0:
                    return a.cmd_arm(True, p[1] == FORCE_MAGIC)
                if p[0] == 0.0:
                    return a.cmd_arm(False, p[1] == FORCE_MAGIC)
                return Decision(UNSUPPORTED, f"arm/disarm param1 must be 0 or 1, got {p[0]}")
            if command == M.MAV_CMD_DO_SET_MODE:
                return self._set_mode(p)
            if command == M.MAV_CMD_NAV_TAKEOFF:
                return a.cmd_takeoff(p[6])
            if command == M.MAV_CMD_NAV_LAND:
                return a.cmd_land()
            if command == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
                return a.cmd_rtl()
            if command == M.MAV_CMD_DO_REPOSITION:
                lat, lon = (p[4] * 1e-7, p[5] * 1e-7) if is_int else (p[4], p[5])
                return a.cmd_reposition(lat, lon, p[6], p[3])
            if command == M.MAV_CMD_MISSION_START:
                return a.cmd_mission_start(0 if math.isnan(p[0]) else int(p[0]))
            if command == M.MAV_CMD_DO_LAND_START:
                return a.cmd_land_start()
            if command == M.MAV_CMD_DO_FLIGHTTERMINATION:
                return a.cmd_terminate() if p[0] > 0.5 else Decision(ACCEPTED)
            if command == M.MAV_CMD_INJECT_FAILURE:
                return a.cmd_inject_failure(int(p[0]), int(p[1]), 0 if math.isnan(p[2]) else int(p[2]))
            if command == M.MAV_CMD_SET_MESSAGE_INTERVAL:
                if any(math.isfinite(v) and v != 0.0 for v in (p[2], p[3], p[6])):
                    return Decision(_FAILED, "SET_MESSAGE_INTERVAL: unsupported param3/4/7")
                return a.cmd_set_message_interval(link_index, int(p[0]), 0.0 if math.isnan(p[1]) else p[1])
            if command == M.MAV_CMD_REQUEST_MESSAGE:
                return a.cmd_request_message(link_index, int(p[0]))
            if command == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
                return a.cmd_request_message(link_index, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
            if command == MAV_CMD_REQUEST_PROTOCOL_VERSION:
                # pymavlink 2.4.50 has no PROTOCOL_VERSION message: refuse instead of ACCEPT-without-message,
                # which would make QGC drop to MAVLink 1 (facts §5).
                return Decision(UNSUPPORTED)
            if command == M.MAV_CMD_GET_HOME_POSITION:
                return a.cmd_request_message(link_index, M.MAVLINK_MSG_ID_HOME_POSITION)
            if command == M.MAV_CMD_DO_SET_HOME:
                return a.cmd_set_home(p[0] > 0.5, p[4], p[5], p[6])
        except (ValueError, OverflowError) as exc:
            return Decision(DENIED, f"command {command}: invalid parameter ({exc})")
        return Decision(UNSUPPORTED)

    def _set_mode(self, p: tuple[float, ...]) -> Decision:
        if not all(math.isfinite(v) for v in p[:3]):
            return Decision(DENIED, "DO_SET_MODE: non-finite mode parameters")
        if not all(v.is_integer() and 0 <= v <= 255 for v in p[:3]):
            # PX4 casts to uint8; a value that is not a byte is garbage, not a mode (1e9 & 0xFF must not be 4).
            return Decision(DENIED, "DO_SET_MODE: mode parameters must be whole numbers 0..255")
        base = int(p[0])
        if base & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            mode = mode_from_main_sub(int(p[1]) & 0xFF, int(p[2]) & 0xFF)
        elif base & M.MAV_MODE_FLAG_AUTO_ENABLED:
            mode = FlightMode.MISSION
        elif base & M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED and base & M.MAV_MODE_FLAG_GUIDED_ENABLED:
            mode = FlightMode.POSCTL
        elif base & M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED and base & M.MAV_MODE_FLAG_STABILIZE_ENABLED:
            mode = FlightMode.STABILIZED
        elif base & M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED:
            mode = FlightMode.MANUAL
        else:
            mode = FlightMode.UNKNOWN
        if mode == FlightMode.UNKNOWN:
            return Decision(TEMPORARILY_REJECTED, f"DO_SET_MODE: unknown mode {p[1]:.0f}/{p[2]:.0f}")
        return self.actions.cmd_set_mode(mode)


__all__ = ["FORCE_MAGIC", "CommandHandler", "VehicleActions"]
