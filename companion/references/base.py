"""Reference trajectories: the point type, the protocol and the vectorised preview.

A trajectory is a function of time (RotorPy's ``trajectory.update(t)``) giving position,
velocity, acceleration feed-forward and yaw in NED. The MPC needs the reference at
``t0 + k dt`` for k = 0..N every tick, so the trajectories in this package evaluate a whole
time array at once (:meth:`VectorTrajectory.evaluate_stack`); :func:`sample_preview` falls
back to one :meth:`Trajectory.sample` call per point for any other object with the protocol.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from companion.references.preview import PreviewGrid, PreviewPiece
from mavlink_bridge.types import ZERO3, Vec3

Arrays = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


class TrajectoryConfigError(ValueError):
    """A trajectory configuration names an unknown trajectory or key, or a bad value."""


@dataclass(frozen=True, slots=True)
class TrajectoryPoint:
    """Reference at one instant: NED position, velocity, acceleration feed-forward, yaw."""

    position_ned_m: Vec3
    velocity_ned_m_s: Vec3 = ZERO3
    acceleration_ned_m_s2: Vec3 = ZERO3
    yaw_rad: float = 0.0


@runtime_checkable
class Trajectory(Protocol):
    """Anything the controllers can track."""

    @property
    def duration_s(self) -> float:
        """Nominal length; the reference stays defined (and continuous) after it."""
        ...

    def sample(self, t_s: float) -> TrajectoryPoint:
        """Reference at time ``t_s`` (trajectory time, 0 = start)."""
        ...


class VectorTrajectory:
    """Base of the trajectories here: one vectorised evaluation serves ``sample`` too.

    Subclasses call :func:`init_vector_trajectory` with an evaluator (an object with
    ``evaluate_stack(t) -> stack`` and ``translate(offset)``), the NED origin and the duration.
    Evaluation reuses scratch buffers: one trajectory object per thread (the loops here are
    single-threaded ``tick()`` loops).
    """

    _impl: _Evaluable
    _origin: np.ndarray
    _duration_s: float

    @property
    def duration_s(self) -> float:
        """Nominal length of the trajectory in seconds."""
        return self._duration_s

    def evaluate_stack(self, t_s: np.ndarray) -> np.ndarray:
        """Stack (n, 3, 4): ``[:, d, :3]`` d-th derivative of the NED position, ``[:, d, 3]`` of yaw.

        ``t_s`` must be non-decreasing (a preview grid).
        """
        return self._impl.evaluate_stack(t_s)

    def evaluate_preview(self, t0_s: float, grid: PreviewGrid, out: np.ndarray | None = None) -> np.ndarray:
        """:meth:`evaluate_stack` at ``t0_s + grid.offsets_s`` (equal to rounding), into ``out``.

        ``out`` (n, 3, 4), C-contiguous, is filled and returned; without it a new array is.
        """
        if out is None:
            out = np.empty((grid.n, 3, 4))
        elif not (out.flags.c_contiguous and out.shape == (grid.n, 3, 4)):
            raise ValueError(f"preview output must be a C-contiguous ({grid.n}, 3, 4) array")
        self._impl.preview_into(float(t0_s), grid, 0, grid.n, out.reshape(-1))
        return out

    def preview_pieces(self, t0_s: float, grid: PreviewGrid) -> tuple[PreviewPiece, ...] | None:
        """The preview at ``t0_s + grid.offsets_s`` as linear pieces covering rows 0..n−1.

        None when a segment has no linear form at this time (a ramp, a clamped move caught
        mid-way); :meth:`evaluate_preview` always works.
        """
        return self._impl.preview_pieces(float(t0_s), grid, 0, grid.n)

    def evaluate(self, t_s: np.ndarray) -> Arrays:
        """Positions (n, 3), velocities (n, 3), accelerations (n, 3) and yaws (n,) at ``t_s``."""
        return split_stack(self.evaluate_stack(t_s))

    def sample(self, t_s: float) -> TrajectoryPoint:
        """Reference at one time (the same numbers as :meth:`evaluate`)."""
        p, v, a = self.evaluate_stack(np.array([float(t_s)]))[0].tolist()
        return TrajectoryPoint(
            position_ned_m=(p[0], p[1], p[2]),
            velocity_ned_m_s=(v[0], v[1], v[2]),
            acceleration_ned_m_s2=(a[0], a[1], a[2]),
            yaw_rad=p[3],
        )


class _Evaluable(Protocol):
    def evaluate_stack(self, t_s: np.ndarray) -> np.ndarray: ...
    def preview_into(self, t0_s: float, grid: PreviewGrid, a: int, b: int, out: np.ndarray) -> None: ...
    def preview_pieces(
        self, t0_s: float, grid: PreviewGrid, a: int, b: int, end: int = -1
    ) -> tuple[PreviewPiece, ...] | None: ...
    def translate(self, offset_ned_m: np.ndarray) -> None: ...


@dataclass(frozen=True, slots=True)
class TimeShifted:
    """A trajectory started at ``start_time_s`` of another clock (e.g. the mission's)."""

    trajectory: Trajectory
    start_time_s: float

    @property
    def duration_s(self) -> float:
        """Duration of the wrapped trajectory."""
        return self.trajectory.duration_s

    def sample(self, t_s: float) -> TrajectoryPoint:
        """Sample the wrapped trajectory at ``t_s - start_time_s``."""
        return self.trajectory.sample(t_s - self.start_time_s)

    def evaluate_stack(self, t_s: np.ndarray) -> np.ndarray:
        """Vectorised sample (point by point for trajectories without ``evaluate_stack``)."""
        return evaluate_stack(self.trajectory, t_s - self.start_time_s)

    def evaluate_preview(self, t0_s: float, grid: PreviewGrid, out: np.ndarray | None = None) -> np.ndarray:
        """The wrapped trajectory's preview from ``t0_s - start_time_s``."""
        return evaluate_preview(self.trajectory, t0_s - self.start_time_s, grid, out)

    def preview_pieces(self, t0_s: float, grid: PreviewGrid) -> tuple[PreviewPiece, ...] | None:
        """The wrapped trajectory's preview pieces from ``t0_s - start_time_s``."""
        return preview_pieces(self.trajectory, t0_s - self.start_time_s, grid)


def split_stack(stack: np.ndarray) -> Arrays:
    """Positions, velocities, accelerations (each (n, 3)) and yaws (n,) of a stack (views)."""
    return stack[:, 0, :3], stack[:, 1, :3], stack[:, 2, :3], stack[:, 0, 3]


def evaluate_stack(trajectory: Trajectory, t_s: np.ndarray) -> np.ndarray:
    """Stack (n, 3, 4) of any trajectory (see :meth:`VectorTrajectory.evaluate_stack`)."""
    fast = getattr(trajectory, "evaluate_stack", None)
    if fast is not None:
        result: np.ndarray = fast(t_s)
        return result
    stack = np.zeros((t_s.shape[0], 3, 4))
    for i, t in enumerate(t_s):
        pt = trajectory.sample(float(t))
        stack[i, 0, :3] = pt.position_ned_m
        stack[i, 1, :3] = pt.velocity_ned_m_s
        stack[i, 2, :3] = pt.acceleration_ned_m_s2
        stack[i, 0, 3] = pt.yaw_rad
    return stack


def evaluate_preview(
    trajectory: Trajectory, t0_s: float, grid: PreviewGrid, out: np.ndarray | None = None
) -> np.ndarray:
    """Stack (n, 3, 4) at ``t0_s + grid.offsets_s`` of any trajectory, into ``out`` if given.

    Uses the trajectory's ``evaluate_preview`` when it has one, else :func:`evaluate_stack`.
    """
    fast = getattr(trajectory, "evaluate_preview", None)
    if fast is not None:
        result: np.ndarray = fast(t0_s, grid, out)
        return result
    stack = evaluate_stack(trajectory, t0_s + grid.offsets_s)
    if out is None:
        return stack
    out[...] = stack
    return out


def preview_pieces(trajectory: Trajectory, t0_s: float, grid: PreviewGrid) -> tuple[PreviewPiece, ...] | None:
    """:meth:`VectorTrajectory.preview_pieces` of any trajectory (None if it has none)."""
    fast = getattr(trajectory, "preview_pieces", None)
    if fast is None:
        return None
    pieces: tuple[PreviewPiece, ...] | None = fast(t0_s, grid)
    return pieces


def evaluate_times(trajectory: Trajectory, t_s: np.ndarray) -> Arrays:
    """Positions, velocities, accelerations (each (n, 3)) and yaws (n,) of any trajectory."""
    return split_stack(evaluate_stack(trajectory, t_s))


def init_vector_trajectory(obj: VectorTrajectory, impl: _Evaluable, origin: Vec3, duration_s: float) -> None:
    """Give a frozen-dataclass trajectory its evaluator, origin (baked in) and duration."""
    impl.translate(np.asarray(origin, dtype=float))
    object.__setattr__(obj, "_impl", impl)
    object.__setattr__(obj, "_origin", np.asarray(origin, dtype=float))
    object.__setattr__(obj, "_duration_s", float(duration_s))


def require_positive(name: str, value: float) -> None:
    """Raise TrajectoryConfigError naming ``name`` unless value is finite and > 0."""
    if not (math.isfinite(value) and value > 0.0):
        raise TrajectoryConfigError(f"{name} must be a positive number, got {value!r}")


def require_non_negative(name: str, value: float) -> None:
    """Raise TrajectoryConfigError naming ``name`` unless value is finite and >= 0."""
    if not (math.isfinite(value) and value >= 0.0):
        raise TrajectoryConfigError(f"{name} must be >= 0, got {value!r}")


def preview_times(t0_s: float, dt_s: float, n: int) -> np.ndarray:
    """The n times ``t0 + k dt``, k = 0..n-1."""
    return t0_s + dt_s * np.arange(n, dtype=float)


def sample_preview(
    trajectory: Trajectory, t0_s: float, dt_s: float, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions, velocities and accelerations (each (n, 3), NED) at ``t0 + k dt``, k < n."""
    p, v, a, _ = evaluate_times(trajectory, preview_times(t0_s, dt_s, n))
    return p, v, a


__all__ = [
    "Arrays",
    "PreviewGrid",
    "PreviewPiece",
    "TimeShifted",
    "Trajectory",
    "TrajectoryConfigError",
    "TrajectoryPoint",
    "VectorTrajectory",
    "evaluate_preview",
    "evaluate_stack",
    "evaluate_times",
    "preview_pieces",
    "preview_times",
    "sample_preview",
    "split_stack",
]
