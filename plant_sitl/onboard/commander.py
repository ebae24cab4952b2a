"""PX4 commander in miniature: arming, mode changes, offboard signal and failsafes.

Follows PX4 ``commander/Commander.cpp``, ``failsafe/failsafe.cpp`` and
``HealthAndArmingChecks`` as summarised in ``shared/reference/px4_mavlink_facts.md`` §3:

* Boot mode is HOLD; after a disarm the mode goes back to HOLD (UserModeIntention).
* OFFBOARD is accepted (and arming in OFFBOARD allowed) only while the offboard signal is
  alive: the last valid setpoint is younger than COM_OF_LOSS_T.
* Offboard loss in OFFBOARD: COM_OBL_RC_ACT picks the action; 0..2 need a pilot, and without
  RC (always, in this SITL) NAV_RCL_ACT applies instead. The vehicle holds for
  COM_FAIL_ACT_T before the action ("for the user to realise"), as PX4 does.
* COM_DISARM_LAND auto-disarm after landing, COM_DISARM_PRFLT after arming without takeoff.
* Forced disarm (21196) works in flight; force does not skip arming checks from MAVLink.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum

from mavlink_bridge.mavlink import mavlink2
from mavlink_bridge.types import FlightMode

log = logging.getLogger(__name__)

ACCEPTED = mavlink2.MAV_RESULT_ACCEPTED
TEMPORARILY_REJECTED = mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
DENIED = mavlink2.MAV_RESULT_DENIED
UNSUPPORTED = mavlink2.MAV_RESULT_UNSUPPORTED

# COM_OBL_RC_ACT values (PX4 commander_params).
_OBL_POSITION, _OBL_ALTITUDE, _OBL_STABILIZED = 0, 1, 2
_OBL_ACTIONS = {3: "return", 4: "land", 5: "hold", 6: "terminate", 7: "disarm"}
# NAV_RCL_ACT values.
_RCL_ACTIONS = {0: "hold", 1: "hold", 2: "return", 3: "land", 5: "terminate", 6: "disarm"}

_MODES_ALLOWED = frozenset(
    {
        FlightMode.HOLD,
        FlightMode.POSCTL,
        FlightMode.ALTCTL,
        FlightMode.OFFBOARD,
        FlightMode.TAKEOFF,
        FlightMode.LAND,
        FlightMode.RTL,
        FlightMode.MISSION,
        FlightMode.STABILIZED,  # the stick modes of plant_sitl.onboard.manual_attitude
        FlightMode.MANUAL,
        FlightMode.ACRO,
    }
)


class Failsafe(Enum):
    """Active failsafe, if any."""

    NONE = "none"
    OFFBOARD_LOSS = "offboard_loss"
    DATA_LINK_LOSS = "data_link_loss"  # NAV_DLL_ACT (plant_sitl.onboard.link_loss)
    MANUAL_CONTROL_LOSS = "manual_control_loss"  # NAV_RCL_ACT in POSCTL/ALTCTL (plant_sitl.onboard.manual_control)
    POSITION_LOSS = "position_loss"  # GPS off -> descend (plant_sitl.onboard.sensor_failures)


@dataclass(frozen=True, slots=True)
class Decision:
    """A command outcome: MAV_RESULT and the STATUSTEXT to send with it (may be empty)."""

    result: int
    text: str = ""

    @property
    def accepted(self) -> bool:
        """True for MAV_RESULT_ACCEPTED."""
        return self.result == ACCEPTED


class Commander:
    """Arming, modes and failsafes; time is the vehicle's simulated time in seconds.

    Args:
        param: Reads a parameter by PX4 name (COM_OF_LOSS_T, COM_OBL_RC_ACT, ...).
        announce: Called with (severity, text) for STATUSTEXT.
    """

    def __init__(self, param: Callable[[str], float], announce: Callable[[int, str], None]) -> None:
        self._param = param
        self._announce = announce
        self.armed = False
        self.mode = FlightMode.HOLD
        self.terminated = False
        self.failsafe = Failsafe.NONE
        self._failsafe_action_at: float | None = None
        self._failsafe_action = ""
        self._last_offboard_setpoint_s = -1e9
        self._armed_at = 0.0
        self._landed_since: float | None = None
        self._has_taken_off = False
        self.mode_changes = 0
        self.preflight_ok = True
        self.preflight_reason = ""

    # Offboard signal -------------------------------------------------------------------------
    def offboard_setpoint(self, now_s: float) -> None:
        """A valid offboard setpoint arrived (proof of life)."""
        self._last_offboard_setpoint_s = now_s

    def offboard_signal_alive(self, now_s: float) -> bool:
        """PX4 offboardCheck: the last setpoint is younger than COM_OF_LOSS_T."""
        return now_s - self._last_offboard_setpoint_s < self._param("COM_OF_LOSS_T")

    # Commands ----------------------------------------------------------------------------------
    def arm(self, now_s: float, landed: bool) -> Decision:
        """MAV_CMD_COMPONENT_ARM_DISARM param1 = 1."""
        if self.armed:
            return Decision(ACCEPTED)
        if self.terminated:
            return Decision(TEMPORARILY_REJECTED, "Arming denied: flight termination active")
        if not self.preflight_ok:
            return Decision(TEMPORARILY_REJECTED, f"Arming denied: {self.preflight_reason}")
        if not landed:
            return Decision(TEMPORARILY_REJECTED, "Arming denied: vehicle not landed")
        if self.mode == FlightMode.OFFBOARD and not self.offboard_signal_alive(now_s):
            return Decision(TEMPORARILY_REJECTED, "Arming denied: No offboard signal")
        if self.mode in (FlightMode.LAND, FlightMode.RTL):
            return Decision(TEMPORARILY_REJECTED, f"Arming denied: not possible in {self.mode.value}")
        self.armed = True
        self._armed_at = now_s
        self._has_taken_off = False
        self._landed_since = None
        self._announce(mavlink2.MAV_SEVERITY_INFO, "Armed by external command")
        return Decision(ACCEPTED)

    def disarm(self, now_s: float, landed: bool, *, forced: bool, reason: str = "external command") -> Decision:
        """MAV_CMD_COMPONENT_ARM_DISARM param1 = 0 (forced with param2 = 21196)."""
        if not self.armed:
            return Decision(ACCEPTED)
        if not landed and not forced:
            return Decision(TEMPORARILY_REJECTED, "Disarming denied: not landed")
        self.armed = False
        self.failsafe = Failsafe.NONE
        self._failsafe_action_at = None
        self._set_mode(FlightMode.HOLD)
        self._announce(mavlink2.MAV_SEVERITY_INFO, f"Disarmed by {reason}")
        return Decision(ACCEPTED)

    def request_mode(self, mode: FlightMode, now_s: float) -> Decision:
        """DO_SET_MODE with PX4 custom main/sub modes."""
        if mode not in _MODES_ALLOWED:
            return Decision(TEMPORARILY_REJECTED, f"Switching to {mode.value} is not supported")
        if mode == FlightMode.OFFBOARD and not self.offboard_signal_alive(now_s):
            return Decision(TEMPORARILY_REJECTED, "Switching to Offboard is currently not possible: No offboard signal")
        if mode == FlightMode.TAKEOFF and not self.armed:
            return Decision(TEMPORARILY_REJECTED, "Takeoff denied: disarmed")
        if self.failsafe is not Failsafe.NONE and mode == FlightMode.OFFBOARD:
            self.failsafe = Failsafe.NONE
        if self.failsafe is not Failsafe.NONE:
            # A user mode change ends the hold-before-action delay (PX4 lets the user take over).
            self.failsafe = Failsafe.NONE
            self._failsafe_action_at = None
        self._set_mode(mode)
        return Decision(ACCEPTED)

    def terminate(self) -> Decision:
        """MAV_CMD_DO_FLIGHTTERMINATION: motors off for good."""
        if not self.armed:
            return Decision(DENIED, "Flight termination needs an armed vehicle")
        self.terminated = True
        self.armed = False
        self._announce(mavlink2.MAV_SEVERITY_CRITICAL, "Flight termination active")
        return Decision(ACCEPTED)

    def auto_mode_done(self, mode: FlightMode) -> None:
        """The navigator finished an AUTO mode (e.g. TAKEOFF -> HOLD, COM_TAKEOFF_ACT = 0)."""
        if self.mode == mode and mode == FlightMode.TAKEOFF:
            self._set_mode(FlightMode.HOLD)

    # Periodic ----------------------------------------------------------------------------------
    def update(self, now_s: float, landed: bool) -> None:
        """Failsafes and auto-disarm; call at the vehicle's control rate."""
        if not self.armed:
            return
        if not landed:
            self._has_taken_off = True
            self._landed_since = None
        elif self._landed_since is None:
            self._landed_since = now_s
        if self.mode == FlightMode.OFFBOARD and not self.offboard_signal_alive(now_s):
            self._offboard_lost(now_s)
        if self.failsafe is not Failsafe.NONE and self._failsafe_action_at is not None:
            if now_s >= self._failsafe_action_at:
                self._failsafe_action_at = None
                self._run_action(self._failsafe_action, now_s, landed)
        self._auto_disarm(now_s, landed)

    def _auto_disarm(self, now_s: float, landed: bool) -> None:
        if not self.armed or not landed or self._landed_since is None:
            return
        if self._has_taken_off:
            delay = self._param("COM_DISARM_LAND")
            if delay > 0 and now_s - self._landed_since >= delay:
                self.disarm(now_s, landed, forced=False, reason="auto disarm on land")
        else:
            delay = self._param("COM_DISARM_PRFLT")
            if delay > 0 and now_s - max(self._armed_at, self._landed_since) >= delay:
                self.disarm(now_s, landed, forced=False, reason="auto disarm: no takeoff")

    def _offboard_lost(self, now_s: float) -> None:
        action = _OBL_ACTIONS.get(int(self._param("COM_OBL_RC_ACT")))
        if action is None:  # Position/Altitude/Stabilized need RC, which this SITL never has.
            action = _RCL_ACTIONS.get(int(self._param("NAV_RCL_ACT")), "return")
        self.start_failsafe(Failsafe.OFFBOARD_LOSS, action, now_s, "offboard control lost")

    def start_failsafe(self, kind: Failsafe, action: str, now_s: float, what: str) -> None:
        """Hold COM_FAIL_ACT_T (return/land), then run ``action`` (return, land, descend, hold, terminate, disarm)."""
        self.failsafe = kind
        self._failsafe_action = action
        delay = max(0.0, self._param("COM_FAIL_ACT_T"))
        self._announce(
            mavlink2.MAV_SEVERITY_CRITICAL,
            f"Failsafe: {what}, {action} in {delay:.1f} s" if delay > 0 else f"Failsafe: {what}, activating {action}",
        )
        if delay > 0 and action not in ("terminate", "disarm", "hold", "descend"):
            self._set_mode(FlightMode.HOLD)
            self._failsafe_action_at = now_s + delay
        else:
            self._failsafe_action_at = now_s

    def _run_action(self, action: str, now_s: float, landed: bool) -> None:
        if action == "return":
            self._set_mode(FlightMode.RTL)
        elif action in ("land", "descend"):  # descend: PX4 DESCEND, shown as AUTO/LAND
            self._set_mode(FlightMode.LAND)
        elif action == "hold":
            self._set_mode(FlightMode.HOLD)
        elif action == "terminate":
            self.terminate()
        elif action == "disarm":
            self.disarm(now_s, landed, forced=True, reason="failsafe")

    def _set_mode(self, mode: FlightMode) -> None:
        if mode != self.mode:
            log.info("mode %s -> %s", self.mode.value, mode.value)
            self.mode = mode
            self.mode_changes += 1


__all__ = ["ACCEPTED", "DENIED", "TEMPORARILY_REJECTED", "UNSUPPORTED", "Commander", "Decision", "Failsafe"]
