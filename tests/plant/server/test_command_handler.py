"""COMMAND_LONG / COMMAND_INT: one ACK per command, retransmissions, routing, parameter decoding.

A fake VehicleActions records every call, so "executed once" is checked directly (facts §5).
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mavlink_bridge.mavlink import MAV_CMD_REQUEST_PROTOCOL_VERSION, new_codec
from mavlink_bridge.mavlink import mavlink2 as M
from mavlink_bridge.types import Address, FlightMode
from plant_sitl.onboard.commander import ACCEPTED, DENIED, TEMPORARILY_REJECTED, UNSUPPORTED, Decision
from plant_sitl.server.command_handler import FORCE_MAGIC, RETRANSMIT_WINDOW_S, CommandHandler

NAN = math.nan
OWN = Address(1, 1)
GCS = (255, 190)


class FakeActions:
    """Records calls; returns `self.result` (ACCEPTED unless a test changes it)."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, tuple[Any, ...]]] = []
        self.result = Decision(ACCEPTED)

    def _record(self, name: str, *args: Any) -> Decision:
        self.calls.append((name, args))
        return self.result

    def cmd_arm(self, arm: bool, forced: bool) -> Decision:
        return self._record("arm", arm, forced)

    def cmd_set_mode(self, mode: FlightMode) -> Decision:
        return self._record("set_mode", mode)

    def cmd_takeoff(self, altitude_amsl_m: float) -> Decision:
        return self._record("takeoff", altitude_amsl_m)

    def cmd_land(self) -> Decision:
        return self._record("land")

    def cmd_rtl(self) -> Decision:
        return self._record("rtl")

    def cmd_reposition(
        self, latitude_deg: float, longitude_deg: float, altitude_amsl_m: float, yaw_rad: float
    ) -> Decision:
        return self._record("reposition", latitude_deg, longitude_deg, altitude_amsl_m, yaw_rad)

    def cmd_mission_start(self, first_item: int) -> Decision:
        return self._record("mission_start", first_item)

    def cmd_terminate(self) -> Decision:
        return self._record("terminate")

    def cmd_inject_failure(self, unit: int, failure_type: int, instance: int) -> Decision:
        return self._record("inject_failure", unit, failure_type, instance)

    def cmd_set_message_interval(self, link_index: int, msg_id: int, interval_us: float) -> Decision:
        return self._record("set_message_interval", link_index, msg_id, interval_us)

    def cmd_request_message(self, link_index: int, msg_id: int) -> Decision:
        return self._record("request_message", link_index, msg_id)

    def cmd_set_home(self, use_current: bool, latitude_deg: float, longitude_deg: float, altitude_m: float) -> Decision:
        return self._record("set_home", use_current, latitude_deg, longitude_deg, altitude_m)


class Rig:
    def __init__(self) -> None:
        self.actions = FakeActions()
        self.texts: list[tuple[int, str]] = []
        self.handler = CommandHandler(OWN, self.actions, lambda sev, text: self.texts.append((sev, text)))

    def long(
        self,
        command: int,
        *params: float,
        confirmation: int = 0,
        target: tuple[int, int] = (1, 1),
        src: tuple[int, int] = GCS,
        now_s: float = 0.0,
        link: int = 0,
    ) -> Any | None:
        p = list(params) + [NAN] * (7 - len(params))
        msg = M.MAVLink_command_long_message(target[0], target[1], command, confirmation, *p)
        return self.handler.handle(wire(msg, src), now_s, link)

    def int_(
        self,
        command: int,
        p1: float = NAN,
        p2: float = NAN,
        p3: float = NAN,
        p4: float = NAN,
        x: int = 0,
        y: int = 0,
        z: float = NAN,
        frame: int = M.MAV_FRAME_GLOBAL_INT,
        target: tuple[int, int] = (1, 1),
        src: tuple[int, int] = GCS,
        now_s: float = 0.0,
    ) -> Any | None:
        msg = M.MAVLink_command_int_message(target[0], target[1], frame, command, 0, 0, p1, p2, p3, p4, x, y, z)
        return self.handler.handle(wire(msg, src), now_s, 0)


def wire(msg: Any, src: tuple[int, int]) -> Any:
    out = new_codec(1, 1).parse_buffer(msg.pack(new_codec(*src)))
    assert out is not None and len(out) == 1
    return out[0]


def check_ack(ack: Any, command: int, result: int, to: tuple[int, int] = GCS) -> None:
    assert ack is not None
    ack = wire(ack, (1, 1))  # it must pack and parse
    assert ack.get_type() == "COMMAND_ACK"
    assert (ack.command, ack.result) == (command, result)
    assert (ack.target_system, ack.target_component) == to


ARM = M.MAV_CMD_COMPONENT_ARM_DISARM
SET_MODE = M.MAV_CMD_DO_SET_MODE


# ACKs ------------------------------------------------------------------------------------------


def test_one_ack_with_the_actions_result() -> None:
    rig = Rig()
    check_ack(rig.long(ARM, 1), ARM, ACCEPTED)
    assert rig.actions.calls == [("arm", (True, False))]
    rig.actions.result = Decision(TEMPORARILY_REJECTED, "Arming denied: No offboard signal")
    check_ack(rig.long(ARM, 1, 0, src=(245, 190)), ARM, TEMPORARILY_REJECTED, to=(245, 190))
    assert rig.texts == [(M.MAV_SEVERITY_CRITICAL, "Arming denied: No offboard signal")]
    assert rig.handler.executed == 2


def test_accepted_text_is_info() -> None:
    rig = Rig()
    rig.actions.result = Decision(ACCEPTED, "Landing at current position")
    rig.long(M.MAV_CMD_NAV_LAND)
    assert rig.texts == [(M.MAV_SEVERITY_INFO, "Landing at current position")]


@pytest.mark.parametrize(
    ("params", "call"),
    [
        ((1, 0), ("arm", (True, False))),
        ((0, 0), ("arm", (False, False))),
        ((1, FORCE_MAGIC), ("arm", (True, True))),
        ((0, FORCE_MAGIC), ("arm", (False, True))),  # MAVSDK kill / arm_force
        ((1,), ("arm", (True, False))),  # MAVSDK leaves param2 NaN
    ],
)
def test_arm_disarm_params(params: tuple[float, ...], call: tuple[str, tuple[Any, ...]]) -> None:
    rig = Rig()
    check_ack(rig.long(ARM, *params), ARM, ACCEPTED)
    assert rig.actions.calls == [call]


@pytest.mark.parametrize("p1", [NAN, 2.0, 0.5, -1.0])
def test_arm_with_other_param1_is_unsupported(p1: float) -> None:
    rig = Rig()
    check_ack(rig.long(ARM, p1), ARM, UNSUPPORTED)
    assert rig.actions.calls == []


# Retransmissions -------------------------------------------------------------------------------


def test_retransmission_is_acked_with_the_first_result_and_not_executed_again() -> None:
    rig = Rig()
    rig.actions.result = Decision(TEMPORARILY_REJECTED, "Arming denied")
    check_ack(rig.long(ARM, 1, confirmation=0, now_s=10.0), ARM, TEMPORARILY_REJECTED)
    rig.actions.result = Decision(ACCEPTED)  # would now succeed, but this is the same command
    for confirmation in (1, 2):
        check_ack(rig.long(ARM, 1, confirmation=confirmation, now_s=10.5), ARM, TEMPORARILY_REJECTED)
    assert len(rig.actions.calls) == 1
    assert rig.handler.duplicates == 2 and rig.handler.executed == 1


def test_retransmission_with_nan_params_is_recognised() -> None:
    rig = Rig()
    rig.long(M.MAV_CMD_NAV_TAKEOFF)  # MAVSDK: every param NaN
    rig.long(M.MAV_CMD_NAV_TAKEOFF, confirmation=1)
    assert len(rig.actions.calls) == 1


def test_new_command_with_different_params_is_executed() -> None:
    rig = Rig()
    rig.long(ARM, 1, confirmation=0)
    rig.long(ARM, 0, confirmation=1)  # a disarm, even if confirmation > 0
    assert rig.actions.calls == [("arm", (True, False)), ("arm", (False, False))]


def test_same_command_with_confirmation_zero_is_a_new_command() -> None:
    rig = Rig()
    rig.long(ARM, 1)
    rig.long(ARM, 1)
    assert len(rig.actions.calls) == 2


def test_retransmission_after_the_window_is_executed() -> None:
    rig = Rig()
    rig.long(ARM, 1, now_s=0.0)
    rig.long(ARM, 1, confirmation=1, now_s=RETRANSMIT_WINDOW_S + 0.1)
    assert len(rig.actions.calls) == 2


def test_retransmission_history_is_per_sender() -> None:
    rig = Rig()
    rig.long(ARM, 1, src=(255, 190))
    rig.long(ARM, 1, confirmation=1, src=(245, 190))
    rig.long(ARM, 1, confirmation=1, src=(255, 191))
    assert len(rig.actions.calls) == 3


def test_another_command_in_between_makes_the_same_command_new() -> None:
    """Issue 12 hole 5: HOLD (0), RTL, HOLD (1) from one sender: the second HOLD is executed."""
    rig = Rig()
    hold, rtl = (SET_MODE, 1.0, 4.0, 3.0), (SET_MODE, 1.0, 4.0, 5.0)
    rig.long(*hold, confirmation=0)
    rig.long(*rtl, confirmation=0)
    check_ack(rig.long(*hold, confirmation=1), SET_MODE, ACCEPTED)
    assert [c[1][0] for c in rig.actions.calls] == [FlightMode.HOLD, FlightMode.RTL, FlightMode.HOLD]
    rig.long(M.MAV_CMD_NAV_RETURN_TO_LAUNCH)  # RTL as its own command id, then HOLD with confirmation 2
    check_ack(rig.long(*hold, confirmation=2), SET_MODE, ACCEPTED)
    assert [c[0] for c in rig.actions.calls[3:]] == ["rtl", "set_mode"]
    rig.long(ARM, 1)
    rig.long(M.MAV_CMD_NAV_LAND)  # another command id in between also breaks the chain
    rig.long(ARM, 1, confirmation=1)
    assert len(rig.actions.calls) == 8 and rig.handler.duplicates == 0


def test_retransmission_needs_an_increasing_confirmation() -> None:
    rig = Rig()
    rig.long(ARM, 1, confirmation=0)
    rig.long(ARM, 1, confirmation=2)  # a retransmission (some were lost)
    rig.long(ARM, 1, confirmation=2)  # not higher than the last one: a new command
    rig.long(ARM, 1, confirmation=1)
    assert len(rig.actions.calls) == 3 and rig.handler.duplicates == 1


def test_retransmission_history_is_per_link() -> None:
    rig = Rig()
    rig.long(ARM, 1, link=0)
    rig.long(ARM, 1, confirmation=1, link=1)  # same ids on another link: another sender
    rig.long(ARM, 1, confirmation=2, link=0)  # a genuine retransmission on link 0
    assert len(rig.actions.calls) == 2 and rig.handler.duplicates == 1


def test_other_senders_do_not_break_a_retransmission() -> None:
    rig = Rig()
    rig.long(ARM, 1, src=GCS)
    rig.long(ARM, 0, src=(245, 190))  # someone else disarms
    rig.long(ARM, 1, confirmation=1, src=GCS)  # GCS's own last command is still that ARM
    assert rig.actions.calls == [("arm", (True, False)), ("arm", (False, False))]


# Routing ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("target", [(2, 1), (1, 2), (2, 0), (0, 2), (255, 190)])
def test_wrong_target_gets_no_ack(target: tuple[int, int]) -> None:
    rig = Rig()
    assert rig.long(ARM, 1, target=target) is None
    assert rig.int_(M.MAV_CMD_DO_REPOSITION, target=target) is None
    assert rig.actions.calls == [] and rig.handler.ignored == 2


@pytest.mark.parametrize("target", [(0, 0), (1, 0), (0, 1), (1, 1)])
def test_own_or_broadcast_target_is_handled(target: tuple[int, int]) -> None:
    rig = Rig()
    check_ack(rig.long(ARM, 1, target=target), ARM, ACCEPTED)


def test_capabilities_and_protocol_version_accept_any_component() -> None:
    rig = Rig()
    cmd = M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
    check_ack(rig.long(cmd, 1, target=(1, 100), link=3), cmd, ACCEPTED)
    assert rig.actions.calls == [("request_message", (3, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION))]
    check_ack(
        rig.long(MAV_CMD_REQUEST_PROTOCOL_VERSION, 1, target=(1, 100)), MAV_CMD_REQUEST_PROTOCOL_VERSION, UNSUPPORTED
    )
    assert rig.long(cmd, 1, target=(2, 100)) is None  # the system id must still match


def test_request_protocol_version_is_unsupported_not_accepted() -> None:
    # ACCEPT without a PROTOCOL_VERSION message would make QGC fall back to MAVLink 1 (facts §5).
    rig = Rig()
    check_ack(rig.long(MAV_CMD_REQUEST_PROTOCOL_VERSION, 1), MAV_CMD_REQUEST_PROTOCOL_VERSION, UNSUPPORTED)
    assert rig.actions.calls == []


# COMMAND_INT ----------------------------------------------------------------------------------------


def test_command_int_reposition_scales_lat_lon() -> None:
    rig = Rig()
    ack = rig.int_(M.MAV_CMD_DO_REPOSITION, p2=1, p4=0.5, x=473977420, y=85455940, z=510.0)
    check_ack(ack, M.MAV_CMD_DO_REPOSITION, ACCEPTED)
    [(name, (lat, lon, alt, yaw))] = rig.actions.calls
    assert name == "reposition"
    assert lat == pytest.approx(47.397742, abs=1e-7) and lon == pytest.approx(8.545594, abs=1e-7)
    assert alt == 510.0 and yaw == 0.5


def test_command_long_reposition_uses_degrees() -> None:
    rig = Rig()
    rig.long(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, 47.5, 8.5, 500.0)
    [(_, (lat, lon, alt, yaw))] = rig.actions.calls
    assert lat == pytest.approx(47.5) and lon == pytest.approx(8.5) and alt == 500.0 and math.isnan(yaw)


def test_command_int_set_mode_and_arm() -> None:
    rig = Rig()
    check_ack(rig.int_(SET_MODE, 1, 4, 3, frame=0), SET_MODE, ACCEPTED)
    check_ack(rig.int_(ARM, 1, frame=0), ARM, ACCEPTED)
    assert rig.actions.calls == [("set_mode", (FlightMode.HOLD,)), ("arm", (True, False))]


# DO_SET_MODE --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("params", "mode"),
    [
        ((1, 4, 3), FlightMode.HOLD),
        ((129, 4, 3), FlightMode.HOLD),  # MAVSDK adds 128 when armed
        ((1, 4, 2), FlightMode.TAKEOFF),
        ((1, 4, 4), FlightMode.MISSION),
        ((1, 4, 0), FlightMode.MISSION),  # AUTO with sub 0
        ((1, 4, 5), FlightMode.RTL),
        ((1, 4, 6), FlightMode.LAND),
        ((1, 6, 0), FlightMode.OFFBOARD),
        ((1, 3, 0), FlightMode.POSCTL),
        ((1, 2, 0), FlightMode.ALTCTL),
        ((1, 1, 0), FlightMode.MANUAL),
        ((1, 5, 0), FlightMode.ACRO),
        ((1, 7, 0), FlightMode.STABILIZED),
        ((1, 4.0, 3.0, NAN), FlightMode.HOLD),  # param4+ unset
        ((4, 0, 0), FlightMode.MISSION),  # base flags only: AUTO
        ((64 | 8, 0, 0), FlightMode.POSCTL),  # MANUAL + GUIDED
        ((64 | 16, 0, 0), FlightMode.STABILIZED),  # MANUAL + STABILIZE
        ((64, 0, 0), FlightMode.MANUAL),
    ],
)
def test_do_set_mode_decoding(params: tuple[float, ...], mode: FlightMode) -> None:
    rig = Rig()
    check_ack(rig.long(SET_MODE, *params), SET_MODE, ACCEPTED)
    assert rig.actions.calls == [("set_mode", (mode,))]


def test_do_set_mode_forwards_the_commanders_refusal() -> None:
    rig = Rig()
    rig.actions.result = Decision(TEMPORARILY_REJECTED, "No offboard signal")
    check_ack(rig.long(SET_MODE, 1, 6, 0), SET_MODE, TEMPORARILY_REJECTED)


@pytest.mark.parametrize("params", [(1, 9, 0), (1, 4, 7), (1, 4, 99), (1, 0, 0), (1, 200, 0), (0, 0, 0), (0, 4, 3)])
def test_do_set_mode_unknown_modes_are_temporarily_rejected(params: tuple[float, ...]) -> None:
    rig = Rig()
    check_ack(rig.long(SET_MODE, *params), SET_MODE, TEMPORARILY_REJECTED)
    assert rig.actions.calls == []
    assert rig.texts and "unknown mode" in rig.texts[0][1]


@pytest.mark.parametrize("params", [(NAN, 4, 3), (1, NAN, 3), (1, 4, NAN), (1, math.inf, 0)])
def test_do_set_mode_with_non_finite_params_is_denied(params: tuple[float, ...]) -> None:
    rig = Rig()
    check_ack(rig.long(SET_MODE, *params), SET_MODE, DENIED)
    assert rig.actions.calls == []


# Other commands and NaN params ---------------------------------------------------------------------------


def test_takeoff_passes_param7_and_nan_means_default() -> None:
    rig = Rig()
    rig.long(M.MAV_CMD_NAV_TAKEOFF)
    rig.long(M.MAV_CMD_NAV_TAKEOFF, NAN, NAN, NAN, NAN, NAN, NAN, 500.0)
    (_, (a1,)), (_, (a2,)) = rig.actions.calls
    assert math.isnan(a1) and a2 == 500.0


def test_simple_commands() -> None:
    rig = Rig()
    check_ack(rig.long(M.MAV_CMD_NAV_LAND), M.MAV_CMD_NAV_LAND, ACCEPTED)
    check_ack(rig.long(M.MAV_CMD_NAV_RETURN_TO_LAUNCH), M.MAV_CMD_NAV_RETURN_TO_LAUNCH, ACCEPTED)
    check_ack(rig.long(M.MAV_CMD_MISSION_START), M.MAV_CMD_MISSION_START, ACCEPTED)
    check_ack(rig.long(M.MAV_CMD_MISSION_START, 3), M.MAV_CMD_MISSION_START, ACCEPTED)
    check_ack(rig.long(M.MAV_CMD_GET_HOME_POSITION, link=2), M.MAV_CMD_GET_HOME_POSITION, ACCEPTED)
    check_ack(rig.long(M.MAV_CMD_DO_SET_HOME, 1), M.MAV_CMD_DO_SET_HOME, ACCEPTED)
    check_ack(rig.long(M.MAV_CMD_INJECT_FAILURE, 2, 1, NAN), M.MAV_CMD_INJECT_FAILURE, ACCEPTED)
    names = [(name, args) for name, args in rig.actions.calls if name != "set_home"]
    assert names == [
        ("land", ()),
        ("rtl", ()),
        ("mission_start", (0,)),
        ("mission_start", (3,)),
        ("request_message", (2, M.MAVLINK_MSG_ID_HOME_POSITION)),
        ("inject_failure", (2, 1, 0)),
    ]
    [(_, (use_current, *_))] = [c for c in rig.actions.calls if c[0] == "set_home"]
    assert use_current is True


def test_flight_termination_needs_param1_above_half() -> None:
    rig = Rig()
    check_ack(rig.long(M.MAV_CMD_DO_FLIGHTTERMINATION, 0), M.MAV_CMD_DO_FLIGHTTERMINATION, ACCEPTED)
    check_ack(rig.long(M.MAV_CMD_DO_FLIGHTTERMINATION, NAN), M.MAV_CMD_DO_FLIGHTTERMINATION, ACCEPTED)
    assert rig.actions.calls == []
    rig.long(M.MAV_CMD_DO_FLIGHTTERMINATION, 1)
    assert rig.actions.calls == [("terminate", ())]


def test_set_message_interval_params() -> None:
    cmd = M.MAV_CMD_SET_MESSAGE_INTERVAL
    rig = Rig()
    check_ack(rig.long(cmd, 30, 20000, link=1), cmd, ACCEPTED)
    check_ack(rig.long(cmd, 30, NAN, link=1), cmd, ACCEPTED)  # NaN interval: default (0)
    check_ack(rig.long(cmd, 30, -1, 0, 0, NAN, NAN, 0, link=1), cmd, ACCEPTED)
    assert rig.actions.calls == [
        ("set_message_interval", (1, 30, 20000.0)),
        ("set_message_interval", (1, 30, 0.0)),
        ("set_message_interval", (1, 30, -1.0)),
    ]


@pytest.mark.parametrize("params", [(30, 20000, 1), (30, 20000, NAN, 2), (30, 20000, NAN, NAN, NAN, NAN, 1)])
def test_set_message_interval_with_unsupported_param3_4_7_fails(params: tuple[float, ...]) -> None:
    rig = Rig()
    check_ack(rig.long(M.MAV_CMD_SET_MESSAGE_INTERVAL, *params), M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAV_RESULT_FAILED)
    assert rig.actions.calls == []


NON_FINITE_IDS = [
    (command, bad)
    for command in (
        M.MAV_CMD_REQUEST_MESSAGE,
        M.MAV_CMD_SET_MESSAGE_INTERVAL,
        M.MAV_CMD_INJECT_FAILURE,
        M.MAV_CMD_MISSION_START,
    )
    for bad in (NAN, math.inf, -math.inf)
    if not (command == M.MAV_CMD_MISSION_START and math.isnan(bad))  # NaN first item: from the start
]


@pytest.mark.parametrize(("command", "bad"), NON_FINITE_IDS)
def test_non_finite_ids_are_denied_not_raised(command: int, bad: float) -> None:
    rig = Rig()
    check_ack(rig.long(command, bad, 0, 0), command, DENIED)
    assert rig.actions.calls == []


def test_request_message_forwards_id_and_link() -> None:
    rig = Rig()
    check_ack(rig.long(M.MAV_CMD_REQUEST_MESSAGE, 148, link=4), M.MAV_CMD_REQUEST_MESSAGE, ACCEPTED)
    assert rig.actions.calls == [("request_message", (4, 148))]


@pytest.mark.parametrize("command", [31000, 0, M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_CMD_PREFLIGHT_CALIBRATION])
def test_unknown_commands_are_unsupported(command: int) -> None:
    rig = Rig()
    check_ack(rig.long(command, 1), command, UNSUPPORTED)
    assert rig.actions.calls == []


KNOWN_COMMANDS = [
    ARM,
    SET_MODE,
    M.MAV_CMD_NAV_TAKEOFF,
    M.MAV_CMD_NAV_LAND,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    M.MAV_CMD_DO_REPOSITION,
    M.MAV_CMD_MISSION_START,
    M.MAV_CMD_DO_FLIGHTTERMINATION,
    M.MAV_CMD_INJECT_FAILURE,
    M.MAV_CMD_SET_MESSAGE_INTERVAL,
    M.MAV_CMD_REQUEST_MESSAGE,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
    MAV_CMD_REQUEST_PROTOCOL_VERSION,
    M.MAV_CMD_GET_HOME_POSITION,
    M.MAV_CMD_DO_SET_HOME,
]
any_param = st.floats(width=32)


@settings(max_examples=300)
@given(
    st.one_of(st.sampled_from(KNOWN_COMMANDS), st.integers(0, 65535)),
    st.lists(any_param, min_size=7, max_size=7),
    st.integers(0, 255),
    st.booleans(),
)
def test_any_command_gets_exactly_one_ack_and_never_raises(
    command: int, params: list[float], confirmation: int, as_int: bool
) -> None:
    rig = Rig()
    if as_int:
        ack = rig.int_(command, params[0], params[1], params[2], params[3], z=params[6])
    else:
        ack = rig.long(command, *params, confirmation=confirmation)
    assert ack is not None
    ack = wire(ack, (1, 1))
    assert ack.command == command
    assert ack.result in (ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, M.MAV_RESULT_FAILED)
    assert len(rig.actions.calls) <= 1
