"""SensorFailures (plant_sitl.onboard.sensor_failures) in-process: GPS fusion against EKF2's gate, staleness timing,
and the readings each failure type delivers (PX4 SITL FailureInjection)."""

from __future__ import annotations

import math

import pytest

from mavlink_bridge.mavlink import mavlink2
from mavlink_bridge.types import FlightMode, GeoPoint
from plant_sitl.onboard.commander import Commander, Failsafe
from plant_sitl.onboard.sensor_failures import (
    EKF2_NOAID_TOUT_S,
    GPS_GATE_M,
    SENSOR_RATE_HZ,
    STALE_SAMPLES,
    Sensor,
    SensorFailures,
    true_readings,
)
from plant_sitl.parameters.param_defaults import default_table

M = mavlink2
HOME = GeoPoint(47.397742, 8.545594, 488.0)


def _armed_in(mode: FlightMode) -> Commander:
    table = default_table()
    commander = Commander(table.get, lambda _s, _t: None)
    commander.armed, commander.mode = True, mode
    return commander


def test_a_stuck_gps_is_fused_until_the_vehicle_leaves_the_gate_then_dead_reckons_then_descends() -> None:
    failures, commander = SensorFailures(lambda _s, _t: None), _armed_in(FlightMode.HOLD)
    assert failures.inject(M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_STUCK, 0, 0.0).accepted
    failures.update(0.0, commander, (0.0, 0.0, -3.0), landed=False)
    failures.update(10.0, commander, (GPS_GATE_M - 0.1, 0.0, -3.0), landed=False)  # still agrees
    assert failures.position_valid(10.0)
    failures.update(11.0, commander, (GPS_GATE_M + 0.1, 0.0, -3.0), landed=False)  # rejected from here
    failures.update(11.0 + EKF2_NOAID_TOUT_S - 0.1, commander, (GPS_GATE_M + 0.1, 0.0, -3.0), landed=False)
    assert failures.position_valid(11.0 + EKF2_NOAID_TOUT_S - 0.1) and commander.failsafe == Failsafe.NONE
    failures.update(11.0 + EKF2_NOAID_TOUT_S + 0.1, commander, (GPS_GATE_M + 0.1, 0.0, -3.0), landed=False)
    assert not failures.position_valid(11.0 + EKF2_NOAID_TOUT_S + 0.1)
    assert commander.failsafe == Failsafe.POSITION_LOSS


@pytest.mark.parametrize("sensor", [Sensor.GYRO, Sensor.ACCEL, Sensor.MAG, Sensor.BARO])
def test_a_stuck_sensor_turns_stale_after_100_samples_at_its_rate(sensor: Sensor) -> None:
    failures = SensorFailures(lambda _s, _t: None)
    assert failures.inject(sensor.value, M.FAILURE_TYPE_STUCK, 1, 2.0).accepted
    stale_after = STALE_SAMPLES / SENSOR_RATE_HZ[sensor]
    assert failures.healthy(sensor, 2.0 + stale_after - 1e-3)
    assert not failures.healthy(sensor, 2.0 + stale_after + 1e-3)


def test_stuck_mag_freezes_the_body_field_while_the_vehicle_turns() -> None:
    failures = SensorFailures(lambda _s, _t: None)
    level = (1.0, 0.0, 0.0, 0.0)
    turned = (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4))  # 90 deg yaw
    zero = (0.0, 0.0, 0.0)
    before = true_readings(zero, zero, level, zero, (0.0, 0.0, -9.8), HOME)
    failures.readings(before, 0.0)
    assert failures.inject(M.FAILURE_UNIT_SENSOR_MAG, M.FAILURE_TYPE_STUCK, 0, 0.0).accepted
    failures.readings(before, 0.01)
    after = true_readings(zero, zero, turned, zero, (0.0, 0.0, -9.8), HOME)
    delivered = failures.readings(after, 0.5)
    assert delivered.mag_frd_gauss == pytest.approx(before.mag_frd_gauss)
    assert after.mag_frd_gauss[1] == pytest.approx(-0.21, abs=1e-9)  # the true field did turn
    assert delivered.accel_frd_m_s2 == after.accel_frd_m_s2  # the other sensors are live


def test_ok_restores_every_reading_and_the_health() -> None:
    failures = SensorFailures(lambda _s, _t: None)
    zero = (0.0, 0.0, 0.0)
    truth = true_readings(zero, zero, (1.0, 0.0, 0.0, 0.0), zero, (0.0, 0.0, -9.8), HOME)
    for sensor in Sensor:
        assert failures.inject(sensor.value, M.FAILURE_TYPE_OFF, 0, 0.0).accepted
    assert failures.unhealthy_bits(0.0) and not failures.receiving
    off = failures.readings(truth, 0.1)
    assert off.fields_updated == 0 and not off.gps_fix
    for sensor in Sensor:
        assert failures.inject(sensor.value, M.FAILURE_TYPE_OK, 0, 1.0).accepted
    assert failures.nominal and failures.unhealthy_bits(1.0) == 0 and failures.receiving
