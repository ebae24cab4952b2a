"""Outer-loop controllers and their registry.

Adding a controller is one module, one config file in ``configs/controllers/`` and one line in
:data:`CONTROLLERS` (a plain dict, no entry points). :func:`make_controller` picks the factory
from the table's ``controller`` key.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from companion.controllers.attitude_map import AttitudeLimits, MotionLimits, acceleration_to_attitude
from companion.controllers.attitude_schedule import AttitudeScheduleController
from companion.controllers.base import ControlContext, Controller, ControllerConfigError, ControlOutput
from companion.controllers.fractional.position import PildPositionController
from companion.controllers.lbmpc.lbmpc import LbmpcController
from companion.controllers.lqr import LqrConfig, LqrController
from companion.controllers.mpc.mpc import MpcConfig, MpcController
from companion.controllers.pid import PidConfig, PidController
from companion.controllers.px4_position import Px4PositionController
from companion.controllers.tcmpc_position import TcmpcPositionController
from companion.controllers.tube.tube_mpc import TubeMpcController

CONTROLLERS: dict[str, Callable[[Mapping[str, Any]], Controller]] = {
    "mpc": MpcController.from_config,
    "lqr": LqrController.from_config,
    "pid": PidController.from_config,
    "tube_mpc": TubeMpcController.from_config,
    "lbmpc": LbmpcController.from_config,
    "px4": Px4PositionController.from_config,
    "tcmpc_position": TcmpcPositionController.from_config,
    "attitude_schedule": AttitudeScheduleController.from_config,
    "pild": PildPositionController.from_config,
}


def make_controller(config: Mapping[str, Any]) -> Controller:
    """Build the controller named by ``config["controller"]`` from the rest of the table."""
    name = config.get("controller")
    if name is None:
        raise ControllerConfigError(f"controller config needs a 'controller' key (one of {sorted(CONTROLLERS)})")
    factory = CONTROLLERS.get(name)
    if factory is None:
        raise ControllerConfigError(f"unknown controller {name!r}; known: {sorted(CONTROLLERS)}")
    return factory(config)


__all__ = [
    "CONTROLLERS",
    "AttitudeLimits",
    "ControlContext",
    "ControlOutput",
    "Controller",
    "ControllerConfigError",
    "LqrConfig",
    "LqrController",
    "MotionLimits",
    "MpcConfig",
    "MpcController",
    "PidConfig",
    "PidController",
    "acceleration_to_attitude",
    "make_controller",
]
