"""The vehicle's telemetry, merged into typed values as PX4 streams it (MAVSDK Telemetry semantics).

Feed every received message to :meth:`Telemetry.handle`; read typed properties, which are
``None`` until the data has arrived. Mapping (MAVSDK ``plugins/telemetry/telemetry_impl.cpp``,
PX4 ``streams/*.hpp``; facts file §1, §5):

* state: LOCAL_POSITION_NED (position, velocity) + ATTITUDE_QUATERNION (q1..q4 = w, x, y, z, body
  rates), or ODOMETRY (frame LOCAL_NED / ESTIM_NED; velocity in NED, LOCAL_FRD or BODY_FRD, as
  PX4 ``streams/ODOMETRY.hpp`` sends it). ATTITUDE (Euler) is used
  only while no ATTITUDE_QUATERNION has been seen.
* status: armed = HEARTBEAT.base_mode & SAFETY_ARMED; the mode is decoded from custom_mode only if
  base_mode has CUSTOM_MODE_ENABLED; landed state from EXTENDED_SYS_STATE.
* battery: BATTERY_STATUS (cells summed up to the first UINT16_MAX, plus voltages_ext), falling
  back to SYS_STATUS until a BATTERY_STATUS has been seen.
* health: SYS_STATUS sensor bits as MAVSDK reads them; ``is_armable`` = health & PREARM_CHECK.

Only messages from the vehicle's autopilot address (system id, component 1) count. Times: the
``time_s`` of kinematic values is *vehicle* time (time_boot_ms / time_usec); receive times
(status, home, STATUSTEXT, last-seen) are the caller's ``now_s``.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

from mavlink_bridge.frames import euler_to_quat, quat_rotate, yaw_of
from mavlink_bridge.mavlink import MAV_SYS_STATUS_PREARM_CHECK, mavlink2
from mavlink_bridge.peer_text import printable
from mavlink_bridge.px4_mode import mode_from_custom_mode
from mavlink_bridge.types import (
    Address,
    BatteryState,
    FlightMode,
    GeoPoint,
    LandedState,
    Quat,
    Vec3,
    VehicleState,
    VehicleStatus,
)

_M = mavlink2
_UINT16_MAX = 65535
# time_usec above this is UNIX time, not time since boot (~31 years of uptime).
_BOOT_USEC_LIMIT = 10**15
# Messages whose stamp is "now" on the vehicle. HOME_POSITION / ATTITUDE_TARGET carry older stamps.
_CLOCK_MS = frozenset(
    {"ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "SYSTEM_TIME", "SCALED_IMU"}
)
_CLOCK_US = frozenset({"ODOMETRY", "HIGHRES_IMU"})
# A stamp this far behind the latest means the vehicle rebooted (or the lockstep sim restarted).
_REBOOT_JUMP_S = 1.0
_STATUSTEXT_CHUNK = 50
# ODOMETRY.frame_id of older PX4 (MAV_FRAME_ESTIM_NED; RESERVED_18 in the bundled dialect).
_MAV_FRAME_ESTIM_NED = 18

DEFAULT_VEHICLE = Address(1, 1)
"""PX4's default autopilot address (MAV_SYS_ID 1, MAV_COMP_ID 1)."""


@dataclass(frozen=True, slots=True)
class HomePosition:
    """HOME_POSITION: WGS-84 home and its local NED coordinates; ``time_s`` is receive time."""

    time_s: float
    position: GeoPoint
    local_ned_m: Vec3


@dataclass(frozen=True, slots=True)
class GlobalPosition:
    """GLOBAL_POSITION_INT in SI units; ``heading_deg`` is NaN when the vehicle does not know it."""

    time_s: float
    position: GeoPoint
    relative_altitude_m: float
    velocity_ned_m_s: Vec3
    heading_deg: float


@dataclass(frozen=True, slots=True)
class Health:
    """SYS_STATUS health as MAVSDK reports it."""

    gyro_ok: bool
    accel_ok: bool
    mag_ok: bool
    local_position_ok: bool
    global_position_ok: bool
    home_position_ok: bool
    rc_ok: bool
    is_armable: bool

    @property
    def all_ok(self) -> bool:
        """MAVSDK's ``health_all_ok`` (RC and armability are not part of it)."""
        return (
            self.gyro_ok
            and self.accel_ok
            and self.mag_ok
            and self.local_position_ok
            and self.global_position_ok
            and self.home_position_ok
        )


@dataclass(frozen=True, slots=True)
class AttitudeTarget:
    """ATTITUDE_TARGET: the setpoint the vehicle is applying (vehicle time)."""

    time_s: float
    attitude_wxyz: Quat
    body_rates_frd_rad_s: Vec3
    thrust_normalized: float
    type_mask: int


@dataclass(frozen=True, slots=True)
class Heartbeat:
    """The autopilot's latest HEARTBEAT, raw; ``time_s`` is receive time."""

    time_s: float
    vehicle_type: int
    autopilot: int
    base_mode: int
    custom_mode: int
    system_status: int


class StatusText(NamedTuple):
    """One (reassembled) STATUSTEXT; MAV_SEVERITY 0 EMERGENCY .. 7 DEBUG."""

    time_s: float
    severity: int
    text: str


def _nan_if(value: float, invalid: float, scale: float) -> float:
    return math.nan if value == invalid else value * scale


class Telemetry:
    """Latest typed values from one vehicle's MAVLink stream.

    Args:
        vehicle: Address of the autopilot (component 1 on PX4).
        statustext_maxlen: How many STATUSTEXT entries to keep.
    """

    def __init__(self, vehicle: Address = DEFAULT_VEHICLE, *, statustext_maxlen: int = 200) -> None:
        self.vehicle = vehicle
        self.status_texts: deque[StatusText] = deque(maxlen=statustext_maxlen)
        self.foreign_messages = 0
        self.vehicle_reboots = 0
        self._counts: dict[str, int] = {}
        self._last_seen: dict[str, float] = {}
        self._last_message_s: float | None = None
        self._vehicle_time_s: float | None = None
        self._pos: tuple[float, Vec3, Vec3] | None = None  # (time, position, velocity)
        self._att: tuple[float, Quat, Vec3] | None = None  # (time, attitude, rates)
        self._seen_quaternion = False
        self._heartbeat: Heartbeat | None = None
        self._landed = LandedState.UNDEFINED
        self._battery: BatteryState | None = None
        self._battery_from_status_only = True
        self._home: HomePosition | None = None
        self._global: GlobalPosition | None = None
        self._attitude_target: AttitudeTarget | None = None
        self._sys_status: tuple[int, int] | None = None  # (present, health)
        self._gyro_ok = False
        self._mag_ok = False
        self._local_position_seen = False
        self._text_chunks: dict[int, list[str]] = {}
        self._handlers: dict[str, Callable[[Any, float], None]] = {
            "HEARTBEAT": self._on_heartbeat,
            "EXTENDED_SYS_STATE": self._on_extended_sys_state,
            "LOCAL_POSITION_NED": self._on_local_position_ned,
            "ATTITUDE_QUATERNION": self._on_attitude_quaternion,
            "ATTITUDE": self._on_attitude,
            "ODOMETRY": self._on_odometry,
            "BATTERY_STATUS": self._on_battery_status,
            "SYS_STATUS": self._on_sys_status,
            "HOME_POSITION": self._on_home_position,
            "GLOBAL_POSITION_INT": self._on_global_position_int,
            "ATTITUDE_TARGET": self._on_attitude_target,
            "STATUSTEXT": self._on_statustext,
        }

    # Ingest ----------------------------------------------------------------------------------
    def handle(self, msg: Any, now_s: float) -> bool:
        """Merge one received message; returns True if it came from the vehicle and was used."""
        if msg.get_srcSystem() != self.vehicle.system_id or msg.get_srcComponent() != self.vehicle.component_id:
            self.foreign_messages += 1
            return False
        name = msg.get_type()
        self._counts[name] = self._counts.get(name, 0) + 1
        self._last_seen[name] = now_s
        self._last_message_s = now_s
        self._update_clock(name, msg)
        handler = self._handlers.get(name)
        if handler is not None:
            handler(msg, now_s)
        return True

    def _update_clock(self, name: str, msg: Any) -> None:
        if name in _CLOCK_MS:
            t = int(msg.time_boot_ms) / 1000.0
        elif name in _CLOCK_US and 0 < int(msg.time_usec) < _BOOT_USEC_LIMIT:
            t = int(msg.time_usec) / 1e6
        else:
            return
        latest = self._vehicle_time_s
        if latest is None or t >= latest:
            self._vehicle_time_s = t
        elif t < latest - _REBOOT_JUMP_S:
            self.vehicle_reboots += 1
            self._vehicle_time_s = t

    def _on_heartbeat(self, msg: Any, now_s: float) -> None:
        if int(msg.autopilot) == _M.MAV_AUTOPILOT_INVALID:
            return
        self._heartbeat = Heartbeat(
            now_s, int(msg.type), int(msg.autopilot), int(msg.base_mode), int(msg.custom_mode), int(msg.system_status)
        )

    def _on_extended_sys_state(self, msg: Any, now_s: float) -> None:
        value = int(msg.landed_state)
        self._landed = LandedState(value) if value in LandedState._value2member_map_ else LandedState.UNDEFINED

    def _on_local_position_ned(self, msg: Any, now_s: float) -> None:
        t = int(msg.time_boot_ms) / 1000.0
        self._pos = (t, (float(msg.x), float(msg.y), float(msg.z)), (float(msg.vx), float(msg.vy), float(msg.vz)))
        self._local_position_seen = True

    def _on_attitude_quaternion(self, msg: Any, now_s: float) -> None:
        t = int(msg.time_boot_ms) / 1000.0
        q = (float(msg.q1), float(msg.q2), float(msg.q3), float(msg.q4))
        self._att = (t, q, (float(msg.rollspeed), float(msg.pitchspeed), float(msg.yawspeed)))
        self._seen_quaternion = True

    def _on_attitude(self, msg: Any, now_s: float) -> None:
        if self._seen_quaternion:
            return
        t = int(msg.time_boot_ms) / 1000.0
        q = euler_to_quat(float(msg.roll), float(msg.pitch), float(msg.yaw))
        self._att = (t, q, (float(msg.rollspeed), float(msg.pitchspeed), float(msg.yawspeed)))

    def _on_odometry(self, msg: Any, now_s: float) -> None:
        if int(msg.frame_id) not in (_M.MAV_FRAME_LOCAL_NED, _MAV_FRAME_ESTIM_NED):
            return
        child = int(msg.child_frame_id)
        if child not in (_M.MAV_FRAME_LOCAL_NED, _M.MAV_FRAME_LOCAL_FRD, _M.MAV_FRAME_BODY_FRD, _M.MAV_FRAME_BODY_NED):
            return
        t = int(msg.time_usec) / 1e6
        q = tuple(float(v) for v in msg.q)
        if len(q) != 4 or not all(math.isfinite(v) for v in q):
            return
        quat: Quat = (q[0], q[1], q[2], q[3])
        vel: Vec3 = (float(msg.vx), float(msg.vy), float(msg.vz))
        if child in (_M.MAV_FRAME_BODY_FRD, _M.MAV_FRAME_BODY_NED):
            vel = quat_rotate(quat, vel)
        elif child == _M.MAV_FRAME_LOCAL_FRD:  # heading-aligned local frame: rotate by yaw only
            c, s = math.cos(yaw_of(quat)), math.sin(yaw_of(quat))
            vel = (c * vel[0] - s * vel[1], s * vel[0] + c * vel[1], vel[2])
        self._pos = (t, (float(msg.x), float(msg.y), float(msg.z)), vel)
        self._att = (t, quat, (float(msg.rollspeed), float(msg.pitchspeed), float(msg.yawspeed)))
        self._local_position_seen = True

    def _on_battery_status(self, msg: Any, now_s: float) -> None:
        millivolts = 0
        cells = 0
        for v in list(msg.voltages):
            if int(v) == _UINT16_MAX:
                break
            millivolts += int(v)
            cells += 1
        for v in list(getattr(msg, "voltages_ext", None) or ()):
            if int(v) == 0:
                break
            millivolts += int(v)
            cells += 1
        self._battery = BatteryState(
            voltage_v=millivolts / 1000.0 if cells else math.nan,
            remaining_fraction=_nan_if(float(msg.battery_remaining), -1.0, 0.01),
            current_a=_nan_if(float(msg.current_battery), -1.0, 0.01),
        )
        self._battery_from_status_only = False

    def _on_sys_status(self, msg: Any, now_s: float) -> None:
        present, health = int(msg.onboard_control_sensors_present), int(msg.onboard_control_sensors_health)
        self._sys_status = (present, health)
        if present & _M.MAV_SYS_STATUS_SENSOR_3D_GYRO:
            self._gyro_ok = bool(health & _M.MAV_SYS_STATUS_SENSOR_3D_GYRO)
        if present & _M.MAV_SYS_STATUS_SENSOR_3D_MAG:
            self._mag_ok = bool(health & _M.MAV_SYS_STATUS_SENSOR_3D_MAG)
        if self._battery_from_status_only:
            self._battery = BatteryState(
                voltage_v=_nan_if(float(msg.voltage_battery), _UINT16_MAX, 0.001),
                remaining_fraction=_nan_if(float(msg.battery_remaining), -1.0, 0.01),
                current_a=_nan_if(float(msg.current_battery), -1.0, 0.01),
            )

    def _on_home_position(self, msg: Any, now_s: float) -> None:
        geo = GeoPoint(int(msg.latitude) * 1e-7, int(msg.longitude) * 1e-7, int(msg.altitude) / 1000.0)
        self._home = HomePosition(now_s, geo, (float(msg.x), float(msg.y), float(msg.z)))

    def _on_global_position_int(self, msg: Any, now_s: float) -> None:
        self._global = GlobalPosition(
            time_s=int(msg.time_boot_ms) / 1000.0,
            position=GeoPoint(int(msg.lat) * 1e-7, int(msg.lon) * 1e-7, int(msg.alt) / 1000.0),
            relative_altitude_m=int(msg.relative_alt) / 1000.0,
            velocity_ned_m_s=(int(msg.vx) / 100.0, int(msg.vy) / 100.0, int(msg.vz) / 100.0),
            heading_deg=_nan_if(float(msg.hdg), _UINT16_MAX, 0.01),
        )

    def _on_attitude_target(self, msg: Any, now_s: float) -> None:
        q = [float(v) for v in msg.q]
        self._attitude_target = AttitudeTarget(
            time_s=int(msg.time_boot_ms) / 1000.0,
            attitude_wxyz=(q[0], q[1], q[2], q[3]),
            body_rates_frd_rad_s=(float(msg.body_roll_rate), float(msg.body_pitch_rate), float(msg.body_yaw_rate)),
            thrust_normalized=float(msg.thrust),
            type_mask=int(msg.type_mask),
        )

    def _on_statustext(self, msg: Any, now_s: float) -> None:
        text = str(msg.text)
        chunk_id = int(getattr(msg, "id", 0) or 0)
        if chunk_id == 0:
            self.status_texts.append(StatusText(now_s, int(msg.severity), printable(text)))
            return
        # Multi-chunk text (MAVLink 2 id/chunk_seq): the last chunk is shorter than the field.
        if chunk_id not in self._text_chunks and len(self._text_chunks) >= 4:
            self._text_chunks.clear()
        parts = self._text_chunks.setdefault(chunk_id, [])
        parts.append(text)
        if len(text) < _STATUSTEXT_CHUNK or len(parts) >= 8:
            del self._text_chunks[chunk_id]
            self.status_texts.append(StatusText(now_s, int(msg.severity), printable("".join(parts))))

    # Typed accessors -------------------------------------------------------------------------
    @property
    def vehicle_time_s(self) -> float | None:
        """Latest vehicle clock (time since boot) seen in a stamped stream."""
        return self._vehicle_time_s

    @property
    def last_message_s(self) -> float | None:
        """Receive time of the latest message from the vehicle."""
        return self._last_message_s

    @property
    def state(self) -> VehicleState | None:
        """Position, velocity, attitude, rates; ``time_s`` is the older of the two parts' stamps."""
        if self._pos is None or self._att is None:
            return None
        t_pos, position, velocity = self._pos
        t_att, attitude, rates = self._att
        return VehicleState(min(t_pos, t_att), position, velocity, attitude, rates)

    @property
    def status(self) -> VehicleStatus | None:
        """Armed, flight mode and landed state, from the autopilot's HEARTBEAT."""
        hb = self._heartbeat
        if hb is None:
            return None
        armed = bool(hb.base_mode & _M.MAV_MODE_FLAG_SAFETY_ARMED)
        custom = bool(hb.base_mode & _M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
        mode = mode_from_custom_mode(hb.custom_mode) if custom else FlightMode.UNKNOWN
        return VehicleStatus(time_s=hb.time_s, armed=armed, mode=mode, landed_state=self._landed)

    @property
    def heartbeat(self) -> Heartbeat | None:
        """The autopilot's latest raw HEARTBEAT."""
        return self._heartbeat

    @property
    def battery(self) -> BatteryState | None:
        """BATTERY_STATUS, or SYS_STATUS until a BATTERY_STATUS arrives."""
        return self._battery

    @property
    def home(self) -> HomePosition | None:
        """Latest HOME_POSITION."""
        return self._home

    @property
    def global_position(self) -> GlobalPosition | None:
        """Latest GLOBAL_POSITION_INT."""
        return self._global

    @property
    def attitude_target(self) -> AttitudeTarget | None:
        """Latest ATTITUDE_TARGET (what the vehicle's attitude loop is tracking)."""
        return self._attitude_target

    @property
    def health(self) -> Health | None:
        """SYS_STATUS-derived health; None until the first SYS_STATUS."""
        if self._sys_status is None:
            return None
        present, health = self._sys_status
        s = _M
        global_ok = bool(present & s.MAV_SYS_STATUS_SENSOR_GPS and health & s.MAV_SYS_STATUS_SENSOR_GPS)
        flow_ok = bool(present & s.MAV_SYS_STATUS_SENSOR_OPTICAL_FLOW and health & s.MAV_SYS_STATUS_SENSOR_OPTICAL_FLOW)
        vision = s.MAV_SYS_STATUS_SENSOR_VISION_POSITION
        vision_ok = bool(present & vision and health & vision)
        return Health(
            gyro_ok=self._gyro_ok,
            accel_ok=bool(health & s.MAV_SYS_STATUS_SENSOR_3D_ACCEL),  # PX4: present bit ignored
            mag_ok=self._mag_ok,
            local_position_ok=global_ok or flow_ok or vision_ok or self._local_position_seen,
            global_position_ok=global_ok,
            home_position_ok=self._home is not None,
            rc_ok=bool(health & s.MAV_SYS_STATUS_SENSOR_RC_RECEIVER),
            is_armable=bool(health & MAV_SYS_STATUS_PREARM_CHECK),
        )

    def last_seen_s(self, message_type: str) -> float | None:
        """Receive time of the latest message of a type (e.g. ``"HEARTBEAT"``)."""
        return self._last_seen.get(message_type)

    def count(self, message_type: str) -> int:
        """How many messages of a type arrived from the vehicle."""
        return self._counts.get(message_type, 0)

    @property
    def message_counts(self) -> dict[str, int]:
        """A copy of the per-type message counts."""
        return dict(self._counts)


__all__ = [
    "DEFAULT_VEHICLE",
    "AttitudeTarget",
    "GlobalPosition",
    "Health",
    "Heartbeat",
    "HomePosition",
    "StatusText",
    "Telemetry",
]
