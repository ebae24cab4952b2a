"""Configuration of the tube MPC outer loop (``configs/controllers/tube_mpc.toml``; seed 003 §3.2).

:class:`TubeConfig` is the ``[tube]`` table: the disturbance bound W (per-axis acceleration, the
estimator's residual plus model mismatch), the ancillary LQR weights that give K, Raković's ε for
the mRPI outer approximation and the nominal-state policy. :class:`TubeMpcConfig` is the whole
file: the linear MPC's keys plus ``[tube]``. The controller is :mod:`companion.controllers.tube.tube_mpc`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from companion.controllers.base import ControllerConfigError
from companion.controllers.mpc.mpc import QpTrackingConfig
from mavlink_bridge.types import Vec3

RATE_LIMITED_INPUTS = ("applied", "nominal")


@dataclass(frozen=True, slots=True)
class TubeConfig:
    """Config table ``[tube]``: the disturbance bound, the ancillary gain and the tube policy."""

    disturbance_accel_m_s2: Vec3
    model_mismatch_accel_m_s2: Vec3
    gain_position: Vec3
    gain_velocity: Vec3
    gain_input: Vec3
    epsilon: float
    reinit_scale: float
    use_disturbance_estimate: bool
    design_hover_thrust: float
    rate_limited_input: str
    """What ``limits.max_jerk_m_s3`` limits: "applied" (u = ū + K e − ŵ, the whole input, as the linear MPC's
    limit holds its whole input) or "nominal" (ū only; K e and ŵ unlimited)."""

    def __post_init__(self) -> None:
        for name in ("disturbance_accel_m_s2", "model_mismatch_accel_m_s2", "gain_position", "gain_velocity"):
            if any(not (math.isfinite(v) and v >= 0.0) for v in getattr(self, name)):
                raise ValueError(f"tube.{name} must be finite and >= 0")
        if any(not (math.isfinite(v) and v > 0.0) for v in self.gain_input):
            raise ValueError("tube.gain_input must be > 0")
        if any(a + b <= 0.0 for a, b in zip(self.disturbance_accel_m_s2, self.model_mismatch_accel_m_s2, strict=True)):
            raise ValueError("tube: the total disturbance bound must be > 0 on every axis")
        if not (math.isfinite(self.epsilon) and self.epsilon > 0.0):
            raise ValueError(f"tube.epsilon must be > 0, got {self.epsilon}")
        if not 0.05 < self.design_hover_thrust < 0.95:
            raise ValueError(f"tube.design_hover_thrust must be in (0.05, 0.95), got {self.design_hover_thrust}")
        if self.rate_limited_input not in RATE_LIMITED_INPUTS:
            got = self.rate_limited_input
            raise ValueError(f"tube.rate_limited_input must be one of {RATE_LIMITED_INPUTS}, got {got!r}")
        if not self.reinit_scale >= 1.0:
            raise ValueError(f"tube.reinit_scale must be >= 1 (inf: never re-initialise), got {self.reinit_scale}")


@dataclass(frozen=True)
class TubeMpcConfig(QpTrackingConfig):
    """``configs/controllers/tube_mpc.toml`` (the MPC's keys plus ``[tube]``)."""

    NAME: ClassVar[str] = "tube_mpc"

    tube: TubeConfig

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.model.attitude_lag:
            raise ControllerConfigError("tube_mpc.model.attitude_lag must be false: the tube is per [p, v] axis")


__all__ = ["RATE_LIMITED_INPUTS", "TubeConfig", "TubeMpcConfig"]
