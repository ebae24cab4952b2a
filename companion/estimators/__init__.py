"""State and disturbance estimators between telemetry and the controller, and their registry.

An estimator turns the measured :class:`VehicleState` and the acceleration the controller
applied into the state the controller should use plus an estimate of the disturbance
acceleration (wind force / mass, NED), which the MPC uses as its model offset (offset-free
MPC). :data:`ESTIMATORS` maps names to factories from a config table; :func:`make_estimator`
accepts a name or a table ``{"estimator": name, ...}``. :class:`HoverThrustEstimator` (PX4's
hover-thrust EKF) is separate: it feeds ``ControlContext.hover_thrust_normalized``.

The Kalman estimator's ``drag_per_s`` must equal the controller model's ``drag_per_s`` (both 0
by default): its disturbance is "what the model does not explain", so a drag modelled in one
and not the other is compensated twice or not at all.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from companion.estimators.base import Estimator, EstimatorConfigError, EstimatorOutput
from companion.estimators.hover_thrust import HoverThrustEstimator
from companion.estimators.kalman import KalmanDisturbanceEstimator
from companion.estimators.passthrough import PassthroughEstimator

ESTIMATORS: dict[str, Callable[[Mapping[str, Any]], Estimator]] = {
    "passthrough": PassthroughEstimator.from_config,
    "kalman": KalmanDisturbanceEstimator.from_config,
}


def make_estimator(config: str | Mapping[str, Any]) -> Estimator:
    """Build an estimator from its name or from a table whose ``estimator`` key names it."""
    table: dict[str, Any] = {"estimator": config} if isinstance(config, str) else dict(config)
    name = table.pop("estimator", None)
    if name is None:
        raise EstimatorConfigError(f"estimator config needs an 'estimator' key (one of {sorted(ESTIMATORS)})")
    factory = ESTIMATORS.get(name)
    if factory is None:
        raise EstimatorConfigError(f"unknown estimator {name!r}; known: {sorted(ESTIMATORS)}")
    return factory(table)


__all__ = [
    "ESTIMATORS",
    "Estimator",
    "EstimatorConfigError",
    "EstimatorOutput",
    "HoverThrustEstimator",
    "KalmanDisturbanceEstimator",
    "PassthroughEstimator",
    "make_estimator",
]
