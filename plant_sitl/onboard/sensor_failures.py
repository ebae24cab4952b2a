"""MAV_CMD_INJECT_FAILURE for the sensors, as PX4 SITL's ``FailureInjection`` applies it, and what follows from it.

PX4 SITL, SYS_FAILURE_EN = 1 (``simulation/failure_injection``, ``SensorGpsFailureInjector``): each sensor unit
accepts the failure types its simulator can produce and answers UNSUPPORTED to the rest. This vehicle has one of
each sensor (instance 1; 0 = all):

* **gyro, accel, mag, baro**: off, stuck, ok. HIGHRES_IMU: off -> the unit's ``fields_updated`` bits cleared and
  its last values kept; stuck -> its values frozen at the injection (baro: pressure, pressure altitude and
  temperature).
* **GPS**: off, stuck, wrong, ok. GPS_RAW_INT: off -> NO_FIX, no satellites; stuck -> the fix frozen; wrong ->
  +1 deg latitude and longitude, +100 m altitude, velocity + (5, -8, 2) m/s NED (PX4's offsets).
* **airspeed, optical flow, VIO, distance sensor**: UNSUPPORTED, the vehicle has no such sensor.

Types PX4 SITL does not simulate (garbage, slow, delayed, intermittent) are UNSUPPORTED, as in PX4.

Health (SYS_STATUS ``onboard_control_sensors_health``): an off sensor is unhealthy at once; a stuck one once PX4's
``DataValidator`` flags it stale, after ``VALUE_EQUAL_COUNT_DEFAULT`` = 100 equal samples at the sensor's rate
(:data:`SENSOR_RATE_HZ` [chosen]: PX4 SITL sensor rates differ by simulator). While gyro, accel, mag or baro is
unhealthy, arming is denied ("Preflight Fail: ... sensor 0 missing" / "stale").

In flight:

* **GPS**: EKF2 fuses a fix only while it agrees with the estimate: an off GPS gives none, a wrong one fails the
  innovation gate (EKF2_GPS_P_GATE 5 x EKF2_GPS_P_NOISE 0.5 m = :data:`GPS_GATE_M`), a stuck one fails it once
  the vehicle has moved that far from the frozen fix. Without fusion EKF2 dead-reckons for EKF2_NOAID_TOUT (5 s)
  and then declares the horizontal position invalid: SYS_STATUS clears the position bits (MAVSDK
  ``is_global_position_ok`` false) and, armed in a mode that needs a position, the failsafe descends (PX4
  nav_state DESCEND, reported as AUTO/LAND): "Failsafe: no position estimate". Fusion back makes it valid again
  at once (the mode is not changed back, as in PX4).
* **Baro / mag**: EKF2 falls back to GPS height / GNSS heading: reported ("height from GPS", "heading from GNSS"),
  no failsafe.
* **Gyro / accel**: PX4 cannot stabilise without its only IMU (every multicopter mode needs an attitude, so its
  failsafe has no mode left to fly). This SITL's inner loop flies on the simulated state, so it models the loss
  as what the vehicle would suffer: flight termination in the air (motors off), a forced disarm on the ground.

Not simulated: the estimate does not drift while the GPS is not fused (the SITL has no EKF); EKF2's reset to a
wrong GPS after its reset time-out; the GPS drift failure type of newer PX4 (not in MAVLink's FAILURE_TYPE).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from enum import Enum

from mavlink_bridge.frames import quat_conjugate, quat_rotate
from mavlink_bridge.geo import ned_to_geo
from mavlink_bridge.mavlink import mavlink2
from mavlink_bridge.types import FlightMode, GeoPoint, Quat, Vec3
from plant_sitl.onboard.commander import ACCEPTED, DENIED, UNSUPPORTED, Commander, Decision, Failsafe

_M = mavlink2
EKF2_NOAID_TOUT_S = 5.0
GPS_GATE_M = 5.0 * 0.5  # EKF2_GPS_P_GATE (sigma) x EKF2_GPS_P_NOISE (m)
STALE_SAMPLES = 100  # PX4 DataValidator VALUE_EQUAL_COUNT_DEFAULT
_NEEDS_POSITION = frozenset({FlightMode.HOLD, FlightMode.MISSION, FlightMode.RTL, FlightMode.TAKEOFF,
                             FlightMode.POSCTL, FlightMode.OFFBOARD})
_MAG_NED_GAUSS: Vec3 = (0.21, 0.0, 0.42)  # the earth field near the default home (Zurich), NED
_GPS_WRONG_VELOCITY_NED_M_S: Vec3 = (5.0, -8.0, 2.0)


class Sensor(Enum):
    """The sensor units this vehicle has (FAILURE_UNIT values)."""

    GYRO = _M.FAILURE_UNIT_SENSOR_GYRO
    ACCEL = _M.FAILURE_UNIT_SENSOR_ACCEL
    MAG = _M.FAILURE_UNIT_SENSOR_MAG
    BARO = _M.FAILURE_UNIT_SENSOR_BARO
    GPS = _M.FAILURE_UNIT_SENSOR_GPS


_OK, _OFF, _STUCK, _WRONG = _M.FAILURE_TYPE_OK, _M.FAILURE_TYPE_OFF, _M.FAILURE_TYPE_STUCK, _M.FAILURE_TYPE_WRONG
SUPPORTED_TYPES: dict[Sensor, frozenset[int]] = {
    Sensor.GYRO: frozenset({_OK, _OFF, _STUCK}),
    Sensor.ACCEL: frozenset({_OK, _OFF, _STUCK}),
    Sensor.MAG: frozenset({_OK, _OFF, _STUCK}),
    Sensor.BARO: frozenset({_OK, _OFF, _STUCK}),
    Sensor.GPS: frozenset({_OK, _OFF, _STUCK, _WRONG}),
}
ABSENT_UNITS = {_M.FAILURE_UNIT_SENSOR_AIRSPEED: "airspeed", _M.FAILURE_UNIT_SENSOR_OPTICAL_FLOW: "optical flow",
                _M.FAILURE_UNIT_SENSOR_VIO: "VIO", _M.FAILURE_UNIT_SENSOR_DISTANCE_SENSOR: "distance sensor"}
SENSOR_RATE_HZ = {Sensor.GYRO: 250.0, Sensor.ACCEL: 250.0, Sensor.MAG: 100.0, Sensor.BARO: 50.0, Sensor.GPS: 10.0}
_TYPE_NAMES = {_OK: "ok", _OFF: "off", _STUCK: "stuck", _M.FAILURE_TYPE_GARBAGE: "garbage", _WRONG: "wrong",
               _M.FAILURE_TYPE_SLOW: "slow", _M.FAILURE_TYPE_DELAYED: "delayed",
               _M.FAILURE_TYPE_INTERMITTENT: "intermittent"}
# HIGHRES_IMU fields_updated bits of each unit (MAVLink HIGHRES_IMU_UPDATED_FLAGS).
FIELD_BITS = {Sensor.ACCEL: 0x007, Sensor.GYRO: 0x038, Sensor.MAG: 0x1C0, Sensor.BARO: 0x200 | 0x800 | 0x1000}
_ALL_FIELDS = 0x1BFF  # no differential pressure (bit 10): no airspeed sensor
# SYS_STATUS sensor bits of each unit.
HEALTH_BITS = {Sensor.GYRO: _M.MAV_SYS_STATUS_SENSOR_3D_GYRO, Sensor.ACCEL: _M.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
               Sensor.MAG: _M.MAV_SYS_STATUS_SENSOR_3D_MAG, Sensor.BARO: _M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE,
               Sensor.GPS: _M.MAV_SYS_STATUS_SENSOR_GPS}


@dataclass(frozen=True, slots=True)
class SensorReadings:
    """What the sensors deliver at one instant (HIGHRES_IMU and GPS_RAW_INT are built from it)."""

    accel_frd_m_s2: Vec3
    gyro_frd_rad_s: Vec3
    mag_frd_gauss: Vec3
    pressure_hpa: float
    pressure_altitude_m: float
    temperature_c: float
    gps_geo: GeoPoint
    gps_velocity_ned_m_s: Vec3
    gps_fix: bool = True
    fields_updated: int = _ALL_FIELDS
    unhealthy_bits: int = 0  # SYS_STATUS sensor bits to report unhealthy


def true_readings(position_ned_m: Vec3, velocity_ned_m_s: Vec3, attitude_wxyz: Quat, body_rates_frd_rad_s: Vec3,
                  specific_force_frd_m_s2: Vec3, home: GeoPoint) -> SensorReadings:
    """Healthy sensors: the IMU, the earth field in the body frame, the ISA pressure of the altitude, the fix."""
    altitude_m = home.altitude_amsl_m - position_ned_m[2]
    pressure = 1013.25 * (1.0 - 2.25577e-5 * altitude_m) ** 5.25588
    return SensorReadings(specific_force_frd_m_s2, body_rates_frd_rad_s,
                          quat_rotate(quat_conjugate(attitude_wxyz), _MAG_NED_GAUSS), pressure, altitude_m, 20.0,
                          ned_to_geo(position_ned_m, home), velocity_ned_m_s)


def _wrong_gps(r: SensorReadings) -> SensorReadings:
    g = r.gps_geo
    v = tuple(a + b for a, b in zip(r.gps_velocity_ned_m_s, _GPS_WRONG_VELOCITY_NED_M_S, strict=True))
    return replace(r, gps_geo=GeoPoint(g.latitude_deg + 1.0, g.longitude_deg + 1.0, g.altitude_amsl_m + 100.0),
                   gps_velocity_ned_m_s=(v[0], v[1], v[2]))


def _take(unit: Sensor, src: SensorReadings, into: SensorReadings) -> SensorReadings:
    """``into`` with ``unit``'s values from ``src``."""
    if unit is Sensor.ACCEL:
        return replace(into, accel_frd_m_s2=src.accel_frd_m_s2)
    if unit is Sensor.GYRO:
        return replace(into, gyro_frd_rad_s=src.gyro_frd_rad_s)
    if unit is Sensor.MAG:
        return replace(into, mag_frd_gauss=src.mag_frd_gauss)
    if unit is Sensor.BARO:
        return replace(into, pressure_hpa=src.pressure_hpa, pressure_altitude_m=src.pressure_altitude_m,
                       temperature_c=src.temperature_c)
    return replace(into, gps_geo=src.gps_geo, gps_velocity_ned_m_s=src.gps_velocity_ned_m_s)


class SensorFailures:
    """The injected state of every sensor and what follows from it (module docstring).

    Args:
        announce: Called with (severity, text) for STATUSTEXT.
    """

    def __init__(self, announce: Callable[[int, str], None]) -> None:
        self._announce = announce
        self._type = {u: _OK for u in Sensor}
        self._nominal = True  # every _type is OK (kept with _type by inject)
        self._since_s: dict[Sensor, float] = {}
        self._frozen: dict[Sensor, SensorReadings] = {}  # stuck: the values at the injection
        self._last: SensorReadings | None = None  # the last delivered values (off keeps them)
        self._stuck_gps_ned_m: Vec3 | None = None
        self._unfused_since_s: float | None = None
        self._reported: set[Sensor] = set()
        self._position_failsafe_done = False
        self._imu_failsafe_done = False
        self._blocked_arming = False

    # INJECT_FAILURE ---------------------------------------------------------------------------------
    def inject(self, unit: int, failure_type: int, instance: int, now_s: float) -> Decision:
        """INJECT_FAILURE param1 ``unit``, param2 ``failure_type``, param3 ``instance`` (0 = all)."""
        if unit in ABSENT_UNITS:
            return Decision(UNSUPPORTED, f"No {ABSENT_UNITS[unit]} sensor on this vehicle")
        try:
            sensor = Sensor(unit)
        except ValueError:
            return Decision(UNSUPPORTED, f"Failure unit {unit} not simulated")
        name = _TYPE_NAMES.get(failure_type, str(failure_type))
        if failure_type not in SUPPORTED_TYPES[sensor]:
            return Decision(UNSUPPORTED, f"{sensor.name.lower()} failure type {name} not simulated")
        if instance not in (0, 1):
            return Decision(DENIED, f"No {sensor.name.lower()} instance {instance}")
        self._type[sensor] = failure_type
        self._nominal = all(kind == _OK for kind in self._type.values())
        self._frozen.pop(sensor, None)
        self._last = None  # an off sensor keeps the values of the first reading after this
        self._reported.discard(sensor)
        if failure_type == _OK:
            self._since_s.pop(sensor, None)
            self._announce(_M.MAV_SEVERITY_INFO, f"{sensor.name.lower()} restored")
        else:
            self._since_s[sensor] = now_s
            if sensor is Sensor.GPS:
                self._stuck_gps_ned_m = None
            self._announce(_M.MAV_SEVERITY_CRITICAL, f"Injected {sensor.name.lower()} failure: {name}")
        return Decision(ACCEPTED)

    def failure_type(self, sensor: Sensor) -> int:
        """The injected FAILURE_TYPE of ``sensor`` (FAILURE_TYPE_OK when none)."""
        return self._type[sensor]

    @property
    def nominal(self) -> bool:
        """No sensor failure is injected (the readings are the true ones)."""
        return self._nominal

    def unhealthy_bits(self, now_s: float) -> int:
        """The SYS_STATUS sensor bits of the unhealthy sensors."""
        return sum(HEALTH_BITS[s] for s in Sensor if not self.healthy(s, now_s))

    def healthy(self, sensor: Sensor, now_s: float) -> bool:
        """Off: unhealthy at once; stuck: once stale (STALE_SAMPLES at its rate); wrong GPS reports healthy."""
        kind = self._type[sensor]
        if kind == _OFF:
            return False
        if kind == _STUCK:
            return now_s - self._since_s[sensor] < STALE_SAMPLES / SENSOR_RATE_HZ[sensor]
        return True

    # What the sensors deliver ----------------------------------------------------------------------
    def readings(self, true: SensorReadings, now_s: float) -> SensorReadings:
        """``true`` as the failed sensors deliver it, with the fields and health bits that follow."""
        out, fields, unhealthy = true, _ALL_FIELDS, 0
        last = self._last or true
        for sensor, kind in self._type.items():
            if kind == _OFF:
                out = _take(sensor, last, out)
                fields &= ~FIELD_BITS.get(sensor, 0)
            elif kind == _STUCK:
                out = _take(sensor, self._frozen.setdefault(sensor, last), out)
            elif kind == _WRONG:  # the GPS only
                out = _wrong_gps(out)
            if not self.healthy(sensor, now_s):
                unhealthy |= HEALTH_BITS[sensor]
        self._last = out
        return replace(out, gps_fix=self._type[Sensor.GPS] != _OFF, fields_updated=fields, unhealthy_bits=unhealthy)

    @property
    def receiving(self) -> bool:
        """The GPS receiver delivers fixes (not off)."""
        return self._type[Sensor.GPS] != _OFF

    def _gps_fused(self, position_ned_m: Vec3) -> bool:
        kind = self._type[Sensor.GPS]
        if kind in (_OFF, _WRONG):
            return False
        if kind == _STUCK:
            if self._stuck_gps_ned_m is None:
                self._stuck_gps_ned_m = position_ned_m
            return math.dist(self._stuck_gps_ned_m[:2], position_ned_m[:2]) <= GPS_GATE_M
        return True

    def position_valid(self, now_s: float) -> bool:
        """EKF2 still has a horizontal position (GPS fused, or not fused for less than EKF2_NOAID_TOUT)."""
        return self._unfused_since_s is None or now_s - self._unfused_since_s < EKF2_NOAID_TOUT_S

    # Failsafes ---------------------------------------------------------------------------------------
    def update(self, now_s: float, commander: Commander, position_ned_m: Vec3, *, landed: bool) -> None:
        """GPS fusion and position validity, arming checks, the fall-backs and failsafes (once per failure)."""
        if self._unfused_since_s is None and not self._blocked_arming and not self._reported and self.nominal:
            self._imu_failsafe_done = self._position_failsafe_done = False
            return  # nothing injected and nothing left to undo: the per-chunk fast path
        if self._gps_fused(position_ned_m):
            self._unfused_since_s, self._position_failsafe_done = None, False
        elif self._unfused_since_s is None:
            self._unfused_since_s = now_s
        if not self.position_valid(now_s) and not self._position_failsafe_done:
            self._position_failsafe_done = True
            self._announce(_M.MAV_SEVERITY_CRITICAL, "Position estimate invalid (GPS not fused)")
            if commander.armed and commander.mode in _NEEDS_POSITION:
                commander.start_failsafe(Failsafe.POSITION_LOSS, "descend", now_s, "no position estimate")
        failed = [s for s in (Sensor.GYRO, Sensor.ACCEL, Sensor.MAG, Sensor.BARO) if not self.healthy(s, now_s)]
        self._check_arming(commander, failed)
        for sensor in failed:
            if sensor not in self._reported:
                self._reported.add(sensor)
                self._announce(_M.MAV_SEVERITY_CRITICAL, _FALLBACK_TEXT[sensor])
        imu_lost = Sensor.GYRO in failed or Sensor.ACCEL in failed
        if not imu_lost:
            self._imu_failsafe_done = False
        elif commander.armed and not self._imu_failsafe_done:
            self._imu_failsafe_done = True
            if landed:
                commander.disarm(now_s, True, forced=True, reason="attitude estimate invalid")
            else:
                self._announce(_M.MAV_SEVERITY_EMERGENCY, "Failsafe: attitude estimate invalid, terminating")
                commander.terminate()

    def _check_arming(self, commander: Commander, failed: list[Sensor]) -> None:
        if failed:
            s = failed[0]
            state = "missing" if self._type[s] == _OFF else "stale"
            commander.preflight_ok = False
            commander.preflight_reason = f"Preflight Fail: {s.name.lower()} sensor 0 {state}"
            self._blocked_arming = True
        elif self._blocked_arming:
            commander.preflight_ok, commander.preflight_reason = True, ""
            self._blocked_arming = False


_FALLBACK_TEXT = {
    Sensor.GYRO: "Gyro sensor 0 failed: attitude estimate invalid",
    Sensor.ACCEL: "Accel sensor 0 failed: attitude estimate invalid",
    Sensor.MAG: "Mag sensor 0 failed: heading from GNSS",
    Sensor.BARO: "Baro sensor 0 failed: height from GPS",
}


__all__ = ["EKF2_NOAID_TOUT_S", "GPS_GATE_M", "SENSOR_RATE_HZ", "STALE_SAMPLES", "SUPPORTED_TYPES", "Sensor",
           "SensorFailures", "SensorReadings", "true_readings"]
