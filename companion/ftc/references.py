"""Reference trajectories of seed 004 §4.1-4.4: hover, the 1 m and 1.5 m squares, the circle.

Each returns position, velocity and acceleration [x, y, z] (m, m/s, m/s², inertial frame, z up) at time t.
The chapter gives shapes only; periods and the smoothing of the square's corners are [chosen] (the scenario file
configs/scenarios/ftc_paper.toml sets them): a square leg is a minimum-jerk move (quintic, zero velocity and
acceleration at each corner) so the references the controllers differentiate stay bounded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

Sample = tuple[np.ndarray, np.ndarray, np.ndarray]


class ReferenceError(ValueError):
    """A reference was given a non-positive size or period."""


def _positive(name: str, v: float) -> float:
    if not (math.isfinite(v) and v > 0):
        raise ReferenceError(f"reference {name} must be a positive number, got {v!r}")
    return float(v)


@dataclass(frozen=True, slots=True)
class Hover:
    """Hold ``altitude_m`` over the origin."""

    altitude_m: float = 1.0

    def __call__(self, t: float) -> Sample:
        """Position, velocity, acceleration at ``t``."""
        return np.array([0.0, 0.0, self.altitude_m]), np.zeros(3), np.zeros(3)


@dataclass(frozen=True, slots=True)
class Square:
    """Fly a ``side_m`` square from the origin (+x, +y, −x, −y) after ``start_s``, ``leg_s`` per side, repeated."""

    side_m: float = 1.0
    leg_s: float = 5.0
    altitude_m: float = 1.0
    start_s: float = 2.0

    def __post_init__(self) -> None:
        _positive("side_m", self.side_m)
        _positive("leg_s", self.leg_s)

    def __call__(self, t: float) -> Sample:
        """Position, velocity, acceleration at ``t``."""
        corners = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]) * self.side_m
        if t < self.start_s:
            return np.array([0.0, 0.0, self.altitude_m]), np.zeros(3), np.zeros(3)
        tau = (t - self.start_s) / self.leg_s
        leg = int(tau) % 4
        s = tau - math.floor(tau)
        a, b = corners[leg], corners[(leg + 1) % 4]
        shape = 10 * s**3 - 15 * s**4 + 6 * s**5
        dshape = (30 * s**2 - 60 * s**3 + 30 * s**4) / self.leg_s
        ddshape = (60 * s - 180 * s**2 + 120 * s**3) / self.leg_s**2
        d = b - a
        pos = np.array([*(a + d * shape), self.altitude_m])
        return pos, np.array([*(d * dshape), 0.0]), np.array([*(d * ddshape), 0.0])


@dataclass(frozen=True, slots=True)
class Circle:
    """A ``radius_m`` circle about the origin at ``altitude_m``, one turn per ``period_s``, from t = 0."""

    radius_m: float = 1.0
    period_s: float = 10.0
    altitude_m: float = 1.0

    def __post_init__(self) -> None:
        _positive("radius_m", self.radius_m)
        _positive("period_s", self.period_s)

    def __call__(self, t: float) -> Sample:
        """Position, velocity, acceleration at ``t``."""
        w, r = 2.0 * math.pi / self.period_s, self.radius_m
        c, s = math.cos(w * t), math.sin(w * t)
        return (
            np.array([r * c, r * s, self.altitude_m]),
            np.array([-r * w * s, r * w * c, 0.0]),
            np.array([-r * w * w * c, -r * w * w * s, 0.0]),
        )


__all__ = ["Circle", "Hover", "ReferenceError", "Sample", "Square"]
