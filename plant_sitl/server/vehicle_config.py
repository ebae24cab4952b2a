"""How a SITL vehicle is built (:class:`VehicleConfig`; the CLI fills it).

Kept apart from :mod:`plant_sitl.server.vehicle` so that the vehicle's mixins
(:mod:`plant_sitl.server.vehicle_commands`, :mod:`plant_sitl.server.vehicle_params`) can name the configuration
without importing the vehicle.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mavlink_bridge.types import GeoPoint

DEFAULT_HOME = GeoPoint(47.397742, 8.545594, 488.0)
"""PX4 SITL's default home (Zurich, ETH Hoenggerberg), the same as ``PX4_HOME_*``'s defaults."""


@dataclass(frozen=True, slots=True)
class VehicleConfig:
    """How to build a vehicle (the CLI fills it)."""

    airframe: str = "px4_sih_quad"
    system_id: int = 1
    component_id: int = 1
    physics_dt_s: float = 0.001
    control_period_s: float = 0.004
    home: GeoPoint = DEFAULT_HOME
    params: dict[str, Any] = field(default_factory=dict)
    params_source: str = "--param"
    signing_key: bytes | None = None
    signing_key_file: Path | None = None  # PX4 /mavlink/.secret: key + timestamp (plant_sitl.server.signing_setup)
    log_path: Path | None = None
    log_rate_hz: float = 100.0
    instance: int = 0

    def __post_init__(self) -> None:
        ratio = self.control_period_s / self.physics_dt_s
        if not (self.physics_dt_s > 0 and ratio >= 1 and abs(ratio - round(ratio)) < 1e-9):
            raise ValueError(
                f"control period {self.control_period_s} s must be a whole multiple of the physics step "
                f"{self.physics_dt_s} s"
            )


__all__ = ["DEFAULT_HOME", "VehicleConfig"]
