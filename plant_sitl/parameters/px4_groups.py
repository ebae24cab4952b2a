"""Parameter groups of the PX4 modules above the inner loop: position control, navigator, land detector.

Each group is a :class:`~plant_sitl.parameters.group.ParamGroup`: the field names are SI (``tilt_max_air_rad``),
each field declares its PX4 parameter with PX4 ``main``'s default and range (``rc.mc_defaults`` for NAV_ACC_RAD
and the RTL altitudes; deg and deg/s converted to rad). Sources: PX4 ``mc_pos_control_params.c`` /
``multicopter_*_params.c`` (MPC_*), ``navigator_params.c``, ``mission_params.c``, ``rtl_params.c`` (NAV_*, MIS_*,
RTL_*), ``land_detector_params_mc.c`` (LNDMC_*), ``commander_params.c`` (COM_SPOOLUP_TIME).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from plant_sitl.parameters.group import ParamGroup, choice, integer, param_label, real, shared

_D2R = math.pi / 180.0
_OFF_ON = {0: "Disabled", 1: "Enabled"}


@dataclass(frozen=True, slots=True)
class PositionControlGains(ParamGroup):
    """Gains and limits of :class:`plant_sitl.onboard.position_control.PositionController` (mc_pos_control)."""

    group_name = "position control"

    pos_p_xy: float = real("MPC_XY_P", 0.95, 0, 2, "", "Horizontal position gain (m/s per m)")
    pos_p_z: float = real("MPC_Z_P", 1.0, 0.1, 1.5, "", "Vertical position gain (m/s per m)")
    vel_p_xy: float = real("MPC_XY_VEL_P_ACC", 1.8, 1.2, 5, "", "Horizontal velocity P gain (m/s^2 per m/s)")
    vel_i_xy: float = real("MPC_XY_VEL_I_ACC", 0.4, 0, 60, "", "Horizontal velocity I gain (m/s^2 per m)")
    vel_d_xy: float = real("MPC_XY_VEL_D_ACC", 0.2, 0.1, 2, "", "Horizontal velocity D gain (m/s^2 per m/s^2)")
    vel_p_z: float = real("MPC_Z_VEL_P_ACC", 4.0, 2, 15, "", "Vertical velocity P gain (m/s^2 per m/s)")
    vel_i_z: float = real("MPC_Z_VEL_I_ACC", 2.0, 0.2, 3, "", "Vertical velocity I gain (m/s^2 per m)")
    vel_d_z: float = real("MPC_Z_VEL_D_ACC", 0.0, 0, 2, "", "Vertical velocity D gain (m/s^2 per m/s^2)")
    vel_max_xy_m_s: float = real("MPC_XY_VEL_MAX", 12.0, 0, 20, "m/s", "Maximum horizontal velocity, all modes")
    vel_max_up_m_s: float = real(
        "MPC_Z_VEL_MAX_UP", 3.0, 0.5, 8, "m/s", "Maximum ascent velocity (offboard and manual)"
    )
    vel_max_down_m_s: float = real(
        "MPC_Z_VEL_MAX_DN", 1.5, 0.5, 4, "m/s", "Maximum descent velocity (offboard and manual)"
    )
    tilt_max_air_rad: float = real(
        "MPC_TILTMAX_AIR", 45.0, 20, 89, "deg", "Maximum tilt in velocity/acceleration controlled modes", _D2R
    )
    tilt_max_land_rad: float = real(
        "MPC_TILTMAX_LND", 12.0, 5, 89, "deg", "Maximum tilt during the initial takeoff ramp", _D2R
    )
    thrust_min: float = real("MPC_THR_MIN", 0.12, 0.05, 0.5, "norm", "Minimum collective thrust in climb-rate modes")
    thrust_max: float = real("MPC_THR_MAX", 1.0, 0, 1, "norm", "Maximum collective thrust in climb-rate modes")
    hover_thrust: float = real(
        "MPC_THR_HOVER", 0.5, 0.1, 0.8, "norm", "Hover thrust (the vehicle sets the airframe's true value)"
    )
    thrust_xy_margin: float = real(
        "MPC_THR_XY_MARG", 0.3, 0, 0.5, "norm", "Horizontal thrust margin kept when vertical thrust saturates"
    )
    acc_decouple: bool = choice(
        "MPC_ACC_DECOUPLE", 1, _OFF_ON, "Decouple tilt from vertical acceleration", as_bool=True
    )
    takeoff_ramp_time_s: float = real(
        "MPC_TKO_RAMP_T", 3.0, 0, 5, "s", "Smooth takeoff ramp time constant (0 disables the ramp)"
    )
    spoolup_time_s: float = real(
        "COM_SPOOLUP_TIME", 1.0, 0, 30, "s", "Time from arming until the position controller may take off"
    )
    land_speed_m_s: float = real("MPC_LAND_SPEED", 0.7, 0.6, 5, "m/s", "Descent speed below MPC_LAND_ALT2")
    vel_deriv_cutoff_hz: float = real(
        "MPC_VELD_LP", 5.0, 0, 50, "Hz", "Low-pass cutoff of the velocity derivative (0 disables)"
    )

    def __post_init__(self) -> None:
        for f in fields(self):
            value = float(getattr(self, f.name))
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f"{param_label(self, f.name)} = {value} must be finite and >= 0")
        if self.vel_p_xy <= 0.0 or self.vel_p_z <= 0.0:
            raise ValueError("MPC_XY_VEL_P_ACC and MPC_Z_VEL_P_ACC must be > 0")
        if not 0.0 < self.tilt_max_air_rad <= math.pi / 2 or self.tilt_max_land_rad > math.pi / 2:
            raise ValueError(f"MPC_TILTMAX_AIR/LND must be in (0, 90] deg, got {self.tilt_max_air_rad} rad")
        if not self.thrust_min < self.thrust_max <= 1.0:
            raise ValueError(f"need MPC_THR_MIN {self.thrust_min} < MPC_THR_MAX {self.thrust_max} <= 1")
        if not self.thrust_min < self.hover_thrust < self.thrust_max:
            raise ValueError(f"MPC_THR_HOVER {self.hover_thrust} must lie strictly between MPC_THR_MIN and MAX")


@dataclass(frozen=True, slots=True)
class NavigatorParams(ParamGroup):
    """Speeds, limits and altitudes of the AUTO flight modes (navigator, mc_pos_control's auto limits)."""

    group_name = "navigator"

    takeoff_speed_m_s: float = real("MPC_TKO_SPEED", 1.5, 1, 5, "m/s", "Takeoff climb rate")
    land_speed_m_s: float = shared(PositionControlGains, "MPC_LAND_SPEED")
    land_alt1_m: float = real(
        "MPC_LAND_ALT1", 10.0, 0, 122, "m", "Below this height descent slows towards MPC_LAND_SPEED"
    )
    land_alt2_m: float = real("MPC_LAND_ALT2", 5.0, 0, 122, "m", "Below this height descent is MPC_LAND_SPEED")
    cruise_speed_m_s: float = real("MPC_XY_CRUISE", 5.0, 3, 20, "m/s", "Horizontal speed in autonomous modes")
    up_speed_m_s: float = real("MPC_Z_V_AUTO_UP", 3.0, 0.5, 8, "m/s", "Ascent speed in autonomous modes")
    down_speed_m_s: float = real("MPC_Z_V_AUTO_DN", 1.5, 0.5, 4, "m/s", "Descent speed in autonomous modes")
    acc_hor_m_s2: float = real("MPC_ACC_HOR", 3.0, 2, 15, "m/s^2", "Horizontal acceleration in autonomous modes")
    acc_up_m_s2: float = real(
        "MPC_ACC_UP_MAX", 4.0, 2, 15, "m/s^2", "Maximum upward acceleration in climb-rate controlled modes"
    )
    acc_down_m_s2: float = real(
        "MPC_ACC_DOWN_MAX", 3.0, 2, 15, "m/s^2", "Maximum downward acceleration in climb-rate controlled modes"
    )
    yaw_rate_max_rad_s: float = real(
        "MPC_YAWRAUTO_MAX", 60.0, 5, 360, "deg/s", "Maximum yaw rate in autonomous modes", _D2R
    )
    acceptance_radius_m: float = real(
        "NAV_ACC_RAD", 2.0, 0.05, 200, "m", "Mission waypoint acceptance radius (rc.mc_defaults 2 m)"
    )
    altitude_acceptance_m: float = real(
        "NAV_MC_ALT_RAD", 0.8, 0.05, 200, "m", "Multicopter altitude acceptance radius (waypoints, takeoff)"
    )
    takeoff_alt_m: float = real(
        "MIS_TAKEOFF_ALT", 2.5, 0, 1000, "m", "Takeoff altitude above home when the command gives none"
    )
    first_waypoint_max_m: float = real(
        "MIS_DIST_1WP", 900.0, 0, 10000, "m", "Maximum distance from home to the first waypoint (0: no check)"
    )
    waypoint_spacing_max_m: float = real(
        "MIS_DIST_WPS", 900.0, 0, 10000, "m", "Maximum distance between two waypoints (0: no check)"
    )
    rtl_return_alt_m: float = real(
        "RTL_RETURN_ALT", 30.0, 0, 1000, "m", "Return altitude above home (rc.mc_defaults 30 m)"
    )
    rtl_descend_alt_m: float = real(
        "RTL_DESCEND_ALT", 10.0, 0, 1000, "m", "Return loiter altitude above home before landing"
    )
    rtl_land_delay_s: float = real(
        "RTL_LAND_DELAY", 0.0, -1, 300, "s", "Loiter time at RTL_DESCEND_ALT before landing (-1: never land)"
    )
    rtl_cone_half_angle_deg: float = integer(
        "RTL_CONE_ANG", 45, 0, 90, "deg", "Half-angle of the return altitude cone around home (0: no cone)"
    )
    rtl_min_dist_m: float = real(
        "RTL_MIN_DIST", 10.0, 0.5, 100, "m", "Radius around home within which the RTL_CONE_ANG cone applies"
    )

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            positive = f.name.endswith(("_m_s", "_m_s2", "_rad_s")) or f.name == "acceptance_radius_m"
            if not math.isfinite(value) or (value <= 0.0 if positive else value < 0.0 and f.name != "rtl_land_delay_s"):
                raise ValueError(f"{param_label(self, f.name)} = {value} is out of range")


@dataclass(frozen=True, slots=True)
class LandDetectorParams(ParamGroup):
    """Thresholds of :class:`plant_sitl.onboard.land_detector.LandDetector` (PX4 land_detector, multicopter).

    LNDMC_Z_VEL_MAX keeps the detector's 0.5 m/s (PX4 main has lowered it to 0.25).
    """

    group_name = "land detector"

    z_vel_max_m_s: float = real(
        "LNDMC_Z_VEL_MAX", 0.5, 0, 10, "m/s", "Vertical speed below which the vehicle may be on the ground"
    )
    xy_vel_max_m_s: float = real(
        "LNDMC_XY_VEL_MAX", 1.5, 0, 20, "m/s", "Horizontal speed below which the vehicle may be on the ground"
    )
    rot_max_rad_s: float = real(
        "LNDMC_ROT_MAX", 20.0, 0, 360, "deg/s", "Roll/pitch rate below which the vehicle may be landed", _D2R
    )
    trigger_time_s: float = real("LNDMC_TRIG_TIME", 1.0, 0.1, 10, "s", "Time through the three land detector stages")
    thrust_min: float = shared(PositionControlGains, "MPC_THR_MIN")
    hover_thrust: float = shared(PositionControlGains, "MPC_THR_HOVER")
    manual_thrust_min: float = real(
        "MPC_MANTHR_MIN", 0.08, 0, 1, "norm", "Minimum collective thrust in Stabilized mode (land detector)"
    )

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{param_label(self, f.name)} = {value} must be finite and >= 0")
        if not self.thrust_min < self.hover_thrust <= 1.0:
            raise ValueError(f"MPC_THR_HOVER {self.hover_thrust} must be above MPC_THR_MIN {self.thrust_min}")


PX4_GROUPS: tuple[type[ParamGroup], ...] = (PositionControlGains, NavigatorParams, LandDetectorParams)
"""Every group declared here (their specs go into the default table)."""

__all__ = ["PX4_GROUPS", "LandDetectorParams", "NavigatorParams", "PositionControlGains"]
