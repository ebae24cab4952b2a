"""The estimator interface: what every estimator returns and the error a bad config raises.

Kept apart from the registry in ``companion/estimators/__init__.py`` so the estimator modules can import it
without importing the registry that imports them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from companion.config_schema import ConfigError
from mavlink_bridge.types import ZERO3, Vec3, VehicleState


class EstimatorConfigError(ConfigError):
    """Unknown estimator name or key, or a bad value."""


@dataclass(frozen=True, slots=True)
class EstimatorOutput:
    """What the controller gets: the state to use and the disturbance acceleration (NED)."""

    state: VehicleState
    disturbance_accel_ned_m_s2: Vec3 = ZERO3


class Estimator(Protocol):
    """Measured state + applied acceleration in, estimate out; never raises in flight."""

    def reset(self) -> None:
        """Forget the estimate."""
        ...

    def update(self, t_s: float, measured: VehicleState, applied_accel_ned_m_s2: Vec3 | None) -> EstimatorOutput:
        """Fuse one measurement; ``applied_accel_ned_m_s2`` is the last command (None at start)."""
        ...


__all__ = ["Estimator", "EstimatorConfigError", "EstimatorOutput"]
