"""PX4-like multicopter land detector: ground contact -> maybe landed -> landed.

Follows PX4 ``src/modules/land_detector/MulticopterLandDetector.cpp`` and ``LandDetector.cpp``:

* **ground contact**: no vertical movement (``|vz| <= LNDMC_Z_VEL_MAX``, x2.5 once maybe landed), no
  horizontal movement (``|v_xy| <= LNDMC_XY_VEL_MAX``) and low thrust (``<= MPC_THR_MIN + 0.3 (hover - min)``,
  0.6 with a hover-thrust estimate); in climb-rate controlled modes a descent must also be commanded
  (``vz_sp > 1.1 LNDMC_Z_VEL_MAX``) until maybe landed. The position controller cuts thrust on ground contact.
* **maybe landed**: ground contact held, thrust ``<= MPC_THR_MIN + 0.1 (hover - min)`` (``MPC_MANTHR_MIN +
  0.01`` without climb-rate control) and no roll/pitch rotation (``LNDMC_ROT_MAX``, x2.5 once maybe landed).
  Without a vertical velocity estimate: minimum thrust and no rotation for 8 s.
* **landed**: maybe landed held.

Each stage must hold for ``LNDMC_TRIG_TIME / 3`` (PX4 ``systemlib::Hysteresis``: false -> true after the
delay, true -> false at once), so touchdown to landed takes ``LNDMC_TRIG_TIME``. Disarmed counts as landed.
A physical contact flag from the plant (``ground_contact_sensor``) may stand in for the movement / low-thrust
/ descent conditions of the ground-contact stage; the thrust conditions of the later stages still apply, as
in PX4, so a vehicle pushing hover thrust on the ground is not "landed". Free fall is not detected.
"""

from __future__ import annotations

import math

from mavlink_bridge.types import LandedState, Vec3
from plant_sitl.parameters.px4_groups import LandDetectorParams

_NO_VZ_MAYBE_LANDED_S = 8.0


class _Hysteresis:
    """systemlib::Hysteresis with a delay only for false -> true."""

    __slots__ = ("_delay_s", "_requested", "_since_s", "state")

    def __init__(self, state: bool, delay_s: float) -> None:
        self.state = state
        self._requested = state
        self._since_s = 0.0
        self._delay_s = delay_s

    def update(self, value: bool, now_s: float) -> bool:
        if value != self.state:
            if value != self._requested:
                self._requested, self._since_s = value, now_s
            if not value or now_s - self._since_s >= self._delay_s:
                self.state = value
        else:
            self._requested = value
        return self.state


_fin = math.isfinite  # an alias, not a wrapper: one call less on the 4 ms control path


class LandDetector:
    """Three-stage multicopter land detector with injected time; ``update`` never raises."""

    def __init__(self, params: LandDetectorParams | None = None) -> None:
        self._p = params or LandDetectorParams()
        self.fault_count = 0
        self.reset(landed=True)

    @property
    def params(self) -> LandDetectorParams:
        """The thresholds in use."""
        return self._p

    def set_params(self, params: LandDetectorParams) -> None:
        """Swap thresholds (parameter change); the stage states are kept."""
        self._p = params
        stage = params.trigger_time_s / 3.0
        for h in (self._ground_contact, self._maybe_landed, self._landed):
            h._delay_s = stage

    def reset(self, *, landed: bool = True) -> None:
        """Force every stage to ``landed`` (True at boot: PX4 starts landed)."""
        stage = self._p.trigger_time_s / 3.0
        self._ground_contact = _Hysteresis(landed, stage)
        self._maybe_landed = _Hysteresis(landed, stage)
        self._landed = _Hysteresis(landed, stage)
        self._min_thrust_since_s: float | None = None
        self._in_descend = False
        self.just_landed = False
        self.just_took_off = False

    @property
    def landed(self) -> bool:
        """Landed (the third stage)."""
        return self._landed.state

    @property
    def maybe_landed(self) -> bool:
        """Second stage: ground contact with minimal thrust and no rotation."""
        return self._maybe_landed.state

    @property
    def ground_contact(self) -> bool:
        """First stage; feed it to ``PositionController.update(ground_contact=...)``."""
        return self._ground_contact.state

    @property
    def landed_state(self) -> LandedState:
        """ON_GROUND or IN_AIR (the vehicle refines IN_AIR with its mode's TAKEOFF / LANDING hint)."""
        return LandedState.ON_GROUND if self._landed.state else LandedState.IN_AIR

    def update(self, time_s: float, velocity_ned_m_s: Vec3, thrust_normalized: float, *, armed: bool = True,
               ground_contact_sensor: bool = False, climb_rate_control: bool = True,
               velocity_setpoint_down_m_s: float = math.nan, body_rates_frd_rad_s: Vec3 | None = None,
               hover_thrust: float = math.nan) -> LandedState:
        """Advance the detector; returns the landed state and sets ``just_landed`` / ``just_took_off``.

        Args:
            time_s: Monotonic time.
            velocity_ned_m_s: Estimated velocity (NaN components = not available).
            thrust_normalized: Commanded collective thrust in [0, 1] (PX4 reads the thrust setpoint).
            armed: Disarmed counts as landed.
            ground_contact_sensor: The plant says the vehicle rests on the ground.
            climb_rate_control: The mode controls climb rate (position/velocity/auto); False for attitude
                offboard, where the maybe-landed thrust threshold is MPC_MANTHR_MIN + 0.01.
            velocity_setpoint_down_m_s: The trajectory setpoint's vz (NaN = none) for "descent commanded".
            body_rates_frd_rad_s: Gyro rates for the rotation check (None = not checked).
            hover_thrust: A hover-thrust estimate (NaN = use MPC_THR_HOVER with the 0.3 factor).
        """
        was_landed = self._landed.state
        try:
            self._update(time_s, velocity_ned_m_s, thrust_normalized, armed, ground_contact_sensor,
                         climb_rate_control, velocity_setpoint_down_m_s, body_rates_frd_rad_s, hover_thrust)
        except Exception:  # last resort: in-flight code must not raise
            self.fault_count += 1
        self.just_landed = self._landed.state and not was_landed
        self.just_took_off = was_landed and not self._landed.state
        return self.landed_state

    def _update(self, now: float, vel: Vec3, thrust: float, armed: bool, contact: bool, climb_rate: bool,
                vz_sp: float, rates: Vec3 | None, hte: float) -> None:
        p = self._p
        if not _fin(now):
            self.fault_count += 1
            return
        if not _fin(thrust):
            self.fault_count += 1
            thrust = 1.0  # unknown thrust must not look like a landing
        hover = hte if _fin(hte) and p.thrust_min < hte < 1.0 else p.hover_thrust
        maybe = self._maybe_landed.state
        # stage 1: ground contact (PX4 _get_ground_contact_state)
        vz_known = _fin(vel[2])
        vz_limit = p.z_vel_max_m_s * (2.5 if maybe else 1.0)
        vertical_movement = not vz_known or abs(vel[2]) > vz_limit
        horizontal_movement = _fin(vel[0]) and _fin(vel[1]) and math.hypot(vel[0], vel[1]) > p.xy_vel_max_m_s
        low_factor = 0.6 if _fin(hte) else 0.3
        low_thrust = thrust <= p.thrust_min + (hover - p.thrust_min) * low_factor
        ground_contact = low_thrust
        if climb_rate:
            self._in_descend = _fin(vz_sp) and vz_sp > 1.1 * p.z_vel_max_m_s
            if not maybe and not self._landed.state:
                ground_contact = ground_contact and self._in_descend
        else:
            self._in_descend = False
        gc = (ground_contact and not horizontal_movement and not vertical_movement) or contact or not armed
        self._ground_contact.update(gc, now)
        # stage 2: maybe landed (PX4 _get_maybe_landed_state)
        self._maybe_landed.update(self._maybe_landed_condition(now, thrust, hover, armed, climb_rate, rates,
                                                               vz_known, maybe), now)
        # stage 3: landed
        self._landed.update(self._maybe_landed.state or not armed, now)

    def _maybe_landed_condition(self, now: float, thrust: float, hover: float, armed: bool, climb_rate: bool,
                                rates: Vec3 | None, vz_known: bool, maybe: bool) -> bool:
        p = self._p
        if not armed:
            return True
        minimal = p.thrust_min + (hover - p.thrust_min) * 0.1 if climb_rate else p.manual_thrust_min + 0.01
        if thrust > minimal:
            self._min_thrust_since_s = None
            return False
        if self._min_thrust_since_s is None:
            self._min_thrust_since_s = now
        if rates is not None and _fin(rates[0]) and _fin(rates[1]):
            rot_limit = p.rot_max_rad_s * (2.5 if maybe else 1.0)
            if math.hypot(rates[0], rates[1]) > rot_limit:
                return False
        if vz_known:
            return self._ground_contact.state
        return now - self._min_thrust_since_s > _NO_VZ_MAYBE_LANDED_S


__all__ = ["LandDetector", "LandDetectorParams"]
