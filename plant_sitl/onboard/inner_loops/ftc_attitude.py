"""Seed 004's fault-tolerant attitude laws as onboard loops: GS-PID (5), integral SMC (6), backstepping (7).

The attitude rows of the chapter's controllers, run on the vehicle at the Qball-X4's 200 Hz (§4: "run on-board
with a frequency of 200 Hz"; FTC_*_RATE); their position parts run on the companion (companion/ftc/*.py), which
sends the attitude + collective thrust setpoint (SET_ATTITUDE_TARGET), or the onboard position controller does in
the position modes. Per Euler channel (roll φ, pitch θ, yaw ψ; ZYX angles of the NED/FRD vehicle) each law gives a
wanted angular acceleration a; the torque is τ = J a + ω × J ω (the Coriolis terms of eq. 43 / 57 in body form),
normalized by the mixer's torque per unit (:func:`plant_sitl.physics.kernel.mixer_torque_per_unit`):

* **5, GS-PID** (§3.1): a = (K_p e + K_i ∫e − K_d ė_meas) / α_c, the gain set for health α_c = FTC_GS_ALPHA.
  The companion's FDD sets FTC_GS_ALPHA by PARAM_SET when it reports a fault (that PARAM_SET, echoed as
  PARAM_VALUE, is how the schedule reaches the vehicle; 1 = the nominal set).
* **6, integral SMC** (§3.3, eq. 36, 43, 46): s = ė + λ e + k ∫e, a = λ ė + k e + l s + m sat(s), sat the
  clip to ±δ_b of eq. 46 (FTC_SMC_*). Passive: no FDD.
* **7, backstepping** (§3.4, eq. 57): z = e, z̄ = k1 z − ω_meas, a = (1 − k1²) z + (k1 + k2) z̄ (FTC_BS_K1/K2,
  the attitude pair; the §4.4 pairs act on the companion's altitude channel).

Setpoint derivatives are 0 [chosen] (SET_ATTITUDE_TARGET's attitude only). The integrators freeze on the ground and
clear on disarm, as PX4's. A non-finite setpoint holds the current attitude.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mavlink_bridge.frames import quat_to_euler
from plant_sitl.onboard.inner_loops.pid_attitude import _euler_rates, _wrap_pi
from plant_sitl.onboard.inner_loops.plugin import InnerLoopPlugin
from plant_sitl.parameters.group import ParamGroup, check_finite, check_ranges, real
from plant_sitl.physics.airframe import Airframe
from plant_sitl.physics.kernel import Quadrotor, mixer_torque_per_unit
from plant_sitl.physics.kernel_types import ExternalLoopOutput, InnerLoopCommand, PlantState, Vec3

GS_PID, ISMC, BACKSTEPPING = 5, 6, 7


@dataclass(frozen=True, slots=True)
class GsPidGains(ParamGroup):
    """SIM_INNER_LOOP 5 ([chosen] for the Qball-X4 as companion/ftc/gs_pid.py: attitude ω ≈ 8 rad/s)."""

    group_name = "FTC GS-PID attitude"

    ftc_rate_hz: float = real("FTC_PID_RATE", 200.0, 20, 1000, "Hz", "GS-PID attitude: rate (seed 004: 200 Hz)")
    ftc_gs_alpha: float = real("FTC_GS_ALPHA", 1.0, 0.2, 1.0, "", "GS-PID: health of the active gain set")
    ftc_pid_kp: float = real("FTC_PID_KP", 64.0, 0, 1000, "1/s^2", "GS-PID: roll/pitch K_p on the angle")
    ftc_pid_ki: float = real("FTC_PID_KI", 4.0, 0, 1000, "1/s^3", "GS-PID: roll/pitch K_i")
    ftc_pid_kd: float = real("FTC_PID_KD", 14.0, 0, 100, "1/s", "GS-PID: roll/pitch K_d on the rate")
    ftc_pid_yaw_kp: float = real("FTC_PIDY_KP", 16.0, 0, 1000, "1/s^2", "GS-PID: yaw K_p")
    ftc_pid_yaw_kd: float = real("FTC_PIDY_KD", 8.0, 0, 100, "1/s", "GS-PID: yaw K_d")
    ftc_i_lim: float = real("FTC_PID_ILIM", 0.5, 0, 5, "rad s", "GS-PID: integral limit")

    def __post_init__(self) -> None:
        check_finite(self)
        check_ranges(self)


@dataclass(frozen=True, slots=True)
class IsmcGains(ParamGroup):
    """SIM_INNER_LOOP 6 ([chosen] as companion/ftc/smc_bsc.py)."""

    group_name = "FTC integral SMC attitude"

    ftc_rate_hz: float = real("FTC_SMC_RATE", 200.0, 20, 1000, "Hz", "ISMC attitude: rate (seed 004: 200 Hz)")
    ftc_smc_lam: float = real("FTC_SMC_LAM", 8.0, 0, 100, "1/s", "ISMC: lambda of s = de + lambda e + k int e")
    ftc_smc_k: float = real("FTC_SMC_K", 4.0, 0, 1000, "1/s^2", "ISMC: k of the integral term")
    ftc_smc_l: float = real("FTC_SMC_L", 8.0, 0, 100, "1/s", "ISMC: proportional reaching rate l")
    ftc_smc_m: float = real("FTC_SMC_M", 20.0, 0, 1000, "1/s", "ISMC: constant reaching rate m")
    ftc_smc_db: float = real("FTC_SMC_DB", 0.2, 0.001, 10, "rad/s", "ISMC: boundary layer delta_b (eq. 46)")
    ftc_i_lim: float = real("FTC_SMC_ILIM", 0.5, 0, 5, "rad s", "ISMC: integral limit")

    def __post_init__(self) -> None:
        check_finite(self)
        check_ranges(self)


@dataclass(frozen=True, slots=True)
class BacksteppingGains(ParamGroup):
    """SIM_INNER_LOOP 7 ([chosen] as companion/ftc/smc_bsc.py: the attitude pair (10, 40))."""

    group_name = "FTC backstepping attitude"

    ftc_rate_hz: float = real("FTC_BS_RATE", 200.0, 20, 1000, "Hz", "Backstepping attitude: rate (seed 004: 200 Hz)")
    ftc_bs_k1: float = real("FTC_BS_K1", 10.0, 0.01, 100, "1/s", "Backstepping: attitude k1 (eq. 57)")
    ftc_bs_k2: float = real("FTC_BS_K2", 40.0, 0.01, 1000, "1/s", "Backstepping: attitude k2 (eq. 57)")

    def __post_init__(self) -> None:
        check_finite(self)
        check_ranges(self)


FtcGains = GsPidGains | IsmcGains | BacksteppingGains
_LAW_OF = {GsPidGains: GS_PID, IsmcGains: ISMC, BacksteppingGains: BACKSTEPPING}


class FtcAttitudeLoop:
    """One of the three laws (which: the type of its gains) as a kernel :class:`ExternalInnerLoop`."""

    def __init__(self, airframe: Airframe, gains: FtcGains) -> None:
        """A loop for ``airframe`` (its inertia and mixer scale)."""
        self.law: int = _LAW_OF[type(gains)]
        self.gains: FtcGains = gains
        self._inertia = airframe.inertia_kg_m2
        self._tpu = mixer_torque_per_unit(airframe)
        self._integral = [0.0, 0.0, 0.0]

    @property
    def rate_hz(self) -> float:
        """FTC_PID_RATE, FTC_SMC_RATE or FTC_BS_RATE."""
        return self.gains.ftc_rate_hz

    def reset(self) -> None:
        """Clear the integrators."""
        self._integral = [0.0, 0.0, 0.0]

    def _accel(self, e: list[float], rates: Vec3, dt_s: float, frozen: bool) -> list[float]:
        g = self.gains
        if not frozen and not isinstance(g, BacksteppingGains):
            lim = g.ftc_i_lim
            self._integral = [min(max(i + ei * dt_s, -lim), lim) for i, ei in zip(self._integral, e, strict=True)]
        if isinstance(g, GsPidGains):
            kp = (g.ftc_pid_kp, g.ftc_pid_kp, g.ftc_pid_yaw_kp)
            ki = (g.ftc_pid_ki, g.ftc_pid_ki, 0.25 * g.ftc_pid_ki)
            kd = (g.ftc_pid_kd, g.ftc_pid_kd, g.ftc_pid_yaw_kd)
            return [(kp[i] * e[i] + ki[i] * self._integral[i] - kd[i] * rates[i]) / g.ftc_gs_alpha for i in range(3)]
        if isinstance(g, IsmcGains):
            out = []
            for i in range(3):
                de = -rates[i]
                s = de + g.ftc_smc_lam * e[i] + g.ftc_smc_k * self._integral[i]
                sat = min(max(s, -g.ftc_smc_db), g.ftc_smc_db)
                out.append(g.ftc_smc_lam * de + g.ftc_smc_k * e[i] + g.ftc_smc_l * s + g.ftc_smc_m * sat)
            return out
        k1, k2 = g.ftc_bs_k1, g.ftc_bs_k2
        return [(1.0 - k1 * k1) * e[i] + (k1 + k2) * (k1 * e[i] - rates[i]) for i in range(3)]

    def update(self, truth: PlantState, command: InnerLoopCommand, dt_s: float) -> ExternalLoopOutput:
        """The law at ``dt_s``: attitude setpoint + thrust -> normalized torques + the same thrust."""
        angles = quat_to_euler(truth.attitude_wxyz)
        w = truth.body_rates_frd_rad_s
        rates = _euler_rates(angles, w)
        q_sp = command.attitude_wxyz
        target = quat_to_euler(q_sp) if all(math.isfinite(c) for c in q_sp) and any(q_sp) else angles
        e = [target[0] - angles[0], target[1] - angles[1], _wrap_pi(target[2] - angles[2])]
        e[0] = _wrap_pi(e[0])
        a = self._accel(e, rates, dt_s, truth.on_ground)
        j = self._inertia
        jw = (j[0] * w[0], j[1] * w[1], j[2] * w[2])
        gyro = (w[1] * jw[2] - w[2] * jw[1], w[2] * jw[0] - w[0] * jw[2], w[0] * jw[1] - w[1] * jw[0])
        torque = [(j[i] * a[i] + gyro[i]) / self._tpu[i] for i in range(3)]
        return ExternalLoopOutput(
            torque_normalized=(torque[0], torque[1], torque[2]), thrust_normalized=command.thrust_normalized
        )


def _configure(plant: Quadrotor, gains: FtcGains) -> None:
    """PARAM_SET of an FTC_* parameter (FTC_GS_ALPHA from the companion's FDD): the flying loop of that law takes it."""
    loop = plant.external_loop
    if isinstance(loop, FtcAttitudeLoop) and type(loop.gains) is type(gains):
        rate_changed = loop.gains.ftc_rate_hz != gains.ftc_rate_hz
        loop.gains = gains
        if rate_changed:
            plant.set_external_loop(loop)


def _plugin(value: int, group: type[ParamGroup], label: str, law: str) -> InnerLoopPlugin:
    return InnerLoopPlugin(
        value=value,
        label=label,
        group=group,
        language="Python",
        rate="FTC_*_RATE (200 Hz), output held in between",
        input="attitude setpoint + collective thrust (ZYX Euler channels)",
        output=f"torques ({law}) + collective through the airframe's mixer",
        configure=_configure,
        make=lambda plant, gains: FtcAttitudeLoop(plant.airframe, gains),
    )


PLUGINS: tuple[InnerLoopPlugin, ...] = (
    _plugin(GS_PID, GsPidGains, "GS-PID attitude (seed 004 3.1)", "PID / FTC_GS_ALPHA"),
    _plugin(ISMC, IsmcGains, "Integral SMC attitude (seed 004 3.3)", "eq. 43 + 46"),
    _plugin(BACKSTEPPING, BacksteppingGains, "Backstepping attitude (seed 004 3.4)", "eq. 57"),
)
"""SIM_INNER_LOOP 5, 6, 7."""

__all__ = [
    "BACKSTEPPING",
    "GS_PID",
    "ISMC",
    "PLUGINS",
    "BacksteppingGains",
    "FtcAttitudeLoop",
    "GsPidGains",
    "IsmcGains",
]
