"""Plain PID attitude loop, seed 000's "well-tuned PID" baseline (eq 14, Table 3), as an onboard plug-in loop.

Seed 000 (TCMPC paper) compares its MPC with a PID per Euler channel, ``u = K_c e + K_i int(e) + K_d de/dt``
(eq 14 with ``K_i = K_c / tau_i``, ``K_d = K_c tau_d``), tuned by Ziegler-Nichols (Table 2) and then by hand
(Table 3). What the gains act on, as read from the paper:

* ``e`` is the Euler-angle error ``angle_sp - angle`` in rad (roll phi, pitch theta, yaw psi), ZYX angles of the
  attitude setpoint and of the vehicle. [reading] The paper gives no unit; its constraints (eq 13) and the
  model (eq 1) are in rad.
* ``u`` is the paper's effort signal of that channel (eq 1, 3): ``U2 = b (w_1^2 - w_3^2)`` [N] for roll and
  ``U3`` [N] for pitch, which the arm turns into the torque ``L U2``; ``U4 = d (-w_1^2 + w_2^2 - w_3^2 + w_4^2)``
  [N m] for yaw. [reading] The PID replaces the MPC and the MPC's outputs are U2..U4.
* ``de/dt`` is taken as ``-d(angle)/dt``, the Euler-angle rate of the vehicle (ZYX kinematics of the body
  rates): derivative on the measurement. [reading] Eq 14 differentiates the error; between setpoint changes the
  two are equal, but the setpoints the vehicle flies arrive as a staircase (50 Hz from the companion, the onboard
  position controller's from a noisy estimate) and ``K_d`` times each stair over a 2 ms period saturates the yaw
  channel (measured: takeoff fails with sensor noise on), which no real PID baseline does.

Input: the attitude + collective-thrust setpoint the vehicle flies (SET_ATTITUDE_TARGET in offboard, or the
onboard position controller's output); body-rate setpoints keep the kernel's PX4 rate loop. Output: normalized
mixer torques (``L U2 / torque_per_unit`` ...) + the setpoint's collective, through the airframe's mixer ("x" or
"+"). The integrator is frozen on the ground and cleared on disarm like PX4's rate integrator [chosen]; its
contribution is clamped to PID_I_LIM of the mixer's unit torque [chosen, as MC_RR_INT_LIM].

Rate: PID_RATE_HZ, 500 Hz by default [chosen]. The paper gives the attitude MPCs ``T_s = 0.02 s`` (Table 4) and
no period for the PID. On the paper's own airframe (``tcmpc_handmade``: L = 0.143 m, Ixx = 2.5e-3, Izz = 4.3e-3)
``K_d = 3`` is a roll rate gain of ``K_d L / I_xx = 172 1/s`` and the yaw ``K_d = 2`` one of ``465 1/s``, so the
sampled D loop's pole ``1 - K T`` is -2.4 (roll) at 50 Hz and -3.65 (yaw) at 100 Hz, outside the unit circle
(measured at 100 Hz: the vehicle falls); at 250 Hz the yaw pole is -0.86 (it flies, ringing), at 500 Hz the poles
are 0.66 and 0.07. From hover, 10 deg roll/pitch steps reach 90 % in 0.9 s with 12 % overshoot and a slow
integral tail (``K_i / K_c = 0.36 1/s``), a 15 deg yaw step in 1.2 s with 8 % (tests/plant/onboard/test_inner_loops.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mavlink_bridge.frames import quat_to_euler
from plant_sitl.onboard.inner_loops.plugin import InnerLoopPlugin
from plant_sitl.parameters.group import ParamGroup, check_finite, check_ranges, real
from plant_sitl.physics.airframe import Airframe
from plant_sitl.physics.kernel import Quadrotor, mixer_torque_per_unit
from plant_sitl.physics.kernel_types import ExternalLoopOutput, InnerLoopCommand, PlantState, Vec3

_WRAPS = (True, False, True)
"""Roll and yaw live on the circle, pitch in [-pi/2, pi/2]."""


@dataclass(frozen=True, slots=True)
class PidAttitudeGains(ParamGroup):
    """Seed 000 Table 3 gains per channel (all [paper]) and the loop's rate and integrator limit ([chosen])."""

    group_name = "PID attitude"

    pid_roll_kc: float = real("PID_ROLL_KC", 5.5, 0, 100, "N/rad", "PID attitude: roll K_c on U2 (seed 000 Table 3)")
    pid_roll_ki: float = real("PID_ROLL_KI", 2.0, 0, 100, "N/rad/s", "PID attitude: roll K_i (seed 000 Table 3)")
    pid_roll_kd: float = real("PID_ROLL_KD", 3.0, 0, 100, "N s/rad", "PID attitude: roll K_d (seed 000 Table 3)")
    pid_pitch_kc: float = real("PID_PITCH_KC", 5.5, 0, 100, "N/rad", "PID attitude: pitch K_c on U3 (Table 3)")
    pid_pitch_ki: float = real("PID_PITCH_KI", 2.0, 0, 100, "N/rad/s", "PID attitude: pitch K_i (Table 3)")
    pid_pitch_kd: float = real("PID_PITCH_KD", 3.0, 0, 100, "N s/rad", "PID attitude: pitch K_d (Table 3)")
    pid_yaw_kc: float = real("PID_YAW_KC", 3.0, 0, 100, "N m/rad", "PID attitude: yaw K_c on U4 (Table 3)")
    pid_yaw_ki: float = real("PID_YAW_KI", 0.5, 0, 100, "N m/rad/s", "PID attitude: yaw K_i (Table 3)")
    pid_yaw_kd: float = real("PID_YAW_KD", 2.0, 0, 100, "N m s/rad", "PID attitude: yaw K_d (Table 3)")
    pid_rate_hz: float = real("PID_RATE_HZ", 500.0, 10, 1000, "Hz", "PID attitude loop rate (paper: not given)")
    pid_i_lim: float = real("PID_I_LIM", 0.3, 0, 1, "norm", "PID attitude: integrator limit, mixer torque units")

    def __post_init__(self) -> None:
        check_finite(self)
        check_ranges(self)

    @property
    def kc(self) -> Vec3:
        """K_c per channel (roll, pitch, yaw)."""
        return (self.pid_roll_kc, self.pid_pitch_kc, self.pid_yaw_kc)

    @property
    def ki(self) -> Vec3:
        """K_i per channel."""
        return (self.pid_roll_ki, self.pid_pitch_ki, self.pid_yaw_ki)

    @property
    def kd(self) -> Vec3:
        """K_d per channel."""
        return (self.pid_roll_kd, self.pid_pitch_kd, self.pid_yaw_kd)


def _euler_rates(e: Vec3, w: Vec3) -> Vec3:
    """ZYX Euler-angle rates from FRD body rates (pitch kept off +-90 deg)."""
    sr, cr = math.sin(e[0]), math.cos(e[0])
    cp = math.cos(e[1])
    cp = math.copysign(max(abs(cp), 1e-3), cp)
    a = w[1] * sr + w[2] * cr
    return (w[0] + a * math.sin(e[1]) / cp, w[1] * cr - w[2] * sr, a / cp)


def _wrap_pi(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class PidAttitudeLoop:
    """The loop itself (an :class:`~plant_sitl.physics.kernel_types.ExternalInnerLoop` of the kernel)."""

    def __init__(self, airframe: Airframe, gains: PidAttitudeGains) -> None:
        """A loop for ``airframe`` (its arm and mixer scale the paper's U2..U4 to mixer torques)."""
        tpu = mixer_torque_per_unit(airframe)
        arm = airframe.arm_length_m
        # effort signal -> normalized mixer torque: U2, U3 [N] act through the arm, U4 [N m] directly
        self._to_mixer = (arm / tpu[0], arm / tpu[1], 1.0 / tpu[2])
        self.gains = gains
        self._integral = [0.0, 0.0, 0.0]

    @property
    def rate_hz(self) -> float:
        """PID_RATE_HZ."""
        return self.gains.pid_rate_hz

    def reset(self) -> None:
        """Clear the integrators."""
        self._integral = [0.0, 0.0, 0.0]

    def update(self, truth: PlantState, command: InnerLoopCommand, dt_s: float) -> ExternalLoopOutput:
        """Eq 14 per channel at ``dt_s``; a non-finite setpoint holds the current attitude."""
        angles = quat_to_euler(truth.attitude_wxyz)
        rates = _euler_rates(angles, truth.body_rates_frd_rad_s)
        q_sp = command.attitude_wxyz
        target = quat_to_euler(q_sp) if all(math.isfinite(c) for c in q_sp) and any(q_sp) else angles
        g = self.gains
        error = [t - a for t, a in zip(target, angles, strict=True)]
        torque = [0.0, 0.0, 0.0]
        for i in range(3):
            if _WRAPS[i]:
                error[i] = _wrap_pi(error[i])
            if not truth.on_ground:  # frozen while landed, as PX4's rate integrator
                limit = g.pid_i_lim / self._to_mixer[i]
                self._integral[i] = min(max(self._integral[i] + g.ki[i] * error[i] * dt_s, -limit), limit)
            effort = g.kc[i] * error[i] + self._integral[i] - g.kd[i] * rates[i]
            torque[i] = effort * self._to_mixer[i]
        return ExternalLoopOutput(
            torque_normalized=(torque[0], torque[1], torque[2]), thrust_normalized=command.thrust_normalized
        )


def _configure(plant: Quadrotor, gains: PidAttitudeGains) -> None:
    """PARAM_SET of a PID_* parameter: the flying PID loop takes the gains (a new rate restarts it)."""
    loop = plant.external_loop
    if isinstance(loop, PidAttitudeLoop):
        rate_changed = loop.gains.pid_rate_hz != gains.pid_rate_hz
        loop.gains = gains
        if rate_changed:
            plant.set_external_loop(loop)


PLUGIN = InnerLoopPlugin(
    value=2,
    label="PID attitude (seed 000 Table 3)",
    group=PidAttitudeGains,
    language="Python",
    rate="PID_RATE_HZ (500 Hz), output held in between",
    input="attitude setpoint + collective thrust (ZYX Euler channels)",
    output="torques + collective through the airframe's mixer",
    configure=_configure,
    make=lambda plant, gains: PidAttitudeLoop(plant.airframe, gains),
)
"""SIM_INNER_LOOP 2."""

__all__ = ["PLUGIN", "PidAttitudeGains", "PidAttitudeLoop"]
