"""The vehicle's actuator faults: parameters -> plant, timed faults, INJECT_FAILURE for motors, onset records.

The fault model and its parameters are :mod:`plant_sitl.physics.actuator_faults` (SIM_MOT{i}_EFF alpha_i,
SIM_THR_EFF, SIM_PROP{i}_DMG; timed SIM_FLT_T / _KIND / _MOT / _LOSS; the older single-motor schedule
SIM_MOT_FAIL_IDX / _T / _EFF). Every change of the fault state, whatever set it (PARAM_SET, ``--param``, a timed
fault, INJECT_FAILURE), reaches the plant before its next step and is recorded with its onset time in simulated
seconds: a STATUSTEXT (CRITICAL for a fault, INFO when cleared) and a flight-log record on ``/vehicle/fault``
(``kind``, ``motor``, ``value``, ``onset``, ``source`` and the whole state), so a detector's delay can be measured
against it. A timed fault fires at the first control period starting at or after SIM_FLT_T (the onset logged is
that period's start); setting any SIM_FLT_* parameter re-arms it.

MAV_CMD_INJECT_FAILURE, FAILURE_UNIT_SYSTEM_MOTOR, as PX4's ``FailureInjector`` (SYS_FAILURE_EN = 1): instance 0 =
all motors, n = motor n - 1; FAILURE_TYPE_OFF sets SIM_MOT{i}_EFF = 0 (the rotor spins down), FAILURE_TYPE_OK
sets it back to 1 (propeller damage and SIM_THR_EFF are not motor failures and stay). PX4 has no partial motor
failure (its other types answer UNSUPPORTED, FAILURE_TYPE_WRONG only falsifies ESC telemetry), so a loss of
effectiveness, a thrust loss or a damaged propeller is set by parameter; the UNSUPPORTED answer says so. A motor
instance that does not exist is DENIED with a STATUSTEXT (PX4 silently accepts an OFF for it). A refused PARAM_SET
of a fault parameter (NaN, out of range, wrong type) gets a warning STATUSTEXT besides PX4's echo of the old value.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator
from typing import Protocol

from mavlink_bridge.flight_log import FlightLog
from mavlink_bridge.mavlink import mavlink2
from plant_sitl.onboard.commander import ACCEPTED, DENIED, UNSUPPORTED, Decision
from plant_sitl.parameters.params import ParamError, ParameterTable
from plant_sitl.physics.actuator_faults import (
    FAULT_PARAMS,
    N_MOTORS,
    TIMED_FAULT_PARAMS,
    ActuatorFaultState,
    FaultChange,
    TimedFaultError,
    changes,
    motor_eff_param,
    timed_fault_settings,
)
from plant_sitl.physics.kernel import Quadrotor
from plant_sitl.server.param_protocol import ParamServer

log = logging.getLogger(__name__)
M = mavlink2

SCHEDULE_PARAMS = frozenset({"SIM_MOT_FAIL_IDX", "SIM_MOT_FAIL_T", "SIM_MOT_FAIL_EFF"})
"""The single-motor schedule that predates SIM_FLT_* (kept: scenarios use it)."""
HANDLED_PARAMS = FAULT_PARAMS | TIMED_FAULT_PARAMS | SCHEDULE_PARAMS
"""Every parameter :meth:`VehicleFaults.param_changed` acts on."""
FAULT_TOPIC = "/vehicle/fault"


class FaultHost(Protocol):
    """What the vehicle gives this module (:class:`plant_sitl.server.vehicle.SitlVehicle`)."""

    params: ParameterTable
    plant: Quadrotor
    param_server: ParamServer
    flight_log: FlightLog | None

    @property
    def time_s(self) -> float:
        """Simulated time since boot."""
        ...

    def announce(self, severity: int, text: str) -> None:
        """STATUSTEXT on every link and in the flight log."""
        ...


class VehicleFaults:
    """Keeps the plant's actuators in the state the fault parameters say, and records every change."""

    def __init__(self, host: FaultHost) -> None:
        self._host = host
        self._state = ActuatorFaultState.from_params(self._param)
        self._source = "parameter"
        self._timed_done = False
        self._schedule_done = False
        self._idle = False  # neither timer can fire before one of its parameters changes (update's fast path)
        self._push()
        # Faults set at start-up (--param, scenario) are recorded at the first update (the log opens later).
        self._pending = changes(ActuatorFaultState(), self._state)
        host.param_server.on_refused = self._refused

    @property
    def state(self) -> ActuatorFaultState:
        """The fault state the plant flies with."""
        return self._state

    def _param(self, name: str) -> float:
        return float(self._host.params.get(name))  # type: ignore[arg-type]

    def _push(self) -> None:
        plant = self._host.plant
        for i, alpha in enumerate(self._state.kernel_effectiveness):
            plant.set_motor_effectiveness(i, min(1.0, max(0.0, alpha)))
        for i, damage in enumerate(self._state.propeller_damage):
            plant.set_propeller_damage(i, min(1.0, max(0.0, damage)))

    @contextlib.contextmanager
    def _caused_by(self, source: str) -> Iterator[None]:
        previous, self._source = self._source, source
        try:
            yield
        finally:
            self._source = previous

    # Parameter changes ------------------------------------------------------------------------
    def param_changed(self, name: str) -> None:
        """A parameter of :data:`HANDLED_PARAMS` changed: push a new fault state, or re-arm a schedule."""
        if name in TIMED_FAULT_PARAMS:
            self._timed_done = self._idle = False
        elif name in SCHEDULE_PARAMS:
            self._schedule_done = self._idle = False
        elif name in FAULT_PARAMS:
            new = ActuatorFaultState.from_params(self._param)
            found = changes(self._state, new)
            self._state = new
            self._push()
            for change in found:
                self._record(change, self._source)

    def _record(self, change: FaultChange, source: str) -> None:
        host = self._host
        t = host.time_s
        severity = M.MAV_SEVERITY_CRITICAL if change.onset else M.MAV_SEVERITY_INFO
        host.announce(severity, change.text(t, source))
        if host.flight_log is not None:
            s = self._state
            host.flight_log.write(FAULT_TOPIC, t, {
                "kind": change.kind.name, "motor": change.motor, "value": change.value, "onset": change.onset,
                "source": source, "motor_effectiveness": list(s.motor_effectiveness),
                "thrust_effectiveness": s.thrust_effectiveness, "propeller_damage": list(s.propeller_damage),
            })  # fmt: skip

    def _refused(self, name: str, reason: str) -> None:
        if name in HANDLED_PARAMS:
            self._host.announce(M.MAV_SEVERITY_WARNING, f"Fault parameter refused: {reason}")

    # Timed faults -----------------------------------------------------------------------------
    def update(self, now_s: float) -> None:
        """Start of a control period: record start-up faults, fire the timed faults that are due."""
        if self._idle:
            return
        if self._pending:
            for change in self._pending:
                self._record(change, "start-up")
            self._pending = []
        timed_at = self._param("SIM_FLT_T")
        if timed_at >= 0.0 and now_s >= timed_at and not self._timed_done:
            self._timed_done = True
            try:
                settings = timed_fault_settings(int(self._param("SIM_FLT_KIND")), int(self._param("SIM_FLT_MOT")),
                                                self._param("SIM_FLT_LOSS"))
            except TimedFaultError as exc:
                self._host.announce(M.MAV_SEVERITY_WARNING, f"Timed fault not applied: {exc}")
                settings = {}
            self._apply("SIM_FLT_T", settings)
        index = int(self._param("SIM_MOT_FAIL_IDX"))
        at = self._param("SIM_MOT_FAIL_T")
        if index >= 0 and at >= 0.0 and now_s >= at and not self._schedule_done:
            self._schedule_done = True
            self._apply("SIM_MOT_FAIL_T", {motor_eff_param(index): self._param("SIM_MOT_FAIL_EFF")})
        # Idle until a timer parameter changes: each timer is done, or off (a negative time / motor index).
        timed_off = self._timed_done or timed_at < 0.0
        schedule_off = self._schedule_done or index < 0 or at < 0.0
        self._idle = timed_off and schedule_off and not self._pending

    def _apply(self, source: str, settings: dict[str, float]) -> None:
        with self._caused_by(source):
            for name, value in settings.items():
                try:
                    self._host.params.set(name, value)
                except ParamError as exc:  # the settings are in range by construction; never raise in flight
                    log.error("fault %s: %s", source, exc)
                    self._host.announce(M.MAV_SEVERITY_WARNING, f"Fault not applied: {exc}")

    # INJECT_FAILURE ---------------------------------------------------------------------------
    def inject_motor(self, failure_type: int, instance: int) -> Decision:
        """FAILURE_UNIT_SYSTEM_MOTOR with param2 ``failure_type``, param3 ``instance`` (0 = all motors)."""
        if failure_type == M.FAILURE_TYPE_OK:
            effectiveness = 1.0
        elif failure_type == M.FAILURE_TYPE_OFF:
            effectiveness = 0.0
        else:
            return Decision(UNSUPPORTED, f"Motor failure type {failure_type} not simulated (OFF, OK; partial "
                                         "faults: SIM_MOT<i>_EFF, SIM_PROP<i>_DMG, SIM_FLT_*)")
        if not 0 <= instance <= N_MOTORS:
            return Decision(DENIED, f"No motor instance {instance} (1..{N_MOTORS}, 0 = all)")
        motors = range(N_MOTORS) if instance == 0 else [instance - 1]
        self._apply("INJECT_FAILURE", {motor_eff_param(m): effectiveness for m in motors})
        self._host.announce(M.MAV_SEVERITY_CRITICAL,
                            f"Injected motor failure type {failure_type} on instance {instance}")
        return Decision(ACCEPTED)


__all__ = ["FAULT_TOPIC", "HANDLED_PARAMS", "SCHEDULE_PARAMS", "FaultHost", "VehicleFaults"]
