"""Where and when the ball crosses the catch plane (seed 002 §VI-D's x̂_c), and the vehicle target.

"Once 20 initial measurements have been processed, the state estimate is used to propagate the
dynamics model forward to estimate the point x̂_c where the ball's trajectory will intersect the
plane in which the quadrotor is hovering. The quadrotor's reference command is then set to x̂_c,
and it continues to track updates to x̂_c."

:func:`predict_crossing` propagates the observer's estimate with the same model (gravity and
quadratic drag, :func:`companion.estimators.ball_observer.predict_step`) in fine steps until it passes down
through the plane, and interpolates the crossing. :class:`BallInterceptor` does that on every new
estimate and smooths the result exponentially (``smoothing`` = weight of the new prediction), so
the target moves with each measurement without following the noise. The plane is the *cup's*
(``plane_down_m``): with the cup ``cup_height_m`` above the vehicle's centre, the vehicle flies to
the crossing's north/east at ``plane_down_m + cup_height_m``. The plane can follow the cup's
measured height (``plane_down_m`` of :meth:`BallInterceptor.update`): a ball falling at ~6 m/s while
moving ~2.5 m/s across crosses ~0.4 m further along per metre of height error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.estimators.ball_observer import BallEstimate, BallModel, predict_step
from mavlink_bridge.types import Vec3


@dataclass(frozen=True, slots=True)
class Crossing:
    """A predicted downward crossing of the plane: when (feed time) and where (NED)."""

    time_s: float
    position_ned_m: Vec3


def predict_crossing(
    estimate: BallEstimate,
    plane_down_m: float,
    model: BallModel,
    *,
    step_s: float = 0.002,
    max_horizon_s: float = 3.0,
) -> Crossing | None:
    """The next downward crossing of ``down = plane_down_m`` (None if none within the horizon)."""
    p, v = estimate.position_ned_m, estimate.velocity_ned_m_s
    g, k = model.gravity_m_s2, model.drag_per_m
    t = 0.0
    for _ in range(max(1, math.ceil(max_horizon_s / step_s))):
        p_next, v = predict_step(p, v, step_s, g, k)
        if p[2] < plane_down_m <= p_next[2]:
            frac = (plane_down_m - p[2]) / (p_next[2] - p[2])
            north = p[0] + frac * (p_next[0] - p[0])
            east = p[1] + frac * (p_next[1] - p[1])
            return Crossing(estimate.time_s + t + frac * step_s, (north, east, plane_down_m))
        p = p_next
        t += step_s
    return None


@dataclass(frozen=True, slots=True)
class InterceptConfig:
    """Catch geometry and smoothing.

    Attributes:
        plane_down_m: The cup plane (hover at 0.5 m with the cup 0.1 m above the centre: −0.6).
        cup_height_m: Cup opening above the vehicle's centre along body −z.
        smoothing: Weight of each new prediction in the exponential smoothing (1: none).
        step_s: Integration step of the prediction.
        max_horizon_s: How far ahead a crossing is looked for.
    """

    plane_down_m: float = -0.6
    cup_height_m: float = 0.1
    smoothing: float = 0.5
    step_s: float = 0.002
    max_horizon_s: float = 3.0

    def __post_init__(self) -> None:
        if not 0.0 < self.smoothing <= 1.0:
            raise ValueError(f"intercept smoothing must be in (0, 1], got {self.smoothing}")


@dataclass(frozen=True, slots=True)
class InterceptTarget:
    """The smoothed crossing prediction and the vehicle position that puts the cup there.

    Attributes:
        time_s: Time of the estimate it came from (feed time).
        crossing_time_s: Predicted crossing time (smoothed).
        crossing_ned_m: Predicted crossing point on the plane (smoothed).
        raw_crossing_ned_m: This update's unsmoothed prediction.
        vehicle_ned_m: Where the vehicle's centre must be (level) for its cup to be at the crossing.
        measurements: Measurements behind the estimate.
    """

    time_s: float
    crossing_time_s: float
    crossing_ned_m: Vec3
    raw_crossing_ned_m: Vec3
    vehicle_ned_m: Vec3
    measurements: int


class BallInterceptor:
    """Turns ready estimates into smoothed crossing targets; ``update`` never raises."""

    def __init__(self, config: InterceptConfig | None = None, model: BallModel | None = None) -> None:
        self.config = config or InterceptConfig()
        self.model = model or BallModel.shipped()
        self.predictions = 0
        self.misses = 0
        self.reset()

    def reset(self) -> None:
        """Forget the current target (a new throw)."""
        self._target: InterceptTarget | None = None

    @property
    def target(self) -> InterceptTarget | None:
        """The latest target (None before the first prediction)."""
        return self._target

    def update(self, estimate: BallEstimate | None, plane_down_m: float | None = None) -> InterceptTarget | None:
        """New target from a ready estimate; the previous one when there is no (new) prediction.

        ``plane_down_m`` overrides the configured plane for this update: the cup's measured height,
        so an altitude error of the vehicle does not shift the catch point along the throw.
        """
        if estimate is None or not estimate.ready:
            return self._target
        cfg = self.config
        plane = cfg.plane_down_m if plane_down_m is None or not math.isfinite(plane_down_m) else plane_down_m
        try:
            crossing = predict_crossing(estimate, plane, self.model, step_s=cfg.step_s,
                                        max_horizon_s=cfg.max_horizon_s)
        except (ValueError, FloatingPointError, OverflowError):
            crossing = None
        if crossing is None:
            self.misses += 1
            return self._target
        self.predictions += 1
        raw = crossing.position_ned_m
        prev = self._target
        if prev is None:
            point, when = raw, crossing.time_s
        else:
            a = cfg.smoothing
            q = prev.crossing_ned_m
            point = (q[0] + a * (raw[0] - q[0]), q[1] + a * (raw[1] - q[1]), raw[2])
            when = prev.crossing_time_s + a * (crossing.time_s - prev.crossing_time_s)
        vehicle = (point[0], point[1], cfg.plane_down_m + cfg.cup_height_m)
        self._target = InterceptTarget(estimate.time_s, when, point, raw, vehicle, estimate.measurements)
        return self._target


__all__ = ["BallInterceptor", "Crossing", "InterceptConfig", "InterceptTarget", "predict_crossing"]
