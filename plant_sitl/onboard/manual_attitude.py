"""Stabilized and Acro: MANUAL_CONTROL sticks straight to an attitude or body-rate setpoint, PX4-style.

The sticks come from :class:`~plant_sitl.onboard.manual_control.ManualControlInput` (COM_RC_IN_MODE,
COM_RC_LOSS_T); like POSCTL and ALTCTL, these modes need a live manual-control source (PX4 ModeChecks
``mode_req_manual_control``) and losing it runs NAV_RCL_ACT. No position controller is involved: the setpoint goes
to the inner loop as an offboard SET_ATTITUDE_TARGET would.

* **Stabilized** (also PX4's multicopter MANUAL, which flies the same way) [PX4 ``mc_att_control``
  ``generate_attitude_setpoint``]: roll and pitch sticks form one tilt vector ``(roll, -pitch) * MPC_MAN_TILT_MAX``
  about the heading frame's x and y axes, its length capped at MPC_MAN_TILT_MAX; the yaw stick sets a yaw rate up
  to MPC_MAN_Y_MAX deg/s, integrated into the heading (reset to the measured heading while landed). Thrust is the
  throttle curve of MPC_THR_CURVE = 0 (``throttle_curve``): stick -1, 0, +1 -> MPC_MANTHR_MIN, MPC_THR_HOVER,
  MPC_THR_MAX, linear in between; with MPC_THR_CURVE = 1 linear from MPC_MANTHR_MIN to MPC_THR_MAX.
* **Acro** [PX4 ``mc_rate_control``]: the sticks are body rates, roll and yaw as they are and pitch negated
  (stick forward = nose down), scaled by MC_ACRO_R_MAX, MC_ACRO_P_MAX, MC_ACRO_Y_MAX deg/s; thrust
  ``(throttle + 1) / 2``. Body-rate setpoints always fly the PX4 rate loop, whatever SIM_INNER_LOOP selects
  (:meth:`plant_sitl.onboard.inner_loops.plugin.InnerLoopPlugin.select`).

Not modelled: the stick expo (MC_ACRO_EXPO, MC_ACRO_SUPEXPO; linear here) and PX4's arming check on the throttle
stick position.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from mavlink_bridge.frames import quat_multiply
from mavlink_bridge.types import AttitudeSetpoint, FlightMode, Quat
from plant_sitl.onboard.manual_control import ManualControlInput, Sticks

STICK_ATTITUDE_MODES = frozenset({FlightMode.STABILIZED, FlightMode.MANUAL, FlightMode.ACRO})
_CENTRED = Sticks(0.0, 0.0, 0.0, 0.0)


def throttle_curve(throttle: float, param: Callable[[str], float]) -> float:
    """Collective thrust for a throttle stick in -1..1 (PX4 ``throttle_curve``, MPC_THR_CURVE 0 or 1)."""
    lo, hover, hi = param("MPC_MANTHR_MIN"), param("MPC_THR_HOVER"), param("MPC_THR_MAX")
    u = max(-1.0, min(1.0, throttle))
    if int(param("MPC_THR_CURVE")) == 1:
        thrust = lo + (hi - lo) * (u + 1.0) / 2.0
    else:
        thrust = lo + (hover - lo) * (u + 1.0) if u < 0.0 else hover + (hi - hover) * u
    return max(0.0, min(1.0, thrust))


def tilt_quaternion(sticks: Sticks, tilt_max_rad: float, yaw_rad: float) -> Quat:
    """The Stabilized attitude: the stick tilt vector about the heading frame's axes, then the heading."""
    vx, vy = sticks.roll * tilt_max_rad, -sticks.pitch * tilt_max_rad
    angle = math.hypot(vx, vy)
    if angle > tilt_max_rad > 0.0:
        vx, vy, angle = vx * tilt_max_rad / angle, vy * tilt_max_rad / angle, tilt_max_rad
    if angle > 1e-9:
        s = math.sin(angle / 2.0) / angle
        q_tilt: Quat = (math.cos(angle / 2.0), vx * s, vy * s, 0.0)
    else:
        q_tilt = (1.0, 0.0, 0.0, 0.0)
    q_yaw: Quat = (math.cos(yaw_rad / 2.0), 0.0, 0.0, math.sin(yaw_rad / 2.0))
    return quat_multiply(q_yaw, q_tilt)


class StickAttitude:
    """Stabilized / Acro setpoints from the sticks (module docstring); lost sticks read as centred.

    Args:
        manual: The MANUAL_CONTROL source.
        param: Reads a parameter by PX4 name.
    """

    def __init__(self, manual: ManualControlInput, param: Callable[[str], float]) -> None:
        self.manual, self._param = manual, param
        self._yaw_rad = math.nan
        self._t_s = math.nan

    def start(self, yaw_rad: float, time_s: float) -> None:
        """Entering the mode: hold the current heading."""
        self._yaw_rad, self._t_s = yaw_rad, time_s

    def update(self, mode: FlightMode, time_s: float, yaw_rad: float, *, landed: bool) -> AttitudeSetpoint:
        """The setpoint for this tick in ``mode`` (one of :data:`STICK_ATTITUDE_MODES`)."""
        p = self._param
        sticks = self.manual.current(time_s) or _CENTRED
        if mode == FlightMode.ACRO:
            limits = (p("MC_ACRO_R_MAX"), p("MC_ACRO_P_MAX"), p("MC_ACRO_Y_MAX"))
            rates = (sticks.roll * math.radians(limits[0]), -sticks.pitch * math.radians(limits[1]),
                     sticks.yaw * math.radians(limits[2]))
            return AttitudeSetpoint(None, max(0.0, min(1.0, (sticks.throttle + 1.0) / 2.0)), rates)
        dt = time_s - self._t_s if math.isfinite(self._t_s) else 0.0
        self._t_s = time_s
        yaw_rate = sticks.yaw * math.radians(p("MPC_MAN_Y_MAX"))
        if landed or not math.isfinite(self._yaw_rad):
            self._yaw_rad = yaw_rad
        else:
            self._yaw_rad = math.remainder(self._yaw_rad + yaw_rate * max(0.0, min(dt, 0.1)), 2.0 * math.pi)
        q = tilt_quaternion(sticks, math.radians(p("MPC_MAN_TILT_MAX")), self._yaw_rad)
        return AttitudeSetpoint(q, throttle_curve(sticks.throttle, p), (0.0, 0.0, yaw_rate))


__all__ = ["STICK_ATTITUDE_MODES", "StickAttitude", "throttle_curve", "tilt_quaternion"]
