"""The FDD fed from MAVLink telemetry: LOCAL_POSITION_NED + ATTITUDE(_QUATERNION) + SERVO_OUTPUT_RAW.

:class:`TelemetryFdd` turns what the vehicle streams into the chapter's frame and rotor order and runs
:class:`companion.ftc.fdd.QballFdd` on it, one update per new SERVO_OUTPUT_RAW sample (ask the vehicle for 50 Hz
with SET_MESSAGE_INTERVAL; PX4's onboard default is 10 Hz). What it reports is :class:`companion.ftc.fdd.FddReport`;
the GS-PID's onboard gain set (SIM_INNER_LOOP 5) is told by PARAM_SET FTC_GS_ALPHA = :meth:`TelemetryFdd.gain_set`.

Frames: MAVLink gives NED positions/velocities and the FRD body attitude; the chapter's model (4) is in a z-up
frame with x front, y left (§2.3): x = north, y = −east, z = −down; roll φ keeps its sign, pitch θ and yaw ψ (and
their rates) flip. Euler rates come from the FRD body rates by the ZYX kinematics (eq. 3). Rotors: the chapter's
1 back, 2 front, 3 left, 4 right are PX4 quad-+ outputs 4, 3, 2, 1 (motor index 3, 2, 1, 0). PWM: the plant's
thrust setpoint is T_max u for the normalized output u = (pwm − 1000) / 1000, so the chapter's PWM (T = K u_c,
eq. 7) is u_c = T_max u / K.

Saturation: while any output is at 1000 or 2000 µs, and for :data:`SATURATION_HOLD_S` after, the FDD is not updated
(the pair restarts). The TSKF's linear first-order thrust model (eq. 7) does not hold at a rotor's limits: the
plant's rotor speed cannot go below 0 nor above its maximum, and thrust ∝ speed² departs from the first order under
full swings; flown in lockstep, the backstepping law's take-over transient (outputs swinging 0 ↔ 1 for 0.5 s) raised
false alarms without this rule.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from companion.ftc.fdd import FddConfig, FddReport, QballFdd
from companion.ftc.gs_pid import gain_set
from companion.ftc.qball_model import QballParams
from mavlink_bridge.frames import quat_to_euler
from mavlink_bridge.types import VehicleState

SATURATION_HOLD_S = 0.2
"""FDD updates skipped after the last saturated output (3 motor time constants 1/ω of the Qball-X4)."""
CHAPTER_FROM_PX4 = (3, 2, 1, 0)
"""Chapter rotor i (0-based) is PX4 motor CHAPTER_FROM_PX4[i]."""


def measurement_from_state(state: VehicleState) -> np.ndarray:
    """The FDD's 12 measurements [x, y, z, θ, φ, ψ, ẋ, ẏ, ż, θ̇, φ̇, ψ̇] in the chapter's frame."""
    roll, pitch, yaw = quat_to_euler(state.attitude_wxyz)
    p, q, r = state.body_rates_frd_rad_s
    sr, cr, cp = math.sin(roll), math.cos(roll), math.cos(pitch)
    cp = math.copysign(max(abs(cp), 1e-3), cp)
    a = q * sr + r * cr
    droll, dpitch, dyaw = p + a * math.sin(pitch) / cp, q * cr - r * sr, a / cp
    n, e, d = state.position_ned_m
    vn, ve, vd = state.velocity_ned_m_s
    return np.array([n, -e, -d, -pitch, roll, -yaw, vn, -ve, -vd, -dpitch, droll, -dyaw])


def pwm_from_servo(msg: Any, params: QballParams) -> np.ndarray | None:
    """The chapter-ordered PWM u_c of a SERVO_OUTPUT_RAW message (None if an output is outside 1000-2000 µs)."""
    raw = [float(getattr(msg, f"servo{i + 1}_raw")) for i in range(4)]
    if any(not 1000.0 <= v <= 2000.0 for v in raw):
        return None
    u = np.array([(raw[j] - 1000.0) / 1000.0 for j in CHAPTER_FROM_PX4])
    return np.asarray(params.max_thrust_n * u / params.motor_gain_n)


class TelemetryFdd:
    """QballFdd on telemetry: call :meth:`handle` with every received message and the latest vehicle state."""

    def __init__(self, params: QballParams, config: FddConfig | None = None, period_s: float = 0.02) -> None:
        self.params = params
        self.fdd = QballFdd(params, period_s, config)
        self._prev: tuple[float, np.ndarray, np.ndarray] | None = None  # (time, y, pwm)
        self.updates = 0
        self.skipped = 0
        self.saturated = 0
        self._hold_until = -math.inf

    @property
    def report(self) -> FddReport:
        """What the FDD found (times in vehicle seconds)."""
        return self.fdd.report

    def handle(self, msg: Any, state: VehicleState | None) -> None:
        """Use a SERVO_OUTPUT_RAW (with ``state``, the telemetry's latest kinematic state); ignore anything else."""
        if msg.get_type() != "SERVO_OUTPUT_RAW" or state is None:
            return
        pwm = pwm_from_servo(msg, self.params)
        if pwm is None:
            self.skipped += 1
            return
        t = int(msg.time_usec) / 1e6
        if float(np.min(pwm)) <= 0.0 or float(np.max(pwm)) >= self.params.max_thrust_n / self.params.motor_gain_n:
            self._hold_until = t + SATURATION_HOLD_S
        if t < self._hold_until:  # at a rotor's limit eq. 7 does not hold (module docstring)
            self._prev = None
            self.saturated += 1
            return
        y = measurement_from_state(state)
        prev = self._prev
        self._prev = (t, y, pwm)
        if prev is None:
            return
        dt = t - prev[0]
        if not abs(dt - self.fdd.dt) < 0.5 * self.fdd.dt:  # a missed or repeated sample: restart the pair
            self.skipped += 1
            return
        self.fdd.update(t, prev[1], prev[2], y)
        self.updates += 1

    def gain_set(self) -> float:
        """α_c of the GS-PID gain set for what the FDD reports (1 until it reports)."""
        return gain_set(self.fdd.alpha_reported())


__all__ = ["CHAPTER_FROM_PX4", "SATURATION_HOLD_S", "TelemetryFdd", "measurement_from_state", "pwm_from_servo"]
