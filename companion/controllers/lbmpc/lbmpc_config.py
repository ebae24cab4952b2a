"""Configuration of the LBMPC controller and its start-up computations (seed 002 §IV-A).

``configs/controllers/lbmpc.toml`` → :class:`LbmpcConfig`; :func:`build_axis_problems` turns it and
the nominal model into the fixed data of the three axis QPs: the per-axis LQR gain K (u = K x̄ + c
and the terminal law) with its Riccati solution P (terminal weight), the state box X and input box U,
the oracle bound D (:func:`companion.estimators.dual_ekf_math.oracle_bound` over β × X × U) and
X ⊖ D for x̄_1, and the terminal set ω (:mod:`companion.controllers.lbmpc.lbmpc_sets`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from companion.controllers.base import ControllerConfigError, check_config
from companion.controllers.lbmpc.lbmpc_model import AXES, AXIS_INPUT, AXIS_STATES, LbmpcModel
from companion.controllers.lbmpc.lbmpc_qp import AxisProblem
from companion.controllers.lbmpc.lbmpc_sets import terminal_set
from companion.controllers.model import dlqr
from companion.estimators.dual_ekf import DualEkfConfig
from companion.estimators.dual_ekf_math import OracleParametrization, oracle_bound


@dataclass(frozen=True, slots=True)
class LbmpcWeights:
    """Diagonal Q (per state) and R (per input) of cost (5); P is the LQR Riccati solution."""

    position: tuple[float, float, float]
    velocity: tuple[float, float, float]
    angle: tuple[float, float]
    angle_rate: tuple[float, float]
    input: tuple[float, float, float]
    offset: float

    def __post_init__(self) -> None:
        for name in ("position", "velocity", "angle", "angle_rate"):
            if any(not (math.isfinite(w) and w >= 0.0) for w in getattr(self, name)):
                raise ControllerConfigError(f"lbmpc.weights.{name} must be finite and >= 0")
        if any(not (math.isfinite(w) and w > 0.0) for w in (*self.input, self.offset)):
            raise ControllerConfigError("lbmpc.weights.input and offset must be > 0 (a definite Hessian)")

    def axis_weights(self, axis: int) -> tuple[np.ndarray, float]:
        """(Q (n, n), R) of axis 0 (N), 1 (E) or 2 (D)."""
        if axis < 2:
            q = [self.position[axis], self.velocity[axis], self.angle[axis], self.angle_rate[axis]]
        else:
            q = [self.position[2], self.velocity[2]]
        return np.diag(q), float(self.input[axis])


@dataclass(frozen=True, slots=True)
class LbmpcConstraints:
    """X and U (NED; ``inf`` disables a bound).

    ``min_altitude_m`` is the floor x_D ≤ −min_altitude_m: what keeps the vehicle off the ground when
    the oracle mis-learns (seed 002 §VI-C). Angles bound θ and φ of x̄, the command bounds θ_s, φ_s.
    """

    position_min_ne_m: tuple[float, float]
    position_max_ne_m: tuple[float, float]
    min_altitude_m: float
    max_altitude_m: float
    max_velocity_horizontal_m_s: float
    max_velocity_up_m_s: float
    max_velocity_down_m_s: float
    max_angle_deg: float
    max_angle_rate_deg_s: float
    max_angle_command_deg: float
    thrust_min: float
    thrust_max: float
    steady_state_margin: float

    def __post_init__(self) -> None:
        for name in (
            "max_velocity_horizontal_m_s",
            "max_velocity_up_m_s",
            "max_velocity_down_m_s",
            "max_angle_deg",
            "max_angle_rate_deg_s",
            "max_angle_command_deg",
            "steady_state_margin",
        ):
            if not getattr(self, name) > 0.0:
                raise ControllerConfigError(f"lbmpc.constraints.{name} must be > 0")
        if not math.isfinite(self.max_angle_rate_deg_s) or not math.isfinite(self.max_angle_deg):
            raise ControllerConfigError("lbmpc.constraints: angle and angle-rate bounds must be finite (D needs them)")
        if not 0.0 <= self.thrust_min < self.thrust_max <= 1.0:
            raise ControllerConfigError("lbmpc.constraints: need 0 <= thrust_min < thrust_max <= 1")
        if not self.min_altitude_m < self.max_altitude_m:
            raise ControllerConfigError("lbmpc.constraints: min_altitude_m must be below max_altitude_m")

    def state_box(self) -> tuple[np.ndarray, np.ndarray]:
        """(x_lo, x_hi) of the 10-state model."""
        h, a, r = (
            self.max_velocity_horizontal_m_s,
            math.radians(self.max_angle_deg),
            math.radians(self.max_angle_rate_deg_s),
        )
        lo = [self.position_min_ne_m[0], -h, -a, -r, self.position_min_ne_m[1], -h, -a, -r]
        hi = [self.position_max_ne_m[0], h, a, r, self.position_max_ne_m[1], h, a, r]
        lo += [-self.max_altitude_m, -self.max_velocity_up_m_s]
        hi += [-self.min_altitude_m, self.max_velocity_down_m_s]
        return np.array(lo, dtype=float), np.array(hi, dtype=float)

    def input_box(self) -> tuple[np.ndarray, np.ndarray]:
        """(u_lo, u_hi): commanded pitch, roll (rad), thrust."""
        c = math.radians(self.max_angle_command_deg)
        return np.array([-c, -c, self.thrust_min]), np.array([c, c, self.thrust_max])


@dataclass(frozen=True)
class LbmpcConfig:
    """``configs/controllers/lbmpc.toml``."""

    model: str
    horizon_steps: int
    dt_s: float
    solver: str
    solver_settings: Mapping[str, Any]
    max_plan_shift_steps: int
    max_time_gap_s: float
    slack_linear_weight: float
    slack_quadratic_weight: float
    terminal_set_robust: bool
    weights: LbmpcWeights
    constraints: LbmpcConstraints
    ekf: DualEkfConfig

    def __post_init__(self) -> None:
        check_config(
            "lbmpc",
            step_s=("dt_s", self.dt_s),
            solver=self.solver,
            horizon_steps=self.horizon_steps,
            min_horizon_steps=2,
        )
        if not self.max_time_gap_s > self.dt_s:
            raise ControllerConfigError("lbmpc.max_time_gap_s must exceed dt_s")
        if not (self.slack_linear_weight > 0.0 and self.slack_quadratic_weight > 0.0):
            raise ControllerConfigError("lbmpc slack weights must be > 0")


@dataclass(frozen=True, eq=False)
class LbmpcSetup:
    """The start-up results: axis problems and the oracle bound D (10-state box)."""

    axes: tuple[AxisProblem, ...]
    disturbance_lo: np.ndarray
    disturbance_hi: np.ndarray


def build_axis_problems(
    model: LbmpcModel,
    oracle: OracleParametrization,
    beta_lo: np.ndarray,
    beta_hi: np.ndarray,
    cfg: LbmpcConfig,
) -> LbmpcSetup:
    """K, P, X, X ⊖ D, U and ω per axis (see the module docstring).

    Raises:
        TerminalSetError: ω cannot be built for an axis (names it).
        ControllerConfigError: X ⊖ D is empty on some state.
    """
    x_lo, x_hi = cfg.constraints.state_box()
    u_lo, u_hi = cfg.constraints.input_box()
    d_lo, d_hi = oracle_bound(oracle, beta_lo, beta_hi, x_lo, x_hi, u_lo, u_hi)
    x1_lo, x1_hi = x_lo - d_lo, x_hi - d_hi
    bad = np.flatnonzero(~(x1_lo < x1_hi))
    if bad.size:
        raise ControllerConfigError(
            f"lbmpc: X ⊖ D is empty for state(s) {bad.tolist()} (the oracle bound D exceeds X): widen "
            "constraints or narrow ekf.beta_bound"
        )
    margin = cfg.constraints.steady_state_margin
    hover = model.params.hover_thrust_normalized
    axes = []
    for a, (name, states, inp) in enumerate(zip(AXES, AXIS_STATES, AXIS_INPUT, strict=True)):
        s = list(states)
        A, B, k = model.A[np.ix_(s, s)], model.B[s, inp], model.k[s]
        Q, R = cfg.weights.axis_weights(a)
        k_lqr, P = dlqr(A, B[:, None], Q, np.array([[R]]))
        K = -k_lqr[0]
        u_steady = hover if inp == 2 else 0.0
        disturbance = (d_lo[s], d_hi[s]) if cfg.terminal_set_robust else None
        omega = terminal_set(
            A + np.outer(B, K),
            K,
            0,
            x1_lo[s],
            x1_hi[s],
            float(u_lo[inp]),
            float(u_hi[inp]),
            u_steady,
            margin,
            disturbance=disturbance,
            axis=name,
        )
        axes.append(
            AxisProblem(
                name=name,
                states=states,
                input_index=inp,
                A=A,
                B=B,
                k=k,
                Q=Q,
                R=R,
                P=P,
                K=K,
                x_lo=x_lo[s],
                x_hi=x_hi[s],
                x1_lo=x1_lo[s],
                x1_hi=x1_hi[s],
                u_lo=float(u_lo[inp]),
                u_hi=float(u_hi[inp]),
                theta_lo=float(x_lo[s[0]] + margin),
                theta_hi=float(x_hi[s[0]] - margin),
                omega=omega,
                offset_weight=cfg.weights.offset,
            )
        )
    return LbmpcSetup(tuple(axes), d_lo, d_hi)


__all__ = ["LbmpcConfig", "LbmpcConstraints", "LbmpcSetup", "LbmpcWeights", "build_axis_problems"]
