from __future__ import annotations

import math
import re
import struct
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import plant_sitl
from mavlink_bridge.mavlink import mavlink2
from plant_sitl.onboard.inner_loops.registry import INNER_LOOPS
from plant_sitl.parameters.group import ParamGroup
from plant_sitl.parameters.param_defaults import default_px4_parameters, default_table
from plant_sitl.parameters.params import (
    SNAN_INT32_RANGES,
    ParamError,
    ParameterTable,
    ParamSpec,
    ParamType,
    to_float32,
)
from plant_sitl.parameters.px4_groups import PX4_GROUPS


def _table() -> ParameterTable:
    return ParameterTable(
        [
            ParamSpec("ZED_GAIN", ParamType.REAL32, 0.5, 0.0, 2.0, "", "a gain"),
            ParamSpec("ALPHA_MODE", ParamType.INT32, 1, 0, 3, "", "a mode", ((0, "Off"), (1, "Slow"), (3, "Fast"))),
            ParamSpec("MID_COUNT", ParamType.INT32, 5, -10, 100, "", "a count"),
        ]
    )


def _reference_crc32_part(data: bytes, crc: int) -> int:
    # Bitwise reflected CRC-32 (poly 0xEDB88320) without inversion, as PX4's crc32part.
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0xEDB88320 if crc & 1 else crc >> 1
    return crc


def test_param_types_are_the_mavlink_values() -> None:
    assert ParamType.INT32 == mavlink2.MAV_PARAM_TYPE_INT32 == 6
    assert ParamType.REAL32 == mavlink2.MAV_PARAM_TYPE_REAL32 == 9


def test_table_is_sorted_by_name_and_indexed_by_position() -> None:
    table = _table()
    assert table.names() == ("ALPHA_MODE", "MID_COUNT", "ZED_GAIN")
    assert [table.index_of(n) for n in table.names()] == [0, 1, 2]
    assert table.spec(2).name == "ZED_GAIN" and table.spec("ZED_GAIN").name == "ZED_GAIN"
    assert len(table) == 3 and "MID_COUNT" in table and "NOPE" not in table and 3 not in table
    assert table.value_at(1) == 5


def test_values_are_stored_as_float32_and_int() -> None:
    table = _table()
    assert table.set("ZED_GAIN", 0.95) == to_float32(0.95) != 0.95
    assert table.get("ZED_GAIN") == struct.unpack("<f", struct.pack("<f", 0.95))[0]
    assert isinstance(table.get("MID_COUNT"), int)


def test_bad_values_raise_naming_parameter_and_value() -> None:
    table = _table()
    cases: list[tuple[str, object, str]] = [
        ("ZED_GAIN", 2.5, "out of range"),
        ("ZED_GAIN", math.nan, "finite"),
        ("ZED_GAIN", math.inf, "finite"),
        ("ZED_GAIN", True, "REAL32"),
        ("ZED_GAIN", "1.0", "REAL32"),
        ("MID_COUNT", 2.0, "INT32"),
        ("MID_COUNT", 101, "out of range"),
        ("ALPHA_MODE", 2, "not one of"),
    ]
    for name, value, text in cases:
        with pytest.raises(ParamError) as err:
            table.set(name, value)
        assert name in str(err.value) and repr(value) in str(err.value) and text in str(err.value)
        assert err.value.name == name
    assert table.get("ZED_GAIN") == 0.5 and table.get("MID_COUNT") == 5 and table.get("ALPHA_MODE") == 1
    with pytest.raises(ParamError, match="NOPE"):
        table.get("NOPE")
    with pytest.raises(ParamError):
        table.spec(3)


def test_spec_validation_at_setup() -> None:
    with pytest.raises(ParamError, match=r"1\.\.16"):
        ParamSpec("A_NAME_LONGER_THAN_16", ParamType.REAL32, 0.0, 0.0, 1.0)
    with pytest.raises(ParamError, match=r"1\.\.16"):
        ParamSpec("lower", ParamType.REAL32, 0.0, 0.0, 1.0)
    with pytest.raises(ParamError, match="out of range"):
        ParamSpec("X", ParamType.REAL32, 2.0, 0.0, 1.0)
    with pytest.raises(ParamError, match="min"):
        ParamSpec("X", ParamType.INT32, 0, 5, 1)
    with pytest.raises(ParamError, match="signaling NaN"):
        ParamSpec("X", ParamType.INT32, 0, -(2**31), 2**31 - 1)
    with pytest.raises(ParamError, match="INT32"):
        ParamSpec("X", ParamType.REAL32, 0.0, 0.0, 1.0, values=((0, "a"),))
    with pytest.raises(ParamError, match="duplicate"):
        ParameterTable([ParamSpec("X", ParamType.REAL32, 0.0, 0.0, 1.0)] * 2)
    # A 16-character name is valid.
    assert ParamSpec("ABCDEFGHIJKLMNOP", ParamType.INT32, 0, 0, 1).name == "ABCDEFGHIJKLMNOP"


def test_snan_ranges_are_exactly_the_values_python_floats_cannot_carry() -> None:
    def survives(i: int) -> bool:
        as_float = struct.unpack("<f", struct.pack("<i", i))[0]
        return struct.unpack("<i", struct.pack("<f", as_float))[0] == i

    for lo, hi in SNAN_INT32_RANGES:
        assert not survives(lo) and not survives(hi)
        assert survives(lo - 1) and survives(hi + 1)


def test_on_change_fires_only_on_change_and_can_veto() -> None:
    table = _table()
    seen: list[tuple[str, object]] = []
    table.on_change("MID_COUNT", lambda n, v: seen.append((n, v)))
    table.set("MID_COUNT", 5)
    assert seen == []
    table.set("MID_COUNT", 7)
    assert seen == [("MID_COUNT", 7)]

    def veto(name: str, value: object) -> None:
        if value == 9:
            raise ValueError("nine is unsupported")

    table.on_change("MID_COUNT", veto)
    with pytest.raises(ParamError, match="nine is unsupported"):
        table.set("MID_COUNT", 9)
    assert table.get("MID_COUNT") == 7
    assert seen == [("MID_COUNT", 7), ("MID_COUNT", 9), ("MID_COUNT", 7)]  # first callback told of the undo
    with pytest.raises(ParamError):
        table.on_change("NOPE", veto)


def test_hash_check_is_px4_crc_over_names_and_value_bytes() -> None:
    table = _table()
    crc = 0
    for name, value in table.items():
        spec = table.spec(name)
        crc = _reference_crc32_part(name.encode(), crc)
        crc = _reference_crc32_part(struct.pack("<i" if spec.type is ParamType.INT32 else "<f", value), crc)
    assert table.hash_check() == crc
    assert _table().hash_check() == crc  # deterministic
    table.set("ZED_GAIN", 1.0)
    assert table.hash_check() != crc
    table.set("ZED_GAIN", 0.5)
    assert table.hash_check() == crc


@settings(max_examples=60, deadline=None)
@given(st.integers(min_value=-10, max_value=100))
def test_hash_check_never_is_a_signaling_nan(value: int) -> None:
    table = _table()
    table.set("MID_COUNT", value)
    h = table.hash_check()
    assert 0 <= h < 2**32
    is_snan = (h & 0x7F800000) == 0x7F800000 and h & 0x7FFFFF and not h & 0x400000
    assert not is_snan


def test_set_default_moves_untouched_values_only() -> None:
    table = _table()
    table.set_default("ZED_GAIN", 1.25)
    assert table.get("ZED_GAIN") == 1.25 and table.spec("ZED_GAIN").default == 1.25 and table.is_default("ZED_GAIN")
    table.set("MID_COUNT", 8)
    table.set_default("MID_COUNT", 3)
    assert table.get("MID_COUNT") == 8 and not table.is_default("MID_COUNT")
    assert table.reset("MID_COUNT") == 3
    with pytest.raises(ParamError, match="out of range"):
        table.set_default("ZED_GAIN", 3.0)


def test_apply_overrides_parses_text_and_labels() -> None:
    table = _table()
    table.apply_overrides({"ZED_GAIN": "1.5", "ALPHA_MODE": "fast", "MID_COUNT": -3}, "cli")
    assert (table.get("ZED_GAIN"), table.get("ALPHA_MODE"), table.get("MID_COUNT")) == (1.5, 3, -3)
    table.apply_overrides({"MID_COUNT": "0x10", "ALPHA_MODE": True}, "cli")
    assert (table.get("MID_COUNT"), table.get("ALPHA_MODE")) == (16, 1)


def test_apply_overrides_is_all_or_nothing_and_names_source_and_keys() -> None:
    table = _table()
    with pytest.raises(ParamError) as err:
        table.apply_overrides({"ZED_GAIN": 1.0, "NOPE": 1, "MID_COUNT": "many", "ALPHA_MODE": 2}, "vehicle.toml")
    text = str(err.value)
    for fragment in ("vehicle.toml: unknown parameter 'NOPE'", "MID_COUNT = 'many'", "ALPHA_MODE = 2"):
        assert fragment in text
    assert table.get("ZED_GAIN") == 0.5  # nothing applied


def test_default_px4_parameters_have_px4_defaults() -> None:
    specs = default_px4_parameters()
    names = [s.name for s in specs]
    assert len(names) == len(set(names))
    assert all(s.description for s in specs)
    table = ParameterTable(specs)
    expected: dict[str, tuple[ParamType, float]] = {
        "MIS_TAKEOFF_ALT": (ParamType.REAL32, 2.5),
        "RTL_RETURN_ALT": (ParamType.REAL32, 30.0),
        "COM_OF_LOSS_T": (ParamType.REAL32, 1.0),
        "COM_OBL_RC_ACT": (ParamType.INT32, 0),
        "NAV_RCL_ACT": (ParamType.INT32, 2),
        "NAV_DLL_ACT": (ParamType.INT32, 0),
        "COM_DISARM_LAND": (ParamType.REAL32, 2.0),
        "COM_DISARM_PRFLT": (ParamType.REAL32, 10.0),
        "COM_FAIL_ACT_T": (ParamType.REAL32, 5.0),
        "MPC_THR_HOVER": (ParamType.REAL32, 0.5),
        "MPC_THR_MIN": (ParamType.REAL32, to_float32(0.12)),
        "MPC_XY_P": (ParamType.REAL32, to_float32(0.95)),
        "MC_ROLL_P": (ParamType.REAL32, 4.0),
        "MC_YAW_P": (ParamType.REAL32, to_float32(2.8)),
        "MC_ROLLRATE_P": (ParamType.REAL32, to_float32(0.15)),
        "MC_YAWRATE_MAX": (ParamType.REAL32, 200.0),
        "SYS_AUTOSTART": (ParamType.INT32, 10040),
        "MAV_SYS_ID": (ParamType.INT32, 1),
        "SIM_MOT_FAIL_IDX": (ParamType.INT32, -1),
        "SIM_MOT0_EFF": (ParamType.REAL32, 1.0),
        "SIM_INNER_LOOP": (ParamType.INT32, 0),
    }
    for name, (param_type, default) in expected.items():
        assert table.spec(name).type is param_type, name
        assert table.get(name) == default, name
    assert table.spec("SIM_INNER_LOOP").allowed_values == (0, 1, 2, 3, 5, 6, 7)  # 5-7: seed 004 (issue 18)
    with pytest.raises(ParamError, match="not one of"):
        table.set("SIM_INNER_LOOP", 4)
    assert table.spec("NAV_RCL_ACT").label(2) == "Return"


# Every parameter group: its declarations are the table's (one source), field defaults included.
_GROUPS: dict[str, type[ParamGroup]] = {g.group_name: g for g in (*PX4_GROUPS, *(p.group for p in INNER_LOOPS))}


@pytest.mark.parametrize("reader", sorted(_GROUPS))
def test_every_parameter_a_group_reads_is_in_the_default_table(reader: str) -> None:
    table = default_table()
    group = _GROUPS[reader]
    fields_default = group()
    for name, default in group.px4_defaults().items():
        assert name in table, f"{reader} reads {name}, which default_px4_parameters() lacks"
        spec = table.spec(name)
        stored = to_float32(default) if spec.type is ParamType.REAL32 else int(default)
        assert table.get(name) == stored, f"{name}: table default {table.get(name)} != {reader} default {default}"
        assert math.isclose(fields_default.as_px4_dict()[name], default, rel_tol=1e-12)


_BY_NAME = re.compile(r'\b(?:_param|get|set|set_default)\("([A-Z][A-Z0-9_]{1,15})"')


def test_every_parameter_named_in_plant_sitl_code_is_in_the_default_table() -> None:
    table = default_table()
    uses = {
        (path.name, name)
        for path in Path(plant_sitl.__file__).parent.rglob("*.py")
        for name in _BY_NAME.findall(path.read_text(encoding="utf-8"))
    }
    assert {"commander.py", "flight_control.py", "vehicle_faults.py", "sim_config.py"} <= {module for module, _ in uses}
    missing = sorted((module, name) for module, name in uses if name not in table)
    assert not missing, f"named in code but not in default_px4_parameters(): {missing}"
