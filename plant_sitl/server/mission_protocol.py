"""MAVLink mission protocol server (mission, fence and rally plans), as PX4's ``mavlink_mission.cpp`` runs it.

* Upload: MISSION_COUNT -> MISSION_REQUEST_INT(seq) for each item -> MISSION_ITEM_INT (legacy MISSION_ITEM is
  accepted too) -> MISSION_ACK ACCEPTED after the last one. Count 0 clears the plan and is ACKed at once. A count
  above capacity gets NO_SPACE. The new plan replaces the old one only when it is complete.
* Download: MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_REQUEST_INT/REQUEST(seq) -> MISSION_ITEM_INT/ITEM -> the
  GCS's MISSION_ACK ends it. As in PX4, the reply uses the INT form unless the peer spoke the legacy float form.
* MISSION_CLEAR_ALL -> MISSION_ACK; MAV_MISSION_TYPE_ALL (255) clears all three plans.
* Types 0 mission, 1 fence and 2 rally are stored separately. Any other type is answered with UNSUPPORTED.
* Timing (PX4 defaults) comes from the caller's clock, ``now_s``: during an upload the pending MISSION_REQUEST is
  resent every 250 ms. After 5 s without a message from the partner the transfer is abandoned: an upload with
  MISSION_ACK OPERATION_CANCELLED, a download (finished or not, the GCS never ACKed) silently, as PX4 does.
* An upload item with the wrong seq makes the server ask again for the one it expects. A seq beyond the count
  gets INVALID_SEQUENCE and aborts the upload.
* A complete upload passes ``plan_checker`` (:mod:`plant_sitl.server.mission_feasibility`) or is refused.
* Targets as PX4 ``CHECK_SYSID_COMPID_MISSION``: target_system ours, target_component ours, 0 or MISSIONPLANNER 190.

Stored items (:mod:`plant_sitl.server.mission_items`) use the MISSION_ITEM_INT encoding.
Nothing here raises on input: bad
messages are refused or ignored and counted.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from enum import Enum

from mavlink_bridge.mavlink import MAVLinkMessage, mavlink2
from mavlink_bridge.types import Address
from plant_sitl.server.mission_feasibility import MissionRefusal
from plant_sitl.server.mission_items import (
    ALL,
    FENCE,
    MISSION,
    PLAN_TYPES,
    RALLY,
    MissionItem,
    item_from_message,
    item_to_message,
)

_M = mavlink2
DEFAULT_CAPACITY: Mapping[int, int] = {MISSION: 500, FENCE: 64, RALLY: 8}
_FENCE_CMDS = frozenset({5001, 5002, 5003, 5004})
_POLYGON_CMDS = frozenset({5001, 5002})
_RALLY_CMD = 5100


@dataclass(frozen=True, slots=True)
class SetCurrentResult:
    """Outcome of MAV_CMD_DO_SET_MISSION_CURRENT: MAV_RESULT, messages to send, and param2's reset request."""

    result: int
    messages: tuple[MAVLinkMessage, ...] = ()
    reset: bool = False


@dataclass(slots=True)
class MissionServerStats:
    """Counters of completed, failed and refused mission operations."""

    uploads: int = 0
    downloads: int = 0
    clears: int = 0
    refused: int = 0
    retries: int = 0
    timeouts: int = 0
    not_for_us: int = 0
    ignored: int = 0
    malformed: int = 0
    errors: dict[str, int] = field(default_factory=dict)


class _Phase(Enum):
    IDLE = "idle"
    UPLOAD = "upload"
    DOWNLOAD = "download"


@dataclass(slots=True)
class _Transfer:
    phase: _Phase
    partner: Address
    mission_type: int
    count: int
    last_recv_s: float
    last_sent_s: float
    seq: int = 0
    items: list[MissionItem] = field(default_factory=list)


def _plan_error(item: MissionItem) -> int | None:
    # PX4 refuses fence/rally commands inside a mission and polygon vertices with a count below 3.
    if item.mission_type == MISSION and (item.command in _FENCE_CMDS or item.command == _RALLY_CMD):
        return int(_M.MAV_MISSION_ERROR)
    if item.mission_type == FENCE and item.command in _POLYGON_CMDS and not item.param1 >= 3:
        return int(_M.MAV_MISSION_ERROR)
    return None


class MissionServer:
    """Stores the vehicle's mission, fence and rally plans and runs the transfer state machine.

    Args:
        own: Our system/component id.
        capacity: Maximum items per plan type (default PX4-like 500 mission, 64 fence, 8 rally items).
        item_retry_s: Resend interval of a pending MISSION_REQUEST during upload.
        protocol_timeout_s: A transfer is cancelled after this long without a message from the partner.
        validator: Optional vehicle check per uploaded item: returns a MAV_MISSION_RESULT error to refuse it.
        plan_checker: Optional check of a complete plan (type, items): a MissionRefusal is the MISSION_ACK result.
    """

    def __init__(
        self,
        own: Address,
        *,
        capacity: Mapping[int, int] | None = None,
        item_retry_s: float = 0.25,
        protocol_timeout_s: float = 5.0,
        validator: Callable[[MissionItem], int | None] | None = None,
        plan_checker: Callable[[int, Sequence[MissionItem]], MissionRefusal | None] | None = None,
    ) -> None:
        self.own = own
        self.capacity = dict(DEFAULT_CAPACITY if capacity is None else capacity)
        self.item_retry_s = item_retry_s
        self.protocol_timeout_s = protocol_timeout_s
        self.validator = validator
        self.plan_checker = plan_checker
        self.stats = MissionServerStats()
        self.last_error: str | None = None
        self._plans: dict[int, tuple[MissionItem, ...]] = {t: () for t in PLAN_TYPES}
        self._current = 0
        self._int_mode = True
        self._transfer: _Transfer | None = None
        self._last_upload: tuple[Address, int, int] | None = None
        self._callbacks: list[Callable[[int], None]] = []
        self.mission_state: Callable[[], int] = lambda: 0  # MISSION_STATE of the vehicle (mission_result)

    # Plans -------------------------------------------------------------------------------------
    @property
    def busy(self) -> bool:
        """True while an upload or download is running."""
        return self._transfer is not None

    @property
    def current_seq(self) -> int:
        """Index of the current mission item."""
        return self._current

    def items(self, mission_type: int = MISSION) -> tuple[MissionItem, ...]:
        """The stored plan of a type (empty for unknown types)."""
        return self._plans.get(mission_type, ())

    def count(self, mission_type: int = MISSION) -> int:
        """Number of stored items of a type."""
        return len(self.items(mission_type))

    def on_change(self, callback: Callable[[int], None]) -> None:
        """Call ``callback(mission_type)`` after a plan was replaced by an upload, a load or a clear."""
        self._callbacks.append(callback)

    def load(self, items: Sequence[MissionItem], mission_type: int = MISSION) -> None:
        """Replace a plan from configuration (set-up time).

        Raises:
            ValueError: Unknown type, too many items, or seq/type/validator errors, naming the item.
        """
        if mission_type not in PLAN_TYPES:
            raise ValueError(f"mission type {mission_type} is not 0 (mission), 1 (fence) or 2 (rally)")
        if len(items) > self.capacity.get(mission_type, 0):
            raise ValueError(f"{len(items)} items exceed the capacity {self.capacity.get(mission_type, 0)}")
        for i, item in enumerate(items):
            error = None if item.seq == i and item.mission_type == mission_type else _M.MAV_MISSION_INVALID_SEQUENCE
            error = error or self._check(item)
            if error is not None:
                raise ValueError(f"mission item {i} ({item}) refused with MAV_MISSION_RESULT {error}")
        refusal = self._check_plan(mission_type, items)
        if refusal is not None:
            raise ValueError(f"{refusal.text} (MAV_MISSION_RESULT {refusal.result})")
        self._commit(mission_type, list(items))

    # Vehicle-side messages ---------------------------------------------------------------------
    def mission_current_message(self, mission_state: int | None = None, mission_mode: int = 0) -> MAVLinkMessage:
        """MISSION_CURRENT as PX4 sends it at 1 Hz: total = count or 65535, state from :attr:`mission_state`."""
        state = self.mission_state() if mission_state is None else mission_state
        return _M.MAVLink_mission_current_message(self._current, self.count(MISSION) or 65535, state, mission_mode)

    def set_current(self, seq: int) -> MAVLinkMessage | None:
        """Make ``seq`` the current item; returns MISSION_CURRENT to send, or None if seq is not in the mission."""
        if isinstance(seq, bool) or not isinstance(seq, int) or not 0 <= seq < max(1, self.count(MISSION)):
            self._error("set_current", f"set_current({seq!r}) outside the mission")
            return None
        self._current = seq
        return self.mission_current_message()

    def item_reached(self, seq: int) -> MAVLinkMessage | None:
        """MISSION_ITEM_REACHED for a stored mission item, or None."""
        if isinstance(seq, bool) or not isinstance(seq, int) or not 0 <= seq < self.count(MISSION):
            return None
        return _M.MAVLink_mission_item_reached_message(seq)

    def do_set_mission_current(self, param1: float, param2: float = math.nan) -> SetCurrentResult:
        """MAV_CMD_DO_SET_MISSION_CURRENT: param1 seq (-1 or NaN: keep), param2 = 1 requests a mission reset."""
        try:
            seq, reset = float(param1), float(param2) == 1.0
        except (TypeError, ValueError, OverflowError):
            return SetCurrentResult(_M.MAV_RESULT_DENIED)
        if not math.isfinite(seq) or seq == -1.0:
            return SetCurrentResult(_M.MAV_RESULT_ACCEPTED, (self.mission_current_message(),), reset)
        if seq != int(seq) or not 0 <= seq < self.count(MISSION):
            return SetCurrentResult(_M.MAV_RESULT_DENIED)
        reply = self.set_current(int(seq))
        return SetCurrentResult(_M.MAV_RESULT_ACCEPTED, (reply,) if reply is not None else (), reset)

    # Protocol ----------------------------------------------------------------------------------
    def handle(self, msg: object, now_s: float) -> list[MAVLinkMessage]:
        """Process one received message at time ``now_s``; returns the replies to send now."""
        try:
            handler = self._handlers.get(msg.get_msgId())  # type: ignore[attr-defined]
            if handler is None:
                return []
            target = (int(msg.target_system), int(msg.target_component))  # type: ignore[attr-defined]
            if target[0] != self.own.system_id or target[1] not in (0, self.own.component_id, 190):
                self.stats.not_for_us += 1
                return []
            now = float(now_s)
            if not math.isfinite(now):
                raise ValueError(f"non-finite clock {now_s!r}")
            sender = Address(int(msg.get_srcSystem()), int(msg.get_srcComponent()))  # type: ignore[attr-defined]
            return handler(self, msg, sender, now)
        except Exception:  # attribute, type or value errors from a malformed message object
            self.stats.malformed += 1
            return []

    def poll(self, now_s: float) -> list[MAVLinkMessage]:
        """Timers: resend a pending upload request, cancel a silent transfer. Call every tick."""
        t = self._transfer
        if t is None or not isinstance(now_s, (int, float)) or not math.isfinite(now_s):
            return []
        if now_s - t.last_recv_s > self.protocol_timeout_s:
            self.stats.timeouts += 1
            self._error("timeout", f"mission {t.phase.value} timed out after {self.protocol_timeout_s} s")
            self._transfer = None  # a download just goes idle (PX4): no MISSION_ACK the GCS did not ask for
            return [] if t.phase is _Phase.DOWNLOAD else [self._ack(t.partner, _M.MAV_MISSION_OPERATION_CANCELLED,
                                                                    t.mission_type)]
        if t.phase is _Phase.UPLOAD and now_s - t.last_sent_s >= self.item_retry_s:
            self.stats.retries += 1
            return [self._request(t, now_s)]
        return []

    def _on_count(self, msg: object, sender: Address, now: float) -> list[MAVLinkMessage]:
        mission_type, count = int(msg.mission_type), int(msg.count)  # type: ignore[attr-defined]
        t = self._transfer
        if t is not None and not (t.phase is _Phase.UPLOAD and t.partner == sender):
            return [self._refuse(sender, _M.MAV_MISSION_ERROR, mission_type, "MISSION_COUNT while busy")]
        if mission_type not in PLAN_TYPES:
            return [self._refuse(sender, _M.MAV_MISSION_UNSUPPORTED, mission_type, f"mission type {mission_type}")]
        if count > self.capacity.get(mission_type, 0):
            self._transfer = None
            return [self._refuse(sender, _M.MAV_MISSION_NO_SPACE, mission_type, f"{count} items do not fit")]
        if count <= 0:
            self._transfer = None
            self._commit(mission_type, [])
            self.stats.uploads += 1
            return [self._ack(sender, _M.MAV_MISSION_ACCEPTED, mission_type)]
        # A repeated COUNT from the same partner restarts its upload (PX4 only allows that before item 0).
        self._transfer = _Transfer(_Phase.UPLOAD, sender, mission_type, count, now, now)
        return [self._request(self._transfer, now)]

    def _on_item(self, msg: object, sender: Address, now: float) -> list[MAVLinkMessage]:
        int_form = msg.get_msgId() == _M.MAVLINK_MSG_ID_MISSION_ITEM_INT  # type: ignore[attr-defined]
        seq, mission_type = int(msg.seq), int(msg.mission_type)  # type: ignore[attr-defined]
        t = self._transfer
        if t is None or t.phase is not _Phase.UPLOAD or t.partner != sender:
            if t is None and self._last_upload == (sender, mission_type, seq + 1):
                return [self._ack(sender, _M.MAV_MISSION_ACCEPTED, mission_type)]  # our final ACK was lost
            if t is not None and t.partner != sender:
                self.stats.ignored += 1
                return []
            return [self._refuse(sender, _M.MAV_MISSION_ERROR, mission_type, "mission item without an upload")]
        t.last_recv_s = now
        self._int_mode = int_form
        if mission_type != t.mission_type:
            return [self._refuse(sender, _M.MAV_MISSION_ERROR, mission_type, "mission item of the wrong type")]
        if seq >= t.count:
            self._transfer = None
            return [self._refuse(sender, _M.MAV_MISSION_INVALID_SEQUENCE, t.mission_type, f"item {seq} >= {t.count}")]
        if seq != t.seq:
            self.stats.ignored += 1
            return [self._request(t, now)]
        item = item_from_message(msg, int_form)
        error = item if isinstance(item, int) else self._check(item)
        if error is not None or isinstance(item, int):
            self._transfer = None
            return [self._refuse(sender, int(error or _M.MAV_MISSION_ERROR), t.mission_type, f"item {seq} invalid")]
        t.items.append(item)
        t.seq += 1
        if t.seq < t.count:
            return [self._request(t, now)]
        self._transfer = None
        refusal = self._check_plan(t.mission_type, t.items)
        if refusal is not None:  # the stored plan stays as it was
            return [self._refuse(sender, refusal.result, t.mission_type, refusal.text)]
        self._commit(t.mission_type, t.items)
        self._last_upload = (sender, t.mission_type, t.count)
        self.stats.uploads += 1
        return [self._ack(sender, _M.MAV_MISSION_ACCEPTED, t.mission_type)]

    def _on_request_list(self, msg: object, sender: Address, now: float) -> list[MAVLinkMessage]:
        mission_type = int(msg.mission_type)  # type: ignore[attr-defined]
        if mission_type not in PLAN_TYPES:
            return [self._refuse(sender, _M.MAV_MISSION_UNSUPPORTED, mission_type, f"mission type {mission_type}")]
        t = self._transfer
        if t is not None and t.phase is _Phase.DOWNLOAD and (t.seq >= t.count or t.partner == sender):
            self._transfer = t = None  # finished without the GCS's ACK, or the same GCS starting over
        if t is not None:
            self.stats.ignored += 1
            return []
        count = self.count(mission_type)
        if count:
            self._transfer = _Transfer(_Phase.DOWNLOAD, sender, mission_type, count, now, now)
        return [_M.MAVLink_mission_count_message(sender.system_id, sender.component_id, count, mission_type)]

    def _on_request(self, msg: object, sender: Address, now: float) -> list[MAVLinkMessage]:
        int_form = msg.get_msgId() == _M.MAVLINK_MSG_ID_MISSION_REQUEST_INT  # type: ignore[attr-defined]
        seq, mission_type = int(msg.seq), int(msg.mission_type)  # type: ignore[attr-defined]
        t = self._transfer
        if t is None or t.phase is not _Phase.DOWNLOAD or t.partner != sender or mission_type != t.mission_type:
            self.stats.ignored += 1  # PX4 ignores stray requests silently (buggy OSDs send them)
            return []
        t.last_recv_s = now
        self._int_mode = int_form
        if not 0 <= seq < t.count:
            self._transfer = None
            return [self._refuse(sender, _M.MAV_MISSION_INVALID_SEQUENCE, mission_type, f"request {seq} >= {t.count}")]
        t.seq = max(t.seq, seq + 1)
        return [self._item_message(self._plans[mission_type][seq], sender, int_form)]

    def _on_ack(self, msg: object, sender: Address, now: float) -> list[MAVLinkMessage]:
        t = self._transfer
        result, mission_type = int(msg.type), int(msg.mission_type)  # type: ignore[attr-defined]
        if t is None or t.partner != sender:
            self.stats.ignored += 1
        elif t.phase is _Phase.DOWNLOAD and mission_type == t.mission_type:
            self._transfer = None
            if result == _M.MAV_MISSION_ACCEPTED:
                self.stats.downloads += 1
        elif t.phase is _Phase.UPLOAD and result == _M.MAV_MISSION_OPERATION_CANCELLED:
            self._transfer = None
        elif t.phase is _Phase.UPLOAD and result == _M.MAV_MISSION_UNSUPPORTED:
            self._int_mode = not self._int_mode  # the partner cannot do this form: ask in the other one
            t.last_recv_s = now
            return [self._request(t, now)]
        return []

    def _on_clear_all(self, msg: object, sender: Address, now: float) -> list[MAVLinkMessage]:
        mission_type = int(msg.mission_type)  # type: ignore[attr-defined]
        if self._transfer is not None:
            self.stats.ignored += 1  # PX4: "IGN CLEAR CMD: Busy", no ACK
            return []
        if mission_type not in (*PLAN_TYPES, ALL):
            return [self._refuse(sender, _M.MAV_MISSION_UNSUPPORTED, mission_type, f"mission type {mission_type}")]
        for plan in PLAN_TYPES if mission_type == ALL else (mission_type,):
            self._commit(plan, [])
        self.stats.clears += 1
        return [self._ack(sender, _M.MAV_MISSION_ACCEPTED, mission_type)]

    def _on_set_current(self, msg: object, sender: Address, now: float) -> list[MAVLinkMessage]:
        seq = int(msg.seq)  # type: ignore[attr-defined]
        if self._transfer is not None or not 0 <= seq < self.count(MISSION):
            self.stats.ignored += 1
            return []
        reply = self.set_current(seq)
        return [reply] if reply is not None else []

    _handlers: Mapping[int, Callable[[MissionServer, object, Address, float], list[MAVLinkMessage]]] = {
        _M.MAVLINK_MSG_ID_MISSION_COUNT: _on_count,
        _M.MAVLINK_MSG_ID_MISSION_ITEM_INT: _on_item,
        _M.MAVLINK_MSG_ID_MISSION_ITEM: _on_item,
        _M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST: _on_request_list,
        _M.MAVLINK_MSG_ID_MISSION_REQUEST_INT: _on_request,
        _M.MAVLINK_MSG_ID_MISSION_REQUEST: _on_request,
        _M.MAVLINK_MSG_ID_MISSION_ACK: _on_ack,
        _M.MAVLINK_MSG_ID_MISSION_CLEAR_ALL: _on_clear_all,
        _M.MAVLINK_MSG_ID_MISSION_SET_CURRENT: _on_set_current,
    }

    # Helpers -----------------------------------------------------------------------------------
    def _check(self, item: MissionItem) -> int | None:
        error = _plan_error(item)
        if error is None and self.validator is not None:
            try:
                error = self.validator(item)
            except Exception:  # a failing vehicle validator refuses the item instead of crashing the link
                error = int(_M.MAV_MISSION_ERROR)
        return error

    def _check_plan(self, mission_type: int, items: Sequence[MissionItem]) -> MissionRefusal | None:
        try:
            return None if self.plan_checker is None else self.plan_checker(mission_type, items)
        except Exception as exc:  # a failing vehicle check refuses the plan instead of crashing the link
            return MissionRefusal(int(_M.MAV_MISSION_ERROR), f"mission check failed: {exc}")

    def _commit(self, mission_type: int, items: list[MissionItem]) -> None:
        self._plans[mission_type] = tuple(items)
        self._last_upload = None
        if mission_type == MISSION:
            self._current = next((i.seq for i in items if i.current), 0)
        for callback in self._callbacks:
            try:
                callback(mission_type)
            except Exception as exc:  # vehicle code must not break the protocol
                self._error("callback", f"mission on_change callback failed: {exc}")

    def _request(self, t: _Transfer, now: float) -> MAVLinkMessage:
        t.last_sent_s = now
        cls = _M.MAVLink_mission_request_int_message if self._int_mode else _M.MAVLink_mission_request_message
        return cls(t.partner.system_id, t.partner.component_id, t.seq, t.mission_type)

    def _item_message(self, item: MissionItem, to: Address, int_form: bool) -> MAVLinkMessage:
        current = int(item.mission_type == MISSION and item.seq == self._current)
        return item_to_message(item, to, current, int_form)

    def _ack(self, to: Address, result: int, mission_type: int) -> MAVLinkMessage:
        return _M.MAVLink_mission_ack_message(to.system_id, to.component_id, result, mission_type & 0xFF)

    def _refuse(self, to: Address, result: int, mission_type: int, reason: str) -> MAVLinkMessage:
        self.stats.refused += 1
        self._error(f"result_{result}", reason)
        return self._ack(to, result, mission_type)

    def _error(self, category: str, reason: str) -> None:
        self.stats.errors[category] = self.stats.errors.get(category, 0) + 1
        self.last_error = reason


__all__ = ["ALL", "DEFAULT_CAPACITY", "FENCE", "MISSION", "PLAN_TYPES", "RALLY", "MissionItem", "MissionServer",
    "MissionServerStats", "SetCurrentResult", "item_from_message"]  # fmt: skip
