"""Telemetry stream scheduling per link, at PX4's default rates.

Rates come from PX4 ``Mavlink::configure_streams_to_default`` (facts §2): the ONBOARD profile
on the API link (14580 -> 14540) and the NORMAL profile plus the SITL extras at 50 Hz on the
GCS link (18570 -> 14550). SET_MESSAGE_INTERVAL changes a rate (interval > 0), restores the
default (0) or stops a stream (< 0); HEARTBEAT is fixed at 1 Hz and cannot be changed.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from mavlink_bridge.mavlink import mavlink2


class Profile(Enum):
    """PX4 MAVLink instance mode."""

    ONBOARD = "onboard"
    NORMAL = "normal"


# Rates in Hz. Only messages this SITL can fill are listed.
ONBOARD_RATES_HZ: dict[str, float] = {
    "HEARTBEAT": 1.0,
    "TIMESYNC": 10.0,
    "HIGHRES_IMU": 50.0,
    "LOCAL_POSITION_NED": 30.0,
    "ATTITUDE": 100.0,
    "ODOMETRY": 30.0,
    "ATTITUDE_QUATERNION": 50.0,
    "ATTITUDE_TARGET": 10.0,
    "BATTERY_STATUS": 0.5,
    "EXTENDED_SYS_STATE": 5.0,
    "GLOBAL_POSITION_INT": 50.0,
    "GPS_RAW_INT": 5.0,
    "HOME_POSITION": 0.5,
    "SYS_STATUS": 5.0,
    "SYSTEM_TIME": 1.0,
    "MISSION_CURRENT": 1.0,
    "POSITION_TARGET_LOCAL_NED": 10.0,
    "VFR_HUD": 10.0,
    "SERVO_OUTPUT_RAW": 10.0,  # SERVO_OUTPUT_RAW_0
}

NORMAL_RATES_HZ: dict[str, float] = {
    "HEARTBEAT": 1.0,
    # PX4 SITL's GCS link adds these at 50 Hz (px4-rc.mavlink).
    "ATTITUDE": 50.0,
    "ATTITUDE_QUATERNION": 50.0,
    "LOCAL_POSITION_NED": 50.0,
    "GLOBAL_POSITION_INT": 50.0,
    "ATTITUDE_TARGET": 50.0,
    "POSITION_TARGET_LOCAL_NED": 50.0,
    "SERVO_OUTPUT_RAW": 50.0,
    "BATTERY_STATUS": 0.5,
    "EXTENDED_SYS_STATE": 1.0,
    "GPS_RAW_INT": 5.0,
    "HOME_POSITION": 0.5,
    "SYS_STATUS": 1.0,
    "MISSION_CURRENT": 1.0,
    "VFR_HUD": 4.0,
}

# Messages the vehicle can stream or send on request (REQUEST_MESSAGE / SET_MESSAGE_INTERVAL).
STREAMABLE: frozenset[str] = frozenset(ONBOARD_RATES_HZ) | frozenset(NORMAL_RATES_HZ)
REQUESTABLE: frozenset[str] = STREAMABLE | {"AUTOPILOT_VERSION", "PROTOCOL_VERSION"}


def message_id(name: str) -> int:
    """MAVLink message id of a message name in the dialect."""
    return int(getattr(mavlink2, f"MAVLINK_MSG_ID_{name}"))


_NAME_BY_ID = {message_id(n): n for n in REQUESTABLE if hasattr(mavlink2, f"MAVLINK_MSG_ID_{n}")}


def message_name_of(msg_id: int) -> str | None:
    """Name of a message id we know how to send, else None."""
    return _NAME_BY_ID.get(msg_id)


@dataclass(slots=True)
class _Stream:
    interval_s: float
    next_due_s: float


class StreamScheduler:
    """Which messages are due on one link at a given vehicle time."""

    def __init__(self, profile: Profile) -> None:
        self.profile = profile
        self._defaults = dict(ONBOARD_RATES_HZ if profile is Profile.ONBOARD else NORMAL_RATES_HZ)
        self._streams: dict[str, _Stream] = {
            name: _Stream(1.0 / hz, 0.0) for name, hz in self._defaults.items() if hz > 0
        }

        self._next_s = 0.0  # the earliest next_due_s of all streams (due() is called every 4 ms chunk)

    def due(self, now_s: float) -> list[str]:
        """Names due now; advances their schedule (no burst after a pause)."""
        out: list[str] = []
        if now_s + 1e-9 < self._next_s:
            return out
        earliest = float("inf")
        for name, stream in self._streams.items():
            if now_s + 1e-9 >= stream.next_due_s:
                out.append(name)
                stream.next_due_s += stream.interval_s
                if stream.next_due_s <= now_s:
                    stream.next_due_s = now_s + stream.interval_s
            if stream.next_due_s < earliest:
                earliest = stream.next_due_s
        self._next_s = earliest
        return out

    def set_interval(self, name: str, interval_us: float, now_s: float) -> bool:
        """SET_MESSAGE_INTERVAL semantics; False for HEARTBEAT or an unknown message."""
        if name == "HEARTBEAT" or name not in STREAMABLE:
            return False
        if interval_us < 0:
            self._streams.pop(name, None)
        elif interval_us == 0:
            hz = self._defaults.get(name, 0.0)
            if hz > 0:
                self._streams[name] = _Stream(1.0 / hz, now_s)
            else:
                self._streams.pop(name, None)
        else:
            self._streams[name] = _Stream(interval_us * 1e-6, now_s)
        self._next_s = 0.0  # look at every stream again on the next due()
        return True

    def interval_us(self, name: str) -> int:
        """Current interval in microseconds; -1 when the stream is off (MESSAGE_INTERVAL)."""
        stream = self._streams.get(name)
        return round(stream.interval_s * 1e6) if stream is not None else -1


__all__ = [
    "NORMAL_RATES_HZ",
    "ONBOARD_RATES_HZ",
    "REQUESTABLE",
    "STREAMABLE",
    "Profile",
    "StreamScheduler",
    "message_id",
    "message_name_of",
]
