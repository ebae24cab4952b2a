"""Onboard multicopter position controller: PX4 ``mc_pos_control`` in Python.

A :class:`TrajectorySetpoint` (position / velocity / acceleration, NaN = "not controlled") and the
current :class:`NavState` become an attitude quaternion and a collective thrust for the inner loop.
It follows PX4 ``src/modules/mc_pos_control``:

* ``PositionControl::_positionControl``: ``v_sp = v_ff + K_p (p_sp - p)`` per axis, each term only if
  finite; horizontal norm limited by ``ControlMath::constrainXY`` (the position term has priority),
  vertical clamped to ``[-speed_up, speed_down]``.
* ``_velocityControl``: ``a_sp = a_ff + P e_v + I - D v_dot`` (acceleration-unit gains ``MPC_*_VEL_*_ACC``),
  vertical integrator clamped to +-g and frozen while the thrust is at a limit, horizontal tracking
  anti-windup with gain ``2 / P_xy``; vertical thrust has priority over horizontal, keeping a
  ``MPC_THR_XY_MARG`` margin.
* ``_accelerationControl``: body z = normalize(-a_x, -a_y, g) (``MPC_ACC_DECOUPLE``), tilt limited to
  ``MPC_TILTMAX_AIR``, thrust ``T_z = a_z h/g - h`` projected on body z and at least ``MPC_THR_MIN``.
* ``ControlMath::bodyzToAttitude``: the quaternion from body z and the yaw setpoint (these ControlMath helpers
  are in :mod:`plant_sitl.onboard.control_math`).
* ``MulticopterPositionControl::Run``: the takeoff state machine (``TakeoffHandling``: spool-up, ramp of the
  upward velocity limit from ``-g / MPC_Z_VEL_P_ACC`` over ``MPC_TKO_RAMP_T``), ground idle while landed or
  with ground contact, the 200 ms fallback to the last valid setpoint and ``generateFailsafeSetpoint``.

Deviations: velocity is not notch/low-pass filtered; ``v_dot`` is a first-order low-passed
(``MPC_VELD_LP``) finite difference; the tilt limit switches without PX4's slew rate; ``want_takeoff`` uses
the FlightTask thresholds (0.2 m, 0.3 m/s, 0.5 m/s^2) in every mode.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

from mavlink_bridge.frames import yaw_of
from mavlink_bridge.types import AttitudeSetpoint, PositionTarget, Vec3, VehicleState
from plant_sitl.onboard.control_math import (
    _add_if_not_nan,
    _constrain_xy,
    _limit_tilt,
    _px4_constrain,
    body_z_to_attitude,
)
from plant_sitl.parameters.px4_groups import PositionControlGains

NAN = math.nan
NAN3: Vec3 = (NAN, NAN, NAN)
GRAVITY_M_S2 = 9.80665  # CONSTANTS_ONE_G
_LAST_VALID_TIMEOUT_S = 0.2
_IDLE_ACCEL: Vec3 = (0.0, 0.0, 100.0)  # PX4: "high downwards acceleration to make sure there's no thrust"


@dataclass(frozen=True, slots=True)
class TrajectorySetpoint:
    """PX4 ``trajectory_setpoint``: NaN components are not controlled; NaN yaw = current heading."""

    position_ned_m: Vec3 = NAN3
    velocity_ned_m_s: Vec3 = NAN3
    acceleration_ned_m_s2: Vec3 = NAN3
    yaw_rad: float = NAN
    yaw_rate_rad_s: float = NAN

    @classmethod
    def from_position_target(cls, target: PositionTarget) -> TrajectorySetpoint:
        """Map an offboard SET_POSITION_TARGET_LOCAL_NED (``None`` = ignored) as PX4 does (ignored -> NaN)."""
        return cls(
            target.position_ned_m or NAN3,
            target.velocity_ned_m_s or NAN3,
            target.acceleration_ned_m_s2 or NAN3,
            NAN if target.yaw_rad is None else target.yaw_rad,
            NAN if target.yaw_rate_rad_s is None else target.yaw_rate_rad_s,
        )


@dataclass(frozen=True, slots=True)
class NavState:
    """What the onboard position controller and navigator read each step (estimate, NED)."""

    time_s: float
    position_ned_m: Vec3
    velocity_ned_m_s: Vec3
    yaw_rad: float
    landed: bool = False

    @classmethod
    def from_vehicle_state(cls, state: VehicleState, *, landed: bool = False) -> NavState:
        """Build from a :class:`VehicleState`; yaw is the heading of its attitude."""
        return cls(state.time_s, state.position_ned_m, state.velocity_ned_m_s, yaw_of(state.attitude_wxyz), landed)


class TakeoffState(IntEnum):
    """PX4 ``TakeoffState`` (takeoff_status.takeoff_state)."""

    DISARMED = 1
    SPOOLUP = 2
    READY_FOR_TAKEOFF = 3
    RAMPUP = 4
    FLIGHT = 5


@dataclass(frozen=True, slots=True)
class PositionControlOutput:
    """One controller step: the inner-loop setpoint plus PX4's internal setpoints for logging."""

    attitude_setpoint: AttitudeSetpoint  # attitude FRD->NED + collective thrust, body rates None
    yaw_rate_ff_rad_s: float  # PX4 yaw_sp_move_rate (world-z rate; the attitude loop adds it)
    thrust_ned: Vec3  # normalized thrust vector (PX4 thr_sp)
    acceleration_setpoint_ned_m_s2: Vec3
    velocity_setpoint_ned_m_s: Vec3  # after the position loop and limits; NaN where not controlled
    yaw_setpoint_rad: float
    takeoff_state: TakeoffState
    fault: bool  # invalid state/setpoint: a fallback or failsafe setpoint was flown

    @property
    def thrust_normalized(self) -> float:
        """Collective thrust in [0, 1]."""
        return self.attitude_setpoint.thrust_normalized


_fin = math.isfinite  # an alias, not a wrapper: one call less on the 4 ms control path


def _input_valid(sp: TrajectorySetpoint, pos: Vec3, vel: Vec3, vel_dot: Vec3) -> bool:
    """PositionControl::_inputValid."""
    p, v, a = sp.position_ned_m, sp.velocity_ned_m_s, sp.acceleration_ned_m_s2
    for i in range(3):
        if not (_fin(p[i]) or _fin(v[i]) or _fin(a[i])):
            return False
        if _fin(p[i]) and not _fin(pos[i]):
            return False
        if _fin(v[i]) and not (_fin(vel[i]) and _fin(vel_dot[i])):
            return False
    return _fin(p[0]) == _fin(p[1]) and _fin(v[0]) == _fin(v[1]) and _fin(a[0]) == _fin(a[1])


def _wants_takeoff(sp: TrajectorySetpoint, z_m: float) -> bool:
    """FlightTask::_checkTakeoff: a setpoint 0.2 m above, a 0.3 m/s climb or a 0.5 m/s^2 upward acceleration."""
    pz, vz, az = sp.position_ned_m[2], sp.velocity_ned_m_s[2], sp.acceleration_ned_m_s2[2]
    return (_fin(pz) and _fin(z_m) and pz < z_m - 0.2) or (_fin(vz) and vz < -0.3) or (_fin(az) and az < -0.5)


class PositionController:
    """PX4-like multicopter position/velocity/acceleration controller (see the module docstring).

    ``update`` never raises: invalid input flies PX4's fallback, and ``fault_count`` counts such steps.
    """

    def __init__(self, gains: PositionControlGains | None = None) -> None:
        self._g = gains or PositionControlGains()
        self._hover = self._g.hover_thrust
        self.fault_count = 0
        self._takeoff_state = TakeoffState.DISARMED
        self._armed_time_s = 0.0
        self._ramp_progress = 0.0
        self._last_valid: TrajectorySetpoint | None = None
        self._last_valid_time_s = -math.inf
        self._last_yaw = 0.0
        self.reset()

    @property
    def gains(self) -> PositionControlGains:
        """The gains in use."""
        return self._g

    @property
    def takeoff_state(self) -> TakeoffState:
        """The takeoff state machine's state."""
        return self._takeoff_state

    @property
    def hover_thrust(self) -> float:
        """The hover thrust in use (MPC_THR_HOVER or the last :meth:`set_hover_thrust`)."""
        return self._hover

    def set_gains(self, gains: PositionControlGains) -> None:
        """Swap the gains (parameter change), keeping integrators."""
        self._g = gains
        self._hover = gains.hover_thrust

    def set_hover_thrust(self, hover_thrust: float) -> None:
        """PositionControl::updateHoverThrust: change hover thrust and shift the z integrator to keep thrust."""
        if not (_fin(hover_thrust) and self._g.thrust_min < hover_thrust < self._g.thrust_max):
            return
        prev, self._hover = self._hover, hover_thrust
        az = self._acc_sp_z if _fin(self._acc_sp_z) else 0.0
        self._vel_int[2] += (az - GRAVITY_M_S2) * prev / hover_thrust + GRAVITY_M_S2 - az

    def reset(self) -> None:
        """Clear integrators and the velocity-derivative filter (on a mode change)."""
        self._vel_int = [0.0, 0.0, 0.0]
        self._prev_vel: Vec3 | None = None
        self._vel_dot = [0.0, 0.0, 0.0]
        self._acc_sp_z = NAN

    def update(self, setpoint: TrajectorySetpoint, state: NavState, dt_s: float, *, armed: bool = True,
               ground_contact: bool = False) -> PositionControlOutput:
        """Run one step (PX4 ``MulticopterPositionControl::Run`` + ``PositionControl::update``).

        Args:
            setpoint: The trajectory setpoint (NaN = not controlled).
            state: Current estimate; ``state.landed`` comes from the land detector.
            dt_s: Time since the previous step (clamped to PX4's 2..40 ms; <= 0 or NaN: no integration).
            armed: Vehicle armed; disarmed gives idle output and restarts the takeoff state machine.
            ground_contact: Land detector ground contact; while flying this cuts thrust to MPC_THR_MIN.
        """
        try:
            return self._update(setpoint, state, dt_s, armed, ground_contact)
        except Exception:  # last resort: in-flight code must not raise
            self.fault_count += 1
            self.reset()
            return self._output(self._level_thrust(), NAN3, NAN3, self._last_yaw, 0.0, True)

    def _update(self, sp: TrajectorySetpoint, st: NavState, dt_s: float, armed: bool,
                ground_contact: bool) -> PositionControlOutput:
        g = self._g
        dt = min(max(dt_s, 0.002), 0.04) if _fin(dt_s) and dt_s > 0.0 else 0.0
        pos, vel = st.position_ned_m, st.velocity_ned_m_s
        vel_dot = self._velocity_derivative(vel, dt)
        if _fin(st.yaw_rad):
            self._last_yaw = st.yaw_rad
        yaw = self._last_yaw
        self._update_takeoff_state(armed, st.landed, _wants_takeoff(sp, pos[2]), dt)
        flying = self._takeoff_state == TakeoffState.FLIGHT
        decouple = g.acc_decouple
        if self._takeoff_state < TakeoffState.RAMPUP or (flying and ground_contact):
            sp = TrajectorySetpoint(acceleration_ned_m_s2=_IDLE_ACCEL)
            decouple = True  # coupled, the idle setpoint would point body z up and command full tilt
            self.reset()
            self._prev_vel = vel
        elif self._takeoff_state == TakeoffState.RAMPUP and _fin(sp.velocity_ned_m_s[2]):
            a = sp.acceleration_ned_m_s2
            sp = TrajectorySetpoint(sp.position_ned_m, sp.velocity_ned_m_s, (a[0], a[1], NAN), sp.yaw_rad,
                                    sp.yaw_rate_rad_s)
        tilt = g.tilt_max_air_rad if flying else g.tilt_max_land_rad
        speed_up = self._ramp_speed_up(dt)
        limits = (g.vel_max_xy_m_s, min(speed_up, g.vel_max_up_m_s), g.vel_max_down_m_s,
                  g.thrust_min if flying else 0.0)
        v, p = sp.velocity_ned_m_s, sp.position_ned_m
        if not (_fin(v[0]) and _fin(v[1])) and not (_fin(p[0]) and _fin(p[1])):
            self._vel_int[0] = self._vel_int[1] = 0.0  # horizontal velocity not controlled
        fault = False
        if _input_valid(sp, pos, vel, vel_dot):
            self._last_valid, self._last_valid_time_s = sp, st.time_s
        else:
            fault = True
            recent = self._last_valid is not None and st.time_s < self._last_valid_time_s + _LAST_VALID_TIMEOUT_S
            if recent and self._last_valid is not None and _input_valid(self._last_valid, pos, vel, vel_dot):
                sp = self._last_valid
            else:
                sp = self._failsafe_setpoint(vel)
                limits = (g.vel_max_xy_m_s, g.vel_max_up_m_s, g.vel_max_down_m_s, limits[3])
        thr, acc_sp, vel_sp = self._control(sp, pos, vel, vel_dot, dt, limits, tilt, decouple)
        yaw_sp = sp.yaw_rad if _fin(sp.yaw_rad) else yaw
        yaw_rate = sp.yaw_rate_rad_s if _fin(sp.yaw_rate_rad_s) else 0.0
        if not all(_fin(c) for c in thr):
            fault = True
            thr = self._level_thrust()
        if fault:
            self.fault_count += 1
        return self._output(thr, acc_sp, vel_sp, yaw_sp, yaw_rate, fault)

    def _velocity_derivative(self, vel: Vec3, dt: float) -> Vec3:
        prev, self._prev_vel = self._prev_vel, vel
        if prev is None or dt <= 0.0:
            return (self._vel_dot[0], self._vel_dot[1], self._vel_dot[2])
        alpha = dt / (dt + 1.0 / (2.0 * math.pi * self._g.vel_deriv_cutoff_hz)) if self._g.vel_deriv_cutoff_hz else 1.0
        for i in range(3):
            raw = (vel[i] - prev[i]) / dt
            if not _fin(raw):
                self._vel_dot[i] = 0.0 if _fin(vel[i]) else NAN
            else:
                last = self._vel_dot[i] if _fin(self._vel_dot[i]) else 0.0
                self._vel_dot[i] = last + alpha * (raw - last)
        return (self._vel_dot[0], self._vel_dot[1], self._vel_dot[2])

    def _update_takeoff_state(self, armed: bool, landed: bool, want_takeoff: bool, dt: float) -> None:
        """TakeoffHandling::updateTakeoffState (fall-through switch), plus an in-air start straight to FLIGHT."""
        s = self._takeoff_state
        if not armed:
            self._takeoff_state, self._armed_time_s = TakeoffState.DISARMED, 0.0
            return
        self._armed_time_s += dt
        if s < TakeoffState.RAMPUP and not landed:
            self._takeoff_state = TakeoffState.FLIGHT  # armed in the air (no land detector wired, or restart)
            return
        if s == TakeoffState.DISARMED:
            s = TakeoffState.SPOOLUP
        if s == TakeoffState.SPOOLUP and self._armed_time_s >= self._g.spoolup_time_s:
            s = TakeoffState.READY_FOR_TAKEOFF
        if s == TakeoffState.READY_FOR_TAKEOFF and want_takeoff:
            s, self._ramp_progress = TakeoffState.RAMPUP, 0.0
        if s == TakeoffState.RAMPUP and self._ramp_progress >= 1.0:
            s = TakeoffState.FLIGHT
        if s == TakeoffState.FLIGHT and landed:
            s = TakeoffState.READY_FOR_TAKEOFF
        self._takeoff_state = s

    def _ramp_speed_up(self, dt: float) -> float:
        """TakeoffHandling::updateRamp: the upward velocity limit starts at -g/P_z (zero thrust) and ramps up."""
        g = self._g
        init = -GRAVITY_M_S2 / max(g.vel_p_z, 0.01)
        if self._takeoff_state < TakeoffState.RAMPUP:
            return init
        if self._takeoff_state == TakeoffState.RAMPUP:
            ramp = g.takeoff_ramp_time_s
            self._ramp_progress = self._ramp_progress + dt / ramp if ramp > dt else 1.0
            if self._ramp_progress < 1.0:
                return init + self._ramp_progress * (g.vel_max_up_m_s - init)
        return g.vel_max_up_m_s

    def _failsafe_setpoint(self, vel: Vec3) -> TrajectorySetpoint:
        """MulticopterPositionControl::generateFailsafeSetpoint: stop, or descend blind."""
        v, a = [NAN, NAN, NAN], [NAN, NAN, NAN]
        if _fin(vel[0]) and _fin(vel[1]):
            v[0] = v[1] = 0.0
        else:
            a[0] = a[1] = 0.0
            v[2] = self._g.land_speed_m_s
        if _fin(vel[2]):
            v[2] = v[2] if _fin(v[2]) else 0.0
        else:
            v[2], a[2] = NAN, 0.3  # a bit below hover thrust
        return TrajectorySetpoint(velocity_ned_m_s=(v[0], v[1], v[2]), acceleration_ned_m_s2=(a[0], a[1], a[2]))

    def _control(self, sp: TrajectorySetpoint, pos: Vec3, vel: Vec3, vel_dot: Vec3, dt: float,
                 limits: tuple[float, float, float, float], tilt: float, decouple: bool) -> tuple[Vec3, Vec3, Vec3]:
        g, vint = self._g, self._vel_int
        lim_xy, speed_up, speed_down, thr_min = limits
        # _positionControl
        kp = (g.pos_p_xy, g.pos_p_xy, g.pos_p_z)
        vsp_pos = [(sp.position_ned_m[i] - pos[i]) * kp[i] for i in range(3)]
        vsp = [_add_if_not_nan(sp.velocity_ned_m_s[i], vsp_pos[i]) for i in range(3)]
        vsp_pos = [x if _fin(x) else 0.0 for x in vsp_pos]
        vsp[0], vsp[1] = _constrain_xy((vsp_pos[0], vsp_pos[1]), (vsp[0] - vsp_pos[0], vsp[1] - vsp_pos[1]), lim_xy)
        vsp[2] = _px4_constrain(vsp[2], -speed_up, max(speed_down, 0.0))
        # _velocityControl
        vint[2] = min(max(vint[2], -GRAVITY_M_S2), GRAVITY_M_S2)
        kvp, kvi, kvd = (g.vel_p_xy, g.vel_p_xy, g.vel_p_z), (g.vel_i_xy, g.vel_i_xy, g.vel_i_z), \
            (g.vel_d_xy, g.vel_d_xy, g.vel_d_z)
        err = [vsp[i] - vel[i] for i in range(3)]
        acc = [_add_if_not_nan(sp.acceleration_ned_m_s2[i], err[i] * kvp[i] + vint[i] - vel_dot[i] * kvd[i])
               for i in range(3)]
        thr = self._acceleration_control(acc, tilt, decouple, max(thr_min, 1e-3))
        lo, hi = max(thr_min, 1e-3), g.thrust_max
        if (thr[2] >= -lo and err[2] >= 0.0) or (thr[2] <= -hi and err[2] <= 0.0):
            err[2] = 0.0
        xy = math.hypot(thr[0], thr[1])
        z_max_sq = hi * hi - min(xy, g.thrust_xy_margin) ** 2
        thr[2] = max(thr[2], -math.sqrt(max(z_max_sq, 0.0)))
        xy_max_sq = hi * hi - thr[2] * thr[2]
        xy_max = math.sqrt(xy_max_sq) if xy_max_sq > 0.0 else 0.0
        if xy > xy_max:
            thr[0], thr[1] = thr[0] / xy * xy_max, thr[1] / xy * xy_max
        # tracking anti-windup (Rundqwist 1990) on the horizontal integrator
        prod = (thr[0] * GRAVITY_M_S2 / self._hover, thr[1] * GRAVITY_M_S2 / self._hover)
        lim = prod if acc[0] ** 2 + acc[1] ** 2 > prod[0] ** 2 + prod[1] ** 2 else (acc[0], acc[1])
        arw = 2.0 / g.vel_p_xy
        err[0] -= arw * (acc[0] - lim[0])
        err[1] -= arw * (acc[1] - lim[1])
        for i in range(3):
            vint[i] += (err[i] if _fin(err[i]) else 0.0) * kvi[i] * dt
        self._acc_sp_z = acc[2]
        return (thr[0], thr[1], thr[2]), (acc[0], acc[1], acc[2]), (vsp[0], vsp[1], vsp[2])

    def _acceleration_control(self, acc: list[float], tilt: float, decouple: bool, thr_min: float) -> list[float]:
        z_specific_force = -GRAVITY_M_S2 if decouple else -GRAVITY_M_S2 + acc[2]
        bx, by, bzz = -acc[0], -acc[1], -z_specific_force
        n = math.sqrt(bx * bx + by * by + bzz * bzz)
        bz = (bx / n, by / n, bzz / n) if n > 1e-9 else (0.0, 0.0, 1.0)
        bz = _limit_tilt(bz, tilt)
        thrust_ned_z = acc[2] * (self._hover / GRAVITY_M_S2) - self._hover
        collective = min(thrust_ned_z / bz[2], -thr_min) if bz[2] > 1e-6 else -thr_min
        return [bz[0] * collective, bz[1] * collective, bz[2] * collective]

    def _level_thrust(self) -> Vec3:
        # level, a bit below hover: PX4's blind-descent failsafe (0.3 m/s^2 down)
        return (0.0, 0.0, -self._hover * (1.0 - 0.3 / GRAVITY_M_S2))

    def _output(self, thr: Vec3, acc: Vec3, vel_sp: Vec3, yaw_sp: float, yaw_rate: float,
                fault: bool) -> PositionControlOutput:
        q = body_z_to_attitude((-thr[0], -thr[1], -thr[2]), yaw_sp if _fin(yaw_sp) else 0.0)
        thrust = min(max(math.sqrt(thr[0] ** 2 + thr[1] ** 2 + thr[2] ** 2), 0.0), 1.0)
        return PositionControlOutput(AttitudeSetpoint(q, thrust), yaw_rate, thr, acc, vel_sp, yaw_sp,
                                     self._takeoff_state, fault)


__all__ = [
    "GRAVITY_M_S2",
    "NAN3",
    "NavState",
    "PositionControlGains",
    "PositionControlOutput",
    "PositionController",
    "TakeoffState",
    "TrajectorySetpoint",
    "body_z_to_attitude",
]
