"""Offboard actuator control: SET_ACTUATOR_CONTROL_TARGET flown as PX4 up to v1.13 flew it (seed 004 FT-MPC path).

PX4 v1.13 ``MavlinkReceiver::handle_message_set_actuator_control_target`` (the rules kept here):

* the message is for the vehicle when its target system / component is the vehicle's or 0 (others are dropped);
* every such message publishes ``offboard_control_mode`` (proof of life: OFFBOARD can be entered and is kept, and
  its loss after COM_OF_LOSS_T triggers the offboard-loss failsafe like any other setpoint stream);
* the controls reach the mixer only while offboard control is enabled (OFFBOARD mode), armed; outside OFFBOARD the
  message is counted as ignored, as attitude setpoints are;
* group 0 is the flight-control group: controls[0..3] = roll, pitch, yaw (-1..1), throttle (0..1) into the
  airframe's mixer (PX4's quad mixer; here the kernel's sequential-desaturation mixer, as the attitude loops use).
  ``SIM_ACT_MIX = 1`` stands for a loaded pass-through mixer (MAVLink: "load a pass-through mixer to repurpose them
  as generic outputs"): controls[i] is motor i's command (PX4 numbering, 0..1; a negative value is 0, the motors do
  not reverse). The latest offboard message kind is flown: an attitude or position setpoint ends actuator control
  and an actuator target ends theirs.

Deviations, said plainly: PX4 SITL refused this message with lockstep enabled ("SET_ACTUATOR_CONTROL_TARGET not
supported with lockstep enabled"); this vehicle takes it in lockstep too (its lockstep is the MAVLink step protocol,
the targets are held between steps). PX4 published groups 1-3 as well (alternate, gimbal, manual passthrough), which
move nothing on a multicopter; here they are refused with a STATUSTEXT, and non-finite or out-of-range values are
refused (PX4 passed them to the mixer), so a bad target is never flown.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from mavlink_bridge.actuator_codec import (
    FLIGHT_CONTROL_GROUP,
    ActuatorRejected,
    ActuatorTarget,
    decode_actuator_target,
)
from mavlink_bridge.codec import targets_us
from mavlink_bridge.types import Address
from plant_sitl.physics.kernel_types import ExternalLoopOutput

PASS_THROUGH = 1
"""SIM_ACT_MIX value of the pass-through mixer."""


class ActuatorOffboard:
    """The held actuator target and what the plant flies from it."""

    def __init__(self, param: Callable[[str], float]) -> None:
        self._param = param
        self.target: ActuatorTarget | None = None
        self.received_s = -1.0
        self.accepted = 0
        self.rejected = 0
        self.foreign = 0

    def handle(self, msg: Any, own: Address, now_s: float, announce: Callable[[str, str], None]) -> bool:
        """A SET_ACTUATOR_CONTROL_TARGET arrived: route, validate, hold; True = accepted (offboard proof of life).

        ``announce(key, text)``: the vehicle's rate-limited STATUSTEXT (one per second per refusal kind).
        """
        if not targets_us(msg, own):
            self.foreign += 1
            return False
        result = decode_actuator_target(msg, (FLIGHT_CONTROL_GROUP,))
        if isinstance(result, ActuatorRejected):
            self.rejected += 1
            announce(result.fault, f"Actuator target rejected: {result.reason}")
            return False
        self.accepted += 1
        self.target, self.received_s = result, now_s
        return True

    def clear(self) -> None:
        """An attitude or position setpoint arrived: it is what OFFBOARD flies now."""
        self.target = None

    def output(self, offboard: bool, armed: bool) -> ExternalLoopOutput | None:
        """What the plant flies this chunk: None unless OFFBOARD, armed and an actuator target is held."""
        t = self.target
        if t is None or not (offboard and armed):
            return None
        c = t.controls
        if int(self._param("SIM_ACT_MIX")) == PASS_THROUGH:
            motors = tuple(min(1.0, max(0.0, v)) for v in c[:4])
            return ExternalLoopOutput(motor_commands=(motors[0], motors[1], motors[2], motors[3]))
        return ExternalLoopOutput(torque_normalized=(c[0], c[1], c[2]), thrust_normalized=max(0.0, c[3]))


__all__ = ["PASS_THROUGH", "ActuatorOffboard"]
