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
from dataclasses import dataclass, fields, replace
from typing import Any

_ALPHA_BYPASS = 1.0


def field_values(values: dict[str, Any], known: tuple[str, ...], source: str, what: str) -> dict[str, float]:
    """Parameter-named numbers -> dataclass field values (lower case); errors name ``source`` and the key."""
    kwargs: dict[str, float] = {}
    for key, value in values.items():
        if key not in known:
            raise ValueError(f"{source}: unknown {what} parameter {key!r}")
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"{source}: {what} parameter {key!r} must be a number, got {value!r}")
        kwargs[key.lower()] = float(value)
    return kwargs


@dataclass(frozen=True, slots=True)
class InnerLoopGains:
    """PX4 inner-loop parameters (defaults: PX4 main, facts section 6). Field = lower-case PX4 name."""

    mc_roll_p: float = 4.0
    mc_pitch_p: float = 4.0
    mc_yaw_p: float = 2.8
    mc_yaw_weight: float = 0.4
    mc_rollrate_p: float = 0.15
    mc_rollrate_i: float = 0.2
    mc_rollrate_d: float = 0.003
    mc_rollrate_ff: float = 0.0
    mc_rollrate_k: float = 1.0
    mc_pitchrate_p: float = 0.15
    mc_pitchrate_i: float = 0.2
    mc_pitchrate_d: float = 0.003
    mc_pitchrate_ff: float = 0.0
    mc_pitchrate_k: float = 1.0
    mc_yawrate_p: float = 0.2
    mc_yawrate_i: float = 0.1
    mc_yawrate_d: float = 0.0
    mc_yawrate_ff: float = 0.0
    mc_yawrate_k: float = 1.0
    mc_rr_int_lim: float = 0.3
    mc_pr_int_lim: float = 0.3
    mc_yr_int_lim: float = 0.3
    mc_rollrate_max: float = 220.0
    mc_pitchrate_max: float = 220.0
    mc_yawrate_max: float = 200.0
    mc_yaw_tq_cutoff: float = 2.0
    imu_gyro_cutoff: float = 40.0
    imu_dgyro_cutoff: float = 20.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ValueError(f"{f.name.upper()} must be a finite number, got {value!r}")
            object.__setattr__(self, f.name, float(value))

    @classmethod
    def px4_names(cls) -> tuple[str, ...]:
        """All parameter names in PX4 spelling (``MC_ROLL_P`` ...)."""
        return tuple(f.name.upper() for f in fields(cls))

    @classmethod
    def from_dict(cls, values: dict[str, Any], source: str) -> InnerLoopGains:
        """Build from PX4-named values; missing names keep the PX4 default.

        Raises:
            ValueError: an unknown name or a non-numeric value; the message names ``source`` and the key.
        """
        kwargs = field_values(values, cls.px4_names(), source, "inner-loop")
        try:
            return cls(**kwargs)
        except ValueError as exc:
            raise ValueError(f"{source}: {exc}") from exc

    def as_px4_dict(self) -> dict[str, float]:
        """PX4-named values, e.g. for PARAM_VALUE."""
        return {f.name.upper(): getattr(self, f.name) for f in fields(self)}

    def with_param(self, name: str, value: float) -> InnerLoopGains:
        """Return a copy with PX4 parameter ``name`` set to ``value`` (PARAM_SET).

        Raises:
            KeyError: ``name`` is not an inner-loop parameter.
        """
        if name.upper() not in self.px4_names():
            raise KeyError(name)
        return replace(self, **{name.lower(): float(value)})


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
