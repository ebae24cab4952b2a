"""PX4 custom_mode / base_mode encoding: every value of px4_mavlink_facts.md §1, both directions."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mavlink_bridge.mavlink import mavlink2 as M
from mavlink_bridge.px4_mode import (
    MAIN_AUTO,
    MAIN_OFFBOARD,
    base_mode_of,
    custom_mode_of,
    main_sub_of,
    mode_from_custom_mode,
    mode_from_main_sub,
)
from mavlink_bridge.types import FlightMode

CUSTOM_MODES = [
    (FlightMode.HOLD, 50593792),
    (FlightMode.TAKEOFF, 33816576),
    (FlightMode.LAND, 100925440),
    (FlightMode.RTL, 84148224),
    (FlightMode.MISSION, 67371008),
    (FlightMode.OFFBOARD, 393216),
    (FlightMode.POSCTL, 196608),
    (FlightMode.ALTCTL, 131072),
    (FlightMode.MANUAL, 65536),
    (FlightMode.STABILIZED, 458752),
    (FlightMode.ACRO, 327680),
]


@pytest.mark.parametrize(("mode", "value"), CUSTOM_MODES, ids=[m.value for m, _ in CUSTOM_MODES])
def test_custom_mode_both_directions(mode: FlightMode, value: int) -> None:
    assert custom_mode_of(mode) == value
    assert mode_from_custom_mode(value) is mode


def test_custom_mode_layout_is_main_16_sub_24() -> None:
    assert custom_mode_of(FlightMode.HOLD) == 0x03040000
    assert custom_mode_of(FlightMode.OFFBOARD) == 0x00060000


# MAVSDK's set_flight_mode main/sub pairs [MSDK, facts §5].
MAIN_SUB = [
    (FlightMode.HOLD, (4, 3)),
    (FlightMode.RTL, (4, 5)),
    (FlightMode.TAKEOFF, (4, 2)),
    (FlightMode.LAND, (4, 6)),
    (FlightMode.MISSION, (4, 4)),
    (FlightMode.OFFBOARD, (6, 0)),
    (FlightMode.MANUAL, (1, 0)),
    (FlightMode.POSCTL, (3, 0)),
    (FlightMode.ALTCTL, (2, 0)),
    (FlightMode.ACRO, (5, 0)),
    (FlightMode.STABILIZED, (7, 0)),
]


@pytest.mark.parametrize(("mode", "pair"), MAIN_SUB, ids=[m.value for m, _ in MAIN_SUB])
def test_main_sub_both_directions(mode: FlightMode, pair: tuple[int, int]) -> None:
    assert main_sub_of(mode) == pair
    assert mode_from_main_sub(*pair) is mode


def test_auto_with_sub_zero_is_mission() -> None:
    assert mode_from_main_sub(MAIN_AUTO, 0) is FlightMode.MISSION


def test_sub_mode_is_ignored_outside_auto() -> None:
    # POSCTL sub 1 is ORBIT, still Position for a MAVSDK/pymavlink client.
    assert mode_from_main_sub(3, 1) is FlightMode.POSCTL
    assert mode_from_main_sub(MAIN_OFFBOARD, 7) is FlightMode.OFFBOARD


@pytest.mark.parametrize(
    ("main", "sub"), [(0, 0), (8, 0), (9, 0), (10, 0), (11, 0), (4, 7), (4, 8), (4, 11), (255, 255)]
)
def test_unknown_pairs_are_unknown(main: int, sub: int) -> None:
    assert mode_from_main_sub(main, sub) is FlightMode.UNKNOWN


def test_ready_round_trips_even_though_px4_never_sends_it() -> None:
    assert mode_from_custom_mode(custom_mode_of(FlightMode.READY)) is FlightMode.READY


@given(st.integers(0, 2**32 - 1))
def test_any_custom_mode_decodes_to_a_mode(value: int) -> None:
    # The low 16 bits are reserved and never change the answer.
    mode = mode_from_custom_mode(value)
    assert isinstance(mode, FlightMode)
    assert mode_from_custom_mode(value & 0xFFFF0000) is mode


BASE_MODES = [
    (FlightMode.HOLD, 29, 157),
    (FlightMode.TAKEOFF, 29, 157),
    (FlightMode.LAND, 29, 157),
    (FlightMode.RTL, 29, 157),
    (FlightMode.MISSION, 29, 157),
    (FlightMode.OFFBOARD, 17, 145),
    (FlightMode.POSCTL, 81, 209),
    (FlightMode.ALTCTL, 81, 209),
    (FlightMode.STABILIZED, 81, 209),
    (FlightMode.MANUAL, 81, 209),
    (FlightMode.ACRO, 65, 193),
]


def test_rates_only_offboard_base_mode_has_no_stabilize_flag() -> None:
    assert base_mode_of(FlightMode.OFFBOARD, False, rates_only=True) == 1
    assert base_mode_of(FlightMode.OFFBOARD, True, rates_only=True) == 129
    assert base_mode_of(FlightMode.HOLD, True, rates_only=True) == 157  # only OFFBOARD depends on it


@pytest.mark.parametrize(("mode", "disarmed", "armed"), BASE_MODES, ids=[m.value for m, _, _ in BASE_MODES])
def test_base_mode_values(mode: FlightMode, disarmed: int, armed: int) -> None:
    assert base_mode_of(mode, armed=False) == disarmed
    assert base_mode_of(mode, armed=True) == armed


@pytest.mark.parametrize("mode", list(FlightMode))
def test_base_mode_always_has_custom_mode_enabled(mode: FlightMode) -> None:
    # MAVSDK decodes the flight mode only when this bit is set.
    for armed in (False, True):
        flags = base_mode_of(mode, armed)
        assert flags & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert bool(flags & M.MAV_MODE_FLAG_SAFETY_ARMED) is armed
        assert not flags & M.MAV_MODE_FLAG_HIL_ENABLED
