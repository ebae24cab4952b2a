"""PX4 multicopter attitude/rate-loop parameters of the simulated vehicle's onboard inner loop.

:class:`InnerLoopGains` holds the PX4 parameters that shape the inner loop in ``onboard/csrc/px4_control.c``,
under their
PX4 names (``MC_ROLL_P``, ``MC_ROLLRATE_P`` ...; PX4 mc_att_control_params.c, mc_rate_control_params.c,
sensors/vehicle_angular_velocity/imu_gyro_parameters.c). The vehicle serves them over the MAVLink
parameter protocol and may change them in flight (:meth:`InnerLoopGains.with_param`).

:func:`kernel_gain_values` turns them into what the kernel uses: ideal-form rate gains ``K * (P, I, D)``,
the yaw P gain divided by the yaw weight (PX4 ``AttitudeControl::setProportionalGain``), rate limits in
rad/s, second-order Butterworth coefficients for the gyro and gyro-derivative filters (PX4
``LowPassFilter2p``) and the yaw-torque ``AlphaFilter`` gain, all at the inner-loop sample rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from plant_sitl.onboard.inner_loops.plugin import InnerLoopPlugin
from plant_sitl.parameters.group import ParamGroup, check_finite, real
from plant_sitl.physics.kernel_types import InnerLoop

_ALPHA_BYPASS = 1.0


@dataclass(frozen=True, slots=True)
class InnerLoopGains(ParamGroup):
    """PX4 inner-loop parameters (defaults: PX4 main, facts section 6). Field = lower-case PX4 name."""

    group_name = "inner-loop"

    mc_roll_p: float = real("MC_ROLL_P", 4.0, 0, 12, "", "Roll attitude gain (rad/s per rad)")
    mc_pitch_p: float = real("MC_PITCH_P", 4.0, 0, 12, "", "Pitch attitude gain (rad/s per rad)")
    mc_yaw_p: float = real("MC_YAW_P", 2.8, 0, 5, "", "Yaw attitude gain (rad/s per rad)")
    mc_yaw_weight: float = real(
        "MC_YAW_WEIGHT", 0.4, 0, 1, "", "Yaw priority relative to roll/pitch in the attitude error"
    )
    mc_rollrate_p: float = real("MC_ROLLRATE_P", 0.15, 0.01, 0.5, "", "Roll rate P gain")
    mc_rollrate_i: float = real("MC_ROLLRATE_I", 0.2, 0, 10, "", "Roll rate I gain")
    mc_rollrate_d: float = real("MC_ROLLRATE_D", 0.003, 0, 0.01, "", "Roll rate D gain")
    mc_rollrate_ff: float = real("MC_ROLLRATE_FF", 0.0, 0, 30, "", "Roll rate feed-forward")
    mc_rollrate_k: float = real("MC_ROLLRATE_K", 1.0, 0.01, 5, "", "Roll rate controller gain (scales P, I, D)")
    mc_pitchrate_p: float = real("MC_PITCHRATE_P", 0.15, 0.01, 0.6, "", "Pitch rate P gain")
    mc_pitchrate_i: float = real("MC_PITCHRATE_I", 0.2, 0, 10, "", "Pitch rate I gain")
    mc_pitchrate_d: float = real("MC_PITCHRATE_D", 0.003, 0, 1, "", "Pitch rate D gain")
    mc_pitchrate_ff: float = real("MC_PITCHRATE_FF", 0.0, 0, 30, "", "Pitch rate feed-forward")
    mc_pitchrate_k: float = real("MC_PITCHRATE_K", 1.0, 0.01, 5, "", "Pitch rate controller gain (scales P, I, D)")
    mc_yawrate_p: float = real("MC_YAWRATE_P", 0.2, 0, 0.6, "", "Yaw rate P gain")
    mc_yawrate_i: float = real("MC_YAWRATE_I", 0.1, 0, 10, "", "Yaw rate I gain")
    mc_yawrate_d: float = real("MC_YAWRATE_D", 0.0, 0, 1, "", "Yaw rate D gain")
    mc_yawrate_ff: float = real("MC_YAWRATE_FF", 0.0, 0, 30, "", "Yaw rate feed-forward")
    mc_yawrate_k: float = real("MC_YAWRATE_K", 1.0, 0.01, 5, "", "Yaw rate controller gain (scales P, I, D)")
    mc_rr_int_lim: float = real("MC_RR_INT_LIM", 0.3, 0, 10, "", "Roll rate integrator limit (normalized torque)")
    mc_pr_int_lim: float = real("MC_PR_INT_LIM", 0.3, 0, 10, "", "Pitch rate integrator limit (normalized torque)")
    mc_yr_int_lim: float = real("MC_YR_INT_LIM", 0.3, 0, 10, "", "Yaw rate integrator limit (normalized torque)")
    mc_rollrate_max: float = real("MC_ROLLRATE_MAX", 220.0, 0, 1800, "deg/s", "Roll rate limit of the attitude loop")
    mc_pitchrate_max: float = real("MC_PITCHRATE_MAX", 220.0, 0, 1800, "deg/s", "Pitch rate limit of the attitude loop")
    mc_yawrate_max: float = real("MC_YAWRATE_MAX", 200.0, 0, 1800, "deg/s", "Yaw rate limit of the attitude loop")
    mc_yaw_tq_cutoff: float = real(
        "MC_YAW_TQ_CUTOFF", 2.0, 0, 10, "Hz", "Low-pass cutoff on the yaw torque setpoint (0 disables)"
    )
    imu_gyro_cutoff: float = real(
        "IMU_GYRO_CUTOFF", 40.0, 0, 1000, "Hz", "Gyro low-pass cutoff for the rate loop (0 disables)"
    )
    imu_dgyro_cutoff: float = real(
        "IMU_DGYRO_CUTOFF", 20.0, 0, 1000, "Hz", "Cutoff of the gyro derivative used by the rate D term"
    )

    def __post_init__(self) -> None:
        check_finite(self)


def butterworth2_coefficients(sample_rate_hz: float, cutoff_hz: float) -> tuple[float, float, float, float, float]:
    """PX4 ``LowPassFilter2p`` coefficients ``(b0, b1, b2, a1, a2)``; bypass when the cutoff is out of range."""
    if sample_rate_hz <= 0.0 or cutoff_hz <= 0.0 or cutoff_hz >= 0.5 * sample_rate_hz:
        return (1.0, 0.0, 0.0, 0.0, 0.0)
    ohm = math.tan(math.pi * cutoff_hz / sample_rate_hz)
    c = 1.0 + 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm
    b0 = ohm * ohm / c
    a1 = 2.0 * (ohm * ohm - 1.0) / c
    a2 = (1.0 - 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm) / c
    return (b0, 2.0 * b0, b0, a1, a2)


def alpha_filter_gain(sample_rate_hz: float, cutoff_hz: float) -> float:
    """PX4 ``AlphaFilter`` gain dt / (dt + 1/(2 pi fc)); 1 (bypass) when the cutoff is not positive."""
    if sample_rate_hz <= 0.0 or cutoff_hz <= 0.0:
        return _ALPHA_BYPASS
    dt = 1.0 / sample_rate_hz
    return dt / (dt + 1.0 / (2.0 * math.pi * cutoff_hz))


@dataclass(frozen=True, slots=True)
class KernelGainValues:
    """The gains in the form the C kernel's ``Gains`` struct takes them."""

    att_p: tuple[float, float, float]
    yaw_weight: float
    rate_max_rad_s: tuple[float, float, float]
    rate_p: tuple[float, float, float]
    rate_i: tuple[float, float, float]
    rate_d: tuple[float, float, float]
    rate_ff: tuple[float, float, float]
    int_lim: tuple[float, float, float]
    gyro_lpf: tuple[float, float, float, float, float]
    dgyro_lpf: tuple[float, float, float, float, float]
    yaw_tq_alpha: float


def kernel_gain_values(gains: InnerLoopGains, inner_loop_rate_hz: float) -> KernelGainValues:
    """Convert PX4 parameters to kernel gains for an inner loop running at ``inner_loop_rate_hz``."""
    g = gains
    yaw_w = min(max(g.mc_yaw_weight, 0.0), 1.0)
    yaw_p = g.mc_yaw_p / yaw_w if yaw_w > 1e-4 else g.mc_yaw_p
    k = (g.mc_rollrate_k, g.mc_pitchrate_k, g.mc_yawrate_k)
    return KernelGainValues(
        att_p=(g.mc_roll_p, g.mc_pitch_p, yaw_p),
        yaw_weight=yaw_w,
        rate_max_rad_s=(
            math.radians(g.mc_rollrate_max),
            math.radians(g.mc_pitchrate_max),
            math.radians(g.mc_yawrate_max),
        ),
        rate_p=(k[0] * g.mc_rollrate_p, k[1] * g.mc_pitchrate_p, k[2] * g.mc_yawrate_p),
        rate_i=(k[0] * g.mc_rollrate_i, k[1] * g.mc_pitchrate_i, k[2] * g.mc_yawrate_i),
        rate_d=(k[0] * g.mc_rollrate_d, k[1] * g.mc_pitchrate_d, k[2] * g.mc_yawrate_d),
        rate_ff=(g.mc_rollrate_ff, g.mc_pitchrate_ff, g.mc_yawrate_ff),
        int_lim=(g.mc_rr_int_lim, g.mc_pr_int_lim, g.mc_yr_int_lim),
        gyro_lpf=butterworth2_coefficients(inner_loop_rate_hz, g.imu_gyro_cutoff),
        dgyro_lpf=butterworth2_coefficients(inner_loop_rate_hz, g.imu_dgyro_cutoff),
        yaw_tq_alpha=alpha_filter_gain(inner_loop_rate_hz, g.mc_yaw_tq_cutoff),
    )


PLUGIN = InnerLoopPlugin(
    value=int(InnerLoop.PX4),
    label="PX4-like cascaded attitude P + rate PID",
    group=InnerLoopGains,
    language="C",
    rate="the kernel's inner-loop rate (every inner_loop_divider physics steps, 1 kHz by default)",
    input="attitude (or body-rate) setpoint + collective thrust",
    output="torques + collective through the airframe's mixer",
    configure=lambda plant, gains: plant.set_gains(gains),
    kernel_law=InnerLoop.PX4,
)
"""SIM_INNER_LOOP 0; its rate loop also flies body-rate setpoints whatever loop is selected."""
