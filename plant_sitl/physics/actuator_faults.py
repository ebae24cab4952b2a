"""Actuator faults of the simulated vehicle (seed 004 sections 3-4): their parameters and what the plant applies.

All faults are ``SIM_*`` parameters, settable at start-up (``--param``, scenarios) and in flight (PARAM_SET,
MAVSDK ``param.set_param_float``); :mod:`plant_sitl.server.vehicle_faults` also sets them from timed events and
INJECT_FAILURE. Motor indices are PX4's (0..3; INJECT_FAILURE instance = index + 1). The faults:

* **Loss of effectiveness of motor i** (seed 004 eq 65, ``u_i -> alpha_i u_i``): ``SIM_MOT{i}_EFF`` = alpha_i in
  [0, 1], 1 healthy. The rotor sees the command ``alpha_i u_i`` (rotor-speed setpoint ``w_max sqrt(alpha_i u_i)``
  or thrust setpoint ``T_max alpha_i u_i``): with thrust linear in u (THR_MDL_FAC = 0, eq 9) the steady thrust
  *and* drag torque of the rotor scale by alpha_i, the rotor slows down, the mixer is not told.
* **Complete motor failure**: ``SIM_MOT{i}_EFF = 0`` (INJECT_FAILURE FAILURE_UNIT_SYSTEM_MOTOR / FAILURE_TYPE_OFF):
  the rotor spins down with the motor time constant and gives no thrust or torque.
* **Loss of total thrust** (seed 004 section 4.2's "loss in the total thrust u_z", 4.1's "loss of overall power of
  all motors"): ``SIM_THR_EFF`` = alpha_T in [0, 1] multiplies every motor's effectiveness, alpha_T alpha_i.
* **Propeller damage of rotor i** (section 4.2: the controller "tries to speed up the 4th rotor so as to produce
  the same lift", bounded by the rotor's maximal speed): ``SIM_PROP{i}_DMG`` = d_i in [0, 1], the fraction of the
  thrust coefficient lost. Unlike a loss of effectiveness the motor still reaches its commanded speed, so to keep
  the lift the controller must spin it faster; the drag torque coefficient keeps ``(1 - d) ** 1.25`` (blade
  shortened at constant C_T, C_Q: :data:`plant_sitl.physics.kernel.PROPELLER_DAMAGE_TORQUE_EXPONENT`), so the yaw
  torque per newton of lift changes too, which an alpha on u never does.

A timed fault (``SIM_FLT_T`` onset [s of simulated time], ``SIM_FLT_KIND`` :class:`FaultKind`, ``SIM_FLT_MOT``
motor index, ``SIM_FLT_LOSS`` the fraction lost, as the chapter states its faults: "18 % loss", "12 % damage")
sets the parameters above at its onset (:func:`timed_fault_settings`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import IntEnum

N_MOTORS = 4


class FaultKind(IntEnum):
    """Values of SIM_FLT_KIND."""

    NONE = 0
    MOTOR_LOE = 1
    """SIM_MOT{SIM_FLT_MOT}_EFF = 1 - SIM_FLT_LOSS."""
    THRUST_LOSS = 2
    """SIM_THR_EFF = 1 - SIM_FLT_LOSS (all motors)."""
    PROPELLER_DAMAGE = 3
    """SIM_PROP{SIM_FLT_MOT}_DMG = SIM_FLT_LOSS."""
    MOTOR_FAILURE = 4
    """SIM_MOT{SIM_FLT_MOT}_EFF = 0."""


def motor_eff_param(index: int) -> str:
    """Name of motor ``index``'s loss-of-effectiveness parameter."""
    return f"SIM_MOT{index}_EFF"


def propeller_damage_param(index: int) -> str:
    """Name of rotor ``index``'s propeller-damage parameter."""
    return f"SIM_PROP{index}_DMG"


THRUST_EFF_PARAM = "SIM_THR_EFF"
FAULT_PARAMS = frozenset(
    {THRUST_EFF_PARAM, *(motor_eff_param(i) for i in range(N_MOTORS)),
     *(propeller_damage_param(i) for i in range(N_MOTORS))}
)  # fmt: skip
"""The parameters that hold the fault state (a change reaches the plant at once)."""
TIMED_FAULT_PARAMS = frozenset({"SIM_FLT_T", "SIM_FLT_KIND", "SIM_FLT_MOT", "SIM_FLT_LOSS"})
"""The parameters of the timed fault (a change re-arms it)."""


@dataclass(frozen=True, slots=True)
class ActuatorFaultState:
    """The fault state: per-motor effectiveness alpha_i, total-thrust effectiveness alpha_T, propeller damage d_i."""

    motor_effectiveness: tuple[float, ...] = (1.0,) * N_MOTORS
    thrust_effectiveness: float = 1.0
    propeller_damage: tuple[float, ...] = (0.0,) * N_MOTORS

    @classmethod
    def from_params(cls, get: Callable[[str], float]) -> ActuatorFaultState:
        """Read the state from the parameters (their table has already range-checked them)."""
        return cls(
            tuple(float(get(motor_eff_param(i))) for i in range(N_MOTORS)),
            float(get(THRUST_EFF_PARAM)),
            tuple(float(get(propeller_damage_param(i))) for i in range(N_MOTORS)),
        )

    @property
    def kernel_effectiveness(self) -> tuple[float, ...]:
        """alpha_T alpha_i: what the rotor of motor i sees of its command."""
        return tuple(self.thrust_effectiveness * a for a in self.motor_effectiveness)

    @property
    def healthy(self) -> bool:
        """No fault at all."""
        return self == ActuatorFaultState()


@dataclass(frozen=True, slots=True)
class FaultChange:
    """One fault that began or ended: what a STATUSTEXT and the flight log's ``/vehicle/fault`` report."""

    kind: FaultKind
    motor: int
    """PX4 motor index, -1 for the total thrust."""
    value: float
    """The new alpha (MOTOR_LOE, MOTOR_FAILURE, THRUST_LOSS) or damage fraction (PROPELLER_DAMAGE)."""
    onset: bool
    """True for a fault that begins or changes severity, False when the actuator is healthy again."""

    def text(self, time_s: float, source: str) -> str:
        """The STATUSTEXT: what, how much, when (simulated s), and what caused it."""
        if not self.onset:
            what = "thrust" if self.motor < 0 else f"motor {self.motor}"
            if self.kind is FaultKind.PROPELLER_DAMAGE:
                what = f"propeller {self.motor}"
            return f"Fault cleared: {what} healthy at t={time_s:.3f} s ({source})"
        if self.kind is FaultKind.MOTOR_FAILURE:
            return f"Motor {self.motor} failure at t={time_s:.3f} s ({source})"
        if self.kind is FaultKind.MOTOR_LOE:
            return f"Fault: motor {self.motor} effectiveness {self.value:.3f} at t={time_s:.3f} s ({source})"
        if self.kind is FaultKind.THRUST_LOSS:
            return f"Fault: total thrust effectiveness {self.value:.3f} at t={time_s:.3f} s ({source})"
        return f"Fault: propeller {self.motor} damage {self.value:.3f} at t={time_s:.3f} s ({source})"


def changes(before: ActuatorFaultState, after: ActuatorFaultState) -> list[FaultChange]:
    """The faults that began, changed or cleared from ``before`` to ``after``."""
    out: list[FaultChange] = []
    for i, (a0, a1) in enumerate(zip(before.motor_effectiveness, after.motor_effectiveness, strict=True)):
        if a0 != a1:
            kind = FaultKind.MOTOR_FAILURE if a1 == 0.0 else FaultKind.MOTOR_LOE
            out.append(FaultChange(kind, i, a1, a1 != 1.0))
    if before.thrust_effectiveness != after.thrust_effectiveness:
        a1 = after.thrust_effectiveness
        out.append(FaultChange(FaultKind.THRUST_LOSS, -1, a1, a1 != 1.0))
    for i, (d0, d1) in enumerate(zip(before.propeller_damage, after.propeller_damage, strict=True)):
        if d0 != d1:
            out.append(FaultChange(FaultKind.PROPELLER_DAMAGE, i, d1, d1 != 0.0))
    return out


class TimedFaultError(ValueError):
    """A timed fault that cannot be applied (its message names the parameter)."""


def timed_fault_settings(kind: int, motor: int, loss: float) -> dict[str, float]:
    """The parameter values a SIM_FLT_* fault sets at its onset.

    Raises:
        TimedFaultError: an unknown kind, a motor index outside 0..3 for a per-motor kind, a loss outside [0, 1].
    """
    try:
        k = FaultKind(kind)
    except ValueError:
        raise TimedFaultError(f"SIM_FLT_KIND {kind} is not a fault kind (0..4)") from None
    if not (math.isfinite(loss) and 0.0 <= loss <= 1.0):
        raise TimedFaultError(f"SIM_FLT_LOSS {loss} must be in [0, 1]")
    if k is FaultKind.NONE:
        return {}
    if k is FaultKind.THRUST_LOSS:
        return {THRUST_EFF_PARAM: 1.0 - loss}
    if not 0 <= motor < N_MOTORS:
        raise TimedFaultError(f"SIM_FLT_MOT {motor} is not a motor index (0..3)")
    if k is FaultKind.MOTOR_LOE:
        return {motor_eff_param(motor): 1.0 - loss}
    if k is FaultKind.PROPELLER_DAMAGE:
        return {propeller_damage_param(motor): loss}
    return {motor_eff_param(motor): 0.0}


__all__ = [
    "FAULT_PARAMS",
    "N_MOTORS",
    "THRUST_EFF_PARAM",
    "TIMED_FAULT_PARAMS",
    "ActuatorFaultState",
    "FaultChange",
    "FaultKind",
    "TimedFaultError",
    "changes",
    "motor_eff_param",
    "propeller_damage_param",
    "timed_fault_settings",
]
