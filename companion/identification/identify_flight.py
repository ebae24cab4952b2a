"""The identification flight: small roll, pitch and thrust steps in OFFBOARD, as seed 002 §III.A.

Seed 002 identified the Pelican's closed-loop attitude response and thrust gain "based on empirical
data from tests using step inputs". :class:`IdentifyFlight` is a :class:`companion.runtime.flight.Flight`
(so it has the PX4 offboard sequence, timeouts, link-loss and mode-loss aborts): take off with
NAV_TAKEOFF, OFFBOARD, then a schedule of maneuvers flown with SET_ATTITUDE_TARGET. Between
maneuvers a position-hold LQR (tilt capped) flies the vehicle back to the start point; during a
maneuver one input is taken over open loop:

* angle step: the axis is held at its trim for ``angle_pre_s``, stepped by ±``angle_step_deg`` for
  ``angle_step_s``, returned to trim for ``angle_level_s`` (the other axis and the thrust stay under
  position/altitude feedback);
* thrust doublet: ``trim ± dT`` for ``h``, ``trim ∓ dT`` for ``2 h``, ``trim ± dT`` for ``h`` (zero
  net velocity change), then trim for ``thrust_post_s``; attitude stays under feedback.

The trim is the mean of the hold controller's command over the second before the maneuver. Safety:
commanded angles are bounded (step ≤ 10°, hold tilt ≤ ``hold_tilt_deg``); a measured tilt over
``max_tilt_deg``, an altitude outside the window around the start, or a horizontal excursion over
``max_horizontal_m`` aborts the flight (streaming stops; :func:`companion.identification.identify.identify` then
lands the vehicle).
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from companion.identification.identify_fit import InputOutputWindow
from companion.references import Trajectory
from companion.runtime.flight import Flight, Phase, TickInfo
from companion.runtime.mission_config import Mission, Segment
from mavlink_bridge.frames import euler_to_quat, quat_to_euler
from mavlink_bridge.types import AttitudeSetpoint
from mavlink_bridge.vehicle_link import VehicleLink

KINDS = ("roll", "pitch", "thrust")


class IdentifyConfigError(ValueError):
    """An identification plan value is out of its safe range; the message names it."""


@dataclass(frozen=True, slots=True)
class IdentifyPlan:
    """What the identification flight does (defaults: ±5° for 1 s, ±0.05 thrust doublets of 0.5 s)."""

    takeoff_altitude_m: float = 2.0
    settle_s: float = 3.0
    angle_step_deg: float = 5.0
    angle_pre_s: float = 0.4
    angle_step_s: float = 1.0
    angle_level_s: float = 0.8
    thrust_step: float = 0.05
    thrust_half_s: float = 0.5
    thrust_post_s: float = 0.4
    recover_s: float = 3.0
    trim_s: float = 1.0
    fit_steps_per_axis: int = 2
    validation_steps_per_axis: int = 1
    thrust_doublets: int = 2
    validation_doublets: int = 1
    hold_controller: str = "lqr"
    hold_tilt_deg: float = 12.0
    hold_accel_m_s2: float = 2.0
    max_tilt_deg: float = 20.0
    altitude_window_m: tuple[float, float] = (-0.8, 1.2)
    min_altitude_m: float = 0.8
    max_horizontal_m: float = 3.0

    def __post_init__(self) -> None:
        bounds: dict[str, tuple[float, float]] = {
            "takeoff_altitude_m": (1.0, 10.0),
            "settle_s": (0.5, 30.0),
            "angle_step_deg": (1.0, 10.0),
            "angle_pre_s": (0.1, 2.0),
            "angle_step_s": (0.3, 2.0),
            "angle_level_s": (0.3, 2.0),
            "thrust_step": (0.01, 0.15),
            "thrust_half_s": (0.2, 1.0),
            "thrust_post_s": (0.0, 2.0),
            "recover_s": (1.0, 10.0),
            "trim_s": (0.2, 5.0),
            "hold_tilt_deg": (3.0, 25.0),
            "hold_accel_m_s2": (0.5, 5.0),
            "max_tilt_deg": (5.0, 35.0),
            "min_altitude_m": (0.3, 10.0),
            "max_horizontal_m": (0.5, 20.0),
        }
        for name, (lo, hi) in bounds.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not lo <= value <= hi:
                raise IdentifyConfigError(f"identify: {name} must be in [{lo:g}, {hi:g}], got {value!r}")
        for name in ("fit_steps_per_axis", "thrust_doublets"):
            if not 1 <= getattr(self, name) <= 10:
                raise IdentifyConfigError(f"identify: {name} must be 1..10, got {getattr(self, name)!r}")
        for name in ("validation_steps_per_axis", "validation_doublets"):
            if not 0 <= getattr(self, name) <= 10:
                raise IdentifyConfigError(f"identify: {name} must be 0..10, got {getattr(self, name)!r}")
        if self.max_tilt_deg < self.angle_step_deg + self.hold_tilt_deg:
            raise IdentifyConfigError(
                f"identify: max_tilt_deg ({self.max_tilt_deg:g}) must be >= angle_step_deg + hold_tilt_deg "
                f"({self.angle_step_deg + self.hold_tilt_deg:g}): a step from a held tilt would trip the limit"
            )
        if self.trim_s > self.recover_s:
            raise IdentifyConfigError(
                f"identify: trim_s ({self.trim_s:g}) must not exceed recover_s ({self.recover_s:g})"
            )
        lo, hi = self.altitude_window_m
        if not (lo < 0 < hi):
            raise IdentifyConfigError(f"identify: altitude_window_m must be (below < 0, above > 0), got {lo}, {hi}")


@dataclass(frozen=True, slots=True)
class Maneuver:
    """One excitation: ``kind`` roll/pitch/thrust, ``sign`` ±1, its open-loop window, fit or validate."""

    kind: str
    sign: float
    start_s: float
    excitation_end_s: float
    end_s: float
    purpose: str

    def override(self, plan: IdentifyPlan, t_s: float, trim: float) -> float | None:
        """The open-loop command at segment time ``t_s`` (None outside the excitation)."""
        if not self.start_s <= t_s < self.excitation_end_s:
            return None
        tau = t_s - self.start_s
        if self.kind == "thrust":
            h, d = plan.thrust_half_s, self.sign * plan.thrust_step
            if tau < h:
                return trim + d
            if tau < 3.0 * h:
                return trim - d
            return trim + d if tau < 4.0 * h else trim
        step_start = plan.angle_pre_s
        in_step = step_start <= tau < step_start + plan.angle_step_s
        return trim + self.sign * math.radians(plan.angle_step_deg) if in_step else trim


def build_schedule(plan: IdentifyPlan) -> tuple[Maneuver, ...]:
    """The maneuvers in flight order.

    Fit angle steps (axes interleaved, signs alternating), fit thrust doublets, then the validation
    steps and doublets (flown last, never fitted).
    """
    angle_len = plan.angle_pre_s + plan.angle_step_s + plan.angle_level_s
    thrust_len = 4.0 * plan.thrust_half_s + plan.thrust_post_s
    order: list[tuple[str, float, str]] = []
    for i in range(plan.fit_steps_per_axis):
        sign = 1.0 if i % 2 == 0 else -1.0
        order += [("roll", sign, "fit"), ("pitch", sign, "fit")]
    order += [("thrust", 1.0 if i % 2 == 0 else -1.0, "fit") for i in range(plan.thrust_doublets)]
    for i in range(plan.validation_steps_per_axis):
        order += [("roll", 1.0 if i % 2 == 0 else -1.0, "validate"), ("pitch", -1.0 if i % 2 == 0 else 1.0, "validate")]
    order += [("thrust", -1.0 if i % 2 == 0 else 1.0, "validate") for i in range(plan.validation_doublets)]
    out, t = [], plan.settle_s
    for kind, sign, purpose in order:
        length = thrust_len if kind == "thrust" else angle_len
        out.append(Maneuver(kind, sign, t, t + length, t + length + plan.recover_s, purpose))
        t += length + plan.recover_s
    return tuple(out)


@dataclass(frozen=True, slots=True)
class Sample:
    """One tracking tick: what was sent and what was measured (vehicle clock, radians, NED)."""

    time_s: float
    measured_time_s: float
    maneuver: int
    roll_cmd_rad: float
    pitch_cmd_rad: float
    thrust_cmd_normalized: float
    roll_rad: float
    pitch_rad: float
    roll_rate_rad_s: float
    pitch_rate_rad_s: float
    position_ned_m: tuple[float, float, float]
    velocity_down_m_s: float


class IdentifyFlight(Flight):
    """A Flight whose single hover segment carries the identification maneuvers.

    It overrides ``Flight._control`` (the one place a tick's setpoint is made): the hold controller's
    setpoint is computed as usual, then the maneuver's axis is replaced, the safety limits checked
    and the tick logged. Estimator "passthrough": the open-loop inputs must not leak into a
    disturbance estimate the hold controller would then fight after the maneuver.
    """

    def __init__(self, vehicle: VehicleLink, plan: IdentifyPlan | None = None, *, rate_hz: float = 40.0) -> None:
        self.plan = plan if plan is not None else IdentifyPlan()
        self.schedule = build_schedule(self.plan)
        duration = self.schedule[-1].end_s if self.schedule else self.plan.settle_s
        p = self.plan
        mission = Mission(
            name="identify",
            segments=(Segment(p.hold_controller, duration, {"name": "hover", "hold_s": duration + 60.0}),),
            takeoff="px4",
            takeoff_altitude_m=p.takeoff_altitude_m,
            hold_s=1.0,
            land=True,
            source="companion identify",
        )
        overrides: dict[str, Any] = {
            "attitude": {"max_tilt_deg": p.hold_tilt_deg},
            "limits": {"max_accel_horizontal_m_s2": p.hold_accel_m_s2},
        }
        if p.hold_controller == "lqr":
            overrides["dt_s"] = 1.0 / rate_hz
        super().__init__(
            vehicle, mission, estimator="passthrough", controller_config_overrides=overrides, rate_hz=rate_hz
        )
        self.samples: list[Sample] = []
        self.start_ned_m: tuple[float, float, float] | None = None
        self._history: deque[tuple[float, float, float, float]] = deque()  # (t, roll, pitch, thrust) commanded
        self._trims: dict[int, float] = {}

    def _control(self, now_s: float, reference: Trajectory, t_ref: float, *, record: bool) -> TickInfo:
        info = super()._control(now_s, reference, t_ref, record=False)
        if self.phase is not Phase.TRACK or not record:
            return info
        state = self.vehicle.state
        sp = info.setpoint
        if state is None or not isinstance(sp, AttitudeSetpoint) or sp.attitude_wxyz is None:
            self._abort("identify: the hold controller must stream attitude setpoints", now_s)
            return TickInfo(self.phase, None, None, None)
        if self.start_ned_m is None:
            self.start_ned_m = state.position_ned_m
        reason = self._unsafe(state.position_ned_m, state.attitude_wxyz)
        if reason is not None:
            self._abort(f"identify safety limit: {reason}", now_s)
            return TickInfo(self.phase, None, None, None)
        roll_c, pitch_c, yaw_c = quat_to_euler(sp.attitude_wxyz)
        thrust_c = sp.thrust_normalized
        index, maneuver = self._active(t_ref)
        if maneuver is not None:
            if index not in self._trims:
                self._trims[index] = self._trim(maneuver.kind, (roll_c, pitch_c, thrust_c))
            value = maneuver.override(self.plan, t_ref, self._trims[index])
            if value is not None and maneuver.kind == "roll":
                roll_c = value
            elif value is not None and maneuver.kind == "pitch":
                pitch_c = value
            elif value is not None:
                thrust_c = min(max(value, 0.0), 1.0)
            if value is not None:
                q = euler_to_quat(roll_c, pitch_c, yaw_c)
                sp = dataclasses.replace(sp, attitude_wxyz=q, thrust_normalized=thrust_c)
                info = dataclasses.replace(info, setpoint=sp)
        self._history.append((t_ref, roll_c, pitch_c, thrust_c))
        while self._history and self._history[0][0] < t_ref - self.plan.trim_s:
            self._history.popleft()
        self._record(now_s, index if maneuver is not None else -1, roll_c, pitch_c, thrust_c)
        return info

    def _active(self, t_ref: float) -> tuple[int, Maneuver | None]:
        for i, m in enumerate(self.schedule):
            if m.start_s <= t_ref < m.excitation_end_s:
                return i, m
        return -1, None

    def _trim(self, kind: str, current: tuple[float, float, float]) -> float:
        column = KINDS.index(kind)
        if not self._history:
            return current[column] if kind == "thrust" else 0.0
        return sum(h[column + 1] for h in self._history) / len(self._history)

    def _unsafe(self, position_ned_m: tuple[float, float, float], attitude_wxyz: tuple[float, ...]) -> str | None:
        p, start = self.plan, self.start_ned_m
        assert start is not None
        roll, pitch, _ = quat_to_euler(attitude_wxyz)  # type: ignore[arg-type]
        tilt = math.degrees(max(abs(roll), abs(pitch)))
        if tilt > p.max_tilt_deg:
            return f"tilt {tilt:.1f} deg > {p.max_tilt_deg:g} deg"
        altitude, rise = -position_ned_m[2], start[2] - position_ned_m[2]
        if altitude < p.min_altitude_m or not p.altitude_window_m[0] <= rise <= p.altitude_window_m[1]:
            return f"altitude {altitude:.2f} m outside the window (start {-start[2]:.2f} m {p.altitude_window_m} m)"
        horizontal = math.hypot(position_ned_m[0] - start[0], position_ned_m[1] - start[1])
        if horizontal > p.max_horizontal_m:
            return f"{horizontal:.2f} m from the start point > {p.max_horizontal_m:g} m"
        return None

    def _record(self, now_s: float, maneuver: int, roll_c: float, pitch_c: float, thrust_c: float) -> None:
        state = self.vehicle.state
        assert state is not None
        roll, pitch, _ = quat_to_euler(state.attitude_wxyz)
        p_rate, q_rate, r_rate = state.body_rates_frd_rad_s
        # Euler-angle rates from body rates (3-2-1 kinematics): the G(s) state is the Euler angle's rate.
        roll_rate = p_rate + (q_rate * math.sin(roll) + r_rate * math.cos(roll)) * math.tan(pitch)
        pitch_rate = q_rate * math.cos(roll) - r_rate * math.sin(roll)
        sample = Sample(now_s, state.time_s, maneuver, roll_c, pitch_c, thrust_c, roll, pitch, roll_rate, pitch_rate,
                        state.position_ned_m, state.velocity_ned_m_s[2])  # fmt: skip
        self.samples.append(sample)


def maneuver_window(samples: list[Sample], index: int, kind: str) -> InputOutputWindow | None:
    """The input/output window of maneuver ``index`` of ``kind`` (None if it was not flown whole).

    Commands are the ticks' setpoints from the last one in effect at the first measurement (of two on
    one vehicle time, the later); the measurements run to the tick after the excitation (it shows the
    last command's effect), duplicates (no fresh telemetry between two ticks) dropped.
    """
    ticks = [k for k, s in enumerate(samples) if s.maneuver == index]
    if len(ticks) < 4 or ticks[-1] - ticks[0] + 1 != len(ticks):
        return None
    first, last = ticks[0], ticks[-1]
    meas = samples[first : min(last + 2, len(samples))]
    # From the last command sent before the first measurement: it is what the vehicle was flying
    # (the thrust lag starts from it); a command stamped at a measurement's time acts after it.
    c0 = first
    while c0 > 0 and samples[c0].time_s >= meas[0].measured_time_s - 1e-9:
        c0 -= 1
    if samples[c0].time_s > meas[0].measured_time_s + 1e-9:
        return None
    cmds = samples[c0 : last + 1]
    pick = {
        "roll": (lambda s: s.roll_cmd_rad, lambda s: s.roll_rad, lambda s: s.roll_rate_rad_s),
        "pitch": (lambda s: s.pitch_cmd_rad, lambda s: s.pitch_rad, lambda s: s.pitch_rate_rad_s),
        "thrust": (lambda s: s.thrust_cmd_normalized, lambda s: s.velocity_down_m_s, lambda s: 0.0),
    }[kind]
    unique: list[Sample] = []
    for s in meas:
        if not unique or s.measured_time_s > unique[-1].measured_time_s:
            unique.append(s)
    # Real time: a timer tick without fresh telemetry has the previous tick's vehicle time; the later
    # command is the one that stood.
    commands: list[Sample] = []
    for s in cmds:
        if commands and s.time_s <= commands[-1].time_s:
            commands[-1] = dataclasses.replace(s, time_s=commands[-1].time_s)
        else:
            commands.append(s)
    return InputOutputWindow(
        command_time_s=np.array([s.time_s for s in commands]),
        command=np.array([pick[0](s) for s in commands]),
        measured_time_s=np.array([s.measured_time_s for s in unique]),
        measured=np.array([pick[1](s) for s in unique]),
        initial_rate=pick[2](unique[0]),
    )


def windows(samples: list[Sample], schedule: tuple[Maneuver, ...], kind: str, purpose: str) -> list[InputOutputWindow]:
    """Every complete window of ``kind`` flown for ``purpose`` ("fit" or "validate")."""
    out = []
    for i, m in enumerate(schedule):
        if m.kind == kind and m.purpose == purpose:
            w = maneuver_window(samples, i, kind)
            if w is not None:
                out.append(w)
    return out


__all__ = [
    "KINDS",
    "IdentifyConfigError",
    "IdentifyFlight",
    "IdentifyPlan",
    "Maneuver",
    "Sample",
    "build_schedule",
    "maneuver_window",
    "windows",
]
