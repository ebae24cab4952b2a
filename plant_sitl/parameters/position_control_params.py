"""Gains and limits of the onboard position controller, read from PX4 ``mc_pos_control`` parameters.

:class:`PositionControlGains` holds what :class:`plant_sitl.onboard.position_control.PositionController` uses, each
field named after its PX4 parameter in ``_GAIN_PARAMS`` (PX4 ``main`` defaults, angles converted to radians).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields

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


__all__ = ["PositionControlGains"]
