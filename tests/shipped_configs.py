"""Config dataclasses for tests: the shipped ``configs/`` tables with some fields overridden.

The dataclasses have no default values (``configs/`` is the one source), so a test that needs, say, the MPC's
limits with a tighter velocity writes ``motion_limits(max_velocity_horizontal_m_s=0.5)`` instead of
``MotionLimits(max_velocity_horizontal_m_s=0.5)``. The whole-controller configs are
``MpcController.default_config(...)`` and the like; these are the shared sub-tables, taken from ``mpc.toml``
(the values the old dataclass defaults had) and from ``tube_mpc.toml``'s ``[tube]``.
"""

from __future__ import annotations

from typing import Any

from companion.config_schema import shipped_config
from companion.controllers.attitude_map import AttitudeLimits, MotionLimits
from companion.controllers.model import ModelConfig, TrackingWeights
from companion.controllers.tube.tube_mpc_config import TubeConfig


def motion_limits(**overrides: Any) -> MotionLimits:
    """``mpc.toml [limits]`` with overrides."""
    return shipped_config(MotionLimits, "controllers", "mpc", "limits", **overrides)


def attitude_limits(**overrides: Any) -> AttitudeLimits:
    """``mpc.toml [attitude]`` with overrides."""
    return shipped_config(AttitudeLimits, "controllers", "mpc", "attitude", **overrides)


def model_config(**overrides: Any) -> ModelConfig:
    """``mpc.toml [model]`` with overrides."""
    return shipped_config(ModelConfig, "controllers", "mpc", "model", **overrides)


def tracking_weights(**overrides: Any) -> TrackingWeights:
    """``mpc.toml [weights]`` with overrides."""
    return shipped_config(TrackingWeights, "controllers", "mpc", "weights", **overrides)


def tube_config(**overrides: Any) -> TubeConfig:
    """``tube_mpc.toml [tube]`` with overrides."""
    return shipped_config(TubeConfig, "controllers", "tube_mpc", "tube", **overrides)
