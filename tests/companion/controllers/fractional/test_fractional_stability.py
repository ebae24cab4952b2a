"""CRB/RRB stability region (seed 001, eq. 21-29) checked against the closed loop's own roots."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from companion.controllers.fractional.pild import PAPER_TABLE2, PiLambdaD, PildGains
from companion.controllers.fractional.plant_model import SoiPlant, paper_loops, simulate_step
from companion.controllers.fractional.stability import (
    StabilityInputError,
    closed_loop_poles,
    crb,
    crossing_frequency,
    has_infinite_root_boundary,
    is_stable_by_roots,
    real_root_boundary_ki,
    t_df_upper_bound,
)
from companion.reports.plots import plot_region, plot_surface

LOOPS = ("x", "z", "roll", "pitch", "yaw")


@pytest.mark.parametrize("name", LOOPS)
def test_inside_is_stable_and_outside_is_not_on_the_roots(name: str) -> None:
    plant = paper_loops()[name]
    g = PAPER_TABLE2[name]
    curve = crb(plant, g.lam, g.t_df)
    # Table 2's own point; half-way up to the CRB at K_p = T_df/(2 theta); 20 % above the CRB there;
    # and beyond the CRB's K_p intercept T_df/theta.
    kp_mid, ki_edge = _crb_point_at_half_intercept(plant, g.lam, g.t_df)
    inside = [(g.kp, g.ki), (kp_mid, 0.5 * ki_edge)]
    outside = [(kp_mid, 1.2 * ki_edge), (1.2 * g.t_df / plant.delay_s, 1e-3 * ki_edge)]
    for kp, ki in inside:
        assert curve.contains(kp, ki)
        assert is_stable_by_roots(plant, kp, ki, g.lam, g.t_df), (kp, ki)
    for kp, ki in outside:
        assert not curve.contains(kp, ki)
        assert not is_stable_by_roots(plant, kp, ki, g.lam, g.t_df), (kp, ki)


def _crb_point_at_half_intercept(
    plant: SoiPlant, lam: float, t_df: float, fraction: float = 0.5
) -> tuple[float, float]:
    """The CRB point on its descending branch with K_p nearest fraction * T_df/theta."""
    curve = crb(plant, lam, t_df)
    top = int(np.argmax(curve.ki))
    branch = slice(top, None)
    i = int(np.argmin(np.abs(curve.kp[branch] - fraction * t_df / plant.delay_s)))
    return float(curve.kp[branch][i]), float(curve.ki[branch][i])


def test_region_and_roots_agree_over_random_points() -> None:
    rng = np.random.default_rng(7)
    print()
    for name in LOOPS:
        plant = paper_loops()[name]
        g = PAPER_TABLE2[name]
        curve = crb(plant, g.lam, g.t_df)
        n = 150
        agree = 0
        for _ in range(n):
            kp = rng.uniform(-0.1, 1.3) * curve.kp.max()
            ki = rng.uniform(1e-6, 1.3) * curve.ki.max()
            agree += curve.contains(kp, ki) == is_stable_by_roots(plant, kp, ki, g.lam, g.t_df)
        print(f"  {name}: CRB region vs Oustaloup-loop roots agree on {agree}/{n} random (Kp, Ki)")
        assert agree >= 0.97 * n


def test_crb_meets_the_characteristic_equation() -> None:
    plant = paper_loops()["x"]
    curve = crb(plant, 0.3, 1.0, points=50)
    k, th = plant.gain, plant.delay_s
    for w, kp, ki in zip(curve.omega_rad_s, curve.kp, curve.ki, strict=True):
        s = 1j * w
        p = k * (kp + ki * s**-0.3) + th * s**3 + s**2 + k * 1.0 * s
        assert abs(p) < 1e-9 * (abs(th * s**3) + abs(s**2) + abs(k * s) + 1.0)
    assert curve.kp[-1] == pytest.approx(1.0 / th) and curve.ki[-1] == 0.0
    assert crossing_frequency(plant, 1.0) == pytest.approx(math.sqrt(k / th))


def test_the_discrete_delay_loop_agrees_far_from_the_boundary() -> None:
    # A second, time-domain check on the exact-delay discrete loop the GA tunes. The CRB is drawn for the
    # lag model 1/(1 + theta s) of eq. 19; the exact delay e^{-theta s} (with the 5 ms ZOH) loses
    # stability at about half the CRB's K_p intercept (x: 12.6 vs 24.5), so the check stays at a quarter.
    plant = paper_loops()["x"]
    g = PAPER_TABLE2["x"]
    kp, ki = _crb_point_at_half_intercept(plant, g.lam, g.t_df, fraction=0.25)
    stable = simulate_step(PiLambdaD(PildGains(kp, 0.3 * ki, g.lam, g.t_df)), plant, 40.0)
    unstable = simulate_step(PiLambdaD(PildGains(kp, 2.0 * ki, g.lam, g.t_df)), plant, 40.0)
    assert not stable.diverged and abs(stable.y[-1] - 1.0) < 0.05
    assert unstable.diverged


def test_bounds_and_boundaries() -> None:
    loops = paper_loops()
    assert t_df_upper_bound(loops["z"]) == pytest.approx(1.39, abs=1e-3)  # eq. 33 T_dfz
    assert t_df_upper_bound(loops["x"]) == pytest.approx(2.004, abs=1e-3)  # eq. 33 prints 1.6989
    assert real_root_boundary_ki() == 0.0
    assert not has_infinite_root_boundary(loops["x"])
    assert has_infinite_root_boundary(SoiPlant("n", 1.0, 0.0))
    poles = closed_loop_poles(loops["x"], 3.959, 0.055, 0.12, 1.225)
    assert poles.size == 3 + 17


@pytest.mark.parametrize("kwargs", [{"lam": 0.0}, {"lam": 2.5}, {"t_df": -1.0}, {"t_df": math.nan}])
def test_bad_inputs_are_named_errors(kwargs: dict[str, float]) -> None:
    args = {"lam": 0.3, "t_df": 1.0} | kwargs
    with pytest.raises(StabilityInputError, match=next(iter(kwargs))):
        crb(paper_loops()["x"], args["lam"], args["t_df"])
    with pytest.raises(StabilityInputError, match="theta_t"):
        crb(SoiPlant("n", 1.0, 0.0), 0.3, 1.0)


def test_plots_are_written(tmp_path: Path) -> None:
    plant = paper_loops()["z"]
    g = PAPER_TABLE2["z"]
    region = plot_region(plant, g.lam, g.t_df, tmp_path / "z_region.png", {"Table 2": (g.kp, g.ki)})
    surface = plot_surface(plant, 1.39, tmp_path / "z_surface.png", points=80)
    for path in (region, surface):
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 10_000
