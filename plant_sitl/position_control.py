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
* ``ControlMath::bodyzToAttitude``: the quaternion from body z and the yaw setpoint.
* ``MulticopterPositionControl::Run``: the takeoff state machine (``TakeoffHandling``: spool-up, ramp of the
  upward velocity limit from ``-g / MPC_Z_VEL_P_ACC`` over ``MPC_TKO_RAMP_T``), ground idle while landed or
  with ground contact, the 200 ms fallback to the last valid setpoint and ``generateFailsafeSetpoint``.

Deviations: velocity is not notch/low-pass filtered; ``v_dot`` is a first-order low-passed
(``MPC_VELD_LP``) finite difference; the tilt limit switches without PX4's slew rate; ``want_takeoff`` uses
the FlightTask thresholds (0.2 m, 0.3 m/s, 0.5 m/s^2) in every mode.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from enum import IntEnum

from mavlink_bridge.frames import yaw_of
from mavlink_bridge.types import AttitudeSetpoint, PositionTarget, Quat, Vec3, VehicleState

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


# field name -> (PX4 parameter, PX4 default in the parameter's own unit, unit scale to SI)
_GAIN_PARAMS: Mapping[str, tuple[str, float, float]] = {
    "pos_p_xy": ("MPC_XY_P", 0.95, 1.0),
    "pos_p_z": ("MPC_Z_P", 1.0, 1.0),
    "vel_p_xy": ("MPC_XY_VEL_P_ACC", 1.8, 1.0),
    "vel_i_xy": ("MPC_XY_VEL_I_ACC", 0.4, 1.0),
    "vel_d_xy": ("MPC_XY_VEL_D_ACC", 0.2, 1.0),
    "vel_p_z": ("MPC_Z_VEL_P_ACC", 4.0, 1.0),
    "vel_i_z": ("MPC_Z_VEL_I_ACC", 2.0, 1.0),
    "vel_d_z": ("MPC_Z_VEL_D_ACC", 0.0, 1.0),
    "vel_max_xy_m_s": ("MPC_XY_VEL_MAX", 12.0, 1.0),
    "vel_max_up_m_s": ("MPC_Z_VEL_MAX_UP", 3.0, 1.0),
    "vel_max_down_m_s": ("MPC_Z_VEL_MAX_DN", 1.5, 1.0),
    "tilt_max_air_rad": ("MPC_TILTMAX_AIR", 45.0, math.pi / 180.0),
    "tilt_max_land_rad": ("MPC_TILTMAX_LND", 12.0, math.pi / 180.0),
    "thrust_min": ("MPC_THR_MIN", 0.12, 1.0),
    "thrust_max": ("MPC_THR_MAX", 1.0, 1.0),
    "hover_thrust": ("MPC_THR_HOVER", 0.5, 1.0),
    "thrust_xy_margin": ("MPC_THR_XY_MARG", 0.3, 1.0),
    "acc_decouple": ("MPC_ACC_DECOUPLE", 1.0, 1.0),
    "takeoff_ramp_time_s": ("MPC_TKO_RAMP_T", 3.0, 1.0),
    "spoolup_time_s": ("COM_SPOOLUP_TIME", 1.0, 1.0),
    "land_speed_m_s": ("MPC_LAND_SPEED", 0.7, 1.0),
    "vel_deriv_cutoff_hz": ("MPC_VELD_LP", 5.0, 1.0),
}


@dataclass(frozen=True, slots=True)
class PositionControlGains:
    """Gains and limits of the position controller, named after their PX4 parameters (see ``_GAIN_PARAMS``)."""

    pos_p_xy: float = 0.95
    pos_p_z: float = 1.0
    vel_p_xy: float = 1.8
    vel_i_xy: float = 0.4
    vel_d_xy: float = 0.2
    vel_p_z: float = 4.0
    vel_i_z: float = 2.0
    vel_d_z: float = 0.0
    vel_max_xy_m_s: float = 12.0
    vel_max_up_m_s: float = 3.0
    vel_max_down_m_s: float = 1.5
    tilt_max_air_rad: float = math.radians(45.0)
    tilt_max_land_rad: float = math.radians(12.0)
    thrust_min: float = 0.12
    thrust_max: float = 1.0
    hover_thrust: float = 0.5
    thrust_xy_margin: float = 0.3
    acc_decouple: bool = True
    takeoff_ramp_time_s: float = 3.0
    spoolup_time_s: float = 1.0
    land_speed_m_s: float = 0.7
    vel_deriv_cutoff_hz: float = 5.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = float(getattr(self, f.name))
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f"{_GAIN_PARAMS[f.name][0]} ({f.name}) = {value} must be finite and >= 0")
        if self.vel_p_xy <= 0.0 or self.vel_p_z <= 0.0:
            raise ValueError("MPC_XY_VEL_P_ACC and MPC_Z_VEL_P_ACC must be > 0")
        if not 0.0 < self.tilt_max_air_rad <= math.pi / 2 or self.tilt_max_land_rad > math.pi / 2:
            raise ValueError(f"MPC_TILTMAX_AIR/LND must be in (0, 90] deg, got {self.tilt_max_air_rad} rad")
        if not self.thrust_min < self.thrust_max <= 1.0:
            raise ValueError(f"need MPC_THR_MIN {self.thrust_min} < MPC_THR_MAX {self.thrust_max} <= 1")
        if not self.thrust_min < self.hover_thrust < self.thrust_max:
            raise ValueError(f"MPC_THR_HOVER {self.hover_thrust} must lie strictly between MPC_THR_MIN and MAX")

    @classmethod
    def from_params(cls, get: Callable[[str], float]) -> PositionControlGains:
        """Read every gain from a parameter table by its PX4 name.

        A name the table does not know (``get`` raises ``LookupError`` or ``ValueError``) keeps its PX4
        default; a known value out of range raises ``ValueError`` naming the parameter.
        """
        values: dict[str, float | bool] = {}
        for name, (param, default, scale) in _GAIN_PARAMS.items():
            try:
                raw = float(get(param))
            except (LookupError, ValueError):
                raw = default
            values[name] = raw >= 0.5 if name == "acc_decouple" else raw * scale
        return cls(**values)  # type: ignore[arg-type]

    @staticmethod
    def px4_defaults() -> Mapping[str, float]:
        """PX4 parameter name -> default (in the parameter's unit) for every parameter read here."""
        return {param: default for param, default, _ in _GAIN_PARAMS.values()}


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


def _fin(x: float) -> bool:
    return math.isfinite(x)


def _add_if_not_nan(sp: float, add: float) -> float:
    # ControlMath::addIfNotNan: a NaN setpoint takes the addition, a NaN addition changes nothing.
    if _fin(sp):
        return sp + add if _fin(add) else sp
    return add


def _px4_constrain(x: float, lo: float, hi: float) -> float:
    # math::constrain keeps NaN and returns lo when lo > hi (the takeoff ramp relies on that).
    return lo if x < lo else (hi if x > hi else x)


def _constrain_xy(v0: tuple[float, float], v1: tuple[float, float], vmax: float) -> tuple[float, float]:
    """ControlMath::constrainXY: |v0 + v1| <= vmax, keeping as much of v0 (the priority part) as possible."""
    if not (_fin(v1[0]) and _fin(v1[1])):
        return (NAN, NAN)
    sx, sy = v0[0] + v1[0], v0[1] + v1[1]
    n0 = math.hypot(*v0)
    if math.hypot(sx, sy) <= vmax:
        return (sx, sy)
    if n0 >= vmax:
        return (v0[0] / n0 * vmax, v0[1] / n0 * vmax)
    n1 = math.hypot(*v1)
    if math.hypot(v1[0] - v0[0], v1[1] - v0[1]) < 0.001:
        return (v0[0] / n0 * vmax, v0[1] / n0 * vmax)
    if n0 < 0.001:
        return (v1[0] / n1 * vmax, v1[1] / n1 * vmax)
    ux, uy = v1[0] / n1, v1[1] / n1
    m = ux * v0[0] + uy * v0[1]
    s = -m + math.sqrt(max(m * m - (n0 * n0 - vmax * vmax), 0.0))
    return (v0[0] + ux * s, v0[1] + uy * s)


def _limit_tilt(bz: Vec3, max_angle: float) -> Vec3:
    """ControlMath::limitTilt of a unit body-z vector against world down."""
    dot = max(-1.0, min(1.0, bz[2]))
    angle = min(math.acos(dot), max_angle)
    rx, ry = bz[0], bz[1]
    n = math.hypot(rx, ry)
    if n * n < 1e-12:
        rx, ry, n = 1.0, 0.0, 1.0
    s = math.sin(angle)
    return (s * rx / n, s * ry / n, math.cos(angle))


def _quat_from_columns(bx: Vec3, by: Vec3, bz: Vec3) -> Quat:
    """Quaternion (w, x, y, z) of the rotation matrix with columns bx, by, bz (Shepperd's method)."""
    m00, m10, m20 = bx
    m01, m11, m21 = by
    m02, m12, m22 = bz
    tr = m00 + m11 + m22
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = (0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s)
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        q = ((m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s)
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        q = ((m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        q = ((m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s)
    return (-q[0], -q[1], -q[2], -q[3]) if q[0] < 0.0 else q


def body_z_to_attitude(body_z: Vec3, yaw_rad: float) -> Quat:
    """ControlMath::bodyzToAttitude: attitude whose body z is ``body_z`` (NED) and whose heading is ``yaw_rad``."""
    n = math.sqrt(body_z[0] ** 2 + body_z[1] ** 2 + body_z[2] ** 2)
    bz = (0.0, 0.0, 1.0) if not n > 1e-7 else (body_z[0] / n, body_z[1] / n, body_z[2] / n)
    yc = (-math.sin(yaw_rad), math.cos(yaw_rad), 0.0)
    bx = (yc[1] * bz[2] - yc[2] * bz[1], yc[2] * bz[0] - yc[0] * bz[2], yc[0] * bz[1] - yc[1] * bz[0])
    if bz[2] < 0.0:  # keep the nose to the front while inverted
        bx = (-bx[0], -bx[1], -bx[2])
    if abs(bz[2]) < 1e-6:
        bx = (0.0, 0.0, 1.0)
    nx = math.sqrt(bx[0] ** 2 + bx[1] ** 2 + bx[2] ** 2)
    bx = (bx[0] / nx, bx[1] / nx, bx[2] / nx)
    by = (bz[1] * bx[2] - bz[2] * bx[1], bz[2] * bx[0] - bz[0] * bx[2], bz[0] * bx[1] - bz[1] * bx[0])
    return _quat_from_columns(bx, by, bz)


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
