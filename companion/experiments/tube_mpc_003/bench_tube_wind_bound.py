"""How small can the position error in seed 003's wind step be on a given airframe? A lower bound.

The scenario's wind (3.5 m/s from t = 60 s, ``SIM_WIND_N``) reaches the vehicle through the paper's drag
D = −K1 (V − V_wind) (seed 003 eq. Π1): a step of K1 · 3.5 / m in acceleration (6.6 m/s² on the paper's
0.318 kg quad). To hold position the thrust must tilt into the wind, and the tilt cannot change
faster than the rotors' torque allows against the paper's rotational drag K4..K6 (J ω̇ = τ − K ω):
ω(t) ≤ (τ_max / K)(1 − e^(−K t / J)), so θ(t) ≤ θ_fast(t) = ∫ ω ≤ θ_max.

Bound (a comparison argument, no controller involved): start at rest on the reference, and know the
wind at the instant it starts (no causal controller knows more). Along the wind axis
v̇ = k w − k v − a_h(θ), k = K1 / m, with a_h the horizontal acceleration the thrust can give at tilt θ,
non-decreasing in θ. Any admissible tilt history has θ(t) ≤ θ_fast(t), hence a_h(θ(t)) ≤ a_h(θ_fast(t)),
hence v(t) ≥ v_fast(t) and x(t) ≥ x_fast(t) for all t. At the time t* where v_fast returns to 0 the
fastest-tilting vehicle has its largest drift x_fast(t*), and every other vehicle is at least as far:
max_t |x(t)| ≥ x_fast(t*). Three versions of a_h, each a rigorous bound under its assumptions:

* ``physics``: full rotor thrust at any tilt up to 90° (a_h = T_max sin θ / m), altitude free;
* ``tilt``: the same with the scenario's tilt limit θ ≤ ``max_tilt_deg``;
* ``box``: the controllers' input box too (a_h ≤ the per-axis acceleration bound of
  :func:`~companion.controllers.attitude_map.acceleration_bounds`);
* ``level``: the box, for a vehicle that holds its altitude: the thrust's vertical part balances
  gravity, a_h = g tan θ. The three above let the thrust climb (full thrust at a small tilt), which
  the error norm then sees as a height error; this one is the bound for controllers that keep height.

Torque and thrust come from ``configs/airframes/<name>.toml`` read as data (the companion does not
import the plant): X geometry, τ_max = 2 T_max · arm · sin 45° (two rotors at full thrust, two off),
T_max = k_f ω_max² per rotor. Motor lag and the inner loop's own response are ignored (they only
slow the tilt), so the bound is optimistic for every real controller.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from companion.controller_configs import configs_dir
from companion.physics import GRAVITY_M_S2

STEP_S = 1e-4
"""Integration step of the bound (the test checks 1e-5 agrees to 0.1 mm)."""


@dataclass(frozen=True, slots=True)
class WindAxisLimits:
    """What limits the response along the wind axis: the pitch axis for a north wind."""

    mass_kg: float
    drag_n_s_m: float
    inertia_kg_m2: float
    rotational_drag_n_m_s_rad: float
    max_torque_n_m: float
    max_thrust_n: float

    @property
    def max_tilt_rate_rad_s(self) -> float:
        """τ_max / K: the body rate the torque can hold against the rotational drag."""
        return self.max_torque_n_m / self.rotational_drag_n_m_s_rad


def airframe_wind_limits(airframe: str, axis: str = "N") -> WindAxisLimits:
    """Read ``configs/airframes/<airframe>.toml``; ``axis`` "N" (pitch) or "E" (roll) is the wind's."""
    if axis not in ("N", "E"):
        raise ValueError(f"wind axis must be 'N' or 'E', got {axis!r}")
    path = configs_dir() / "airframes" / f"{airframe}.toml"
    with open(path, "rb") as f:
        data = tomllib.load(f)
    try:
        rotor = data["rotor"]
        per_rotor_n = float(rotor["thrust_coefficient_n_s2"]) * float(rotor["max_rotor_speed_rad_s"]) ** 2
        body = 1 if axis == "N" else 0  # a north wind is fought with pitch (body y), an east one with roll (x)
        return WindAxisLimits(
            mass_kg=float(data["mass_kg"]),
            drag_n_s_m=float(data["drag"]["linear_n_s_m"][0 if axis == "N" else 1]),
            inertia_kg_m2=float(data["inertia_kg_m2"][body]),
            rotational_drag_n_m_s_rad=float(data["drag"]["rotational_n_m_s_rad"][body]),
            max_torque_n_m=2.0 * per_rotor_n * float(data["arm_length_m"]) * math.sqrt(0.5),
            max_thrust_n=4.0 * per_rotor_n,
        )
    except (KeyError, IndexError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: cannot read the wind-axis limits ({exc!r})") from exc


@dataclass(frozen=True, slots=True)
class WindBound:
    """The smallest largest drift (m) and when the fastest vehicle reaches it (s after the wind starts)."""

    drift_m: float
    time_s: float


def wind_error_lower_bound(
    limits: WindAxisLimits,
    wind_m_s: float,
    *,
    max_tilt_deg: float = 90.0,
    max_horizontal_accel_m_s2: float = math.inf,
    hold_altitude: bool = False,
    step_s: float = STEP_S,
) -> WindBound:
    """max_t |x(t)| ≥ the returned drift for every controller (see the module docstring)."""
    if not (wind_m_s > 0.0 and math.isfinite(wind_m_s)):
        raise ValueError(f"wind must be a positive speed, got {wind_m_s}")
    if limits.rotational_drag_n_m_s_rad <= 0.0 or limits.inertia_kg_m2 <= 0.0 or limits.mass_kg <= 0.0:
        raise ValueError("mass, inertia and rotational drag must be positive")
    k = limits.drag_n_s_m / limits.mass_kg
    push = k * wind_m_s
    thrust_accel = limits.max_thrust_n / limits.mass_kg
    tilt_max = math.radians(min(max_tilt_deg, 90.0))
    rate_hold = limits.max_tilt_rate_rad_s
    decay = limits.rotational_drag_n_m_s_rad / limits.inertia_kg_m2
    theta = v = x = t = 0.0
    while t < 30.0:
        t += step_s
        theta_next = min(tilt_max, rate_hold * (t - (1.0 - math.exp(-decay * t)) / decay))
        theta_mid = 0.5 * (theta + theta_next)
        theta = theta_next
        if hold_altitude:  # T cos θ = m g, and no more than the rotors give
            a_h = min(GRAVITY_M_S2 * math.tan(theta_mid), thrust_accel * math.sin(theta_mid))
        else:
            a_h = thrust_accel * math.sin(theta_mid)
        a = push - k * v - min(max_horizontal_accel_m_s2, a_h)
        v_next = v + a * step_s
        if v_next <= 0.0 < v:  # the fastest vehicle stops: its drift is the bound
            return WindBound(x + 0.5 * v * (v / max(-a, 1e-12)), t - step_s + v / max(-a, 1e-12))
        x += 0.5 * (v + v_next) * step_s
        v = v_next
    return WindBound(math.inf, math.inf)  # the thrust cannot even hold the wind


def scenario_wind_bounds(
    airframe: str,
    events: Sequence[tuple[str, float]],
    max_tilt_deg: float,
    max_horizontal_accel_m_s2: float | Callable[[int, float], float],
    periodic_force_n: float = 0.0,
) -> dict[str, float] | None:
    """The bounds for a scenario's strongest wind event (``SIM_WIND_N`` / ``SIM_WIND_E``), or None.

    ``max_tilt_deg`` and ``max_horizontal_accel_m_s2`` are the goal controller's tilt limit and per-axis
    acceleration bound (its box U): a number, or for a box that follows the disturbance estimate a function
    (wind axis 0 = N / 1 = E, steady push m/s²) -> U's half-width along that axis. The bounds take U at the
    wind's push. Also ``hold_accel_m_s2``: what holding station in the wind takes along its axis when the
    scenario's periodic force term (``SIM_DIST_AMP``, ``periodic_force_n``) pushes the same way, k·w + a/m;
    above ``box_accel_m_s2`` (U at that push) the box cannot hold the vehicle and the error grows again.
    """
    winds = [(abs(value), name[-1]) for name, value in events if name in ("SIM_WIND_N", "SIM_WIND_E") and value]
    if not winds:
        return None
    speed, axis = max(winds)
    limits = airframe_wind_limits(airframe, axis)
    push = limits.drag_n_s_m * speed / limits.mass_kg
    hold = push + abs(periodic_force_n) / limits.mass_kg
    index = 0 if axis == "N" else 1
    box = max_horizontal_accel_m_s2

    def box_at(need_m_s2: float) -> float:
        return box(index, need_m_s2) if callable(box) else box

    box_push = box_at(push)
    return {
        "push_m_s2": push,
        "hold_accel_m_s2": hold,
        "box_accel_m_s2": box_at(hold),
        "wind_m_s": speed,
        "axis": float(index),
        "max_torque_n_m": limits.max_torque_n_m,
        "max_tilt_rate_rad_s": limits.max_tilt_rate_rad_s,
        "physics_m": wind_error_lower_bound(limits, speed).drift_m,
        "tilt_m": wind_error_lower_bound(limits, speed, max_tilt_deg=max_tilt_deg).drift_m,
        "box_m": wind_error_lower_bound(
            limits, speed, max_tilt_deg=max_tilt_deg, max_horizontal_accel_m_s2=box_push
        ).drift_m,
        "level_m": wind_error_lower_bound(
            limits, speed, max_tilt_deg=max_tilt_deg, max_horizontal_accel_m_s2=box_push, hold_altitude=True
        ).drift_m,
    }


__all__ = [
    "STEP_S",
    "WindAxisLimits",
    "WindBound",
    "airframe_wind_limits",
    "scenario_wind_bounds",
    "wind_error_lower_bound",
]
