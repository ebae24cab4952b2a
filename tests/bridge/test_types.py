"""Value types: validation at construction, immutability, hashing, JSON-ability."""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

import pytest

from mavlink_bridge.types import (
    IDENTITY_WXYZ,
    ZERO3,
    Address,
    AttitudeSetpoint,
    BatteryState,
    FlightMode,
    GeoPoint,
    LandedState,
    PositionTarget,
    VehicleState,
    VehicleStatus,
)


def test_address_accepts_full_mavlink_range() -> None:
    for sys_id, comp_id in [(0, 0), (1, 1), (255, 190), (255, 255)]:
        assert Address(sys_id, comp_id).system_id == sys_id


@pytest.mark.parametrize(("sys_id", "comp_id"), [(-1, 1), (256, 1), (1, -1), (1, 256)])
def test_address_out_of_range_raises_naming_the_values(sys_id: int, comp_id: int) -> None:
    with pytest.raises(ValueError, match=f"{sys_id}/{comp_id}"):
        Address(sys_id, comp_id)


def test_types_are_frozen_and_hashable() -> None:
    a = Address(1, 1)
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.system_id = 2  # type: ignore[misc]
    assert {a, Address(1, 1)} == {a}
    state = VehicleState(0.0, (1.0, 2.0, 3.0), ZERO3, IDENTITY_WXYZ)
    assert hash(state) == hash(VehicleState(0.0, (1.0, 2.0, 3.0), ZERO3, IDENTITY_WXYZ))


def test_attitude_setpoint_thrust_range() -> None:
    AttitudeSetpoint(IDENTITY_WXYZ, 0.0)
    AttitudeSetpoint(IDENTITY_WXYZ, 1.0)
    for bad in (-1e-9, 1.0 + 1e-9, math.nan, math.inf, -math.inf):
        with pytest.raises(ValueError, match="thrust_normalized"):
            AttitudeSetpoint(IDENTITY_WXYZ, bad)


def test_attitude_setpoint_needs_attitude_or_rates() -> None:
    with pytest.raises(ValueError, match="attitude or body rates"):
        AttitudeSetpoint(None, 0.5)
    rates_only = AttitudeSetpoint(None, 0.5, (0.1, 0.0, 0.0))
    assert rates_only.attitude_wxyz is None


def test_position_target_needs_a_kinematic_field() -> None:
    with pytest.raises(ValueError, match="position, velocity or acceleration"):
        PositionTarget(yaw_rad=1.0)
    assert PositionTarget(velocity_ned_m_s=(1.0, 0.0, 0.0)).position_ned_m is None
    assert PositionTarget(acceleration_ned_m_s2=(0.0, 0.0, 1.0)).yaw_rad is None


@pytest.mark.parametrize(
    ("landed", "in_air"),
    [
        (LandedState.UNDEFINED, False),
        (LandedState.ON_GROUND, False),
        (LandedState.IN_AIR, True),
        (LandedState.TAKEOFF, True),
        (LandedState.LANDING, True),
    ],
)
def test_vehicle_status_in_air_matches_mavsdk(landed: LandedState, in_air: bool) -> None:
    assert VehicleStatus(0.0, True, FlightMode.HOLD, landed).in_air is in_air


def test_landed_state_values_are_mav_landed_state() -> None:
    assert [int(s) for s in LandedState] == [0, 1, 2, 3, 4]


def test_values_are_json_able_with_asdict() -> None:
    values: list[Any] = [
        VehicleState(1.5, (1.0, 2.0, -3.0), (0.1, 0.2, 0.3), IDENTITY_WXYZ, (0.0, 0.1, 0.0)),
        AttitudeSetpoint(IDENTITY_WXYZ, 0.5, (0.0, 0.0, 0.2)),
        PositionTarget(position_ned_m=(0.0, 0.0, -2.0), yaw_rad=0.5),
        BatteryState(16.2, 0.8, 3.0),
        GeoPoint(47.397742, 8.545594, 488.0),
        Address(1, 1),
    ]
    for value in values:
        text = json.dumps(dataclasses.asdict(value))
        assert json.loads(text)


def test_battery_current_defaults_to_unknown() -> None:
    assert math.isnan(BatteryState(16.0, 1.0).current_a)
