"""The simulator's own SIM_* parameters turned into environment models.

Parameters are the single source of truth at run time (a GCS or the companion changes wind or
motor faults with PARAM_SET). The seed-003 disturbance ``σ = a sin(ω t) + N(0, s)`` is applied
per NED axis with a per-axis clip of ``SIM_DIST_F_BND / √3`` so that ‖σ_D‖ ≤ ε_D holds; the
torque channel uses the same law scaled by ``SIM_DIST_T_BND / SIM_DIST_F_BND``.
Sensor noise (``SIM_NOISE_EN``) is that of an EKF fed by motion capture or RTK, not raw IMU
noise: what PX4 would put in LOCAL_POSITION_NED and ATTITUDE_QUATERNION.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from plant_sitl.physics.environment import (
    AxisDisturbance,
    DisturbanceConfig,
    EnvironmentConfig,
    Gust,
    SensorNoiseConfig,
    TurbulenceConfig,
    WindConfig,
)

ENVIRONMENT_PARAMS = frozenset(
    {
        "SIM_WIND_N", "SIM_WIND_E", "SIM_WIND_D", "SIM_GUST_T0", "SIM_GUST_DUR", "SIM_GUST_N", "SIM_GUST_E",
        "SIM_GUST_D", "SIM_TURB_INT", "SIM_TURB_LEN", "SIM_DIST_F_BND", "SIM_DIST_T_BND", "SIM_DIST_AMP",
        "SIM_DIST_OMG", "SIM_DIST_SIG", "SIM_NOISE_EN", "SIM_SEED",
    }
)

EKF_NOISE = SensorNoiseConfig(
    position_m=0.003, velocity_m_s=0.01, attitude_rad=0.002, gyro_rad_s=0.005, accel_m_s2=0.05
)


def environment_config(get: Callable[[str], float]) -> EnvironmentConfig:
    """EnvironmentConfig from the SIM_* parameters."""
    gusts: tuple[Gust, ...] = ()
    if get("SIM_GUST_DUR") > 0:
        gusts = (
            Gust(
                float(get("SIM_GUST_T0")),
                float(get("SIM_GUST_DUR")),
                (float(get("SIM_GUST_N")), float(get("SIM_GUST_E")), float(get("SIM_GUST_D"))),
            ),
        )
    turbulence = TurbulenceConfig(wind_speed_at_6m_m_s=float(get("SIM_TURB_INT")))
    wind = WindConfig(
        mean_ned_m_s=(float(get("SIM_WIND_N")), float(get("SIM_WIND_E")), float(get("SIM_WIND_D"))),
        gusts=gusts,
        turbulence=turbulence,
    )
    f_bound = float(get("SIM_DIST_F_BND"))
    t_bound = float(get("SIM_DIST_T_BND"))
    amp, omega, sigma = float(get("SIM_DIST_AMP")), float(get("SIM_DIST_OMG")), float(get("SIM_DIST_SIG"))
    disturbance = DisturbanceConfig()
    if f_bound > 0 and (amp > 0 or sigma > 0):
        per_axis = f_bound / math.sqrt(3.0)
        force = AxisDisturbance(amp, omega, 0.0, sigma, per_axis)
        torque = AxisDisturbance(0.0, 0.0, 0.0, 0.0, 0.0)
        if t_bound > 0:
            k = t_bound / f_bound
            torque = AxisDisturbance(amp * k, omega, 0.0, sigma * k, t_bound / math.sqrt(3.0))
        disturbance = DisturbanceConfig(force_ned_n=(force, force, force), torque_frd_n_m=(torque, torque, torque))
    noise = EKF_NOISE if int(get("SIM_NOISE_EN")) else SensorNoiseConfig()
    return EnvironmentConfig(wind=wind, disturbance=disturbance, sensor_noise=noise, seed=int(get("SIM_SEED")))


__all__ = ["EKF_NOISE", "ENVIRONMENT_PARAMS", "environment_config"]
