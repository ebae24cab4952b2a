"""Per-tick record of a flight, kept in memory for metrics and plots (and logged to MCAP)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mavlink_bridge.frames import quat_to_euler
from mavlink_bridge.types import AttitudeSetpoint, Quat, Setpoint, Vec3, VehicleState


@dataclass(slots=True)
class RunRecord:
    """Columns appended once per tracking tick."""

    time_s: list[float] = field(default_factory=list)
    position_ned_m: list[Vec3] = field(default_factory=list)
    velocity_ned_m_s: list[Vec3] = field(default_factory=list)
    reference_ned_m: list[Vec3] = field(default_factory=list)
    # Attitudes as flown; arrays() turns them into Euler angles (two conversions a tick the loop no longer pays).
    attitude_wxyz: list[Quat] = field(default_factory=list)
    attitude_setpoint_wxyz: list[Quat | None] = field(default_factory=list)
    thrust_setpoint: list[float] = field(default_factory=list)
    solve_time_s: list[float] = field(default_factory=list)
    step_time_s: list[float] = field(default_factory=list)
    fallback: list[bool] = field(default_factory=list)
    segment: list[int] = field(default_factory=list)

    def append(
        self,
        time_s: float,
        state: VehicleState,
        reference_ned_m: Vec3,
        setpoint: Setpoint | None,
        *,
        solve_time_s: float,
        step_time_s: float,
        fallback: bool,
        segment: int,
    ) -> None:
        """Add one tick."""
        self.time_s.append(time_s)
        self.position_ned_m.append(state.position_ned_m)
        self.velocity_ned_m_s.append(state.velocity_ned_m_s)
        self.reference_ned_m.append(reference_ned_m)
        self.attitude_wxyz.append(state.attitude_wxyz)
        if isinstance(setpoint, AttitudeSetpoint) and setpoint.attitude_wxyz is not None:
            self.attitude_setpoint_wxyz.append(setpoint.attitude_wxyz)
            self.thrust_setpoint.append(setpoint.thrust_normalized)
        else:
            self.attitude_setpoint_wxyz.append(None)
            self.thrust_setpoint.append(math.nan)
        self.solve_time_s.append(solve_time_s)
        self.step_time_s.append(step_time_s)
        self.fallback.append(fallback)
        self.segment.append(segment)

    def arrays(self) -> dict[str, np.ndarray]:
        """Columns as numpy arrays (Euler angles from the recorded attitudes)."""
        nan3 = (math.nan, math.nan, math.nan)
        euler = [quat_to_euler(q) for q in self.attitude_wxyz]
        euler_sp = [nan3 if q is None else quat_to_euler(q) for q in self.attitude_setpoint_wxyz]
        return {
            "time_s": np.asarray(self.time_s, dtype=float),
            "position_ned_m": np.asarray(self.position_ned_m, dtype=float).reshape(-1, 3),
            "velocity_ned_m_s": np.asarray(self.velocity_ned_m_s, dtype=float).reshape(-1, 3),
            "reference_ned_m": np.asarray(self.reference_ned_m, dtype=float).reshape(-1, 3),
            "euler_rad": np.asarray(euler, dtype=float).reshape(-1, 3),
            "euler_setpoint_rad": np.asarray(euler_sp, dtype=float).reshape(-1, 3),
            "thrust_setpoint": np.asarray(self.thrust_setpoint, dtype=float),
            "solve_time_s": np.asarray(self.solve_time_s, dtype=float),
            "step_time_s": np.asarray(self.step_time_s, dtype=float),
            "fallback": np.asarray(self.fallback, dtype=bool),
            "segment": np.asarray(self.segment, dtype=int),
        }

    def __len__(self) -> int:
        return len(self.time_s)


__all__ = ["RunRecord"]
