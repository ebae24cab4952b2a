from __future__ import annotations

import math
import struct
from typing import Any

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mavlink_bridge.link import MemoryLink
from mavlink_bridge.mavlink import mavlink2
from mavlink_bridge.types import Address
from plant_sitl.parameters.param_defaults import default_table
from plant_sitl.parameters.params import ParameterTable, ParamSpec, ParamType
from plant_sitl.server.param_protocol import (
    HASH_CHECK_INDEX,
    HASH_CHECK_NAME,
    ParamServer,
    decode_param_id,
    decode_param_value,
    encode_param_value,
)

VEHICLE = Address(1, 1)


class Rig:
    """A ParamServer behind the vehicle end of a MemoryLink, and a GCS at the other end."""

    def __init__(self, table: ParameterTable | None = None) -> None:
        self.table = table if table is not None else default_table()
        self.server = ParamServer(self.table, VEHICLE)
        self.vehicle, self.gcs = MemoryLink.pair((1, 1), (255, 190))

    def send(self, msg: Any) -> list[Any]:
        self.gcs.send(msg)
        for received in self.vehicle.recv_all():
            for reply in self.server.handle(received):
                self.vehicle.send(reply)
        return self.gcs.recv_all()

    def drain_dump(self, per_tick: int = 7) -> list[Any]:
        ticks = 0
        while self.server.dump_active and ticks < 10_000:
            for msg in self.server.poll(per_tick):
                self.vehicle.send(msg)
            ticks += 1
        return self.gcs.recv_all()

    def set_msg(self, name: str, value: float | int, param_type: int, target: tuple[int, int] = (1, 1)) -> Any:
        raw = encode_param_value(ParamType(param_type), value) if param_type in (6, 9) else float(value)
        return mavlink2.MAVLink_param_set_message(target[0], target[1], name.encode(), raw, param_type)


def _read_msg(name: str = "", index: int = -1, target: tuple[int, int] = (1, 1)) -> Any:
    return mavlink2.MAVLink_param_request_read_message(target[0], target[1], name.encode(), index)


def _value_of(msg: Any) -> float | int:
    return decode_param_value(ParamType(msg.param_type), msg.param_value)


def test_list_dump_sends_hash_first_then_every_parameter_in_index_order() -> None:
    rig = Rig()
    assert rig.send(mavlink2.MAVLink_param_request_list_message(1, 1)) == []
    assert rig.server.dump_active
    received = rig.drain_dump()
    n = len(rig.table)
    assert len(received) == n + 1
    first = received[0]
    assert first.param_id == HASH_CHECK_NAME and first.param_index == HASH_CHECK_INDEX
    assert first.param_type == mavlink2.MAV_PARAM_TYPE_UINT32 and first.param_count == n
    assert struct.unpack("<I", struct.pack("<f", first.param_value))[0] == rig.table.hash_check()
    for index, (msg, name) in enumerate(zip(received[1:], rig.table.names(), strict=True)):
        spec = rig.table.spec(name)
        assert (msg.param_id, msg.param_index, msg.param_count, msg.param_type) == (name, index, n, int(spec.type))
        value = _value_of(msg)
        assert value == rig.table.get(name) and type(value) is type(rig.table.get(name))
    assert rig.server.stats.sent == n + 1


def test_int32_values_travel_bytewise() -> None:
    rig = Rig()
    (reply,) = rig.send(_read_msg("SYS_AUTOSTART"))
    assert reply.param_type == 6 and reply.param_value != 10040.0
    assert struct.unpack("<i", struct.pack("<f", reply.param_value))[0] == 10040


def test_second_list_request_restarts_the_dump() -> None:
    rig = Rig()
    rig.send(mavlink2.MAVLink_param_request_list_message(1, 0))
    for msg in rig.server.poll(10):
        rig.vehicle.send(msg)
    rig.gcs.recv_all()
    rig.send(mavlink2.MAVLink_param_request_list_message(1, 1))
    received = rig.drain_dump(per_tick=3)
    assert received[0].param_id == HASH_CHECK_NAME and len(received) == len(rig.table) + 1


def test_list_request_needs_our_system_and_component_or_zero() -> None:
    for target in ((0, 0), (2, 1), (1, 5)):
        rig = Rig()
        rig.send(mavlink2.MAVLink_param_request_list_message(*target))
        assert not rig.server.dump_active and rig.server.poll(10) == []
        assert rig.server.stats.not_for_us == 1


def test_read_by_name_index_and_hash() -> None:
    rig = Rig()
    (by_name,) = rig.send(_read_msg("MIS_TAKEOFF_ALT"))
    assert by_name.param_id == "MIS_TAKEOFF_ALT" and by_name.param_value == 2.5 and by_name.param_type == 9
    assert by_name.param_index == rig.table.index_of("MIS_TAKEOFF_ALT")
    (by_index,) = rig.send(_read_msg("IGNORED", index=3))
    assert by_index.param_id == rig.table.names()[3] and by_index.param_index == 3
    (hash_msg,) = rig.send(_read_msg(HASH_CHECK_NAME))
    assert hash_msg.param_index == HASH_CHECK_INDEX
    assert rig.send(_read_msg("NO_SUCH_PARAM")) == []
    assert rig.send(_read_msg(index=len(rig.table))) == []
    assert rig.send(_read_msg("MIS_TAKEOFF_ALT", target=(0, 1))) == []
    assert rig.server.stats.unknown == 2 and rig.server.stats.not_for_us == 1


def test_sixteen_character_names_read_and_set() -> None:
    rig = Rig()
    name = "MC_PITCHRATE_MAX"
    assert len(name) == 16
    (reply,) = rig.send(_read_msg(name))
    assert reply.param_id == name and reply.param_value == 220.0
    (echo,) = rig.send(rig.set_msg(name, 180.0, 9))
    assert echo.param_id == name and echo.param_value == 180.0 and rig.table.get(name) == 180.0


def test_set_is_applied_and_echoed_with_the_new_value() -> None:
    rig = Rig()
    (echo,) = rig.send(rig.set_msg("MIS_TAKEOFF_ALT", 10.0, 9))
    assert (echo.param_id, echo.param_type, echo.param_value) == ("MIS_TAKEOFF_ALT", 9, 10.0)
    assert rig.table.get("MIS_TAKEOFF_ALT") == 10.0
    (echo,) = rig.send(rig.set_msg("NAV_RCL_ACT", 3, 6, target=(1, 0)))
    assert echo.param_type == 6 and _value_of(echo) == 3 and rig.table.get("NAV_RCL_ACT") == 3
    rig.table.set("SIM_MOT_FAIL_IDX", 2)
    (echo,) = rig.send(rig.set_msg("SIM_MOT_FAIL_IDX", -1, 6))
    assert _value_of(echo) == -1 and rig.table.get("SIM_MOT_FAIL_IDX") == -1
    assert rig.server.stats.sets_accepted == 3


def test_refused_sets_echo_the_current_value_and_record_why() -> None:
    rig = Rig()
    cases = [
        (rig.set_msg("NAV_RCL_ACT", 3.0, 9), "type_mismatch"),  # INT32 parameter sent as REAL32
        (rig.set_msg("MIS_TAKEOFF_ALT", 3, 6), "type_mismatch"),
        (rig.set_msg("MIS_TAKEOFF_ALT", 2.0, 4), "type_mismatch"),  # INT16
        (rig.set_msg("MPC_XY_P", 5.0, 9), "refused"),  # out of range
        (rig.set_msg("NAV_RCL_ACT", 4, 6), "refused"),  # not an allowed enum value
        (rig.set_msg("MIS_TAKEOFF_ALT", math.nan, 9), "bad_value"),
        (rig.set_msg("MIS_TAKEOFF_ALT", math.inf, 9), "bad_value"),
    ]
    for msg, category in cases:
        name = msg.param_id
        before = rig.table.get(name)
        (echo,) = rig.send(msg)
        assert echo.param_id == name and echo.param_type == int(rig.table.spec(name).type)
        assert _value_of(echo) == before == rig.table.get(name)
        assert rig.server.stats.refusals.get(category, 0) >= 1, category
        assert rig.server.last_refusal is not None and name in rig.server.last_refusal
    assert rig.server.stats.sets_refused == len(cases) and rig.server.stats.sets_accepted == 0


def test_sets_that_get_no_echo() -> None:
    rig = Rig()
    before = rig.table.items()
    assert rig.send(rig.set_msg("NO_SUCH_PARAM", 1.0, 9)) == []
    for target in ((0, 1), (2, 1), (1, 190), (0, 0)):
        assert rig.send(rig.set_msg("MIS_TAKEOFF_ALT", 9.0, 9, target=target)) == []
    assert rig.table.items() == before
    assert rig.server.stats.unknown == 1 and rig.server.stats.not_for_us == 4


def test_setting_hash_check_stops_a_dump() -> None:
    rig = Rig()
    rig.send(mavlink2.MAVLink_param_request_list_message(1, 1))
    assert rig.send(rig.set_msg(HASH_CHECK_NAME, 0.0, 9)) == []
    assert not rig.server.dump_active and rig.server.stats.refusals == {"read_only": 1}


def test_vehicle_veto_is_a_refused_set() -> None:
    rig = Rig()

    def veto(_name: str, _value: object) -> None:
        raise ValueError("not while flying")

    rig.table.on_change("MPC_XY_P", veto)
    before = rig.table.get("MPC_XY_P")
    (echo,) = rig.send(rig.set_msg("MPC_XY_P", 1.5, 9))
    assert echo.param_value == before == rig.table.get("MPC_XY_P")
    assert rig.server.last_refusal is not None and "not while flying" in rig.server.last_refusal


_DEFAULTS = default_table()
_REAL32 = [n for n in _DEFAULTS.names() if _DEFAULTS.spec(n).type is ParamType.REAL32]


@settings(max_examples=150, deadline=None)
@given(st.data())
def test_any_in_range_float_round_trips_exactly_for_real32(data: st.DataObject) -> None:
    rig = Rig()
    name = data.draw(st.sampled_from(_REAL32))
    spec = rig.table.spec(name)
    value = data.draw(st.floats(min_value=float(spec.min), max_value=float(spec.max), width=32))
    (echo,) = rig.send(rig.set_msg(name, value, 9))
    assert echo.param_value == value and rig.table.get(name) == value
    (read,) = rig.send(_read_msg(name))
    assert read.param_value == value


_WIDE = ParamSpec("WIDE_INT", ParamType.INT32, 0, -4_194_304, 2_139_095_040, "", "every int that survives bytewise")


@settings(max_examples=200, deadline=None)
@given(st.integers(min_value=-4_194_304, max_value=2_139_095_040))
def test_any_in_range_int_round_trips_exactly_for_int32(value: int) -> None:
    rig = Rig(ParameterTable([_WIDE]))
    (echo,) = rig.send(rig.set_msg("WIDE_INT", value, 6))
    assert echo.param_type == 6 and _value_of(echo) == value and rig.table.get("WIDE_INT") == value


def test_int32_round_trip_at_nan_patterned_edges() -> None:
    rig = Rig(ParameterTable([_WIDE]))
    for value in (-1, -4_194_304, 2_139_095_040, 2_139_095_039, 0, 1):
        (echo,) = rig.send(rig.set_msg("WIDE_INT", value, 6))
        assert _value_of(echo) == value


def test_decode_param_id_is_robust() -> None:
    assert decode_param_id("ABC") == "ABC"
    assert decode_param_id(b"ABC\x00junk") == "ABC"
    assert decode_param_id(b"ABCDEFGHIJKLMNOP") == "ABCDEFGHIJKLMNOP"
    assert decode_param_id("") is None and decode_param_id(None) is None and decode_param_id(12) is None
    assert decode_param_id("X" * 17) is None


class _Junk:
    """A message-like object with arbitrary attribute values."""

    def __init__(self, msg_id: int, fields: dict[str, Any]) -> None:
        self._id = msg_id
        self.__dict__.update(fields)

    def get_msgId(self) -> int:
        return self._id


_ANY = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=20),
    st.binary(max_size=20),
    st.lists(st.integers(), max_size=3),
)
_FIELDS = ["target_system", "target_component", "param_id", "param_value", "param_type", "param_index"]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.sampled_from([20, 21, 23, 0, 22]),
    st.dictionaries(st.sampled_from(_FIELDS), _ANY),
    st.sampled_from([1, 0]),
    st.one_of(st.integers(), st.none(), st.floats(), st.text()),
)
def test_garbage_never_raises(msg_id: int, fields: dict[str, Any], own_target: int, budget: Any) -> None:
    server = ParamServer(default_table(), VEHICLE)
    if own_target:
        fields.setdefault("target_system", 1)
        fields.setdefault("target_component", 1)
    replies = server.handle(_Junk(msg_id, fields))
    assert isinstance(replies, list)
    assert isinstance(server.poll(budget), list)
    assert server.handle(object()) == [] and server.handle(None) == []


@settings(max_examples=200, deadline=None)
@given(
    st.binary(min_size=0, max_size=16),
    st.floats(width=32, allow_nan=True, allow_infinity=True),
    st.integers(min_value=0, max_value=255),
    st.integers(min_value=0, max_value=3),
    st.integers(min_value=0, max_value=3),
)
def test_random_wire_sets_never_raise_and_keep_values_valid(
    name: bytes, raw: float, param_type: int, system: int, component: int
) -> None:
    rig = Rig()
    replies = rig.send(mavlink2.MAVLink_param_set_message(system, component, name, raw, param_type))
    assert len(replies) <= 1
    for spec_name, value in rig.table.items():
        assert rig.table.spec(spec_name).check(value) == value
