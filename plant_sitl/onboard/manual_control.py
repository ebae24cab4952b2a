"""MANUAL_CONTROL (id 69) and the stick-driven modes Position (POSCTL) and Altitude (ALTCTL), PX4-style.

Input [PX4 mavlink_receiver.cpp ``handle_message_manual_control``]: x -> pitch, y -> roll, r -> yaw, each /1000
(-1..1), z (0..1000) -> throttle ``z/1000*2-1`` (-1..1, centre 0); target_system ours or 0. COM_RC_IN_MODE picks
the sources: 0 RC only and 4 disabled ignore MAVLink (this SITL has no RC), 1..3 accept it. The source is
lost COM_RC_LOSS_T (0.5 s) after the last message.

Commander [PX4 ModeChecks ``mode_req_manual_control``]: POSCTL and ALTCTL need a manual-control source, else
the switch is refused ("No manual control input"). Losing it in those modes starts the NAV_RCL_ACT failsafe
(Hold, Return, Land, ...), after the COM_FAIL_ACT_T hold.

Sticks -> trajectory setpoint (PX4 ``FlightTaskManualAltitude`` / ``FlightTaskManualPosition``), a MPC_HOLD_DZ
dead zone on every stick (no expo):

* vertical (both modes): throttle above/below centre -> climb at up to MPC_Z_VEL_MAX_UP / descend at up to
  MPC_Z_VEL_MAX_DN; centred -> brake, then hold the altitude where the vertical speed fell below 0.3 m/s.
* yaw (both): yaw stick -> yaw rate up to MPC_MAN_Y_MAX deg/s, the heading integrated from it.
* POSCTL horizontal: pitch forward / roll right -> velocity in the heading frame, up to MPC_VEL_MANUAL;
  centred -> brake, then hold the position where the speed fell below 0.3 m/s.
* ALTCTL horizontal: the sticks tilt the vehicle (up to MPC_MAN_TILT_MAX); centred -> level (it drifts).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from mavlink_bridge.mavlink import mavlink2
from mavlink_bridge.types import Address, FlightMode
from plant_sitl.onboard.commander import Commander, Failsafe
from plant_sitl.onboard.nav_modes import NavMode
from plant_sitl.onboard.position_control import GRAVITY_M_S2, NAN3, NavState, TrajectorySetpoint

_M = mavlink2
NAN = math.nan
MANUAL_MODES = frozenset({FlightMode.POSCTL, FlightMode.ALTCTL})  # flown by ManualFlight
# Every mode that needs a manual-control source (PX4 mode_req_manual_control): these two and the stick-attitude
# modes of plant_sitl.onboard.manual_attitude.
NEEDS_MANUAL_CONTROL = MANUAL_MODES | {FlightMode.STABILIZED, FlightMode.MANUAL, FlightMode.ACRO}
_RCL_ACTIONS = {0: "hold", 1: "hold", 2: "return", 3: "land", 5: "terminate", 6: "disarm"}
_LOCK_SPEED_M_S = 0.3


@dataclass(frozen=True, slots=True)
class Sticks:
    """Normalised sticks: pitch (forward +), roll (right +), throttle (up +, centre 0), yaw (right +), -1..1."""

    pitch: float
    roll: float
    throttle: float
    yaw: float


class ManualControlInput:
    """The latest MANUAL_CONTROL, its liveness and the loss failsafe.

    Args:
        own: Our address (target_system check).
        param: Reads a parameter by PX4 name (COM_RC_IN_MODE, COM_RC_LOSS_T, NAV_RCL_ACT, MPC_*).
        announce: Called with (severity, text) for STATUSTEXT.
    """

    def __init__(self, own: Address, param: Callable[[str], float], announce: Callable[[int, str], None]) -> None:
        self.own = own
        self.param = param
        self._announce = announce
        self.sticks: Sticks | None = None
        self.last_s: float | None = None
        self.rejected = 0
        self._was_alive = False

    def handle(self, msg: Any, now_s: float) -> None:
        """MANUAL_CONTROL received; ignored when COM_RC_IN_MODE excludes MAVLink or it is not for us."""
        if int(self.param("COM_RC_IN_MODE")) not in (1, 2, 3) or int(msg.target) not in (0, self.own.system_id):
            self.rejected += 1
            return
        values = [float(msg.x) / 1000.0, float(msg.y) / 1000.0, float(msg.z) / 1000.0 * 2.0 - 1.0,
                  float(msg.r) / 1000.0]
        if not all(math.isfinite(v) for v in values):
            self.rejected += 1
            return
        pitch, roll, throttle, yaw = (max(-1.0, min(1.0, v)) for v in values)
        self.sticks, self.last_s = Sticks(pitch, roll, throttle, yaw), now_s

    def alive(self, now_s: float) -> bool:
        """A MANUAL_CONTROL younger than COM_RC_LOSS_T arrived."""
        return self.last_s is not None and now_s - self.last_s <= self.param("COM_RC_LOSS_T")

    def current(self, now_s: float) -> Sticks | None:
        """The sticks while the source is alive, else None."""
        return self.sticks if self.alive(now_s) else None

    def update(self, now_s: float, commander: Commander) -> None:
        """Manual control loss in a mode that needs it: NAV_RCL_ACT through the commander's failsafe (once per loss)."""
        alive = self.alive(now_s)
        if self._was_alive and not alive and commander.armed and commander.mode in NEEDS_MANUAL_CONTROL:
            self._announce(_M.MAV_SEVERITY_CRITICAL, "Manual control lost")
            action = _RCL_ACTIONS.get(int(self.param("NAV_RCL_ACT")), "return")
            commander.start_failsafe(Failsafe.MANUAL_CONTROL_LOSS, action, now_s, "manual control lost")
        self._was_alive = alive


def _dead_zone(x: float, dz: float) -> float:
    return math.copysign(max(0.0, abs(x) - dz) / (1.0 - dz), x) if dz < 1.0 else 0.0


class ManualFlight(NavMode):
    """POSCTL (``position=True``) or ALTCTL from :class:`ManualControlInput` sticks (module docstring)."""

    def __init__(self, manual: ManualControlInput, *, position: bool) -> None:
        super().__init__()
        self.manual, self.position = manual, position
        self._xy_lock: tuple[float, float] | None = None
        self._z_lock: float | None = None
        self._yaw = NAN
        self._t = NAN

    def _start(self, state: NavState, time_s: float) -> None:
        self._xy_lock, self._z_lock, self._yaw, self._t = None, None, state.yaw_rad, time_s

    def _update(self, state: NavState, time_s: float) -> TrajectorySetpoint:
        p = self.manual.param
        sticks = self.manual.current(time_s) or Sticks(0.0, 0.0, 0.0, 0.0)  # lost: hold (the failsafe acts)
        dz = min(max(p("MPC_HOLD_DZ"), 0.0), 0.9)
        dt = time_s - self._t if math.isfinite(self._t) else 0.0
        self._t = time_s
        yaw_rate = _dead_zone(sticks.yaw, dz) * math.radians(p("MPC_MAN_Y_MAX"))
        if not math.isfinite(self._yaw):
            self._yaw = state.yaw_rad
        self._yaw = math.remainder(self._yaw + yaw_rate * max(0.0, min(dt, 0.1)), 2.0 * math.pi)
        pos, vel, acc = list(NAN3), list(NAN3), list(NAN3)
        x, y, z = state.position_ned_m
        vx, vy, vz = state.velocity_ned_m_s
        # Vertical.
        thr = _dead_zone(sticks.throttle, dz)
        if thr == 0.0:
            if self._z_lock is None and abs(vz) < _LOCK_SPEED_M_S:
                self._z_lock = z
            pos[2], vel[2] = (self._z_lock, 0.0) if self._z_lock is not None else (NAN, 0.0)
        else:
            self._z_lock = None
            vel[2] = -thr * (p("MPC_Z_VEL_MAX_UP") if thr > 0.0 else p("MPC_Z_VEL_MAX_DN"))
        # Horizontal, sticks in the heading frame.
        fwd, right = _dead_zone(sticks.pitch, dz), _dead_zone(sticks.roll, dz)
        c, s = math.cos(self._yaw), math.sin(self._yaw)
        if not self.position:
            self._xy_lock = None
            tilt = math.radians(p("MPC_MAN_TILT_MAX"))
            a_f, a_r = (GRAVITY_M_S2 * math.tan(tilt * u) for u in (fwd, right))
            acc[0], acc[1] = c * a_f - s * a_r, s * a_f + c * a_r
        elif fwd == 0.0 and right == 0.0:
            if self._xy_lock is None and math.hypot(vx, vy) < _LOCK_SPEED_M_S:
                self._xy_lock = (x, y)
            vel[0] = vel[1] = 0.0
            if self._xy_lock is not None:
                pos[0], pos[1] = self._xy_lock
        else:
            self._xy_lock = None
            v_max = p("MPC_VEL_MANUAL")
            vel[0], vel[1] = v_max * (c * fwd - s * right), v_max * (s * fwd + c * right)
        return TrajectorySetpoint((pos[0], pos[1], pos[2]), (vel[0], vel[1], vel[2]), (acc[0], acc[1], acc[2]),
                                  self._yaw, yaw_rate)


__all__ = ["MANUAL_MODES", "NEEDS_MANUAL_CONTROL", "ManualControlInput", "ManualFlight", "Sticks"]
