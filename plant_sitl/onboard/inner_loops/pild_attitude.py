"""PI^λ-D attitude loops of seed 001 (Shankaran et al., Fig. 2–3, eq. 17–18, Table 2) as an onboard plug-in.

Seed 001 controls roll, pitch and yaw each with u = (K_p + K_i / s^λ) e − T_df s / (η T_df s + 1) y, the
fractional PI on the error e = angle_sp − angle, the derivative on the measured angle y only (Fig. 3), on the
decoupled plants φ/τ_x = 1/(I_x s²) ... (eq. 14–15, 32). The law is :class:`mavlink_bridge.fractional.PiLambdaD`
(the same filter the companion's position loops run; 1/s^λ is Oustaloup's approximation, see that module).

* ``e`` and ``y`` are ZYX Euler angles in rad of the attitude setpoint and of the vehicle (roll and yaw errors
  wrapped to [−π, π); the yaw fed to the derivative is unwrapped, so crossing ±π is no kick). [paper] eq. 4, 14.
* ``u`` is the body torque τ_x, τ_y, τ_z in N m (eq. 7, 14), handed to the airframe's mixer as
  ``τ / mixer_torque_per_unit`` with the setpoint's collective thrust. [paper] eq. 11–12 (the mixer inverts
  eq. 11 as PX4's allocator does; the paper's eq. 12–13 solve the same matrix for Ω²).
* Gains: Table 2 [paper]; η = 0.01 [reading] (the paper: "significantly minimal, assumed zero", §III-C).
  [reading] The yaw gains were tuned on ψ/τ_z = 12320 (eq. 32), i.e. I_z = 8.1e-5 kg m²; Table 6 and the
  ``parrot_minidrone`` airframe say I_z = 1.36e-4 (1/I_z = 7321): on the airframe the yaw loop is
  s² + 7321 T_df s + 7321 K_p = s² + 22 s + 205 (ζ 0.77) instead of the paper's s² + 37 s + 345 (ζ 0.99).
* Rate: PILD_RATE_HZ, 200 Hz by default: [paper] the 5 ms sample time of §IV-C.
* No anti-windup [paper: none is given]; [chosen] as PX4's rate integrator the laws are held reset while the
  vehicle is on the ground, and a non-finite setpoint holds the current attitude.

Input: the attitude + collective-thrust setpoint the vehicle flies (SET_ATTITUDE_TARGET in offboard, or the
onboard position controller's output); body-rate setpoints keep the kernel's PX4 rate loop. Output: normalized
mixer torques + the setpoint's collective, through the airframe's mixer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mavlink_bridge.fractional import PiLambdaD, PildGains
from mavlink_bridge.frames import quat_to_euler
from plant_sitl.onboard.inner_loops.plugin import InnerLoopPlugin
from plant_sitl.parameters.group import ParamGroup, check_finite, check_ranges, real
from plant_sitl.physics.airframe import Airframe
from plant_sitl.physics.kernel import Quadrotor, mixer_torque_per_unit
from plant_sitl.physics.kernel_types import ExternalLoopOutput, InnerLoopCommand, PlantState, Vec3

_WRAPS = (True, False, True)
"""Roll and yaw live on the circle, pitch in [-pi/2, pi/2]."""
CHANNELS = ("roll", "pitch", "yaw")


@dataclass(frozen=True, slots=True)
class PildAttitudeGains(ParamGroup):
    """Seed 001 Table 2 attitude gains per channel ([paper]), η ([reading]) and the loop rate ([paper] 5 ms)."""

    group_name = "PI^l-D attitude"

    pild_r_kp: float = real("PILD_R_KP", 0.026, 0, 10, "N m/rad", "PI^l-D roll K_p (seed 001 Table 2)")
    pild_r_ki: float = real("PILD_R_KI", 0.001, 0, 10, "N m/rad s^l", "PI^l-D roll K_i (Table 2)")
    pild_r_lam: float = real("PILD_R_LAM", 0.129, 0, 1.99, "", "PI^l-D roll integral order lambda (Table 2)")
    pild_r_tdf: float = real("PILD_R_TDF", 0.001, 0, 10, "N m s/rad", "PI^l-D roll T_df (Table 2)")
    pild_p_kp: float = real("PILD_P_KP", 0.039, 0, 10, "N m/rad", "PI^l-D pitch K_p (Table 2)")
    pild_p_ki: float = real("PILD_P_KI", 0.001, 0, 10, "N m/rad s^l", "PI^l-D pitch K_i (Table 2)")
    pild_p_lam: float = real("PILD_P_LAM", 0.121, 0, 1.99, "", "PI^l-D pitch lambda (Table 2)")
    pild_p_tdf: float = real("PILD_P_TDF", 0.002, 0, 10, "N m s/rad", "PI^l-D pitch T_df (Table 2)")
    pild_y_kp: float = real("PILD_Y_KP", 0.028, 0, 10, "N m/rad", "PI^l-D yaw K_p (Table 2)")
    pild_y_ki: float = real("PILD_Y_KI", 0.001, 0, 10, "N m/rad s^l", "PI^l-D yaw K_i (Table 2)")
    pild_y_lam: float = real("PILD_Y_LAM", 0.121, 0, 1.99, "", "PI^l-D yaw lambda (Table 2)")
    pild_y_tdf: float = real("PILD_Y_TDF", 0.003, 0, 10, "N m s/rad", "PI^l-D yaw T_df (Table 2)")
    pild_eta: float = real("PILD_ETA", 0.01, 0, 1, "", "PI^l-D derivative filter eta (paper: ~0)")
    pild_rate_hz: float = real("PILD_RATE_HZ", 200.0, 50, 1000, "Hz", "PI^l-D attitude loop rate (paper: 5 ms)")

    def __post_init__(self) -> None:
        check_finite(self)
        check_ranges(self)

    def channel(self, index: int) -> PildGains:
        """The PI^λ-D gains of channel ``index`` (0 roll, 1 pitch, 2 yaw)."""
        p = ("pild_r", "pild_p", "pild_y")[index]
        return PildGains(
            kp=getattr(self, f"{p}_kp"),
            ki=getattr(self, f"{p}_ki"),
            lam=getattr(self, f"{p}_lam"),
            t_df=getattr(self, f"{p}_tdf"),
            eta=self.pild_eta,
        )


def _wrap_pi(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class PildAttitudeLoop:
    """The loop itself (an :class:`~plant_sitl.physics.kernel_types.ExternalInnerLoop` of the kernel)."""

    def __init__(self, airframe: Airframe, gains: PildAttitudeGains) -> None:
        """A loop for ``airframe`` (its mixer's torque per unit turns N m into normalized torque)."""
        self._torque_per_unit = mixer_torque_per_unit(airframe)
        self.gains = gains

    @property
    def gains(self) -> PildAttitudeGains:
        """The parameter group the laws were built from."""
        return self._gains

    @gains.setter
    def gains(self, gains: PildAttitudeGains) -> None:
        """New gains rebuild the three laws (their memory starts over)."""
        self._gains = gains
        dt = 1.0 / gains.pild_rate_hz
        self._laws = [PiLambdaD(gains.channel(i), dt=dt) for i in range(3)]
        self.reset()

    @property
    def rate_hz(self) -> float:
        """PILD_RATE_HZ."""
        return self._gains.pild_rate_hz

    def reset(self) -> None:
        """Forget the fractional integrals and the derivatives' last samples."""
        for law in self._laws:
            law.reset()
        self._last_angles: Vec3 | None = None
        self._unwrapped = [0.0, 0.0, 0.0]

    def update(self, truth: PlantState, command: InnerLoopCommand, dt_s: float) -> ExternalLoopOutput:
        """Eq. 17–18 per channel at ``dt_s``; a non-finite setpoint holds the current attitude."""
        angles = quat_to_euler(truth.attitude_wxyz)
        q_sp = command.attitude_wxyz
        target = quat_to_euler(q_sp) if all(math.isfinite(c) for c in q_sp) and any(q_sp) else angles
        if truth.on_ground:  # held reset on the ground, as PX4's rate integrator is frozen there
            self.reset()
        if self._last_angles is None:
            self._unwrapped = list(angles)
        else:
            for i in range(3):
                step = angles[i] - self._last_angles[i]
                self._unwrapped[i] += _wrap_pi(step) if _WRAPS[i] else step
        self._last_angles = angles
        torque = [0.0, 0.0, 0.0]
        for i in range(3):
            error = target[i] - angles[i]
            if _WRAPS[i]:
                error = _wrap_pi(error)
            torque_n_m = self._laws[i].step(error, self._unwrapped[i], dt_s)
            torque[i] = torque_n_m / self._torque_per_unit[i]
        return ExternalLoopOutput(
            torque_normalized=(torque[0], torque[1], torque[2]), thrust_normalized=command.thrust_normalized
        )


def _configure(plant: Quadrotor, gains: PildAttitudeGains) -> None:
    """PARAM_SET of a PILD_* parameter: the flying loop takes the gains (a new rate restarts it)."""
    loop = plant.external_loop
    if isinstance(loop, PildAttitudeLoop):
        rate_changed = loop.gains.pild_rate_hz != gains.pild_rate_hz
        loop.gains = gains
        if rate_changed:
            plant.set_external_loop(loop)


PLUGIN = InnerLoopPlugin(
    value=4,
    label="PI^l-D attitude (seed 001 Table 2)",
    group=PildAttitudeGains,
    language="Python",
    rate="PILD_RATE_HZ (200 Hz), output held in between",
    input="attitude setpoint + collective thrust (ZYX Euler channels)",
    output="torques + collective through the airframe's mixer",
    configure=_configure,
    make=lambda plant, gains: PildAttitudeLoop(plant.airframe, gains),
)
"""SIM_INNER_LOOP 4."""

__all__ = ["CHANNELS", "PLUGIN", "PildAttitudeGains", "PildAttitudeLoop"]
