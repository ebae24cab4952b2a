from __future__ import annotations

import math
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mavlink_bridge.link import MemoryLink
from mavlink_bridge.mavlink import mavlink2 as M
from mavlink_bridge.types import Address
from plant_sitl.parameters.params import to_float32
from plant_sitl.server.mission_protocol import ALL, FENCE, MISSION, RALLY, MissionItem, MissionServer

VEHICLE = Address(1, 1)
GCS = (255, 190)


class Rig:
    """A MissionServer behind the vehicle end of a MemoryLink, and a GCS at the other end."""

    def __init__(self, server: MissionServer | None = None, gcs: tuple[int, int] = GCS) -> None:
        self.server = server if server is not None else MissionServer(VEHICLE)
        self.vehicle, self.gcs = MemoryLink.pair((1, 1), gcs)

    def send(self, msg: Any, now_s: float = 0.0) -> list[Any]:
        self.gcs.send(msg)
        for received in self.vehicle.recv_all():
            for reply in self.server.handle(received, now_s):
                self.vehicle.send(reply)
        return self.gcs.recv_all()

    def poll(self, now_s: float) -> list[Any]:
        for msg in self.server.poll(now_s):
            self.vehicle.send(msg)
        return self.gcs.recv_all()


def _item(seq: int, mission_type: int = MISSION, command: int = 16, frame: int = 6, **kw: Any) -> Any:
    fields: dict[str, Any] = dict(
        current=0,
        autocontinue=1,
        param1=0.0,
        param2=0.5,
        param3=0.0,
        param4=math.nan,
        x=473977420 + seq * 1000,
        y=85455940 - seq * 1000,
        z=10.0 + seq,
    )
    fields.update(kw)
    return M.MAVLink_mission_item_int_message(
        1,
        1,
        seq,
        frame,
        command,
        fields["current"],
        fields["autocontinue"],
        fields["param1"],
        fields["param2"],
        fields["param3"],
        fields["param4"],
        fields["x"],
        fields["y"],
        fields["z"],
        mission_type,
    )


def _upload(rig: Rig, items: list[Any], mission_type: int = MISSION, now_s: float = 0.0) -> Any:
    (reply,) = rig.send(M.MAVLink_mission_count_message(1, 1, len(items), mission_type), now_s)
    for item in items:
        assert reply.get_type() == "MISSION_REQUEST_INT" and reply.seq == item.seq, reply
        assert (reply.target_system, reply.target_component, reply.mission_type) == (*GCS, mission_type)
        (reply,) = rig.send(item, now_s)
    return reply


def _download(rig: Rig, mission_type: int = MISSION) -> list[Any]:
    (count,) = rig.send(M.MAVLink_mission_request_list_message(1, 1, mission_type))
    assert count.get_type() == "MISSION_COUNT" and count.mission_type == mission_type
    assert (count.target_system, count.target_component) == GCS
    items = []
    for seq in range(count.count):
        (item,) = rig.send(M.MAVLink_mission_request_int_message(1, 1, seq, mission_type))
        items.append(item)
    if count.count:
        assert rig.send(M.MAVLink_mission_ack_message(1, 1, M.MAV_MISSION_ACCEPTED, mission_type)) == []
    return items


def _same_item(a: Any, b: Any) -> bool:
    names = ["seq", "frame", "command", "autocontinue", "param1", "param2", "param3", "x", "y", "z", "mission_type"]
    return all(getattr(a, n) == getattr(b, n) for n in names) and (
        a.param4 == b.param4 or (math.isnan(a.param4) and math.isnan(b.param4))
    )


def test_upload_then_download_round_trip() -> None:
    rig = Rig()
    sent = [_item(i) for i in range(3)]
    ack = _upload(rig, sent)
    assert ack.get_type() == "MISSION_ACK" and ack.type == M.MAV_MISSION_ACCEPTED and ack.mission_type == MISSION
    assert not rig.server.busy and rig.server.count() == 3
    stored = rig.server.items()
    assert all(_same_item(s, m) for s, m in zip(stored, sent, strict=True))
    assert stored[1].coordinates == pytest.approx((47.397842, 8.545494, 11.0), abs=1e-9)
    back = _download(rig)
    assert [m.get_type() for m in back] == ["MISSION_ITEM_INT"] * 3
    assert all(_same_item(b, m) for b, m in zip(back, sent, strict=True))
    assert [m.current for m in back] == [1, 0, 0]
    assert not rig.server.busy and rig.server.stats.uploads == 1 and rig.server.stats.downloads == 1


def test_empty_plans_answer_count_zero_for_all_three_types() -> None:
    rig = Rig()
    for mission_type in (MISSION, FENCE, RALLY):
        (count,) = rig.send(M.MAVLink_mission_request_list_message(1, 1, mission_type))
        assert count.count == 0 and count.mission_type == mission_type
        assert not rig.server.busy


def test_fence_rally_and_mission_are_stored_separately_and_cleared() -> None:
    rig = Rig()
    changed: list[int] = []
    rig.server.on_change(changed.append)
    _upload(rig, [_item(0), _item(1)])
    fence = [_item(i, FENCE, command=5001, frame=5, param1=4.0) for i in range(4)]
    assert _upload(rig, fence, FENCE).type == M.MAV_MISSION_ACCEPTED
    assert _upload(rig, [_item(0, RALLY, command=5100)], RALLY).type == M.MAV_MISSION_ACCEPTED
    assert (rig.server.count(MISSION), rig.server.count(FENCE), rig.server.count(RALLY)) == (2, 4, 1)
    assert all(_same_item(a, b) for a, b in zip(_download(rig, FENCE), fence, strict=True))
    (ack,) = rig.send(M.MAVLink_mission_clear_all_message(1, 1, FENCE))
    assert (ack.type, ack.mission_type) == (M.MAV_MISSION_ACCEPTED, FENCE)
    assert (rig.server.count(MISSION), rig.server.count(FENCE), rig.server.count(RALLY)) == (2, 0, 1)
    (ack,) = rig.send(M.MAVLink_mission_clear_all_message(1, 1, ALL))
    assert (ack.type, ack.mission_type) == (M.MAV_MISSION_ACCEPTED, ALL)
    assert rig.server.count(MISSION) == rig.server.count(RALLY) == 0
    assert changed == [MISSION, FENCE, RALLY, FENCE, MISSION, FENCE, RALLY]


def test_count_zero_upload_clears_and_acks() -> None:
    rig = Rig()
    _upload(rig, [_item(0)])
    (ack,) = rig.send(M.MAVLink_mission_count_message(1, 1, 0, MISSION))
    assert ack.type == M.MAV_MISSION_ACCEPTED and rig.server.count() == 0 and not rig.server.busy


def test_lost_messages_are_requested_again_every_250_ms() -> None:
    rig = Rig()
    (req,) = rig.send(M.MAVLink_mission_count_message(1, 1, 2, MISSION), now_s=10.0)
    assert req.seq == 0
    assert rig.poll(10.1) == []  # the GCS's item is "lost": nothing yet
    (again,) = rig.poll(10.25)
    assert again.get_type() == "MISSION_REQUEST_INT" and again.seq == 0
    assert rig.poll(10.3) == []
    (req,) = rig.send(_item(0), now_s=10.4)
    assert req.seq == 1
    (again,) = rig.poll(10.65)  # our request for 1 was "lost"
    assert again.seq == 1
    (ack,) = rig.send(_item(1), now_s=10.7)
    assert ack.type == M.MAV_MISSION_ACCEPTED and rig.server.stats.retries == 2
    assert rig.poll(20.0) == []


def test_silent_upload_is_cancelled_after_5_s_and_keeps_the_old_mission() -> None:
    rig = Rig()
    _upload(rig, [_item(0)])
    rig.send(M.MAVLink_mission_count_message(1, 1, 3, MISSION), now_s=100.0)
    rig.send(_item(0, z=99.0), now_s=100.5)
    retries = [m for t in (100.75, 101.0, 103.0, 105.5) for m in rig.poll(t)]
    assert retries and all(m.get_type() == "MISSION_REQUEST_INT" and m.seq == 1 for m in retries)
    (cancel,) = rig.poll(105.51)
    assert cancel.get_type() == "MISSION_ACK" and cancel.type == M.MAV_MISSION_OPERATION_CANCELLED
    assert not rig.server.busy and rig.server.count() == 1 and rig.server.items()[0].z == 10.0
    assert rig.server.stats.timeouts == 1


def test_silent_download_is_cancelled_after_5_s() -> None:
    rig = Rig()
    _upload(rig, [_item(0), _item(1)])
    rig.send(M.MAVLink_mission_request_list_message(1, 1, MISSION), now_s=1.0)
    assert rig.server.busy and rig.poll(5.9) == []
    assert rig.poll(6.01) == [] and not rig.server.busy  # PX4 goes idle without a MISSION_ACK


def test_download_the_gcs_did_not_ack_ends_without_a_stray_mission_ack() -> None:
    rig = Rig()
    _upload(rig, [_item(0), _item(1)])
    rig.send(M.MAVLink_mission_request_list_message(1, 1, MISSION), now_s=1.0)
    for seq in (0, 1):
        (item,) = rig.send(M.MAVLink_mission_request_int_message(1, 1, seq, MISSION), now_s=1.1)
        assert item.seq == seq
    sent = [m for t in (2.0, 4.0, 6.2, 8.0, 12.0) for m in rig.poll(t)]  # no ACK from the GCS
    assert sent == [] and not rig.server.busy


def test_out_of_order_items_make_the_server_ask_for_the_expected_one() -> None:
    rig = Rig()
    sent = [_item(i) for i in range(3)]
    rig.send(M.MAVLink_mission_count_message(1, 1, 3, MISSION))
    (req,) = rig.send(sent[1])
    assert req.seq == 0
    (req,) = rig.send(sent[0])
    assert req.seq == 1
    (req,) = rig.send(sent[0])  # a duplicate
    assert req.seq == 1
    rig.send(sent[1])
    (ack,) = rig.send(sent[2])
    assert ack.type == M.MAV_MISSION_ACCEPTED
    assert [i.seq for i in rig.server.items()] == [0, 1, 2]


def test_item_beyond_count_is_invalid_sequence() -> None:
    rig = Rig()
    rig.send(M.MAVLink_mission_count_message(1, 1, 2, MISSION))
    (ack,) = rig.send(_item(5))
    assert ack.type == M.MAV_MISSION_INVALID_SEQUENCE and not rig.server.busy and rig.server.count() == 0


def test_too_many_items_and_unknown_types_are_refused() -> None:
    rig = Rig(MissionServer(VEHICLE, capacity={MISSION: 2, FENCE: 1, RALLY: 1}))
    (ack,) = rig.send(M.MAVLink_mission_count_message(1, 1, 3, MISSION))
    assert ack.type == M.MAV_MISSION_NO_SPACE and not rig.server.busy
    (ack,) = rig.send(M.MAVLink_mission_count_message(1, 1, 1, 7))
    assert ack.type == M.MAV_MISSION_UNSUPPORTED
    (ack,) = rig.send(M.MAVLink_mission_request_list_message(1, 1, ALL))
    assert ack.type == M.MAV_MISSION_UNSUPPORTED


def test_legacy_float_items_are_accepted_and_answered_in_kind() -> None:
    rig = Rig()
    rig.send(M.MAVLink_mission_count_message(1, 1, 2, MISSION))
    legacy = [
        M.MAVLink_mission_item_message(1, 1, s, 3, 16, 0, 1, 0, 0, 0, 0, 47.3977 + s, 8.5456, 5.0, 0) for s in range(2)
    ]
    (req,) = rig.send(legacy[0])
    assert req.get_type() == "MISSION_REQUEST" and req.seq == 1  # PX4 drops out of INT mode
    (ack,) = rig.send(legacy[1])
    assert ack.type == M.MAV_MISSION_ACCEPTED
    stored = rig.server.items()
    assert stored[1].x == round(to_float32(48.3977) * 1e7)  # the float32 on the wire, scaled
    assert stored[1].coordinates[0] == pytest.approx(48.3977, abs=1e-5)
    rig.send(M.MAVLink_mission_request_list_message(1, 1, MISSION))
    (item,) = rig.send(M.MAVLink_mission_request_message(1, 1, 1, MISSION))
    assert item.get_type() == "MISSION_ITEM" and item.x == pytest.approx(48.3977, abs=1e-5) and item.frame == 3
    (item,) = rig.send(M.MAVLink_mission_request_int_message(1, 1, 0, MISSION))
    assert item.get_type() == "MISSION_ITEM_INT" and item.x == stored[0].x


def test_messages_for_others_are_ignored_and_missionplanner_is_accepted() -> None:
    rig = Rig()
    for target in ((2, 1), (0, 1), (1, 7)):
        assert rig.send(M.MAVLink_mission_count_message(target[0], target[1], 1, MISSION)) == []
    assert rig.server.stats.not_for_us == 3 and not rig.server.busy
    (req,) = rig.send(M.MAVLink_mission_count_message(1, M.MAV_COMP_ID_MISSIONPLANNER, 1, MISSION))
    assert req.seq == 0


def test_a_second_gcs_cannot_disturb_a_running_upload() -> None:
    rig = Rig()
    other = Rig(rig.server, gcs=(245, 190))
    rig.send(M.MAVLink_mission_count_message(1, 1, 2, MISSION))
    (ack,) = other.send(M.MAVLink_mission_count_message(1, 1, 1, MISSION))
    assert ack.type == M.MAV_MISSION_ERROR and (ack.target_system, ack.target_component) == (245, 190)
    assert other.send(M.MAVLink_mission_request_list_message(1, 1, MISSION)) == []
    assert other.send(M.MAVLink_mission_clear_all_message(1, 1, MISSION)) == []
    assert other.send(_item(0)) == []
    rig.send(_item(0))
    (ack,) = rig.send(_item(1))
    assert ack.type == M.MAV_MISSION_ACCEPTED and rig.server.count() == 2


def test_final_item_repeated_after_lost_ack_is_acked_again() -> None:
    rig = Rig()
    _upload(rig, [_item(0), _item(1)])
    (ack,) = rig.send(_item(1))
    assert ack.type == M.MAV_MISSION_ACCEPTED and rig.server.count() == 2
    (err,) = rig.send(_item(0))
    assert err.type == M.MAV_MISSION_ERROR


def test_gcs_ack_cancels_or_switches_form() -> None:
    rig = Rig()
    rig.send(M.MAVLink_mission_count_message(1, 1, 2, MISSION))
    (req,) = rig.send(M.MAVLink_mission_ack_message(1, 1, M.MAV_MISSION_UNSUPPORTED, MISSION))
    assert req.get_type() == "MISSION_REQUEST" and req.seq == 0
    assert rig.send(M.MAVLink_mission_ack_message(1, 1, M.MAV_MISSION_OPERATION_CANCELLED, MISSION)) == []
    assert not rig.server.busy and rig.server.count() == 0


def test_download_request_beyond_count_aborts() -> None:
    rig = Rig()
    _upload(rig, [_item(0)])
    rig.send(M.MAVLink_mission_request_list_message(1, 1, MISSION))
    (ack,) = rig.send(M.MAVLink_mission_request_int_message(1, 1, 4, MISSION))
    assert ack.type == M.MAV_MISSION_INVALID_SEQUENCE and not rig.server.busy


def test_invalid_items_are_refused() -> None:
    def no_loiter(item: MissionItem) -> int | None:
        return M.MAV_MISSION_UNSUPPORTED if item.command == 17 else None

    cases = [
        (_item(0, command=5001), M.MAV_MISSION_ERROR, MISSION),  # fence vertex inside a mission
        (_item(0, FENCE, command=5001, param1=2.0), M.MAV_MISSION_ERROR, FENCE),  # polygon with 2 vertices
        (_item(0, frame=99), M.MAV_MISSION_UNSUPPORTED_FRAME, MISSION),
        (_item(0, command=17), M.MAV_MISSION_UNSUPPORTED, MISSION),
    ]
    for item, result, mission_type in cases:
        rig = Rig(MissionServer(VEHICLE, validator=no_loiter))
        rig.send(M.MAVLink_mission_count_message(1, 1, 1, mission_type))
        (ack,) = rig.send(item)
        assert ack.type == result and not rig.server.busy and rig.server.count(mission_type) == 0


def test_current_item_messages_and_commands() -> None:
    rig = Rig()
    _upload(rig, [_item(0), _item(1, current=1), _item(2)])
    assert rig.server.current_seq == 1
    msg = rig.server.mission_current_message()
    assert (msg.seq, msg.total) == (1, 3)
    moved, reached = rig.server.set_current(2), rig.server.item_reached(1)
    assert moved is not None and moved.seq == 2 and rig.server.current_seq == 2
    assert rig.server.set_current(3) is None and rig.server.current_seq == 2
    assert reached is not None and reached.seq == 1 and rig.server.item_reached(3) is None
    result = rig.server.do_set_mission_current(0.0)
    assert result.result == M.MAV_RESULT_ACCEPTED and result.messages[0].seq == 0 and not result.reset
    assert rig.server.do_set_mission_current(7.0).result == M.MAV_RESULT_DENIED
    assert rig.server.do_set_mission_current(1.5).result == M.MAV_RESULT_DENIED
    keep = rig.server.do_set_mission_current(math.nan, 1.0)
    assert keep.result == M.MAV_RESULT_ACCEPTED and keep.reset and rig.server.current_seq == 0
    (current,) = rig.send(M.MAVLink_mission_set_current_message(1, 1, 2))
    assert current.get_type() == "MISSION_CURRENT" and current.seq == 2
    assert rig.send(M.MAVLink_mission_set_current_message(1, 1, 9)) == []
    assert MissionServer(VEHICLE).mission_current_message().total == 65535


def test_load_from_configuration() -> None:
    server = MissionServer(VEHICLE)
    items = [MissionItem(i, 1, 16, 0, 1, 0.0, 0.0, 0.0, math.nan, 10_000 * i, 0, -2.0) for i in range(3)]
    server.load(items)
    assert server.items() == tuple(items) and server.items()[2].coordinates == (2.0, 0.0, -2.0)
    with pytest.raises(ValueError, match="item 1"):
        server.load([items[0], items[2]])
    with pytest.raises(ValueError, match="mission type"):
        server.load(items, mission_type=9)


class _Junk:
    def __init__(self, msg_id: int, fields: dict[str, Any]) -> None:
        self._id = msg_id
        self.__dict__.update(fields)

    def get_msgId(self) -> int:
        return self._id

    def get_srcSystem(self) -> Any:
        return self.__dict__.get("src", 255)

    def get_srcComponent(self) -> Any:
        return 190


_ANY = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2**40), max_value=2**40),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=5),
)
_FIELDS = [
    "target_system",
    "target_component",
    "count",
    "mission_type",
    "seq",
    "frame",
    "command",
    "current",
    "autocontinue",
    "param1",
    "param2",
    "param3",
    "param4",
    "x",
    "y",
    "z",
    "type",
    "src",
]
_IDS = [39, 40, 41, 43, 44, 45, 47, 51, 73, 0]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.sampled_from(_IDS), st.dictionaries(st.sampled_from(_FIELDS), _ANY), _ANY), max_size=8))
def test_garbage_never_raises(script: list[tuple[int, dict[str, Any], Any]]) -> None:
    server = MissionServer(VEHICLE)
    for msg_id, fields, now in script:
        fields.setdefault("target_system", 1)
        fields.setdefault("target_component", 1)
        assert isinstance(server.handle(_Junk(msg_id, fields), now), list)
        assert isinstance(server.poll(now), list)
        assert server.do_set_mission_current(now, now).result in (M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED)
    for mission_type in (MISSION, FENCE, RALLY):
        assert [i.seq for i in server.items(mission_type)] == list(range(server.count(mission_type)))


_WIRE = st.one_of(
    st.builds(M.MAVLink_mission_count_message, st.just(1), st.just(1), st.integers(0, 6), st.integers(0, 3)),
    st.builds(M.MAVLink_mission_request_list_message, st.just(1), st.just(1), st.sampled_from([0, 1, 2, 255])),
    st.builds(M.MAVLink_mission_request_int_message, st.just(1), st.just(1), st.integers(0, 6), st.integers(0, 2)),
    st.builds(M.MAVLink_mission_ack_message, st.just(1), st.just(1), st.integers(0, 15), st.integers(0, 2)),
    st.builds(M.MAVLink_mission_clear_all_message, st.just(1), st.just(1), st.sampled_from([0, 1, 2, 255, 9])),
    st.builds(
        M.MAVLink_mission_item_int_message,
        st.just(1),
        st.just(1),
        st.integers(0, 6),
        st.integers(0, 30),
        st.integers(0, 65535),
        st.integers(0, 1),
        st.integers(0, 1),
        *[st.floats(width=32)] * 4,
        st.integers(-(2**31), 2**31 - 1),
        st.integers(-(2**31), 2**31 - 1),
        st.floats(width=32),
        st.integers(0, 2),
    ),
    st.builds(
        M.MAVLink_mission_item_message,
        st.just(1),
        st.just(1),
        st.integers(0, 6),
        st.integers(0, 12),
        st.integers(0, 65535),
        st.integers(0, 1),
        st.integers(0, 1),
        *[st.floats(width=32)] * 7,
        st.integers(0, 2),
    ),
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(_WIRE, st.floats(min_value=0, max_value=20)), max_size=12))
def test_random_wire_sequences_keep_plans_consistent(script: list[tuple[Any, float]]) -> None:
    rig = Rig()
    now = 0.0
    for msg, dt in script:
        now += dt
        rig.send(msg, now)
        rig.poll(now)
    for mission_type in (MISSION, FENCE, RALLY):
        items = rig.server.items(mission_type)
        assert [i.seq for i in items] == list(range(len(items)))
        assert all(i.mission_type == mission_type for i in items)
