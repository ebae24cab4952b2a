"""Online hover-thrust estimate: a one-state Kalman filter like PX4's mc_hover_thrust_estimator.

PX4's ``ZeroOrderHoverThrustEkf`` models the hover thrust T_h as a random walk and measures
the vertical acceleration: a_up = g · T_z / T_h − g, with T_z the vertical (up) component of
the normalised thrust command. Linearised, H = −g T_z / T_h²; innovations beyond
``gate_sigma`` standard deviations are rejected (PX4 HTE_ACC_GATE = 3), the process noise is
PX4's HTE_HT_NOISE = 0.0036 /√s and the acceleration noise HTE_ACC_NOISE ≈ 0.5 m/s².
:meth:`HoverThrustEstimator.update_from_telemetry` derives both inputs from consecutive
vehicle states and the attitude setpoint that was streamed.
"""

from __future__ import annotations

import math

from companion.physics import GRAVITY_M_S2
from mavlink_bridge.frames import quat_rotate
from mavlink_bridge.types import AttitudeSetpoint, VehicleState


class HoverThrustEstimator:
    """One-state EKF on the hover thrust (normalised, in ``bounds``)."""

    def __init__(
        self,
        initial_hover_thrust: float = 0.5,
        *,
        initial_std: float = 0.05,
        process_noise_per_sqrt_s: float = 0.0036,
        accel_noise_m_s2: float = 0.5,
        gate_sigma: float = 3.0,
        bounds: tuple[float, float] = (0.1, 0.9),
    ) -> None:
        if not bounds[0] < initial_hover_thrust < bounds[1]:
            raise ValueError(f"initial_hover_thrust {initial_hover_thrust} outside {bounds}")
        self._initial = (initial_hover_thrust, initial_std**2)
        self._q = process_noise_per_sqrt_s**2
        self._r = accel_noise_m_s2**2
        self._gate2 = gate_sigma**2
        self._bounds = bounds
        self.rejected = 0
        self.reset()

    def reset(self) -> None:
        """Back to the initial value and variance."""
        self._x, self._p = self._initial
        self._prev: VehicleState | None = None

    @property
    def hover_thrust_normalized(self) -> float:
        """The estimate."""
        return self._x

    @property
    def std(self) -> float:
        """Its standard deviation."""
        return math.sqrt(self._p)

    def update(self, dt_s: float, vertical_thrust_normalized: float, accel_up_m_s2: float) -> float:
        """Predict over dt_s and fuse one acceleration; returns the estimate. Never raises."""
        if not (math.isfinite(dt_s + vertical_thrust_normalized + accel_up_m_s2) and dt_s > 0.0):
            return self._x
        if vertical_thrust_normalized <= 0.0:
            return self._x
        g = GRAVITY_M_S2
        self._p += self._q * dt_s
        x = self._x
        innovation = accel_up_m_s2 - (g * vertical_thrust_normalized / x - g)
        h = -g * vertical_thrust_normalized / (x * x)
        s = h * h * self._p + self._r
        if innovation * innovation / s > self._gate2:
            self.rejected += 1
            return self._x
        k = self._p * h / s
        self._x = min(max(x + k * innovation, self._bounds[0]), self._bounds[1])
        self._p = max((1.0 - k * h) * self._p, 1e-12)
        return self._x

    def update_from_telemetry(self, state: VehicleState, applied: AttitudeSetpoint | None) -> float:
        """Use the velocity change since the last state and the thrust that was commanded."""
        prev, self._prev = self._prev, state
        if prev is None or applied is None:
            return self._x
        dt = state.time_s - prev.time_s
        if dt <= 0.0:
            return self._x
        accel_up = -(state.velocity_ned_m_s[2] - prev.velocity_ned_m_s[2]) / dt
        # thrust acts along body −z; its up component is T · (R e_z)_down
        z_down = quat_rotate(state.attitude_wxyz, (0.0, 0.0, 1.0))[2]
        return self.update(dt, applied.thrust_normalized * z_down, accel_up)


__all__ = ["HoverThrustEstimator"]
