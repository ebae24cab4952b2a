"""Speeds, limits and altitudes of the AUTO flight modes, read from PX4 parameters (``mc_pos_control``, navigator).

:class:`NavigatorParams` fields are named after their PX4 parameters in ``_NAV_PARAMS`` (PX4 ``main`` defaults,
``rc.mc_defaults`` for NAV_ACC_RAD and the RTL altitudes; deg/s converted to rad/s).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields

_D2R = math.pi / 180.0

_NAV_PARAMS: Mapping[str, tuple[str, float, float]] = {
    "takeoff_speed_m_s": ("MPC_TKO_SPEED", 1.5, 1.0),
    "land_speed_m_s": ("MPC_LAND_SPEED", 0.7, 1.0),
    "land_alt1_m": ("MPC_LAND_ALT1", 10.0, 1.0),
    "land_alt2_m": ("MPC_LAND_ALT2", 5.0, 1.0),
    "cruise_speed_m_s": ("MPC_XY_CRUISE", 5.0, 1.0),
    "up_speed_m_s": ("MPC_Z_V_AUTO_UP", 3.0, 1.0),
    "down_speed_m_s": ("MPC_Z_V_AUTO_DN", 1.5, 1.0),
    "acc_hor_m_s2": ("MPC_ACC_HOR", 3.0, 1.0),
    "acc_up_m_s2": ("MPC_ACC_UP_MAX", 4.0, 1.0),
    "acc_down_m_s2": ("MPC_ACC_DOWN_MAX", 3.0, 1.0),
    "yaw_rate_max_rad_s": ("MPC_YAWRAUTO_MAX", 60.0, _D2R),
    "acceptance_radius_m": ("NAV_ACC_RAD", 2.0, 1.0),
    "altitude_acceptance_m": ("NAV_MC_ALT_RAD", 0.8, 1.0),
    "takeoff_alt_m": ("MIS_TAKEOFF_ALT", 2.5, 1.0),
    "rtl_return_alt_m": ("RTL_RETURN_ALT", 30.0, 1.0),
    "rtl_descend_alt_m": ("RTL_DESCEND_ALT", 10.0, 1.0),
    "rtl_land_delay_s": ("RTL_LAND_DELAY", 0.0, 1.0),
    "rtl_cone_half_angle_deg": ("RTL_CONE_ANG", 45.0, 1.0),
    "rtl_min_dist_m": ("RTL_MIN_DIST", 10.0, 1.0),
}


@dataclass(frozen=True, slots=True)
class NavigatorParams:
    """Speeds, limits and altitudes of the AUTO modes, named after PX4 parameters (see ``_NAV_PARAMS``)."""

    takeoff_speed_m_s: float = 1.5
    land_speed_m_s: float = 0.7
    land_alt1_m: float = 10.0
    land_alt2_m: float = 5.0
    cruise_speed_m_s: float = 5.0
    up_speed_m_s: float = 3.0
    down_speed_m_s: float = 1.5
    acc_hor_m_s2: float = 3.0
    acc_up_m_s2: float = 4.0
    acc_down_m_s2: float = 3.0
    yaw_rate_max_rad_s: float = 60.0 * _D2R
    acceptance_radius_m: float = 2.0
    altitude_acceptance_m: float = 0.8
    takeoff_alt_m: float = 2.5
    rtl_return_alt_m: float = 30.0
    rtl_descend_alt_m: float = 10.0
    rtl_land_delay_s: float = 0.0
    rtl_cone_half_angle_deg: float = 45.0
    rtl_min_dist_m: float = 10.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            positive = f.name.endswith(("_m_s", "_m_s2", "_rad_s")) or f.name == "acceptance_radius_m"
            if not math.isfinite(value) or (value <= 0.0 if positive else value < 0.0 and f.name != "rtl_land_delay_s"):
                raise ValueError(f"{_NAV_PARAMS[f.name][0]} ({f.name}) = {value} is out of range")

    @classmethod
    def from_params(cls, get: Callable[[str], float]) -> NavigatorParams:
        """Read from a parameter table by PX4 name; unknown names (LookupError/ValueError) keep PX4 defaults."""
        values: dict[str, float] = {}
        for name, (param, default, scale) in _NAV_PARAMS.items():
            try:
                raw = float(get(param))
            except (LookupError, ValueError):
                raw = default
            values[name] = raw * scale
        return cls(**values)

    @staticmethod
    def px4_defaults() -> Mapping[str, float]:
        """PX4 parameter name -> default for every parameter read here."""
        return {param: default for param, default, _ in _NAV_PARAMS.values()}


__all__ = ["NavigatorParams"]
