"""MAV_CMD_INJECT_FAILURE for the GPS (PX4 ``failure_injector`` + ``sensor_gps_sim``) and the position-loss failsafe.

PX4 SITL, SYS_FAILURE_EN = 1: FAILURE_UNIT_SENSOR_GPS with FAILURE_TYPE_OFF stops the simulated receiver,
FAILURE_TYPE_OK restores it (both ACCEPTED); instance 0 means all receivers (this SITL has one, instance 1).
While it is off the vehicle reports GPS_RAW_INT fix NO_FIX with no satellites and SYS_STATUS without a healthy GPS.
EKF2 dead-reckons for EKF2_NOAID_TOUT (5 s) and then declares the horizontal position invalid: SYS_STATUS clears the
position bits (MAVSDK: ``is_global_position_ok`` / ``is_local_position_ok`` false) and, armed in a mode that needs a
position, the failsafe descends (PX4 nav_state DESCEND, reported as AUTO/LAND): "Failsafe: no position estimate".
Restoring the GPS makes the position valid again at once (the mode is not changed back, as in PX4).

Not simulated here: the other GPS failure types (stuck, garbage, wrong, slow, delayed, intermittent) answer
UNSUPPORTED, and the estimate does not drift while GPS is off (the SITL has no EKF).
"""

from __future__ import annotations

from collections.abc import Callable

from mavlink_bridge.mavlink import mavlink2
from mavlink_bridge.types import FlightMode
from plant_sitl.onboard.commander import ACCEPTED, DENIED, UNSUPPORTED, Commander, Decision, Failsafe

_M = mavlink2
EKF2_NOAID_TOUT_S = 5.0
_NEEDS_POSITION = frozenset({FlightMode.HOLD, FlightMode.MISSION, FlightMode.RTL, FlightMode.TAKEOFF,
                             FlightMode.POSCTL, FlightMode.OFFBOARD})


class GpsFailure:
    """The GPS receiver's injected state and the position validity that follows from it."""

    def __init__(self, announce: Callable[[int, str], None]) -> None:
        self._announce = announce
        self.off_since_s: float | None = None
        self._failsafe_done = False

    def inject(self, failure_type: int, instance: int, now_s: float) -> Decision:
        """INJECT_FAILURE param2/param3 for FAILURE_UNIT_SENSOR_GPS."""
        if instance not in (0, 1):
            return Decision(DENIED, f"No GPS instance {instance}")
        if failure_type == _M.FAILURE_TYPE_OFF:
            if self.off_since_s is None:
                self.off_since_s, self._failsafe_done = now_s, False
            self._announce(_M.MAV_SEVERITY_CRITICAL, "Injected GPS failure: off")
            return Decision(ACCEPTED)
        if failure_type == _M.FAILURE_TYPE_OK:
            self.off_since_s = None
            self._announce(_M.MAV_SEVERITY_INFO, "GPS restored")
            return Decision(ACCEPTED)
        return Decision(UNSUPPORTED, f"GPS failure type {failure_type} not simulated")

    @property
    def receiving(self) -> bool:
        """The receiver delivers fixes."""
        return self.off_since_s is None

    def position_valid(self, now_s: float) -> bool:
        """EKF2 still has a horizontal position (GPS on, or off for less than EKF2_NOAID_TOUT)."""
        return self.off_since_s is None or now_s - self.off_since_s < EKF2_NOAID_TOUT_S

    def update(self, now_s: float, commander: Commander) -> None:
        """Position lost while armed in a mode that needs it: descend (once per loss)."""
        if self.position_valid(now_s) or self._failsafe_done:
            return
        self._failsafe_done = True
        self._announce(_M.MAV_SEVERITY_CRITICAL, "Position estimate invalid (no GPS)")
        if commander.armed and commander.mode in _NEEDS_POSITION:
            commander.start_failsafe(Failsafe.POSITION_LOSS, "descend", now_s, "no position estimate")


__all__ = ["EKF2_NOAID_TOUT_S", "GpsFailure"]
