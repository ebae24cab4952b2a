"""Seed 001's position loops x, y, z (Fig. 2–3, eq. 8–10, 14, 17–18) as a companion outer loop over MAVLink.

Each axis runs one SISO law on the position error, as the paper's decoupled loops do (eq. 14, 32):

* ``law = "pild"``: PI^λ-D, u = (K_p + K_i / s^λ) e − T_df s/(η T_df s + 1) y (:class:`mavlink_bridge.fractional.
  PiLambdaD`, derivative on the measured position); Table 2 gains [paper] in ``configs/controllers/pild.toml``.
* ``law = "pd"`` / ``"pid"``: the integer baselines of the same structure as tuned by the same GA
  (:class:`~companion.controllers.fractional.pild.IntegerPid`, derivative on the error, [reading]: the paper
  names them only), ``configs/controllers/fractional/pild_pd.toml`` / ``pild_pid.toml`` select them.

Units as in eq. 32: the x and y laws return the tilt angle (rad) that eq. 8/14 turn into ẍ = g θ, ÿ = g φ,
the z law the thrust (N) beyond hover, z̈ = f_t/m. The controller sends them as the NED acceleration they
stand for, a = (g u_x, g u_y, −u_z/m), through the shared acceleration → attitude + thrust map
(:func:`companion.controllers.base.acceleration_setpoint`, which applies eq. 10's rotation by ψ exactly): the
vehicle receives SET_ATTITUDE_TARGET (q, thrust) and its onboard loop (SIM_INNER_LOOP 4, the paper's attitude
PI^λ-D) tracks the attitude. ψ comes from the reference. The commanded acceleration is limited the same way
for every law (rule 1 of :mod:`companion.experiments`): the vertical into the thrust range, the horizontal by
its norm into the tilt cone at that vertical, direction kept ([reading] the GA's model clamps each tilt at 35°;
a per-axis square inscribed in the cone at the weakest thrust, PX4's way, would leave 1.1 m/s² per axis on this
airframe); no anti-windup [paper: none is given].
[reading] x → north, y → east, z → −down (the paper's z is the altitude).

``derivative_input``: ``"position"`` differences the reported position each tick, the paper's C_D(s) y
literally; ``"velocity"`` [chosen, the default] feeds the same filter T_df s/(η T_df s + 1) with the reported
velocity (ẏ, and ṙ − ẏ for the baselines' derivative on the error, ṙ the reference's velocity): at 50 Hz
differencing the 3 mm position noise gives T_df · 0.2 m/s ≈ 0.25 rad of tilt jitter on x (measured: ±0.3 rad),
the velocity estimate's 1 cm/s gives 0.012 rad. A setpoint step has ṙ = 0 here, so the baselines lose
the derivative kick the GA's model (D on the sampled error) gave them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.controllers.attitude_map import AttitudeLimits, MotionLimits, acceleration_bounds, usable_hover_thrust
from companion.controllers.base import (
    ControlContext,
    ControllerBase,
    ControllerConfigError,
    ControlOutput,
    check_config,
)
from companion.controllers.fractional.pild import IntegerPid, PidGains
from companion.physics import GRAVITY_M_S2
from companion.references import evaluate_stack
from mavlink_bridge.fractional import PiLambdaD, PildGains, PildInputError

LAWS = ("pild", "pd", "pid")
AXES = ("x", "y", "z")
DERIVATIVE_INPUTS = ("velocity", "position")


@dataclass(frozen=True)
class AxisGains:
    """One axis: K_p, K_i, λ (PI^λ-D only), K_d (T_df for PI^λ-D), η."""

    kp: float
    ki: float
    lam: float
    kd: float
    eta: float


@dataclass(frozen=True)
class LawGains:
    """The three position axes of one law."""

    x: AxisGains
    y: AxisGains
    z: AxisGains


@dataclass(frozen=True)
class PildPositionConfig:
    """``configs/controllers/pild.toml``."""

    law: str
    pild: LawGains
    pd: LawGains
    pid: LawGains
    mass_kg: float
    gravity_m_s2: float
    nominal_dt_s: float
    band_rad_s: tuple[float, float]
    oustaloup_n: int
    setpoint: str
    derivative_input: str
    limits: MotionLimits
    attitude: AttitudeLimits

    def __post_init__(self) -> None:
        check_config("pild", step_s=("nominal_dt_s", self.nominal_dt_s), setpoint=self.setpoint)
        if self.derivative_input not in DERIVATIVE_INPUTS:
            raise ControllerConfigError(
                f"pild.derivative_input must be one of {DERIVATIVE_INPUTS}, got {self.derivative_input!r}"
            )
        if self.law not in LAWS:
            raise ControllerConfigError(f"pild.law must be one of {LAWS}, got {self.law!r}")
        for name in ("mass_kg", "gravity_m_s2"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ControllerConfigError(f"pild.{name} must be finite and > 0, got {value!r}")
        if not 0.0 < self.band_rad_s[0] < self.band_rad_s[1] < math.inf:
            raise ControllerConfigError(f"pild.band_rad_s must satisfy 0 < w_b < w_h, got {self.band_rad_s!r}")
        if not 1 <= self.oustaloup_n <= 20:
            raise ControllerConfigError(f"pild.oustaloup_n must be in 1..20, got {self.oustaloup_n!r}")
        for law in LAWS:
            for axis in AXES:
                try:
                    _law(law, getattr(getattr(self, law), axis), self)
                except PildInputError as exc:
                    raise ControllerConfigError(f"pild.{law}.{axis}: {exc}") from exc

    @property
    def gains(self) -> LawGains:
        """The selected law's gains."""
        gains: LawGains = getattr(self, self.law)
        return gains


def _law(law: str, g: AxisGains, cfg: PildPositionConfig) -> PiLambdaD | IntegerPid:
    if law == "pild":
        return PiLambdaD(PildGains(g.kp, g.ki, g.lam, g.kd, g.eta), cfg.nominal_dt_s, cfg.band_rad_s, cfg.oustaloup_n)
    ki = 0.0 if law == "pd" else g.ki
    return IntegerPid(PidGains(g.kp, ki, g.kd, g.eta), cfg.nominal_dt_s)


class PildPositionController(ControllerBase[PildPositionConfig]):
    """Decoupled x, y, z loops (PI^λ-D, PD or PID) → attitude + thrust setpoints."""

    NAME = "pild"
    CONFIG = PildPositionConfig

    def __init__(self, config: PildPositionConfig | None = None) -> None:
        super().__init__(config)
        cfg = self.config
        self._laws = [_law(cfg.law, getattr(cfg.gains, axis), cfg) for axis in AXES]
        g = cfg.gravity_m_s2
        self._to_accel = np.array([g, g, -1.0 / cfg.mass_kg])  # eq. 14: θ, φ [rad] -> m/s²; f_t [N] -> down m/s²
        self.reset()

    def reset(self) -> None:
        """Forget the laws' memory."""
        for law in self._laws:
            law.reset()
        self._t_prev = math.nan
        self._last_yaw = 0.0

    def _limit(self, a: np.ndarray, hover: float) -> tuple[np.ndarray, np.ndarray]:
        """Vertical into the thrust box; horizontal by norm into the tilt cone at that vertical (direction kept)."""
        cfg = self.config
        lo, hi = acceleration_bounds(hover, cfg.attitude, cfg.limits)
        out = a.copy()
        out[2] = min(max(a[2], lo[2]), hi[2])
        radius = (GRAVITY_M_S2 - out[2]) * cfg.attitude.tan_max_tilt
        norm = math.hypot(a[0], a[1])
        if norm > radius:
            out[:2] *= radius / norm
        return out, np.array([radius, radius, hi[2]])

    def _law_step(self, axis: int, wanted: float, measured: float, v: np.ndarray, ref: np.ndarray, dt: float) -> float:
        """One axis: e = r − y; the derivative from the samples or from the velocity estimate (``derivative_input``)."""
        law = self._laws[axis]
        if self.config.derivative_input == "position":
            return law.step(wanted - measured, measured, dt)
        sign = -1.0 if axis == 2 else 1.0  # the paper's z is up
        y_rate = sign * float(v[axis])
        if isinstance(law, PiLambdaD):
            return law.step(wanted - measured, measured, dt, measurement_rate=y_rate)
        r_rate = sign * float(ref[1, axis])
        rate = r_rate - y_rate if law.gains.derivative_on == "error" else y_rate
        return law.step(wanted - measured, measured, dt, rate=rate)

    def step(self, ctx: ControlContext) -> ControlOutput:
        """One tick of the three loops; never raises (a non-finite state or law output is a level hover)."""
        cfg = self.config
        hover = usable_hover_thrust(ctx.hover_thrust_normalized)
        yaw = self._last_yaw
        try:
            p = np.array(ctx.state.position_ned_m, dtype=float)
            v = np.array(ctx.state.velocity_ned_m_s, dtype=float)
            ref = evaluate_stack(ctx.reference, np.array([ctx.time_s]))[0]
            yaw = float(ref[0, 3])
            dt = ctx.time_s - self._t_prev
            dt = cfg.nominal_dt_s if not math.isfinite(dt) else min(max(dt, 1e-3), 0.1)
            # the paper's axes: x north, y east, z altitude (up)
            measured = (p[0], p[1], -p[2])
            wanted = (ref[0, 0], ref[0, 1], -ref[0, 2])
            u = np.array([self._law_step(i, wanted[i], measured[i], v, ref, dt) for i in range(3)])
            a = self._to_accel * u
            a_sp, hi = self._limit(a, hover)
            if not np.isfinite(a_sp).all():
                raise FloatingPointError("non-finite acceleration")
            out = self._emit(a_sp.tolist(), yaw, hover, cfg.attitude, cfg.setpoint, hi)
        except Exception:
            return self._hover("non_finite:hover", ctx.time_s, yaw, hover, cfg.setpoint)
        out.log.update(u_x_rad=float(u[0]), u_y_rad=float(u[1]), u_z_n=float(u[2]))
        self._t_prev = ctx.time_s
        self._last_yaw = yaw
        return out


__all__ = ["AXES", "LAWS", "AxisGains", "LawGains", "PildPositionConfig", "PildPositionController"]
