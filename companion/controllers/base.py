"""The controller interface: context in, setpoint out, never an exception in flight.

A controller is ``reset()`` + ``step(ctx) -> ControlOutput`` (upkie's ``MPCBalancer.step``):
the node builds a :class:`ControlContext` each tick and streams ``output.setpoint``. When the
main law cannot produce a number (solver failure, NaN), the controller falls back — shifted
previous plan, then LQR, then a level hover setpoint — counts it (``fallback_count``), logs it,
and says which in ``output.fallback``.

Shared helpers: config tables → frozen dataclasses with errors that name the key
(:func:`companion.config_schema.dataclass_from_config`; every default is in ``configs/controllers/<NAME>.toml``,
:meth:`ControllerBase.default_config`), the acceleration → setpoint step used by every controller
(:func:`acceleration_setpoint`), a rate-limited fault logger (:class:`FallbackLog`), and
:class:`ControllerBase`, the base class of every controller (``from_config``, fallback counting,
``fail_next_solve`` and the output stage).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar, Generic, Protocol, Self, TypeVar

from companion.config_schema import ConfigError, merge_tables, shipped_config, shipped_table
from companion.config_schema import dataclass_from_config as _dataclass_from_config
from companion.controllers.attitude_map import (
    AttitudeLimits,
    acceleration_to_attitude,
    level_hover,
    map_acceleration,
)
from companion.controllers.qp_solvers import SOLVERS
from companion.references import Trajectory
from mavlink_bridge.types import ZERO3, AttitudeSetpoint, PositionTarget, Vec3, VehicleState

SETPOINT_KINDS = ("attitude", "acceleration")


class ControllerConfigError(ConfigError):
    """A controller configuration has an unknown key or a bad value."""


@dataclass(frozen=True, slots=True)
class ControlContext:
    """Everything a controller may use on one tick.

    Attributes:
        time_s: Time at which to sample the reference (trajectory time).
        state: Estimated vehicle state.
        reference: Reference trajectory; controllers sample it from ``time_s`` on.
        hover_thrust_normalized: Thrust that holds altitude (MPC_THR_HOVER or the online
            estimate), in (0, 1).
        disturbance_accel_ned_m_s2: Estimated disturbance acceleration (force / mass).
        setpoint_applied: Whether the vehicle flies this controller's setpoints (OFFBOARD).
            False while the stream is primed in another mode (PX4 requires setpoints before
            OFFBOARD is accepted): a learning controller must not take its output for the
            input that moved the vehicle then.
    """

    time_s: float
    state: VehicleState
    reference: Trajectory
    hover_thrust_normalized: float = 0.5
    disturbance_accel_ned_m_s2: Vec3 = ZERO3
    setpoint_applied: bool = True


@dataclass(frozen=True, slots=True)
class ControlOutput:
    """One tick's result.

    Attributes:
        setpoint: What to stream (AttitudeSetpoint, or PositionTarget with acceleration).
        acceleration_ned_m_s2: The commanded acceleration the setpoint realises (gravity
            excluded; after tilt/thrust limits) — the estimator's "applied input".
        fallback: None normally, else why and which fallback ("solver_failed:shifted_plan", ...).
        log: Per-tick numbers (solve time, iterations, cost, first input, ...).
    """

    setpoint: AttitudeSetpoint | PositionTarget
    acceleration_ned_m_s2: Vec3
    fallback: str | None = None
    log: dict[str, float] = field(default_factory=dict)


class Controller(Protocol):
    """Outer-loop controller: estimated state and reference in, setpoint out."""

    def reset(self) -> None:
        """Forget internal state (plans, integrators, warm starts)."""
        ...

    def step(self, ctx: ControlContext) -> ControlOutput:
        """Compute the setpoint for this tick; never raises."""
        ...

    @property
    def fallback_count(self) -> int:
        """Ticks on which a fallback was used since construction."""
        ...


def acceleration_setpoint(
    accel_ned_m_s2: Vec3 | tuple[float, ...],
    yaw_rad: float,
    hover_thrust_normalized: float,
    limits: AttitudeLimits,
    kind: str,
) -> tuple[AttitudeSetpoint | PositionTarget, Vec3, float]:
    """Setpoint of the configured kind, the acceleration it realises, and the tilt (rad)."""
    if kind == "attitude":
        setpoint, achieved, tilt, _ = map_acceleration(accel_ned_m_s2, yaw_rad, hover_thrust_normalized, limits)
        if setpoint is not None:
            return setpoint, achieved, tilt
    cmd = acceleration_to_attitude(accel_ned_m_s2, yaw_rad, hover_thrust_normalized, limits)
    if kind == "acceleration":
        yaw = yaw_rad if math.isfinite(yaw_rad) else 0.0
        target = PositionTarget(acceleration_ned_m_s2=cmd.acceleration_ned_m_s2, yaw_rad=yaw)
        return target, cmd.acceleration_ned_m_s2, cmd.tilt_rad
    return cmd.setpoint, cmd.acceleration_ned_m_s2, cmd.tilt_rad


def hover_output(yaw_rad: float, hover_thrust_normalized: float, kind: str, reason: str) -> ControlOutput:
    """Last-resort output: level hover (cannot fail)."""
    try:
        cmd = level_hover(yaw_rad, hover_thrust_normalized)
        setpoint: AttitudeSetpoint | PositionTarget = cmd.setpoint
        if kind == "acceleration":
            setpoint = PositionTarget(acceleration_ned_m_s2=ZERO3, yaw_rad=yaw_rad if math.isfinite(yaw_rad) else 0.0)
    except Exception:  # nothing may escape the flight path
        setpoint = AttitudeSetpoint((1.0, 0.0, 0.0, 0.0), 0.5)
    return ControlOutput(setpoint, ZERO3, reason, {"fallback": 3.0})


class FallbackLog:
    """Counts fallbacks per kind and logs them without flooding (first, then once a second)."""

    def __init__(self, logger: logging.Logger) -> None:
        self._logger = logger
        self.count = 0
        self.by_kind: dict[str, int] = {}
        self._last_log_s = -math.inf
        self._suppressed = 0

    def record(self, reason: str, time_s: float) -> None:
        """Count one fallback and maybe log it."""
        self.count += 1
        self.by_kind[reason] = self.by_kind.get(reason, 0) + 1
        if not (time_s - self._last_log_s < 1.0):
            extra = f" (+{self._suppressed} since last report)" if self._suppressed else ""
            self._logger.warning("controller fallback at t=%.3f s: %s%s", time_s, reason, extra)
            self._last_log_s = time_s
            self._suppressed = 0
        else:
            self._suppressed += 1


T = TypeVar("T")
C = TypeVar("C")


class ControllerBase(Generic[C]):
    """What every controller shares: ``from_config``, fallback counting, forced solver failures, the output stage.

    A controller names its registry key and config file (``NAME``, ``configs/controllers/<NAME>.toml``) and its
    frozen config dataclass (``CONFIG``, no default values: the file holds every one), calls
    ``super().__init__(config)`` first, and implements ``reset`` and ``step``. Every step ends in :meth:`_emit`
    (acceleration -> setpoint of the configured kind, with the shared log keys) or, when nothing finite is left,
    :meth:`_hover` (counted, logged, level hover).
    """

    NAME: ClassVar[str]
    CONFIG: ClassVar[type[Any]]

    def __init__(self, config: C | None = None) -> None:
        self.config: C = config if config is not None else self.default_config()
        self._faults = FallbackLog(logging.getLogger(type(self).__module__))
        self._fail_next = 0

    @classmethod
    def from_config(cls, config: Mapping[str, Any]) -> Self:
        """Build from a config table (the ``controller`` key, if present, must be this controller's NAME).

        Keys the table leaves out come from the shipped ``configs/controllers/<NAME>.toml``.
        """
        table = dict(config)
        name = table.pop("controller", cls.NAME)
        if name != cls.NAME:
            raise ControllerConfigError(f"config is for controller {name!r}, not {cls.NAME!r}")
        base = shipped_table("controllers", cls.NAME, ControllerConfigError)
        base.pop("controller", None)
        return cls(dataclass_from_config(cls.CONFIG, merge_tables(base, table), cls.NAME))

    @classmethod
    def default_config(cls, **overrides: Any) -> C:
        """The config of ``configs/controllers/<NAME>.toml`` with ``overrides`` (values, tables or dataclasses)."""
        config: C = shipped_config(cls.CONFIG, "controllers", cls.NAME, error=ControllerConfigError, **overrides)
        return config

    @property
    def fallback_count(self) -> int:
        """Ticks on which a fallback was used."""
        return self._faults.count

    @property
    def fallback_counts(self) -> dict[str, int]:
        """Fallback ticks by reason."""
        return dict(self._faults.by_kind)

    def fail_next_solve(self, count: int = 1) -> None:
        """Treat the next ``count`` solves as failed (to exercise the fallback path)."""
        self._fail_next += count

    def _emit(
        self,
        u: Any,
        yaw_rad: float,
        hover_thrust_normalized: float,
        limits: AttitudeLimits,
        kind: str,
        box_hi: Any,
        *,
        label: str | None = None,
        code: float | None = None,
    ) -> ControlOutput:
        """The shared output stage: acceleration u (3,) -> setpoint of ``kind`` + the acceleration it realises.

        The log holds the input, the tilt and the horizontal half-box (``box_hi[0:2]``), after ``fallback``
        (``code``) on a fallback tick.
        """
        un, ue, ud = (float(c) for c in u)
        setpoint, achieved, tilt = acceleration_setpoint((un, ue, ud), yaw_rad, hover_thrust_normalized, limits, kind)
        log = {} if code is None else {"fallback": code}
        log.update(u0_n=un, u0_e=ue, u0_d=ud, tilt_rad=tilt, u_box_n=float(box_hi[0]), u_box_e=float(box_hi[1]))
        return ControlOutput(setpoint, achieved, label, log)

    def _hover(
        self, label: str, time_s: float, yaw_rad: float, hover_thrust_normalized: float, kind: str
    ) -> ControlOutput:
        """Count and log the fallback ``label`` and return the level-hover setpoint (cannot fail)."""
        self._faults.record(label, time_s)
        return hover_output(yaw_rad, hover_thrust_normalized, kind, label)


def check_config(
    where: str,
    *,
    step_s: tuple[str, float] | None = None,
    setpoint: str | None = None,
    solver: str | None = None,
    horizon_steps: int | None = None,
    min_horizon_steps: int = 1,
) -> None:
    """The checks the controllers' configs share; a ControllerConfigError names ``where`` and the key.

    ``step_s`` is (key, value) of the sample period (finite, > 0); ``setpoint`` one of :data:`SETPOINT_KINDS`;
    ``solver`` a registered QP solver; ``horizon_steps`` at least ``min_horizon_steps``.
    """
    if horizon_steps is not None and horizon_steps < min_horizon_steps:
        raise ControllerConfigError(f"{where}.horizon_steps must be >= {min_horizon_steps}, got {horizon_steps}")
    if step_s is not None and not (math.isfinite(step_s[1]) and step_s[1] > 0.0):
        raise ControllerConfigError(f"{where}.{step_s[0]} must be > 0, got {step_s[1]}")
    if solver is not None and solver not in SOLVERS:
        raise ControllerConfigError(f"{where}.solver: unknown QP solver {solver!r}; known: {sorted(SOLVERS)}")
    if setpoint is not None and setpoint not in SETPOINT_KINDS:
        raise ControllerConfigError(f"{where}.setpoint must be one of {SETPOINT_KINDS}, got {setpoint!r}")


def dataclass_from_config(cls: type[T], config: Mapping[str, Any], where: str) -> T:
    """Build the frozen dataclass ``cls`` from a complete config table; a bad key is a ControllerConfigError."""
    return _dataclass_from_config(cls, config, where, ControllerConfigError)


__all__ = [
    "SETPOINT_KINDS",
    "ControlContext",
    "ControlOutput",
    "Controller",
    "ControllerBase",
    "ControllerConfigError",
    "FallbackLog",
    "acceleration_setpoint",
    "check_config",
    "dataclass_from_config",
    "hover_output",
]
