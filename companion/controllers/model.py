"""Discrete prediction models of the translational dynamics for the outer-loop controllers.

The basic model is the NED double integrator with state [p (3), v (3)] and the commanded
acceleration (gravity excluded, the attitude map adds it) as input, optionally with linear
drag v̇ = u − k v, discretised with a zero-order hold at ``dt_s``. With ``attitude_lag`` each
lateral axis also carries the inner loop's closed-loop response from commanded to achieved
tilt acceleration, G(s) = n0 / (s² + d1 s + d0), as identified by Bouffard, Aswani and Tomlin
("Learning-Based MPC on a Quadrotor", ICRA 2012, §III-A, seed 002), with a ≈ g·tilt so the
acceleration stands in for the angle: state [p, v, a_N, a_E, ȧ_N, ȧ_E].

``d`` is the model's own affine term and ``E`` maps a constant NED disturbance acceleration
(wind force / mass, from the estimator) into the discrete state, so offset-free MPC adds
``E @ disturbance`` to ``d`` each tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from companion.physics import GRAVITY_M_S2
from mavlink_bridge.frames import quat_rotate
from mavlink_bridge.types import VehicleState


class ModelConfigError(ValueError):
    """A prediction-model parameter is invalid."""


class StateSpaceSize:
    """``nx`` and ``nu`` of a discrete model x⁺ = A x + B u + ... (mixed into the models' dataclasses)."""

    A: np.ndarray
    B: np.ndarray

    @property
    def nx(self) -> int:
        """Number of states (rows of A)."""
        return int(self.A.shape[0])

    @property
    def nu(self) -> int:
        """Number of inputs (columns of B)."""
        return int(self.B.shape[1])


@dataclass(frozen=True, eq=False)
class PredictionModel(StateSpaceSize):
    """x_{k+1} = A x_k + B u_k + d (+ E w for a disturbance acceleration w), sampled at dt_s."""

    A: np.ndarray
    B: np.ndarray
    d: np.ndarray
    E: np.ndarray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    dt_s: float
    attitude_lag: bool = False
    drag_per_s: float = 0.0
    lag_dc_gain: float = 1.0

    def __post_init__(self) -> None:
        nx, nu = self.B.shape
        if self.A.shape != (nx, nx) or self.d.shape != (nx,) or self.E.shape != (nx, 3):
            raise ModelConfigError(
                f"inconsistent model shapes A{self.A.shape} B{self.B.shape} d{self.d.shape} E{self.E.shape}"
            )
        if len(self.state_names) != nx or len(self.input_names) != nu:
            raise ModelConfigError("one name per state and per input")

    def step(self, x: np.ndarray, u: np.ndarray, disturbance_ned_m_s2: np.ndarray | None = None) -> np.ndarray:
        """One discrete step (used by tests and the benchmark as the linear plant)."""
        x_next: np.ndarray = self.A @ x + self.B @ u + self.d
        if disturbance_ned_m_s2 is not None:
            x_next = x_next + self.E @ disturbance_ned_m_s2
        return x_next

    def state_vector(self, state: VehicleState, out: np.ndarray | None = None) -> np.ndarray:
        """Model state from a vehicle state (tilt accelerations from the attitude and rates)."""
        x = np.empty(self.nx) if out is None else out
        x[0:3] = state.position_ned_m
        x[3:6] = state.velocity_ned_m_s
        if self.attitude_lag:
            x[6:10] = tilt_acceleration(state)
        return x

    def input_reference(self, stack: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Zero-order-hold inputs (n − 1, nu) that make the reference a model trajectory.

        ``stack`` (n, 3, 4) is sampled at the ends t_k, t_{k+1} of n − 1 hold intervals. The
        continuous input that flies the reference is a + k v − w per axis; a zero-order hold
        applies one constant over each interval, and the constant that reproduces the
        reference's velocity change over it is the interval's mean of a + k v, taken here as
        the mean of the two ends (its midpoint value, exact to O(dt²)). Using the value at the
        interval's start instead lags the feed-forward by dt/2: with drag, the lag leaves an
        outward error k·(dt/2)·a_ref/k_p at every turn of a curved reference (measured on
        seed 003's Lissajous leg: 3.4 mm at each east turning point, gone with the mean).
        With attitude lag the lateral inputs are divided by G's DC gain n0/d0.
        """
        cont = stack[:, 2, :3]
        if self.drag_per_s:
            cont = cont + self.drag_per_s * stack[:, 1, :3]
        u: np.ndarray = 0.5 * (cont[:-1] + cont[1:]) - w
        if self.attitude_lag and self.lag_dc_gain != 1.0:
            u[:, :2] /= self.lag_dc_gain
        return u

    def reference_point(self, stack: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Reference state (nx,) at t_k and hold input (nu,) over [t_k, t_{k+1}], for the LQR law.

        ``stack`` (2, 3, 4) is the reference sampled at t_k and t_k + dt_s.
        """
        if stack.shape[0] != 2:
            raise ValueError(f"reference_point needs the stack at t_k and t_k + dt, got {stack.shape[0]} rows")
        x_ref = np.zeros((1, self.nx))
        self.reference_states(stack[:1], x_ref)
        if self.attitude_lag:
            x_ref[0, 6:8] += self.drag_per_s * stack[0, 1, :2] - w[:2]
        return x_ref[0], self.input_reference(stack, w)[0]

    def reference_error(self, xfree: np.ndarray, stack: np.ndarray, w: np.ndarray, out: np.ndarray) -> None:
        """Out = x_k − r_k, k = 1..N, flattened, for predictions ``xfree`` (N·nx,) and a stack.

        ``stack`` (N + 1, 3, 4) is sampled at k = 0..N; ``w`` the disturbance acceleration (the
        attitude-lag states' reference is the tilt acceleration a_ref − w that must be flown).
        """
        if self.attitude_lag:
            _reference_error_lag(self, xfree, stack, w, out)
            return
        n = stack.shape[0] - 1
        np.subtract(xfree.reshape(n, 2, 3), stack[1:, :2, :3], out=out.reshape(n, 2, 3))

    def reference_states(self, stack: np.ndarray, out: np.ndarray) -> None:
        """Fill ``out`` (n, nx) with the reference states of a trajectory stack (n, 3, 4).

        Positions and velocities come from the trajectory; with attitude lag the tilt
        accelerations are the reference accelerations and their rates zero (the jerk of the
        references used here is small); drag and disturbance corrections of the tilt
        reference are the caller's (see :meth:`reference_error`).
        """
        out[:, 0:3] = stack[:, 0, :3]
        out[:, 3:6] = stack[:, 1, :3]
        if self.attitude_lag:
            out[:, 6:8] = stack[:, 2, :2]
            out[:, 8:10] = 0.0


@dataclass(frozen=True, slots=True)
class ModelConfig:
    """Config table ``[model]``: which prediction model (see :func:`translational_model`)."""

    attitude_lag: bool
    lag_n0: float
    lag_d1: float
    lag_d0: float
    drag_per_s: float

    def build(self, dt_s: float) -> PredictionModel:
        """The discrete model at ``dt_s``."""
        return translational_model(
            dt_s,
            drag_per_s=self.drag_per_s,
            attitude_lag=self.attitude_lag,
            lag_n0=self.lag_n0,
            lag_d1=self.lag_d1,
            lag_d0=self.lag_d0,
        )


@dataclass(frozen=True, slots=True)
class TrackingWeights:
    """Diagonal state and input weights shared by the MPC and the LQR (config ``[weights]``).

    ``tilt_acceleration``/``tilt_jerk`` weigh the attitude-lag states (N, E) when present;
    ``acceleration_rate`` is the MPC's input-rate weight S (the LQR ignores it).
    """

    position: tuple[float, float, float]
    velocity: tuple[float, float, float]
    tilt_acceleration: tuple[float, float]
    tilt_jerk: tuple[float, float]
    acceleration: tuple[float, float, float]
    acceleration_rate: tuple[float, float, float]

    def __post_init__(self) -> None:
        for name in ("position", "velocity", "tilt_acceleration", "tilt_jerk", "acceleration_rate"):
            if any(not (math.isfinite(w) and w >= 0.0) for w in getattr(self, name)):
                raise ValueError(f"weights.{name} must be finite and >= 0")
        if any(not (math.isfinite(w) and w > 0.0) for w in self.acceleration):
            raise ValueError("weights.acceleration must be > 0 (R must be positive definite)")

    def state_weight(self, model: PredictionModel) -> np.ndarray:
        """Q (nx, nx) for the model's state layout."""
        q = [*self.position, *self.velocity]
        if model.attitude_lag:
            q += [*self.tilt_acceleration, *self.tilt_jerk]
        return np.diag(q)

    def input_weight(self) -> np.ndarray:
        """R (3, 3)."""
        return np.diag(self.acceleration)

    def rate_weight(self) -> np.ndarray:
        """S (3, 3)."""
        return np.diag(self.acceleration_rate)


def dlqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Infinite-horizon discrete LQR: gain K (u = −K x) and Riccati solution P."""
    P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    return K, P


def _reference_error_lag(
    model: PredictionModel, xfree: np.ndarray, stack: np.ndarray, w: np.ndarray, e: np.ndarray
) -> None:
    n = stack.shape[0] - 1
    ref = np.empty((n, model.nx))
    model.reference_states(stack[1:], ref)
    ref[:, 6:8] -= w[:2]
    np.subtract(xfree, ref.reshape(-1), out=e)


def tilt_acceleration(state: VehicleState) -> tuple[float, float, float, float]:
    """Horizontal acceleration the current tilt produces at hover thrust, and its rate.

    Thrust acts along −z for the body z axis z = R e_z (NED); with its vertical part balancing
    gravity, a_h = −g z_h / z_d, and ż = R (ω × e_z) = R (ω_y, −ω_x, 0) gives the rate.
    """
    q = state.attitude_wxyz
    zn, ze, zd = quat_rotate(q, (0.0, 0.0, 1.0))
    wx, wy, _ = state.body_rates_frd_rad_s
    dzn, dze, _ = quat_rotate(q, (wy, -wx, 0.0))
    zd = max(zd, 0.2)
    g = GRAVITY_M_S2
    return (-g * zn / zd, -g * ze / zd, -g * dzn / zd, -g * dze / zd)


def _zoh(ac: np.ndarray, bc: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    n, m = bc.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n] = ac
    big[:n, n:] = bc
    e = scipy.linalg.expm(big * dt_s)
    return e[:n, :n], e[:n, n:]


def translational_model(
    dt_s: float,
    *,
    drag_per_s: float = 0.0,
    attitude_lag: bool = False,
    lag_n0: float = 150.0,
    lag_d1: float = 27.5,
    lag_d0: float = 150.0,
) -> PredictionModel:
    """Build the NED translational model (see the module docstring).

    Args:
        dt_s: Sample time.
        drag_per_s: Linear drag k in v̇ = u − k v (drag coefficient / mass).
        attitude_lag: Add the lateral closed-loop attitude response states.
        lag_n0: Numerator of G(s). The defaults (poles at −7.5 and −20 rad/s, unit DC gain)
            match plant_sitl's PX4-default inner loop: 10° roll step, 10–90 % rise 0.33 s,
            no overshoot (configs/airframes/px4_sih_quad.toml). Identify them per vehicle.
        lag_d1: s coefficient of the denominator.
        lag_d0: Constant of the denominator.
    """
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise ModelConfigError(f"dt_s must be positive, got {dt_s!r}")
    if not (math.isfinite(drag_per_s) and drag_per_s >= 0.0):
        raise ModelConfigError(f"drag_per_s must be >= 0, got {drag_per_s!r}")
    nx = 10 if attitude_lag else 6
    ac = np.zeros((nx, nx))
    bc = np.zeros((nx, 3))
    ac[0:3, 3:6] = np.eye(3)
    ac[3:6, 3:6] = -drag_per_s * np.eye(3)
    names = ["p_n", "p_e", "p_d", "v_n", "v_e", "v_d"]
    if attitude_lag:
        if not all(math.isfinite(c) and c > 0.0 for c in (lag_n0, lag_d1, lag_d0)):
            raise ModelConfigError("lag_n0, lag_d1 and lag_d0 must be positive (a stable inner loop)")
        for axis in range(2):
            a_i, r_i = 6 + axis, 8 + axis
            ac[3 + axis, a_i] = 1.0
            ac[a_i, r_i] = 1.0
            ac[r_i, a_i] = -lag_d0
            ac[r_i, r_i] = -lag_d1
            bc[r_i, axis] = lag_n0
        bc[5, 2] = 1.0
        names += ["a_n", "a_e", "a_dot_n", "a_dot_e"]
    else:
        bc[3:6, :] = np.eye(3)
    disturbance = np.zeros((nx, 3))
    disturbance[3:6, :] = np.eye(3)
    a_d, b_d = _zoh(ac, np.hstack([bc, disturbance]), dt_s)
    return PredictionModel(
        A=a_d,
        B=b_d[:, :3],
        d=np.zeros(nx),
        E=b_d[:, 3:],
        state_names=tuple(names),
        input_names=("a_n_cmd", "a_e_cmd", "a_d_cmd"),
        dt_s=float(dt_s),
        attitude_lag=attitude_lag,
        drag_per_s=float(drag_per_s),
        lag_dc_gain=lag_n0 / lag_d0 if attitude_lag else 1.0,
    )


__all__ = [
    "ModelConfig",
    "ModelConfigError",
    "PredictionModel",
    "StateSpaceSize",
    "TrackingWeights",
    "dlqr",
    "tilt_acceleration",
    "translational_model",
]
