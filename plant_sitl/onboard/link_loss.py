"""GCS data-link loss failsafe, as PX4's commander (``Commander::dataLinkCheck``) and failsafe framework run it.

* PX4 counts HEARTBEATs of type MAV_TYPE_GCS on any MAVLink instance (``telemetry_status.heartbeat_type_gcs``).
  Only once one has been seen can the link be lost: after COM_DL_LOSS_T seconds without one, the critical
  STATUSTEXT "Connection to ground station lost"; a GCS heartbeat after that gives "Data link regained".
* NAV_DLL_ACT picks the action while armed: 0 disabled (the text only), 1 Hold, 2 Return, 3 Land, 5 Terminate,
  6 Disarm (``fromNavDllOrRclActParam``). Return and Land first hold COM_FAIL_ACT_T, as every PX4 failsafe
  (:meth:`plant_sitl.onboard.commander.Commander.start_failsafe`). In Land the loss is ignored
  (``data_link_loss_ignored``).
* COM_DLL_EXCEPT (bitmask, PX4 ``failsafe.cpp`` ``DatalinkLossExceptionBits``): bit 0 Mission, bit 1 Hold,
  bit 2 Offboard. In a mode whose bit is set the loss is still reported but NAV_DLL_ACT is not run.
* The action is not undone when the link comes back (PX4 clears it on a mode change or disarm).

Not modelled: the high-latency link.
"""

from __future__ import annotations

from collections.abc import Callable

from mavlink_bridge.mavlink import mavlink2
from mavlink_bridge.types import FlightMode
from plant_sitl.onboard.commander import Commander, Failsafe

_M = mavlink2
_DLL_ACTIONS = {1: "hold", 2: "return", 3: "land", 5: "terminate", 6: "disarm"}
# COM_DLL_EXCEPT bits (PX4 DatalinkLossExceptionBits): the modes in which the loss does not run NAV_DLL_ACT.
DLL_EXCEPTION_BITS = {FlightMode.MISSION: 1 << 0, FlightMode.HOLD: 1 << 1, FlightMode.OFFBOARD: 1 << 2}


class DataLinkMonitor:
    """GCS heartbeat watchdog; :meth:`update` starts the NAV_DLL_ACT failsafe on the commander.

    Args:
        param: Reads a parameter by PX4 name (COM_DL_LOSS_T, NAV_DLL_ACT, COM_DLL_EXCEPT).
        announce: Called with (severity, text) for STATUSTEXT.
    """

    def __init__(self, param: Callable[[str], float], announce: Callable[[int, str], None]) -> None:
        self._param = param
        self._announce = announce
        self.last_gcs_heartbeat_s: float | None = None
        self.lost = False
        self.losses = 0

    def heartbeat(self, now_s: float, mav_type: int) -> None:
        """A HEARTBEAT arrived; only MAV_TYPE_GCS ones count."""
        if int(mav_type) != _M.MAV_TYPE_GCS:
            return
        self.last_gcs_heartbeat_s = now_s
        if self.lost:
            self.lost = False
            self._announce(_M.MAV_SEVERITY_INFO, "Data link regained")

    def update(self, now_s: float, commander: Commander) -> None:
        """Detect the loss (once per loss) and start the failsafe when armed."""
        last = self.last_gcs_heartbeat_s
        if last is None or self.lost or now_s - last <= self._param("COM_DL_LOSS_T"):
            return
        self.lost = True
        self.losses += 1
        self._announce(_M.MAV_SEVERITY_CRITICAL, "Connection to ground station lost")
        action = _DLL_ACTIONS.get(int(self._param("NAV_DLL_ACT")))
        if action is None or not commander.armed or commander.mode == FlightMode.LAND:
            return
        if int(self._param("COM_DLL_EXCEPT")) & DLL_EXCEPTION_BITS.get(commander.mode, 0):
            return  # the loss is ignored in this mode (COM_DLL_EXCEPT)
        commander.start_failsafe(Failsafe.DATA_LINK_LOSS, action, now_s, "GCS connection lost")


__all__ = ["DLL_EXCEPTION_BITS", "DataLinkMonitor"]
