"""One lockstep flight with per-rotor commands: plant-sitl (Qball-X4) in OFFBOARD, SET_ACTUATOR_CONTROL_TARGET.

Path (README "Architecture", seed 004 part 2): the FT-MPC and the α MHE run on the companion and send the four
rotor commands every 20 ms as SET_ACTUATOR_CONTROL_TARGET group 0 behind the vehicle's pass-through mixer
(SIM_ACT_MIX = 1, :mod:`plant_sitl.server.actuator_offboard`). Sequence, in vehicle (lockstep) time: motors-off
targets as proof of life, OFFBOARD, arm, then the controller from flight time 0; timed parameter events (the
faults, SIM_MOT{k}_EFF) are sent when their flight time comes, and the vehicle records each with its onset.
The state comes from LOCAL_POSITION_NED + ATTITUDE_QUATERNION and the motor outputs the vehicle applied over the
last interval from SERVO_OUTPUT_RAW (PX4's SERVO_OUTPUT_RAW_0, PWM us), each requested at 50 Hz.

The vehicle is :func:`companion.runtime.sitl_process.start_sitl` (its own process, loopback ports) and the link a
:class:`~mavlink_bridge.vehicle_link.VehicleLink`: the same lockstep protocol as ``companion fly --lockstep``
(:func:`companion.runtime.loop.run_lockstep`), whose Flight speaks attitude setpoints only, hence this loop.
A controller exception, a vehicle that stops answering or a refused command ends the flight with an error text,
never an exception out of the loop.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from companion.experiments.ftmpc_004.qball_frames import CHAPTER_FROM_PX4, chapter_state, px4_motor_commands
from companion.runtime.sitl_process import start_sitl
from mavlink_bridge.actuator_codec import encode_actuator_target, motor_commands_of_servo_raw
from mavlink_bridge.errors import BridgeError
from mavlink_bridge.link import AdaptiveSpin
from mavlink_bridge.mavlink import message_id
from mavlink_bridge.types import FlightMode
from mavlink_bridge.vehicle_link import VehicleLink

LOCKSTEP_TIMEOUT_S = 10.0
"""Wall seconds either side waits for the other (a loaded 2-core machine can starve a process that long)."""
WARMUP_S = 0.3
STATE_STREAMS_HZ = {"LOCAL_POSITION_NED": 50.0, "ATTITUDE_QUATERNION": 50.0, "SERVO_OUTPUT_RAW": 50.0}


class RotorController(Protocol):
    """What the loop flies: chapter-ordered PWM (eq. 7) for the flight time and the 12 measured states."""

    def step(self, t_s: float, y: np.ndarray, applied_pwm: np.ndarray | None) -> np.ndarray:
        """PWM (4) for flight time ``t_s``, measurement ``y`` (chapter frame) and the last interval's outputs.

        ``applied_pwm``: what the motors got over the last interval (SERVO_OUTPUT_RAW; None before its first report).
        """
        ...

    def alpha_estimate(self) -> np.ndarray:
        """The effectiveness the controller flies with (4, chapter order)."""
        ...


@dataclass
class RotorFlight:
    """What one flight recorded, per controller tick (flight time from the first controlled tick)."""

    t_s: list[float] = field(default_factory=list)
    y: list[np.ndarray] = field(default_factory=list)
    pwm: list[np.ndarray] = field(default_factory=list)
    alpha_hat: list[np.ndarray] = field(default_factory=list)
    step_s: list[float] = field(default_factory=list)
    error: str | None = None
    wall_s: float = 0.0
    events_sent: list[tuple[float, str, float]] = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        """The records as arrays (time (n,), y (n, 12), pwm (n, 4), alpha_hat (n, 4), step_s (n,))."""
        n = len(self.t_s)
        return {
            "t_s": np.asarray(self.t_s, dtype=float),
            "y": np.asarray(self.y, dtype=float).reshape(n, 12),
            "pwm": np.asarray(self.pwm, dtype=float).reshape(n, 4),
            "alpha_hat": np.asarray(self.alpha_hat, dtype=float).reshape(n, 4),
            "step_s": np.asarray(self.step_s, dtype=float),
        }


@dataclass(frozen=True)
class ParamEvent:
    """Set ``values`` (PX4 parameter -> value) at flight time ``t_s``."""

    t_s: float
    values: Mapping[str, float]


def fly_rotors(
    controller: RotorController,
    *,
    max_pwm: float,
    duration_s: float,
    vehicle_params: Mapping[str, float | int],
    events: Sequence[ParamEvent] = (),
    rate_hz: float = 50.0,
    progress: Callable[[float], None] | None = None,
    vehicle_timeout_s: float = 30.0,
) -> RotorFlight:
    """Fly ``controller`` for ``duration_s`` of flight time against a lockstep Qball-X4; see the module docstring."""
    rec = RotorFlight()
    wall0 = time.perf_counter()
    params = {"SIM_ACT_MIX": 1, **vehicle_params}
    grant = ["--grant-timeout", str(LOCKSTEP_TIMEOUT_S)]
    with start_sitl(lockstep=True, airframe="qball_x4", params=params, extra_args=grant) as sitl:
        try:
            vehicle = VehicleLink.connect(sitl.companion_url, lockstep=True)
            try:
                vehicle.wait_for_vehicle(vehicle_timeout_s)
                _loop(vehicle, controller, rec, max_pwm, duration_s, events, 1.0 / rate_hz, progress)
            finally:
                vehicle.close()
        except BridgeError as exc:
            tail = sitl.stderr_text().strip()[-300:]
            rec.error = f"{type(exc).__name__}: {exc}" + (f"; plant-sitl: {tail}" if tail else "")
    rec.wall_s = time.perf_counter() - wall0
    return rec


def _loop(
    vehicle: VehicleLink,
    controller: RotorController,
    rec: RotorFlight,
    max_pwm: float,
    duration_s: float,
    events: Sequence[ParamEvent],
    period_s: float,
    progress: Callable[[float], None] | None,
) -> None:
    for name, hz in STATE_STREAMS_HZ.items():
        vehicle.set_message_interval(message_id(name), hz)
    spin = AdaptiveSpin(0.002)
    pending = None
    phase = "warmup"
    t0 = math.nan
    todo = sorted(events, key=lambda e: e.t_s)
    off = [0.0] * 4
    target = vehicle.vehicle
    outputs: list[tuple[float, ...] | None] = [None]

    def tap(msg: Any) -> None:
        if msg.get_type() == "SERVO_OUTPUT_RAW" and msg.get_srcSystem() == target.system_id:
            outputs[0] = motor_commands_of_servo_raw(msg)

    vehicle.taps.append(tap)
    while True:
        request = vehicle.wait_for_step(LOCKSTEP_TIMEOUT_S, spin=spin)
        if request is None:
            rec.error = f"no lockstep step request for {LOCKSTEP_TIMEOUT_S:.0f} s: vehicle lost"
            return
        t = request.time_s
        with vehicle.link.batched():
            command = off
            if phase == "warmup" and t >= WARMUP_S and pending is None:
                pending = vehicle.set_mode(FlightMode.OFFBOARD)
            elif phase in ("warmup", "arm") and pending is not None and pending.done:
                if not pending.accepted:
                    rec.error = f"{phase}: {pending.describe()}"
                    return
                if phase == "warmup":
                    phase, pending = "arm", vehicle.arm()
                else:
                    phase, t0 = "fly", t
            if phase == "fly":
                ft = t - t0
                while todo and ft + 1e-9 >= todo[0].t_s:
                    for name, value in todo.pop(0).values.items():
                        vehicle.set_param(name, value)
                        rec.events_sent.append((ft, name, float(value)))
                state = vehicle.state
                if state is None:
                    rec.error = "no state telemetry"
                    return
                y = chapter_state(state)
                start = time.perf_counter()
                try:
                    pwm = np.asarray(controller.step(ft, y, _chapter_pwm(outputs[0], max_pwm)), dtype=float)
                except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
                    rec.error = f"controller raised at {ft:.2f} s: {exc}"
                    return
                rec.step_s.append(time.perf_counter() - start)
                command = px4_motor_commands(pwm, max_pwm)
                rec.t_s.append(ft)
                rec.y.append(y)
                rec.pwm.append(pwm)
                rec.alpha_hat.append(np.asarray(controller.alpha_estimate(), dtype=float))
                if progress is not None:
                    progress(min(1.0, ft / duration_s))
            vehicle.link.send(encode_actuator_target(command, int(t * 1e6), target.system_id, target.component_id))
            vehicle.lockstep.grant(t + period_s)
        if phase == "fly" and t - t0 >= duration_s - 1e-9:
            return


def _chapter_pwm(px4_commands: tuple[float, ...] | None, max_pwm: float) -> np.ndarray | None:
    """PX4-ordered normalised outputs -> chapter-ordered PWM (None stays None)."""
    if px4_commands is None:
        return None
    return np.array([px4_commands[CHAPTER_FROM_PX4[i]] * max_pwm for i in range(4)])


__all__ = ["LOCKSTEP_TIMEOUT_S", "ParamEvent", "RotorController", "RotorFlight", "fly_rotors"]
