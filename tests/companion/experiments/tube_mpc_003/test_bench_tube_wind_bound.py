from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.experiments.tube_mpc_003.bench_tube_wind_bound import (
    WindAxisLimits,
    airframe_wind_limits,
    scenario_wind_bounds,
    wind_error_lower_bound,
)

PAPER = airframe_wind_limits("tube_mpc_sim")


def test_reads_the_airframe_torque_and_thrust() -> None:
    # configs/airframes/tube_mpc_sim.toml: 1.94 N per rotor, arm 0.5 m, X frame -> 1.37 N m at full thrust
    assert PAPER.max_torque_n_m == pytest.approx(1.373, abs=1e-3)
    assert PAPER.max_thrust_n == pytest.approx(7.766, abs=1e-3)
    assert PAPER.inertia_kg_m2 == 6.933e-3  # a north wind is fought with pitch
    assert airframe_wind_limits("tube_mpc_sim", "E").inertia_kg_m2 == 5.243e-3
    with pytest.raises(ValueError, match="axis"):
        airframe_wind_limits("tube_mpc_sim", "D")


def test_bound_falls_with_torque_and_is_converged_in_the_step() -> None:
    drifts = [
        wind_error_lower_bound(dataclasses.replace(PAPER, max_torque_n_m=tau), 3.5).drift_m for tau in (0.5, 1.37, 5.0)
    ]
    assert drifts[0] > drifts[1] > drifts[2] > 0.0
    fine = wind_error_lower_bound(PAPER, 3.5, step_s=1e-5).drift_m
    assert wind_error_lower_bound(PAPER, 3.5).drift_m == pytest.approx(fine, abs=1e-4)
    # the box (a per-axis acceleration cap) and the tilt limit can only make it larger
    boxed = wind_error_lower_bound(PAPER, 3.5, max_tilt_deg=55.0, max_horizontal_accel_m_s2=7.38).drift_m
    assert boxed > wind_error_lower_bound(PAPER, 3.5, max_tilt_deg=55.0).drift_m >= fine - 1e-9
    # holding altitude (a_h = g tan θ, not full thrust at a small tilt) is the tightest: 0.23 m in the 9.9 m/s² box
    level = wind_error_lower_bound(PAPER, 3.5, max_tilt_deg=55.0, max_horizontal_accel_m_s2=9.9, hold_altitude=True)
    assert level.drift_m > wind_error_lower_bound(PAPER, 3.5, max_tilt_deg=55.0, max_horizontal_accel_m_s2=9.9).drift_m
    assert level.drift_m == pytest.approx(0.230, abs=0.005)


def test_thrust_that_cannot_hold_the_wind_gives_an_infinite_bound() -> None:
    weak = dataclasses.replace(PAPER, max_thrust_n=0.5)  # 1.6 m/s^2 of horizontal thrust against 6.6 of wind
    assert math.isinf(wind_error_lower_bound(weak, 3.5).drift_m)
    with pytest.raises(ValueError, match="wind"):
        wind_error_lower_bound(PAPER, 0.0)


def simulate_drift(limits: WindAxisLimits, wind_m_s: float, torque_fractions: list[float], dt: float = 1e-4) -> float:
    """Largest drift over 1.5 s of an arbitrary torque history (piecewise constant, |tau| <= tau_max)."""
    k = limits.drag_n_s_m / limits.mass_kg
    theta = omega = v = x = 0.0
    worst = 0.0
    steps = int(1.5 / dt)
    for i in range(steps):
        tau = limits.max_torque_n_m * torque_fractions[i * len(torque_fractions) // steps]
        omega += dt * (tau - limits.rotational_drag_n_m_s_rad * omega) / limits.inertia_kg_m2
        theta = min(max(theta + omega * dt, 0.0), math.pi / 2)
        a = k * wind_m_s - k * v - limits.max_thrust_n / limits.mass_kg * math.sin(theta)
        v += a * dt
        x += v * dt
        worst = max(worst, x)
    return worst


@settings(max_examples=15, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=12))
def test_no_torque_history_drifts_less_than_the_bound(fractions: list[float]) -> None:
    """The comparison argument of the module docstring, checked by brute force."""
    bound = wind_error_lower_bound(PAPER, 3.5).drift_m
    assert simulate_drift(PAPER, 3.5, fractions) >= bound - 2e-4


def test_scenario_bounds_pick_the_strongest_wind_event() -> None:
    bounds = scenario_wind_bounds("tube_mpc_sim", [("SIM_WIND_N", 3.5), ("SIM_WIND_N", 0.0)], 55.0, 7.38)
    assert bounds is not None
    assert bounds["wind_m_s"] == 3.5 and bounds["axis"] == 0.0
    assert bounds["box_m"] > bounds["tilt_m"] >= bounds["physics_m"] > 0.05  # issue 4's 0.05 m is below all three
    assert bounds["level_m"] > bounds["box_m"]
    assert np.isclose(bounds["max_tilt_rate_rad_s"], PAPER.max_torque_n_m / 0.602)
    assert scenario_wind_bounds("tube_mpc_sim", [("SIM_MOT_FAIL", 1.0)], 55.0, 7.38) is None
    # Holding station: the drag k w (6.63 m/s^2) plus the paper's 0.5 N periodic term on 0.318 kg (1.57 m/s^2)
    held = scenario_wind_bounds("tube_mpc_sim", [("SIM_WIND_N", 3.5)], 55.0, 7.38, periodic_force_n=0.5)
    assert held is not None
    assert held["hold_accel_m_s2"] == pytest.approx(0.602 * 3.5 / 0.318 + 0.5 / 0.318, rel=1e-9)
    assert held["hold_accel_m_s2"] > held["box_accel_m_s2"] == 7.38
