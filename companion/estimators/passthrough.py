"""The identity estimator: the measured state as is, no disturbance estimate."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from companion.estimators.base import EstimatorConfigError, EstimatorOutput
from mavlink_bridge.types import Vec3, VehicleState


class PassthroughEstimator:
    """Returns the measurement with a zero disturbance (nominal MPC)."""

    @classmethod
    def from_config(cls, config: Mapping[str, Any]) -> PassthroughEstimator:
        """Build from a config table (it takes no keys)."""
        if config:
            raise EstimatorConfigError(f"passthrough estimator takes no keys, got {sorted(config)}")
        return cls()

    def reset(self) -> None:
        """Nothing to forget."""

    def update(self, t_s: float, measured: VehicleState, applied_accel_ned_m_s2: Vec3 | None) -> EstimatorOutput:
        """The measurement, zero disturbance."""
        return EstimatorOutput(measured)


__all__ = ["PassthroughEstimator"]
