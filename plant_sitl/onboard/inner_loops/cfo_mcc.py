"""Parameters of the CFO-MCC onboard attitude controller (seed 003 section 3.3), the plant's second inner loop.

The controller runs one channel per ZYX Euler angle (roll, pitch, yaw), each with three bandwidths:

* ``alpha_h`` of the high-order differentiator (HOD) that gives the setpoint's first and second derivatives,
  gains ``l1 = 3 a_h, l2 = 3 a_h^2, l3 = a_h^3`` (triple pole at ``-a_h``);
* ``alpha_e`` of the compensation function observer (CFO) that estimates angle, rate and the lumped term
  ``f`` (coupling, drag, disturbance / J), gains ``le1 = 9 a_e, le2 = 12 a_e^2, le3 = 4 a_e^3``
  (poles ``-a_e, -(4 +- 2 sqrt 3) a_e``);
* ``alpha_m`` of the model compensation control law, ``kp = a_m^2, kd = 2 a_m`` (double pole at ``-a_m``).

One addition to the paper: the ``u`` the CFO integrates is the torque the mixer allocated passed through a
first-order motor model with time constant ``CFO_ACT_TAU`` (-1: the airframe's motor time constant, 0: the
allocated torque itself, as seed 003 writes it). With the SIH quad's 50 ms motors the raw command leaves the
motor lag inside ``f``, and compensating it makes the loop ring.

:class:`CfoMccGains` holds them under PX4-style names (``CFO_ALPHA_H`` ... for roll and pitch,
``CFO_YAW_ALPHA_H`` ... for yaw). The defaults fly both the PX4 SIH quad (J = 0.025 kg m^2, 50 ms motors) and
seed 003's own simulation quad (``tube_mpc_sim``: J ~ 6e-3 kg m^2, rotational drag 0.602 N m s/rad, 20 ms
motors) with the same numbers. Why these values (measured with the plant kernel at 1 kHz,
tests/plant/onboard/test_cfo_mcc.py):

* ``a_h >> a_m``. The MCC law takes the raw setpoint in its P term and the HOD's derivative estimates as
  feed-forward, and those estimates peak at every corner of the setpoint (the HOD's zeros): the linear closed
  loop overshoots a step by 30-55 % for ``a_h`` between ``a_m / 5`` and ``5 a_m`` (seed 003 flies smooth
  setpoints). With ``a_h = 60 > 4 a_m`` the step's feed-forward is a short kick the SIH rotors cannot follow and
  the PD part does the step; a faster HOD would turn the companion's 50 Hz setpoint staircase into torque kicks.
  Ramped setpoints still overshoot: 10 deg in 0.2 s by 38 % on the SIH quad (17 % in the linear model; the
  50 ms motors add the rest), in 0.4 s by 12 %.
* ``a_e = 100``: the tube quad's drag pole ``K4/J ~ 115 rad/s`` must sit inside the CFO's band, or ``f^`` lags the
  drag and steps overshoot (19 % at 60, 14 % at 100). The kernel caps ``a_e`` at ``0.25 / dt_inner`` (62 rad/s at
  250 Hz): an observer faster than its sampling destabilises the compensation.
* ``a_m = 14`` (roll/pitch), ``8`` (yaw): a 10 deg roll step reaches 90 % in 0.34 s with 3.5 % overshoot on
  the SIH quad (PX4 loop 0.42 s), 0.30 s with 22 % on the tube quad (its 0.5 m arm gives 1.1 N m against
  K4; 0.69 s with 14 % when it had the 150 mm frame's 0.165 N m); a 30 deg yaw step on the SIH quad 0.77 s with
  no overshoot (PX4 27 %).

Limits: J is the controller's model (``b = 1/J``); overestimating b (J model too small by 2x) makes the SIH quad
limit-cycle by ~2 deg, underestimating it is harmless. The Euler channels are singular at pitch +-90 deg.
"""

from __future__ import annotations

from dataclasses import dataclass

from plant_sitl.onboard.inner_loops.plugin import InnerLoopPlugin
from plant_sitl.parameters.group import ParamGroup, check_finite, real
from plant_sitl.physics.kernel_types import InnerLoop

Vec3 = tuple[float, float, float]
MAX_ALPHA_RAD_S = 1000.0
"""Upper bound of every bandwidth (the observers run at the inner-loop rate, 1 kHz by default)."""
MAX_ACT_TAU_S = 1.0
"""Upper bound of the motor-model time constant CFO_ACT_TAU."""
_AIRFRAME_TAU = -1.0


@dataclass(frozen=True, slots=True)
class CfoMccGains(ParamGroup):
    """CFO-MCC bandwidths in rad/s (field = lower-case parameter name); roll and pitch share ``cfo_alpha_*``."""

    group_name = "CFO-MCC"

    cfo_alpha_h: float = real(
        "CFO_ALPHA_H", 60.0, 0.1, 1000, "rad/s", "CFO-MCC roll/pitch setpoint differentiator bandwidth"
    )
    cfo_alpha_e: float = real("CFO_ALPHA_E", 100.0, 0.1, 1000, "rad/s", "CFO-MCC roll/pitch observer bandwidth")
    cfo_alpha_m: float = real("CFO_ALPHA_M", 14.0, 0.1, 1000, "rad/s", "CFO-MCC roll/pitch control bandwidth")
    cfo_yaw_alpha_h: float = real(
        "CFO_YAW_ALPHA_H", 40.0, 0.1, 1000, "rad/s", "CFO-MCC yaw setpoint differentiator bandwidth"
    )
    cfo_yaw_alpha_e: float = real("CFO_YAW_ALPHA_E", 40.0, 0.1, 1000, "rad/s", "CFO-MCC yaw observer bandwidth")
    cfo_yaw_alpha_m: float = real("CFO_YAW_ALPHA_M", 8.0, 0.1, 1000, "rad/s", "CFO-MCC yaw control bandwidth")
    cfo_act_tau: float = real(
        "CFO_ACT_TAU", _AIRFRAME_TAU, -1, 1, "s", "CFO-MCC observer motor model (-1: airframe, 0: none as in seed 003)"
    )
    """Motor-model time constant [s] for the CFO's applied torque; < 0: the airframe's, 0: none (seed 003)."""

    def __post_init__(self) -> None:
        check_finite(self)
        for name, meta in self.px4_fields():
            value = getattr(self, name)
            if name == "cfo_act_tau":
                if value > MAX_ACT_TAU_S:
                    raise ValueError(f"CFO_ACT_TAU must be <= {MAX_ACT_TAU_S:g} s, got {value!r}")
            elif not 0.0 < value <= MAX_ALPHA_RAD_S:
                raise ValueError(f"{meta.spec.name} must be in (0, {MAX_ALPHA_RAD_S:g}] rad/s, got {value!r}")

    def actuator_tau_s(self, airframe_motor_time_constant_s: float) -> float:
        """The motor-model time constant to use: CFO_ACT_TAU, or the airframe's when CFO_ACT_TAU < 0."""
        return airframe_motor_time_constant_s if self.cfo_act_tau < 0.0 else self.cfo_act_tau

    @property
    def alpha_h_rad_s(self) -> Vec3:
        """HOD bandwidth per channel (roll, pitch, yaw)."""
        return (self.cfo_alpha_h, self.cfo_alpha_h, self.cfo_yaw_alpha_h)

    @property
    def alpha_e_rad_s(self) -> Vec3:
        """CFO bandwidth per channel (roll, pitch, yaw)."""
        return (self.cfo_alpha_e, self.cfo_alpha_e, self.cfo_yaw_alpha_e)

    @property
    def alpha_m_rad_s(self) -> Vec3:
        """MCC bandwidth per channel (roll, pitch, yaw)."""
        return (self.cfo_alpha_m, self.cfo_alpha_m, self.cfo_yaw_alpha_m)


PLUGIN = InnerLoopPlugin(
    value=int(InnerLoop.CFO_MCC),
    label="CFO-MCC (seed 003 section 3.3)",
    group=CfoMccGains,
    language="C",
    rate="the kernel's inner-loop rate; its observers substep by forward Euler (onboard/csrc/cfo_mcc.c)",
    input="attitude setpoint + collective thrust (ZYX Euler channels)",
    output="torques + collective through the airframe's mixer",
    configure=lambda plant, gains: plant.set_cfo_gains(gains),
    kernel_law=InnerLoop.CFO_MCC,
)
"""SIM_INNER_LOOP 1."""

__all__ = ["MAX_ACT_TAU_S", "MAX_ALPHA_RAD_S", "PLUGIN", "CfoMccGains"]
