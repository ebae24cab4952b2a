from __future__ import annotations

import math
import struct

import pytest
from fake_px4 import FakeClock, FakePx4, make_pair
from hypothesis import given
from hypothesis import strategies as st

from mavlink_bridge.errors import ParameterError
from mavlink_bridge.params_client import ParamClient, ParamFailure, ParamType, PendingParam, decode_value, encode_value
from mavlink_bridge.types import Address

DT = 1 / 64  # exact in binary, so fake-time deadlines land on steps


class Rig:
    def __init__(self) -> None:
        self.clock = FakeClock(10.0)
        ours, theirs = make_pair()
        self.link = ours
        self.vehicle = FakePx4(theirs, self.clock)
        self.vehicle.heartbeat_period_s = None
        self.client = ParamClient(ours, Address(1, 1))

    def until_done(self, pending: PendingParam, limit_s: float = 10.0) -> None:
        end = self.clock() + limit_s
        while not pending.done and self.clock() < end:
            self.vehicle.step()
            for msg in self.link.recv_all():
                self.client.handle(msg, self.clock())
            self.client.poll(self.clock())
            self.clock.advance(DT)


def test_get_real32_by_name() -> None:
    rig = Rig()
    pending = rig.client.get("MIS_TAKEOFF_ALT", now_s=rig.clock())
    rig.until_done(pending)
    assert pending.ok and pending.value == 2.5 and pending.param_type is ParamType.REAL32
    (req,) = rig.vehicle.of_type("PARAM_REQUEST_READ")
    assert (req.param_index, req.param_id, req.target_system, req.target_component) == (-1, "MIS_TAKEOFF_ALT", 1, 1)
    cached = rig.client.cached("MIS_TAKEOFF_ALT")
    assert cached is not None and cached.value == 2.5 and cached.count == 3


def test_get_int32_is_decoded_bytewise() -> None:
    rig = Rig()
    pending = rig.client.get("SYS_AUTOSTART", now_s=rig.clock())
    rig.until_done(pending)
    assert pending.ok and pending.value == 10040 and isinstance(pending.value, int)
    assert pending.param_type is ParamType.INT32


def test_set_int32_sends_bytewise_and_succeeds_on_equal_echo() -> None:
    rig = Rig()
    pending = rig.client.set("COM_OBL_RC_ACT", 4, now_s=rig.clock())
    rig.until_done(pending)
    assert pending.ok and pending.value == 4
    (msg,) = rig.vehicle.of_type("PARAM_SET")
    assert msg.param_type == ParamType.INT32
    assert struct.pack("<f", msg.param_value) == struct.pack("<i", 4)  # bytes, not a C cast to 4.0
    assert rig.vehicle.params["COM_OBL_RC_ACT"] == (4, ParamType.INT32)


def test_set_real32() -> None:
    rig = Rig()
    pending = rig.client.set("MIS_TAKEOFF_ALT", 3.3, now_s=rig.clock())
    rig.until_done(pending)
    assert pending.ok and pending.value == pytest.approx(3.3, abs=1e-6)  # float32 on the wire


def test_set_with_wrong_type_fails_with_wrong_type() -> None:
    rig = Rig()
    pending = rig.client.set("COM_OBL_RC_ACT", 4.0, now_s=rig.clock())  # a float for an INT32 param
    rig.until_done(pending)
    assert pending.done and not pending.ok and pending.error is ParamFailure.WRONG_TYPE
    assert pending.param_type is ParamType.INT32 and pending.value == 0
    assert rig.vehicle.params["COM_OBL_RC_ACT"] == (0, ParamType.INT32)
    assert "wrong_type" in pending.describe()


def test_get_with_expected_type_mismatch() -> None:
    rig = Rig()
    pending = rig.client.get("MIS_TAKEOFF_ALT", param_type=ParamType.INT32, now_s=rig.clock())
    rig.until_done(pending)
    assert pending.error is ParamFailure.WRONG_TYPE and pending.value == 2.5


def test_unknown_parameter_times_out_after_retries() -> None:
    rig = Rig()
    pending = rig.client.get("NO_SUCH_PARAM", now_s=rig.clock(), timeout_s=0.5, retries=3)
    t0 = rig.clock()
    rig.until_done(pending)
    assert pending.timed_out and pending.attempts == 4 and pending.value is None
    assert len(rig.vehicle.of_type("PARAM_REQUEST_READ")) == 4
    assert rig.clock() - t0 == pytest.approx(2.0, abs=DT)


def test_clamped_echo_ends_as_value_mismatch() -> None:
    rig = Rig()
    rig.vehicle.param_clamp["MIS_TAKEOFF_ALT"] = 1.0
    pending = rig.client.set("MIS_TAKEOFF_ALT", 300.0, now_s=rig.clock())
    rig.until_done(pending)
    assert pending.error is ParamFailure.VALUE_MISMATCH and pending.value == 1.0 and pending.attempts == 4


def test_int_with_signalling_nan_bit_pattern_survives() -> None:
    rig = Rig()
    weird = 0x7F800001  # as a float32 this is a signalling NaN; Python floats would quiet it
    rig.vehicle.params["WEIRD_INT"] = (0, ParamType.INT32)
    pending = rig.client.set("WEIRD_INT", weird, now_s=rig.clock())
    rig.until_done(pending)
    assert pending.ok and pending.value == weird and rig.vehicle.params["WEIRD_INT"][0] == weird


def test_same_name_requests_are_queued() -> None:
    rig = Rig()
    first = rig.client.set("COM_OBL_RC_ACT", 1, now_s=rig.clock())
    second = rig.client.set("COM_OBL_RC_ACT", 2, now_s=rig.clock())
    rig.until_done(second)
    assert first.ok and second.ok and first.value == 1 and second.value == 2
    assert rig.vehicle.params["COM_OBL_RC_ACT"][0] == 2


def test_hash_check_and_foreign_values_are_ignored() -> None:
    rig = Rig()
    from mavlink_bridge.mavlink import mavlink2

    rig.vehicle.send(mavlink2.MAVLink_param_value_message(b"_HASH_CHECK", 1.0, 5, 3, 65535))
    rig.vehicle.step()
    for msg in rig.link.recv_all():
        assert not rig.client.handle(msg, rig.clock())
    assert rig.client.cache == {}


def test_invalid_names_and_values_raise_at_call_time() -> None:
    rig = Rig()
    with pytest.raises(ParameterError, match=r"1\.\.16 ASCII"):
        rig.client.get("THIS_NAME_IS_TOO_LONG")
    with pytest.raises(ParameterError, match="does not fit"):
        rig.client.set("COM_OBL_RC_ACT", 2**31)
    with pytest.raises(ParameterError, match="does not fit"):
        rig.client.set("COM_OBL_RC_ACT", 1.5, param_type=ParamType.INT32)
    assert rig.client.sent == 0


@given(st.integers(min_value=-(2**31), max_value=2**31 - 1))
def test_int32_bytewise_round_trip(value: int) -> None:
    raw = encode_value(value, ParamType.INT32)
    assert raw == struct.pack("<i", value) and decode_value(raw, ParamType.INT32) == value


@given(st.floats(width=32, allow_nan=False))
def test_real32_round_trip(value: float) -> None:
    assert decode_value(encode_value(value, ParamType.REAL32), ParamType.REAL32) == value


@pytest.mark.parametrize(
    ("ptype", "value"),
    [(ParamType.UINT8, 255), (ParamType.INT8, -128), (ParamType.UINT16, 65535), (ParamType.INT16, -2),
     (ParamType.UINT32, 2**32 - 1)],
)  # fmt: skip
def test_small_int_types_use_the_low_bytes(ptype: ParamType, value: int) -> None:
    raw = encode_value(value, ptype)
    assert len(raw) == 4 and decode_value(raw, ptype) == value
    assert not math.isnan(struct.unpack("<f", raw)[0]) or ptype is ParamType.UINT32
