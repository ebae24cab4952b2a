"""Trajectory type ``flatness_004``: seed 004 §3.6's minimal-time flat-output plan as a companion reference.

:data:`FTC_TRAJECTORIES` is what the mission loader (:mod:`companion.runtime.mission_config`,
:func:`companion.runtime.flight_types.place_trajectory`) passes to :func:`companion.references.from_config` beside
the references' own types (the planner lives in this layer, above ``references``).

The plan (:func:`companion.ftc.flatness.minimal_time_plan`: degree-9 x, y and degree-5 z, ψ references of eq.
75-81, the shortest t_f whose rotor commands stay within the ρ bound of eq. 85/87 under ``reading``) is made for the
Qball-X4 of configs/airframes/qball_x4.toml, from rest at ``start_ned_m`` to rest at ``goal_ned_m``, and evaluated
in NED like every trajectory of :mod:`companion.references` (position, velocity, acceleration, yaw): any companion
controller and any mission (``trajectory = {name = "flatness_004", ...}``) can fly it. ``plan`` holds the flat
plan in the chapter's frame (x north, y west, z up, ψ counter-clockwise) for controllers that use its higher
derivatives and rotor feed-forward, and :meth:`FlatnessReference.replanned` is §3.6.4's re-plan after a fault.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from companion.ftc.flatness import (
    FlatPlan,
    PlanInfeasible,
    RotorLimits,
    minimal_time_plan,
    reading,
    replan,
    rest_state,
)
from companion.ftc.qball_model import QballParams, load_qball_airframe
from companion.references.base import TrajectoryConfigError, VectorTrajectory, init_vector_trajectory
from companion.references.preview import PreviewGrid, PreviewPiece
from mavlink_bridge.types import ZERO3, Vec3

_NED = np.array([1.0, -1.0, -1.0])  # chapter (x N, y W, z up) <-> NED, component-wise


class _FlatEvaluator:
    """(n, 3, 4) stacks of a :class:`FlatPlan` in NED (ψ_NED = −ψ)."""

    def __init__(self, plan: FlatPlan) -> None:
        self.plan = plan
        self.offset = np.zeros(3)

    def evaluate_stack(self, t_s: np.ndarray) -> np.ndarray:
        t = np.asarray(t_s, dtype=float)
        out = np.empty((t.shape[0], 3, 4))
        p = self.plan
        for d in range(3):
            out[:, d, 0] = p.x.derivative(d, t) * _NED[0]
            out[:, d, 1] = p.y.derivative(d, t) * _NED[1]
            out[:, d, 2] = p.z.derivative(d, t) * _NED[2]
            out[:, d, 3] = -p.psi.derivative(d, t)
        out[:, 0, :3] += self.offset
        return out

    def preview_into(self, t0_s: float, grid: PreviewGrid, a: int, b: int, out: np.ndarray) -> None:
        out[a:b] = self.evaluate_stack(t0_s + grid.offsets_s[a:b])

    def preview_pieces(
        self, t0_s: float, grid: PreviewGrid, a: int, b: int, end: int = -1
    ) -> tuple[PreviewPiece, ...] | None:
        return None

    def translate(self, offset_ned_m: np.ndarray) -> None:
        self.offset = self.offset + offset_ned_m


@dataclass(frozen=True)
class FlatnessReference(VectorTrajectory):
    """Minimal-time flat plan from rest at ``start_ned_m`` to rest at ``goal_ned_m`` (see the module docstring)."""

    origin_ned_m: Vec3 = ZERO3
    """Added to start and goal (a mission's ``origin = "start"`` puts the start where the vehicle is)."""
    start_ned_m: Vec3 = ZERO3
    goal_ned_m: Vec3 = (20.0, -30.0, 0.0)  # [paper] §4.6: (x, y) = (20, 30) m
    yaw_rad: float = 0.0
    max_thrust_n: float = 8.0
    rho: float = 0.1
    reading: str = "tilt_margin"
    alpha: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)
    airframe: QballParams | None = field(default=None, compare=False, repr=False)
    """The Qball-X4 model (default: configs/airframes/qball_x4.toml)."""

    def __post_init__(self) -> None:
        try:
            r = reading(self.reading)
            a = self.alpha
            limits = RotorLimits(self.max_thrust_n, self.rho, (a[0], a[1], a[2], a[3]))
        except (ValueError, IndexError) as exc:
            raise TrajectoryConfigError(f"flatness_004: {exc}") from exc
        p = self.airframe or load_qball_airframe()
        (sx, sy, sz), (gx, gy, gz) = (np.asarray(v) * _NED for v in (self.start_ned_m, self.goal_ned_m))
        try:
            start = rest_state(sx, sy, sz, -self.yaw_rad)
            result = minimal_time_plan(p, limits, r, start, (gx, gy, gz, -self.yaw_rad))
        except PlanInfeasible as exc:
            raise TrajectoryConfigError(f"flatness_004: {exc}") from exc
        object.__setattr__(self, "airframe", p)
        self._install(result.plan)

    def _install(self, plan: FlatPlan) -> None:
        object.__setattr__(self, "plan", plan)
        init_vector_trajectory(self, _FlatEvaluator(plan), self.origin_ned_m, plan.t_f_s)

    plan: FlatPlan = field(init=False, compare=False, repr=False)

    @property
    def t_f_s(self) -> float:
        """The plan's mission end time (trajectory time)."""
        return self.plan.t_f_s

    def replanned(self, t_rep_s: float, alpha: tuple[float, float, float, float]) -> FlatnessReference:
        """§3.6.4: the same goal, re-planned at ``t_rep_s`` from this plan's state with the identified ``alpha``."""
        assert self.airframe is not None
        limits = RotorLimits(self.max_thrust_n, self.rho, alpha)
        try:
            result = replan(self.plan, t_rep_s, self.airframe, limits, allow_initial_excess=True)
        except PlanInfeasible as exc:
            raise TrajectoryConfigError(f"flatness_004 re-plan: {exc}") from exc
        new = object.__new__(FlatnessReference)
        for name in ("origin_ned_m", "start_ned_m", "goal_ned_m", "yaw_rad", "max_thrust_n", "rho", "reading",
                     "airframe"):
            object.__setattr__(new, name, getattr(self, name))
        object.__setattr__(new, "alpha", tuple(alpha))
        new._install(result.plan)
        return new


FTC_TRAJECTORIES: dict[str, type[VectorTrajectory]] = {"flatness_004": FlatnessReference}
"""The trajectory types of this layer, by mission name."""

__all__ = ["FTC_TRAJECTORIES", "FlatnessReference"]
