from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.references import (
    TRAJECTORIES,
    Circle,
    FigureEight,
    Helix,
    Hover,
    PiLambdaDHelix,
    PiLambdaDSquare,
    TimeShifted,
    TrajectoryConfigError,
    TrajectoryPoint,
    TubeMpcPaperTrajectory,
    Waypoints,
    from_config,
    sample_preview,
)

SMOOTH = {
    "hover": Hover(origin_ned_m=(1.0, 2.0, -3.0), yaw_rad=0.3),
    "waypoints": Waypoints(points_ned_m=((0, 0, 0), (2, 1, -1), (2, -1, -1.5)), yaws_rad=(0, 1, -0.5), dwell_s=0.5),
    "circle": Circle(radius_m=1.5, angular_speed_rad_s=0.8, ramp_s=2.0),
    "helix": Helix(radius_m=1.0, climb_rate_m_s=0.2, ramp_s=1.0),
    "figure_eight": FigureEight(ramp_s=2.0),
    "tube_mpc_paper": TubeMpcPaperTrajectory(origin_ned_m=(0.5, -0.5, -1.0)),
    "pilambdad_square": PiLambdaDSquare(),
    "pilambdad_helix": PiLambdaDHelix(),
}
STEPPED = {"setpoint_steps"}  # seed 001's setpoint steps jump by design (companion/references/steps.py)


def test_registry_names_build_with_defaults() -> None:
    assert set(TRAJECTORIES) == set(SMOOTH) | STEPPED
    for name in TRAJECTORIES:
        traj = from_config({"name": name})
        assert traj.duration_s >= 0.0
        pt = traj.sample(0.5 * traj.duration_s)
        assert isinstance(pt, TrajectoryPoint)
        assert all(math.isfinite(c) for c in (*pt.position_ned_m, *pt.velocity_ned_m_s, *pt.acceleration_ned_m_s2))


def test_config_errors_name_the_problem() -> None:
    with pytest.raises(TrajectoryConfigError, match="'spiral'"):
        from_config({"name": "spiral"})
    with pytest.raises(TrajectoryConfigError, match="'radius'"):
        from_config({"name": "circle", "radius": 2.0})
    with pytest.raises(TrajectoryConfigError, match="origin_ned_m"):
        from_config({"name": "hover", "origin_ned_m": [1.0, 2.0]})
    with pytest.raises(TrajectoryConfigError, match="radius_m"):
        from_config({"name": "circle", "radius_m": -1.0})
    with pytest.raises(TrajectoryConfigError, match="name"):
        from_config({"radius_m": 1.0})
    nested = from_config({"name": "circle", "params": {"radius_m": 2.0}})
    assert nested.sample(0.0).position_ned_m == pytest.approx((2.0, 0.0, 0.0))


@pytest.mark.parametrize("name", sorted(SMOOTH))
def test_derivatives_match_finite_differences(name: str) -> None:
    # Central differences with h = 1e-4 s: O(h²) for smooth parts, O(h · jerk jump) at blend edges.
    traj = SMOOTH[name]
    h = 1e-4
    t = np.linspace(-1.0, traj.duration_s + 1.0, 3001)
    _p, v, a, _ = traj.evaluate(t)
    p_plus, v_plus, _, _ = traj.evaluate(t + h)
    p_minus, v_minus, _, _ = traj.evaluate(t - h)
    np.testing.assert_allclose((p_plus - p_minus) / (2 * h), v, atol=1e-5)
    np.testing.assert_allclose((v_plus - v_minus) / (2 * h), a, atol=2e-3)


@pytest.mark.parametrize("name", sorted(SMOOTH))
def test_position_is_continuous(name: str) -> None:
    traj = SMOOTH[name]
    t = np.linspace(-1.0, traj.duration_s + 1.0, 20001)
    p, v, _, _ = traj.evaluate(t)
    dt = t[1] - t[0]
    vmax = np.abs(v).max() + 1e-9
    assert np.abs(np.diff(p, axis=0)).max() <= 1.01 * vmax * dt + 1e-12


@settings(max_examples=60, deadline=None)
@given(st.floats(-5.0, 80.0), st.integers(1, 30), st.floats(0.005, 0.1))
def test_preview_equals_point_samples(t0: float, n: int, dt: float) -> None:
    traj = SMOOTH["tube_mpc_paper"]
    p, v, a = sample_preview(traj, t0, dt, n)
    assert p.shape == v.shape == a.shape == (n, 3)
    for k in (0, n // 2, n - 1):
        pt = traj.sample(t0 + k * dt)
        np.testing.assert_allclose(p[k], pt.position_ned_m, atol=1e-12)
        np.testing.assert_allclose(v[k], pt.velocity_ned_m_s, atol=1e-12)
        np.testing.assert_allclose(a[k], pt.acceleration_ned_m_s2, atol=1e-12)


def test_tube_mpc_paper_matches_the_paper_away_from_the_transitions() -> None:
    origin = np.array([0.5, -0.5, -1.0])
    traj = TubeMpcPaperTrajectory(origin_ned_m=(0.5, -0.5, -1.0), blend_s=1.5)

    def at(t: float) -> np.ndarray:
        return np.array(traj.sample(t).position_ned_m) - origin

    np.testing.assert_allclose(at(0.0), (0, 0, 0), atol=1e-12)
    np.testing.assert_allclose(at(5.0), (0, 0, -0.5), atol=1e-12)  # 0.5 m up = -0.5 m down
    np.testing.assert_allclose(at(8.0)[1:], (0, -0.5), atol=1e-12)  # point-to-point along north
    for t in np.linspace(10.75, 49.25, 30):
        tau = t - 10.0
        paper = (2 * math.cos(0.1 * math.pi * tau), 2 * math.sin(0.2 * math.pi * tau), -(0.5 + 0.05 * tau))
        np.testing.assert_allclose(at(t), paper, atol=1e-12)
    pt = traj.sample(55.0)
    assert math.hypot(*pt.velocity_ned_m_s) == pytest.approx(0.2, abs=1e-12)  # "linear motion at 0.2 m/s"
    np.testing.assert_allclose(at(65.0), (0, 0, -2.5), atol=1e-12)
    assert traj.duration_s == 70.0
    # inside the 1.5 s transitions the C² reference stays close to the paper's definition
    exact = TubeMpcPaperTrajectory(blend_s=0.0)
    t = np.linspace(0.0, 70.0, 7001)
    deviation = np.linalg.norm(traj.evaluate(t)[0] - origin - exact.evaluate(t)[0], axis=1)
    assert deviation.max() < 0.2
    assert np.linalg.norm(traj.evaluate(t)[2], axis=1).max() < 1.5  # m/s², the jumps' price


def test_tube_mpc_paper_without_blend_is_the_exact_piecewise_definition() -> None:
    traj = TubeMpcPaperTrajectory(blend_s=0.0)
    after = traj.sample(10.0 + 1e-9)
    assert after.velocity_ned_m_s[1] == pytest.approx(2 * 0.2 * math.pi, rel=1e-6)  # the paper's jump at 10 s
    assert traj.sample(10.0 - 1e-3).velocity_ned_m_s[1] == 0.0


def test_pilambdad_square_waypoints_limits_and_yaw() -> None:
    traj = PiLambdaDSquare(max_speed_m_s=1.0, max_accel_m_s2=1.0)
    expected = {4.9: (0, 0, -1), 9.9: (1, 0, -1), 14.9: (1, 1, -1), 19.9: (0, 1, -1), 24.9: (0, 0, -1)}
    for t, p in expected.items():
        np.testing.assert_allclose(traj.sample(t).position_ned_m, p, atol=1e-12)
    t = np.linspace(0.0, 30.0, 6001)
    _, v, a, yaw = traj.evaluate(t)
    assert np.linalg.norm(v, axis=1).max() <= 1.0 + 1e-9
    assert np.abs(a).max() <= 1.0 + 1e-9
    assert yaw[t < 25.0].max() == 0.0
    assert traj.sample(30.0).yaw_rad == pytest.approx(math.pi / 2)


def test_pilambdad_helix_is_equation_39() -> None:
    traj = PiLambdaDHelix()
    w = 3 * math.pi / 20
    for t in (0.0, 3.3, 17.0, 35.0):
        x, y, z_up = math.sin(w * t), math.cos(w * t), -t / 40 + 1.25
        np.testing.assert_allclose(traj.sample(t).position_ned_m, (x, y, -z_up), atol=1e-12)
    assert traj.duration_s == 35.0


def test_waypoints_respect_speed_and_acceleration_limits() -> None:
    traj = Waypoints(points_ned_m=((0, 0, 0), (3, 0, 0), (3, 4, -2)), max_speed_m_s=1.5, max_accel_m_s2=0.8)
    t = np.linspace(-1.0, traj.duration_s + 1.0, 8001)
    p, v, a, _ = traj.evaluate(t)
    assert np.linalg.norm(v, axis=1).max() <= 1.5 + 1e-9
    assert np.linalg.norm(a, axis=1).max() <= 0.8 + 1e-9
    np.testing.assert_allclose(p[-1], (3, 4, -2), atol=1e-12)
    np.testing.assert_allclose(v[-1], 0.0, atol=1e-12)


def test_circle_starts_from_rest_with_a_ramp_and_has_the_radius() -> None:
    traj = Circle(radius_m=2.0, angular_speed_rad_s=0.5, origin_ned_m=(1.0, 1.0, -2.0), ramp_s=4.0)
    start = traj.sample(0.0)
    assert start.velocity_ned_m_s == pytest.approx((0.0, 0.0, 0.0))
    assert start.position_ned_m == pytest.approx((3.0, 1.0, -2.0))
    t = np.linspace(0.0, 30.0, 301)
    p, v, _, _ = traj.evaluate(t)
    np.testing.assert_allclose(np.hypot(p[:, 0] - 1.0, p[:, 1] - 1.0), 2.0, atol=1e-12)
    assert np.linalg.norm(v[t > 4.0], axis=1) == pytest.approx(1.0)  # ω R once ramped up


def test_time_shift_and_plain_protocol_objects() -> None:
    class Line:
        duration_s = 1.0

        def sample(self, t_s: float) -> TrajectoryPoint:
            return TrajectoryPoint((t_s, 0.0, 0.0), (1.0, 0.0, 0.0))

    p, v, _ = sample_preview(TimeShifted(Line(), start_time_s=10.0), 12.0, 0.5, 3)
    np.testing.assert_allclose(p[:, 0], [2.0, 2.5, 3.0])
    np.testing.assert_allclose(v[:, 0], 1.0)
