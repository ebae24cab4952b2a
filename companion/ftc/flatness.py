"""Flatness-based trajectory planning and re-planning of seed 004 §3.6 (eq. 72-87, Steps 1-6).

Flat outputs (§3.6.1): F1 = z, F2 = x, F3 = y, F4 = ψ. References (§3.6.2): degree-9 polynomials for x
and y, degree 5 for z and ψ (:mod:`companion.ftc.bezier`), all sharing the mission end time t_f.
Flat map (eq. 72-73 and eq. 8 inverted): u_z = m (F̈1 + g), u_θ = J_x F2⁽⁴⁾/g, u_φ = −J_y F3⁽⁴⁾/g,
u_ψ = J_z F̈4, and rotor thrusts T = M⁻¹ [u_z, u_θ, u_φ, u_ψ]. A rotor with effectiveness α_i must be
commanded T_i / α_i, so "command ≤ ρ u_max" (eq. 85, 87) is ``T_i ≤ ρ α_i T_max`` — eq. 87 with
1 − δ_i = α_i.

[reading] The chapter's bound cannot hold as printed: ρ T_max = 0.1 x 8 N = 0.8 N is below the hover
thrust per rotor m g / 4 (3.43 N for 1.4 kg; below it for any mass above 0.33 kg). The planner therefore
takes the constraint as one of :data:`READINGS` (a thrust model and a bound kind):

* ``literal``: T_i ≤ ρ α_i T_max (eq. 85/87 as printed; infeasible for the Qball-X4, a named error).
* ``margin``: T_i − m g/4 ≤ ρ α_i T_max (ρ T_max is the margin on the manoeuvre part above hover).
* ``headroom``: T_i − m g/4 ≤ ρ (α_i T_max − m g/4) (ρ is a fraction of each rotor's headroom).
* ``tilt_margin`` / ``tilt_headroom``: as above, but u_z is the level-flight thrust of model (5),
  m sqrt(ẍ² + ÿ² + (z̈ + g)²), instead of eq. 78's m g (the tilted vehicle needs more collective).

Minimal t_f: closed form (eq. 83-86) for rest-to-rest linear readings, the chapter's iteration
(Steps 2-6, ``t_f ← t_f + t_f E/ν``) and a bracketing bisection (the default, minimal to ``tol_s``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from companion.ftc.bezier import BoundaryPolynomial, boundary_polynomial, rest_to_rest_snap_peak
from companion.ftc.qball_model import QballParams, check_alpha


class PlanInfeasible(ValueError):
    """No mission time satisfies the rotor bound; the message says which rotor and why."""


@dataclass(frozen=True, slots=True)
class ConstraintReading:
    """One way of reading eq. 85/87 (see the module docstring)."""

    name: str
    thrust_model: Literal["linear", "tilt"]
    bound: Literal["total", "margin", "headroom"]


READINGS: dict[str, ConstraintReading] = {
    r.name: r
    for r in (
        ConstraintReading("literal", "linear", "total"),
        ConstraintReading("margin", "linear", "margin"),
        ConstraintReading("headroom", "linear", "headroom"),
        ConstraintReading("tilt_margin", "tilt", "margin"),
        ConstraintReading("tilt_headroom", "tilt", "headroom"),
    )
}


def reading(name: str) -> ConstraintReading:
    """The named reading; an unknown name is an error listing the known ones."""
    if name not in READINGS:
        raise ValueError(f"unknown constraint reading {name!r}; known: {sorted(READINGS)}")
    return READINGS[name]


@dataclass(frozen=True, slots=True)
class RotorLimits:
    """T_max per motor, the safety factor ρ (eq. 85) and the effectiveness α_i (eq. 87: α_i = 1 − δ_i)."""

    max_thrust_n: float = 8.0
    rho: float = 0.1
    alpha: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.max_thrust_n) and self.max_thrust_n > 0):
            raise ValueError(f"max_thrust_n must be positive, got {self.max_thrust_n!r}")
        if not (0.0 < self.rho <= 1.0):
            raise ValueError(f"rho must be in (0, 1], got {self.rho!r}")
        check_alpha(self.alpha)

    def bounds_n(self, params: QballParams, r: ConstraintReading) -> tuple[np.ndarray, float]:
        """(per-rotor bound, offset subtracted from T_i before comparing) for reading ``r``."""
        a = np.asarray(self.alpha, dtype=float)
        hover = params.hover_thrust_per_rotor_n
        if r.bound == "total":
            return self.rho * a * self.max_thrust_n, 0.0
        if r.bound == "margin":
            return self.rho * a * self.max_thrust_n, hover
        return self.rho * (a * self.max_thrust_n - hover), hover


FlatState = tuple[float, ...]
Start = tuple[FlatState, FlatState, FlatState, FlatState]
"""(x, y, z, ψ) flat states: 5 derivatives for x and y, 3 for z and ψ."""


@dataclass(frozen=True)
class FlatPlan:
    """References for x, y (degree 9), z, ψ (degree 5) over the same [t0, t_f]."""

    x: BoundaryPolynomial
    y: BoundaryPolynomial
    z: BoundaryPolynomial
    psi: BoundaryPolynomial
    reading: ConstraintReading = field(default_factory=lambda: READINGS["margin"])

    @property
    def t0_s(self) -> float:
        """Start of the plan."""
        return self.x.t0_s

    @property
    def t_f_s(self) -> float:
        """Mission end time t_f (absolute)."""
        return self.x.t_end_s

    def position_m(self, t_s: np.ndarray | float) -> np.ndarray:
        """[x, y, z] at ``t_s`` (shape (3,) or (3, N))."""
        return np.array([self.x.derivative(0, t_s), self.y.derivative(0, t_s), self.z.derivative(0, t_s)])

    def rotor_thrusts_n(self, params: QballParams, t_s: np.ndarray | float) -> np.ndarray:
        """T_i(t) (4, N) the plan needs along the reference (eq. 72-73, 8)."""
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        x2, x4 = self.x.derivative(2, t), self.x.derivative(4, t)
        y2, y4 = self.y.derivative(2, t), self.y.derivative(4, t)
        z2, psi2 = self.z.derivative(2, t), self.psi.derivative(2, t)
        return rotor_thrusts_from_flat(params, self.reading, x2, x4, y2, y4, z2, psi2)

    def flat_state(self, t_s: float) -> Start:
        """(x, y, z, ψ) states at ``t_s``: 5 derivatives for x, y and 3 for z, ψ (re-plan initial conditions)."""
        return self.x.state(t_s, 5), self.y.state(t_s, 5), self.z.state(t_s, 3), self.psi.state(t_s, 3)


def rotor_thrusts_from_flat(
    params: QballParams,
    r: ConstraintReading,
    x2: np.ndarray,
    x4: np.ndarray,
    y2: np.ndarray,
    y4: np.ndarray,
    z2: np.ndarray,
    psi2: np.ndarray,
) -> np.ndarray:
    """Rotor thrusts (4, N) from the flat-output derivatives (eq. 73, with eq. 78 or model 5 for u_z)."""
    g, m = params.gravity_m_s2, params.mass_kg
    jx, jy, jz = params.inertia_kg_m2
    if r.thrust_model == "tilt":
        uz = m * np.sqrt(x2 * x2 + y2 * y2 + (z2 + g) ** 2)
    else:
        uz = m * (z2 + g)
    wrench = np.vstack([uz, jx * x4 / g, -jy * y4 / g, np.broadcast_to(jz * psi2, np.shape(uz))])
    return np.asarray(params.allocation() @ wrench)


@dataclass(frozen=True, slots=True)
class BoundCheck:
    """Worst excess of command over bound along a plan (≤ 0 means the plan respects it)."""

    excess_n: float
    rotor: int
    t_s: float
    peaks_n: tuple[float, float, float, float]
    bounds_n: tuple[float, float, float, float]

    @property
    def relative_error(self) -> float:
        """The chapter's E (Step 4), normalised by the bound of the worst rotor."""
        b = self.bounds_n[self.rotor]
        return self.excess_n / b if b > 0 else math.inf


def check_plan(
    plan: FlatPlan, params: QballParams, limits: RotorLimits, samples: int = 201, zooms: int = 3
) -> BoundCheck:
    """Peak of each rotor's (T_i − offset) over the plan vs its bound.

    A grid of ``samples`` points, then ``zooms`` finer grids of the same size around each rotor's grid
    maximum (each zoom narrows the bracket by ~samples/2): the peak time is resolved to about
    duration / samples^(zooms+1), far below any tolerance used here.
    """
    bounds, offset = limits.bounds_n(params, plan.reading)
    t0, t1 = plan.t0_s, plan.t_f_s
    t = np.linspace(t0, t1, samples)
    values = plan.rotor_thrusts_n(params, t) - offset
    k = np.argmax(values, axis=1)
    peaks = values[np.arange(4), k]
    times = t[k]
    step = (t1 - t0) / (samples - 1)
    for i in range(4):
        center = times[i]
        half = step
        for _ in range(zooms):
            tz = np.linspace(max(t0, center - half), min(t1, center + half), samples)
            vz = plan.rotor_thrusts_n(params, tz)[i] - offset
            j = int(np.argmax(vz))
            if vz[j] > peaks[i]:
                peaks[i], times[i] = vz[j], tz[j]
            center = tz[j]
            half = 2.0 * (tz[1] - tz[0])
    excess = peaks - bounds
    worst = int(np.argmax(excess))
    return BoundCheck(float(excess[worst]), worst, float(times[worst]), _tuple4(peaks), _tuple4(bounds))


def _tuple4(a: np.ndarray) -> tuple[float, float, float, float]:
    return float(a[0]), float(a[1]), float(a[2]), float(a[3])


def make_plan(
    start: Start,
    goal_xyz_psi: Sequence[float],
    t0_s: float,
    t_f_s: float,
    r: ConstraintReading,
) -> FlatPlan:
    """The §3.6.2 references from ``start`` (x, y: 5 derivatives; z, ψ: 3) to rest at the goal at t_f."""
    if len(goal_xyz_psi) != 4:
        raise ValueError(f"goal must be (x, y, z, psi), got {goal_xyz_psi!r}")
    sx, sy, sz, sp = start
    if len(sx) != 5 or len(sy) != 5 or len(sz) != 3 or len(sp) != 3:
        raise ValueError("start needs 5 derivatives for x and y and 3 for z and psi (eq. 75-76)")
    dur = t_f_s - t0_s
    gx, gy, gz, gp = (float(v) for v in goal_xyz_psi)
    return FlatPlan(
        boundary_polynomial(sx, (gx, 0.0, 0.0, 0.0, 0.0), t0_s, dur),
        boundary_polynomial(sy, (gy, 0.0, 0.0, 0.0, 0.0), t0_s, dur),
        boundary_polynomial(sz, (gz, 0.0, 0.0), t0_s, dur),
        boundary_polynomial(sp, (gp, 0.0, 0.0), t0_s, dur),
        r,
    )


def rest_state(x: float, y: float, z: float = 0.0, psi: float = 0.0) -> Start:
    """Flat state of a vehicle hovering at rest (the initial conditions of §3.6.3)."""
    return (x, 0.0, 0.0, 0.0, 0.0), (y, 0.0, 0.0, 0.0, 0.0), (z, 0.0, 0.0), (psi, 0.0, 0.0)


def analytic_rest_to_rest_t_f(
    params: QballParams, limits: RotorLimits, r: ConstraintReading, displacement_xy_m: tuple[float, float]
) -> float:
    """Eq. 83-86: t_f of a level rest-to-rest move for a linear reading (duration, from t0 = 0).

    Rotor 1/2 carry ±J_x F2⁽⁴⁾/(2 g L) and 3/4 ∓/±J_y F3⁽⁴⁾/(2 g L); the snap peaks (eq. 83) are
    |D| S / t_f⁴ with S = :func:`rest_to_rest_snap_peak`, so t_f = (J |D| S / (2 g L b))^(1/4) for
    each rotor's bound b (eq. 86), the largest of the 16 solutions being the answer.
    """
    if r.thrust_model != "linear":
        raise ValueError(f"the closed form of eq. 86 holds for the linear thrust model only, not {r.name!r}")
    bounds, offset = limits.bounds_n(params, r)
    margins = bounds - (params.hover_thrust_per_rotor_n - offset)
    if np.any(margins <= 0):
        i = int(np.argmin(margins))
        raise PlanInfeasible(
            f"reading {r.name!r}: rotor {i + 1} must carry {params.hover_thrust_per_rotor_n:.3f} N in hover but its "
            f"bound is {bounds[i] + offset:.3f} N (rho * T_max below m g / 4)"
        )
    s = rest_to_rest_snap_peak()
    jx, jy, _ = params.inertia_kg_m2
    g, L = params.gravity_m_s2, params.arm_length_m
    dx, dy = abs(displacement_xy_m[0]), abs(displacement_xy_m[1])
    need = [jx * dx * s / (2 * g * L * margins[0]), jx * dx * s / (2 * g * L * margins[1])]
    need += [jy * dy * s / (2 * g * L * margins[2]), jy * dy * s / (2 * g * L * margins[3])]
    return float(max(need) ** 0.25)


@dataclass(frozen=True)
class PlanResult:
    """A minimal-time plan, its bound check and how it was found."""

    plan: FlatPlan
    check: BoundCheck
    iterations: int
    method: str

    @property
    def t_f_s(self) -> float:
        """Absolute mission end time."""
        return self.plan.t_f_s


def _initial_excess(start: Start, params: QballParams, limits: RotorLimits, r: ConstraintReading) -> np.ndarray:
    sx, sy, sz, sp = start
    one = [np.array([v]) for v in (sx[2], sx[4], sy[2], sy[4], sz[2], sp[2])]
    thr = rotor_thrusts_from_flat(params, r, *one)[:, 0]
    bounds, offset = limits.bounds_n(params, r)
    return np.asarray(thr - offset - bounds)


def minimal_time_plan(
    params: QballParams,
    limits: RotorLimits,
    r: ConstraintReading,
    start: Start,
    goal_xyz_psi: Sequence[float],
    t0_s: float = 0.0,
    *,
    tol_s: float = 1e-4,
    max_duration_s: float = 600.0,
    allow_initial_excess: bool = False,
) -> PlanResult:
    """The shortest plan from ``start`` at t0 whose rotor commands stay within the bound (bisection).

    ``allow_initial_excess`` ([reading] for re-planning): when the command the vehicle already has at t0
    exceeds the damaged rotor's bound (no t_f can change a boundary value), bound each rotor by the
    larger of its bound and its value at t0 instead of failing.
    """
    lim = limits
    excess0 = _initial_excess(start, params, limits, r)
    if np.any(excess0 > 0):
        if not allow_initial_excess:
            i = int(np.argmax(excess0))
            raise PlanInfeasible(
                f"reading {r.name!r}: at t0 = {t0_s:.3f} s rotor {i + 1} already exceeds its bound by "
                f"{excess0[i]:.4f} N (a boundary value, no t_f can lower it)"
            )
    relax = np.maximum(excess0, 0.0)

    def excess(duration: float) -> tuple[float, BoundCheck, FlatPlan]:
        plan = make_plan(start, goal_xyz_psi, t0_s, t0_s + duration, r)
        chk = check_plan(plan, params, lim)
        ex = np.array(chk.peaks_n) - (np.array(chk.bounds_n) + relax)
        return float(np.max(ex)), chk, plan

    lo, hi = 0.0, 0.05
    evals = 0
    while True:
        ex_hi, chk, plan = excess(hi)
        evals += 1
        if ex_hi <= 0.0:
            break
        lo, hi = hi, hi * 1.1
        if hi > max_duration_s:
            raise PlanInfeasible(f"reading {r.name!r}: no mission time up to {max_duration_s:.0f} s meets the bound")
    while hi - lo > tol_s:
        mid = 0.5 * (lo + hi)
        ex_mid, chk_mid, plan_mid = excess(mid)
        evals += 1
        if ex_mid <= 0.0:
            hi, chk, plan = mid, chk_mid, plan_mid
        else:
            lo = mid
    return PlanResult(plan, chk, evals, "bisection")


def chapter_iteration(
    params: QballParams,
    limits: RotorLimits,
    r: ConstraintReading,
    start: Start,
    goal_xyz_psi: Sequence[float],
    t0_s: float = 0.0,
    *,
    t_f_guess_s: float = 5.0,
    nu: float = 4.0,
    threshold: float = 1e-4,
    sample_period_s: float = 0.005,
    max_iterations: int = 500,
) -> PlanResult:
    """§3.6.4 Steps 2-6: sample u_i* every T_e; E = worst relative excess; t_f ← t_f + t_f E/ν until |E| < threshold."""
    duration = t_f_guess_s
    for it in range(1, max_iterations + 1):
        plan = make_plan(start, goal_xyz_psi, t0_s, t0_s + duration, r)
        n = max(3, int(math.ceil(duration / sample_period_s)) + 1)
        bounds, offset = limits.bounds_n(params, r)
        values = plan.rotor_thrusts_n(params, np.linspace(t0_s, t0_s + duration, n)) - offset
        e = float(np.max((values.max(axis=1) - bounds) / bounds))
        if abs(e) < threshold:
            return PlanResult(plan, check_plan(plan, params, limits), it, "chapter_steps")
        duration = duration + duration * e / nu
        if not math.isfinite(duration) or duration <= 0.0 or duration > 1e4:
            break
    raise PlanInfeasible(
        f"reading {r.name!r}: the Steps 2-6 iteration did not converge (nu {nu}, last t_f {duration:.3f} s)"
    )


def replan(
    plan: FlatPlan,
    t_rep_s: float,
    params: QballParams,
    damaged: RotorLimits,
    *,
    start: Start | None = None,
    allow_initial_excess: bool = False,
    tol_s: float = 1e-4,
) -> PlanResult:
    """§3.6.4: re-plan at ``t_rep_s`` with the identified α from ``start`` (default: the plan's own state)."""
    s = plan.flat_state(t_rep_s) if start is None else start
    goal = (plan.x.derivative(0, plan.t_f_s), plan.y.derivative(0, plan.t_f_s), plan.z.derivative(0, plan.t_f_s))
    goal4 = (float(goal[0]), float(goal[1]), float(goal[2]), float(plan.psi.derivative(0, plan.t_f_s)))
    return minimal_time_plan(
        params, damaged, plan.reading, s, goal4, t_rep_s, tol_s=tol_s, allow_initial_excess=allow_initial_excess
    )


__all__ = [
    "READINGS",
    "BoundCheck",
    "ConstraintReading",
    "FlatPlan",
    "PlanInfeasible",
    "PlanResult",
    "RotorLimits",
    "analytic_rest_to_rest_t_f",
    "chapter_iteration",
    "check_plan",
    "make_plan",
    "minimal_time_plan",
    "reading",
    "replan",
    "rest_state",
    "rotor_thrusts_from_flat",
]
