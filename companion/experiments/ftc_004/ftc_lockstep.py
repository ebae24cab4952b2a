"""One seed 004 flight over MAVLink in lockstep: plant-sitl (qball_x4) as its own process, the law's position part here.

The path of every ``ftc_paper`` flight (the in-process model of :mod:`companion.ftc.ftc_flight` is only a cross-check):

* ``plant-sitl --lockstep --airframe qball_x4`` on free loopback ports
  (:func:`companion.runtime.sitl_process.start_sitl`) with ``SIM_SEED`` = the seed, the law's onboard attitude part
  ``SIM_INNER_LOOP`` 5 / 6 / 7 (plant_sitl/onboard/inner_loops/ftc_attitude.py; the scenario's ``vehicle_params``
  choose it) and the seed's [chosen] disturbance draw (:func:`disturbance_params`);
* the sequence of the MAVSDK examples, each step a command answered in vehicle time: telemetry rates by
  SET_MESSAGE_INTERVAL (LOCAL_POSITION_NED, ATTITUDE_QUATERNION, SERVO_OUTPUT_RAW at 50 Hz), MIS_TAKEOFF_ALT,
  arm, NAV_TAKEOFF, wait in Hold at the altitude, stream setpoints 1 s, OFFBOARD;
* a 2 s lead-in in OFFBOARD on the reference with its clock ramped up from rest, τ(t) = t + t² / 2L on [−L, 0]
  (the model flights start on the reference at its speed; a hovering vehicle handed a 0.63 m/s circle at once
  saturated every rotor for 0.5 s under the backstepping law);
* then ``duration_s`` of tracking: every 20 ms lockstep step, the law's position part
  (:class:`companion.ftc.ftc_mavlink.MavlinkOuterLoop`) on the telemetry state gives SET_ATTITUDE_TARGET, the FDD
  (:class:`companion.ftc.fdd_telemetry.TelemetryFdd`) runs on SERVO_OUTPUT_RAW, and what it reports goes to the
  vehicle: PARAM_SET FTC_GS_ALPHA (GS-PID's onboard gain set) and a STATUSTEXT from the companion
  (``FDD: rotor 4 effectiveness 0.70``, :func:`fdd_statustext`);
* the fault is the plant's own timed fault (SIM_FLT_T / _KIND / _MOT / _LOSS, set by PARAM_SET when tracking starts:
  a total thrust loss is SIM_THR_EFF, a propeller's damage SIM_PROP{i}_DMG, a rotor's loss SIM_MOT{i}_EFF).

The result is a :class:`companion.ftc.ftc_flight.FlightRecord` in the chapter's frame (z up, rotors 1 back, 2 front,
3 left, 4 right) with times from the start of tracking, so :func:`companion.experiments.ftc_004.ftc_metrics.
flight_metrics` measures it as it measures a model flight. Saturation: a SERVO_OUTPUT_RAW output at 1000 or 2000 µs.
A vehicle that never answers or a refused command ends the flight with an error, a flip (|roll| or |pitch| > 1.5 rad)
with ``diverged`` (no metrics), a vehicle below 5 cm with ``crashed`` (the metrics of what was flown: the altitude
loss is the whole altitude, no recovery) — never with an exception out of the loop.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from companion.ftc.fdd import FddConfig, FddReport
from companion.ftc.fdd_telemetry import CHAPTER_FROM_PX4, TelemetryFdd, measurement_from_state
from companion.ftc.ftc_flight import FlightRecord, FtcController
from companion.ftc.ftc_mavlink import MavlinkOuterLoop
from companion.ftc.qball_model import QballParams
from companion.ftc.references import Sample
from companion.runtime.sitl_process import start_sitl
from mavlink_bridge.commands import PendingCommand
from mavlink_bridge.errors import BridgeError
from mavlink_bridge.mavlink import mavlink2, message_id
from mavlink_bridge.telemetry import Telemetry
from mavlink_bridge.types import FlightMode, VehicleState
from mavlink_bridge.vehicle_link import VehicleLink

RATE_HZ = 50.0
STREAMS = ("LOCAL_POSITION_NED", "ATTITUDE_QUATERNION", "SERVO_OUTPUT_RAW")
UNUSED = (
    "ATTITUDE",
    "HIGHRES_IMU",
    "GLOBAL_POSITION_INT",
    "ODOMETRY",
    "VFR_HUD",
    "POSITION_TARGET_LOCAL_NED",
    "ATTITUDE_TARGET",
    "GPS_RAW_INT",
)  # stopped (MAVSDK set_rate_* 0): the flight reads none of them
PRIME_S = 1.0
LEAD_IN_S = 2.0  # [chosen] OFFBOARD lead-in: the reference's clock ramps from rest to full speed (_Run._ref)
SETTLE_SPEED_M_S = 0.1
LOCKSTEP_TIMEOUT_S = 10.0  # as the other lockstep benches: a busy 2-core machine can starve a process that long
PHASE_LIMIT_S = 40.0  # vehicle seconds any phase before tracking may take
FAULT_KINDS = {"loe": 1, "thrust": 2, "propeller": 3}  # SIM_FLT_KIND


class _TappedTelemetry(Telemetry):
    """The link's telemetry, also handing every SERVO_OUTPUT_RAW to the FDD with the state received before it."""

    fdd: TelemetryFdd | None = None

    def handle(self, msg: Any, now_s: float) -> bool:
        used = super().handle(msg, now_s)
        if self.fdd is not None and msg.get_type() == "SERVO_OUTPUT_RAW":
            self.fdd.handle(msg, self.state)
            self.last_servo = msg
        return used

    last_servo: Any = None


def timed_fault_params(alpha: tuple[float, ...], kind: str, onset_s: float) -> dict[str, float]:
    """The plant's SIM_FLT_* for the chapter-ordered α of a fault (``kind``: thrust, loe or propeller).

    Raises ValueError for an α the plant's single timed fault cannot express (two rotors, unequal losses).
    """
    low = [i for i, a in enumerate(alpha) if a < 1.0]
    if not low:
        raise ValueError(f"fault alpha {alpha} has no loss")
    if kind == "thrust":
        if len(low) != 4 or len(set(alpha)) != 1:
            raise ValueError(f"a total thrust loss needs four equal alphas, got {alpha}")
        return {"SIM_FLT_KIND": 2, "SIM_FLT_MOT": 0, "SIM_FLT_LOSS": 1.0 - alpha[0], "SIM_FLT_T": onset_s}
    if kind not in FAULT_KINDS or len(low) != 1:
        raise ValueError(f"fault kind {kind!r} with alpha {alpha}: one rotor's loss (loe / propeller) or thrust")
    rotor = low[0]
    return {"SIM_FLT_KIND": FAULT_KINDS[kind], "SIM_FLT_MOT": CHAPTER_FROM_PX4[rotor],
            "SIM_FLT_LOSS": 1.0 - alpha[rotor], "SIM_FLT_T": onset_s}  # fmt: skip


def fdd_statustext(report: FddReport) -> str:
    """What the companion announces when its FDD reports (≤ 50 characters, STATUSTEXT's text field)."""
    rotors = report.isolated
    a = report.alpha_hat
    if len(rotors) == 4:
        return f"FDD: all rotors effectiveness {float(np.mean(a)):.2f}"[:50]
    parts = ", ".join(f"rotor {i + 1} effectiveness {float(a[i]):.2f}" for i in rotors)
    return f"FDD: {parts}"[:50] if parts else "FDD: fault detected, not isolated"


def disturbance_params(seed: int, amplitude_n: float) -> dict[str, float]:
    """[chosen] The seed's small force disturbance: a ≤ ``amplitude_n`` N sinusoid of 0.5-2 rad/s plus N(0, a/2).

    Without it the plant differs between seeds only by its sensor noise; the draw makes the CI over seeds one over
    operating conditions too. Torque channel: 1 % of the force (SIM_DIST_T_BND / F_BND). 0 amplitude: none.
    """
    if amplitude_n <= 0.0:
        return {}
    rng = np.random.default_rng(7_000 + seed)
    a = float(rng.uniform(0.3, 1.0)) * amplitude_n
    return {"SIM_DIST_F_BND": 2.0 * amplitude_n, "SIM_DIST_T_BND": 0.02 * amplitude_n, "SIM_DIST_AMP": a,
            "SIM_DIST_OMG": float(rng.uniform(0.5, 2.0)), "SIM_DIST_SIG": 0.5 * a}  # fmt: skip


@dataclass
class LockstepFlight:
    """What one flight needs."""

    params: QballParams
    law: FtcController
    reference: Callable[[float], Sample]
    duration_s: float
    fault_time_s: float
    alpha_after: tuple[float, float, float, float]
    fault_kind: str
    fdd: FddConfig
    seed: int
    vehicle_params: dict[str, float] = field(default_factory=dict)
    send_gain_set: bool = False


@dataclass
class _Trace:
    t: list[float] = field(default_factory=list)
    pos: list[np.ndarray] = field(default_factory=list)
    ref: list[np.ndarray] = field(default_factory=list)
    ang: list[np.ndarray] = field(default_factory=list)
    pwm: list[np.ndarray] = field(default_factory=list)
    sat: list[bool] = field(default_factory=list)
    alpha_hat: list[np.ndarray] = field(default_factory=list)


def _shift(rep: FddReport, t0: float) -> FddReport:
    def s(v: float | None) -> float | None:
        return None if v is None else v - t0

    return dataclasses.replace(rep, detected_s=s(rep.detected_s), identified_s=s(rep.identified_s),
                               reported_s=s(rep.reported_s))  # fmt: skip


class _Run:
    """The phase machine of one flight, one call of :meth:`tick` per lockstep step."""

    def __init__(self, setup: LockstepFlight, vehicle: VehicleLink, tap: _TappedTelemetry) -> None:
        self.s, self.v, self.tap = setup, vehicle, tap
        self.loop = MavlinkOuterLoop(setup.params, setup.law, RATE_HZ)
        self.fdd = TelemetryFdd(setup.params, setup.fdd, 1.0 / RATE_HZ)
        self.streamer = vehicle.make_streamer()
        self.phase, self.phase_t = "wait", math.nan
        self.todo: list[Callable[[], Any]] = [
            *(lambda n=n: vehicle.set_message_interval(message_id(n), RATE_HZ) for n in STREAMS),
            *(lambda n=n: vehicle.set_message_interval(message_id(n), 0.0) for n in UNUSED),
            lambda: vehicle.set_param("MIS_TAKEOFF_ALT", self.altitude),
        ]
        self.pending: Any = None
        self.t0 = math.nan
        self.offset = np.zeros(3)
        self.trace = _Trace()
        self.error: str | None = None
        self.diverged = False
        self.crashed = False
        self.announced = False
        self.statustexts: list[str] = []
        self.gain_sets: list[tuple[float, Any]] = []  # (track time, PendingParam of PARAM_SET FTC_GS_ALPHA)
        self.done = False

    @property
    def altitude(self) -> float:
        return float(self.s.reference(0.0)[0][2])

    def _enter(self, phase: str, t: float) -> None:
        self.phase, self.phase_t = phase, t

    def _fail(self, why: str) -> None:
        self.error, self.done = why, True

    def _command(self, make: Callable[[], PendingCommand]) -> bool | None:
        """True accepted, False refused (the flight ends), None still waiting."""
        if self.pending is None:
            self.pending = make()
        if not self.pending.done:
            return None
        ok, what = bool(self.pending.accepted), self.pending.describe()
        self.pending = None
        if not ok:
            self._fail(f"command refused: {what}")
        return ok

    def _ref(self, tt: float) -> Sample:
        if tt >= 0.0:
            p, v, a = self.s.reference(tt)
            return p + self.offset, v, a
        tt = max(tt, -LEAD_IN_S)
        tau, rate = tt + tt * tt / (2.0 * LEAD_IN_S), 1.0 + tt / LEAD_IN_S
        p, v, a = self.s.reference(tau)
        return p + self.offset, v * rate, a * rate * rate + v / LEAD_IN_S

    def _stream(self, t: float, tt: float, state: VehicleState | None) -> None:
        sp = self.loop.setpoint(tt, state, self._ref(tt), self.fdd.fdd.alpha_reported())
        self.streamer.publish(sp, int(round(t * 1000)))
        self.streamer.tick_ok()

    def tick(self, t: float) -> None:
        if math.isnan(self.phase_t):
            self.phase_t = t
        state, status = self.v.state, self.v.status
        if self.phase not in ("track", "prime", "offboard") and t - self.phase_t > PHASE_LIMIT_S:
            return self._fail(f"{self.phase} took more than {PHASE_LIMIT_S:.0f} s of vehicle time")
        if self.phase == "wait":
            health = self.v.telemetry.health
            if state is not None and status is not None and health is not None and health.is_armable:
                self._enter("setup", t)
        elif self.phase == "setup":
            if self.pending is None or self.pending.done:
                if self.pending is not None and not getattr(self.pending, "ok", getattr(self.pending, "accepted", 1)):
                    return self._fail(f"setup refused: {self.pending.describe()}")
                self.pending = self.todo.pop(0)() if self.todo else None
                if self.pending is None:
                    self._enter("arm", t)
        elif self.phase == "arm":
            if self._command(self.v.arm):
                self._enter("takeoff", t)
        elif self.phase == "takeoff":
            if self._command(self.v.takeoff):
                self._enter("climb", t)
        elif self.phase == "climb":
            assert state is not None and status is not None
            alt, speed = -state.position_ned_m[2], float(np.linalg.norm(state.velocity_ned_m_s))
            if status.mode == FlightMode.HOLD and abs(alt - self.altitude) < 0.1 and speed < SETTLE_SPEED_M_S:
                y = measurement_from_state(state)
                p0 = self._ref(-LEAD_IN_S)[0]
                self.offset = np.array([y[0] - p0[0], y[1] - p0[1], 0.0])  # the reference starts where it hovers
                self.tap.fdd = self.fdd  # the FDD watches from the hover on (not the ground contact of the take-off)
                self._enter("prime", t)
        elif self.phase in ("prime", "offboard"):
            self._stream(t, -LEAD_IN_S, state)
            if self.phase == "prime" and t - self.phase_t >= PRIME_S:
                self._enter("offboard", t)
            elif self.phase == "offboard" and self._command(lambda: self.v.set_mode(FlightMode.OFFBOARD)):
                self.t0 = t + LEAD_IN_S
                self.pending = None
                onset = self.t0 + self.s.fault_time_s  # tracking time 0 is after the lead-in
                if self.s.alpha_after != (1.0, 1.0, 1.0, 1.0):
                    for name, value in timed_fault_params(self.s.alpha_after, self.s.fault_kind, onset).items():
                        self.v.set_param(name, value)
                self._enter("track", t)
        elif self.phase == "track":
            self._track(t, state)

    def _track(self, t: float, state: VehicleState | None) -> None:
        tt = t - self.t0
        if tt >= self.s.duration_s - 1e-9:
            self.done = True
            return
        self._stream(t, tt, state)
        alpha_c = self.loop.take_gain_set()
        if alpha_c is not None and self.s.send_gain_set:
            self.gain_sets.append((tt, self.v.set_param("FTC_GS_ALPHA", alpha_c)))
        rep = self.fdd.report
        if rep.reported_s is not None and not self.announced:
            self.announced = True
            text = fdd_statustext(rep)
            self.statustexts.append(text)
            self.v.link.send(mavlink2.MAVLink_statustext_message(mavlink2.MAV_SEVERITY_WARNING, text.encode(), 0, 0))
        if tt < 0.0 or state is None:  # the lead-in is flown, not recorded
            return
        y = measurement_from_state(state)
        servo = self.tap.last_servo
        raw = np.array([float(getattr(servo, f"servo{CHAPTER_FROM_PX4[i] + 1}_raw")) for i in range(4)]) if servo \
            is not None else np.full(4, math.nan)  # fmt: skip
        tr = self.trace
        tr.t.append(tt)
        tr.pos.append(y[0:3])
        tr.ref.append(self._ref(tt)[0])
        tr.ang.append(y[3:6])
        tr.pwm.append(self.s.params.max_thrust_n * (raw - 1000.0) / 1000.0 / self.s.params.motor_gain_n)
        tr.sat.append(bool(np.any(raw <= 1000.0) or np.any(raw >= 2000.0)))
        tr.alpha_hat.append(self.fdd.fdd.alpha_reported().copy())
        if y[2] < 0.05:  # on the ground: the flight ends, its metrics count what was flown (the loss of altitude)
            self.crashed, self.done = True, True
        elif np.any(np.abs(y[3:5]) > 1.5) or not np.all(np.isfinite(y)):
            self.diverged, self.done = True, True

    def record(self) -> FlightRecord:
        tr = self.trace
        t = np.array(tr.t)
        n = t.size
        after = np.array(self.s.alpha_after)
        alpha_true = np.where((t >= self.s.fault_time_s)[:, None], after[None, :], 1.0) if n else np.zeros((0, 4))
        arr: Callable[[list[Any], int], np.ndarray] = lambda x, w: np.array(x).reshape(-1, w)  # noqa: E731
        return FlightRecord(t, arr(tr.pos, 3), arr(tr.ref, 3), arr(tr.ang, 3), arr(tr.pwm, 4), np.array(tr.sat, bool),
                            alpha_true, arr(tr.alpha_hat, 4), _shift(self.fdd.report, self.t0), self.s.fault_time_s,
                            self.diverged or n == 0)  # fmt: skip


@dataclass(frozen=True)
class LockstepResult:
    """A flown flight: its record, what went wrong (None: nothing), the FDD's STATUSTEXTs, counts."""

    record: FlightRecord
    crashed: bool
    error: str | None
    statustexts: tuple[str, ...]
    fallbacks: int
    fdd_updates: int
    sim_time_s: float
    gain_sets: tuple[tuple[float, float | None], ...] = ()  # (sent at, value the vehicle echoed; None: no echo)


def fly_lockstep(setup: LockstepFlight, progress: Callable[[float], None] | None = None) -> LockstepResult:
    """Fly ``setup`` against its own plant-sitl in lockstep (module docstring)."""
    params = {"SIM_SEED": setup.seed, **setup.vehicle_params}
    grant = ["--grant-timeout", str(LOCKSTEP_TIMEOUT_S)]
    with start_sitl(lockstep=True, airframe="qball_x4", params=params, extra_args=grant) as sitl:
        vehicle = VehicleLink.connect(sitl.companion_url, lockstep=True)
        tap = _TappedTelemetry(vehicle.vehicle)
        vehicle.telemetry = tap
        run = _Run(setup, vehicle, tap)
        t = 0.0
        try:
            vehicle.wait_for_vehicle(30.0)
            while not run.done:
                request = vehicle.wait_for_step(LOCKSTEP_TIMEOUT_S)
                if request is None:
                    run._fail(f"no lockstep step request for {LOCKSTEP_TIMEOUT_S:.0f} s: vehicle lost")
                    break
                t = request.time_s
                with vehicle.link.batched():
                    run.tick(t)
                    vehicle.lockstep.grant(t + 1.0 / RATE_HZ)
                if progress is not None and run.phase == "track" and t >= run.t0:
                    progress(min(1.0, (t - run.t0) / setup.duration_s))
        except BridgeError as exc:
            stderr = sitl.stderr_text().strip()[-300:]
            run._fail(f"{type(exc).__name__}: {exc}" + (f"; plant-sitl: {stderr}" if stderr else ""))
        finally:
            vehicle.close()
    return LockstepResult(
        run.record(), run.crashed, run.error, tuple(run.statustexts), run.loop.fallbacks, run.fdd.updates, t,
        tuple((at, float(p.value) if p.done and p.ok else None) for at, p in run.gain_sets),
    )


__all__ = ["LockstepFlight", "LockstepResult", "disturbance_params", "fdd_statustext", "fly_lockstep",
           "timed_fault_params"]  # fmt: skip
