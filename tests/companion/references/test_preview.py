from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.references import (
    Circle,
    FigureEight,
    Helix,
    Hover,
    PiLambdaDHelix,
    PiLambdaDSquare,
    PreviewGrid,
    TimeShifted,
    Trajectory,
    TrajectoryPoint,
    TubeMpcPaperTrajectory,
    Waypoints,
    evaluate_preview,
    evaluate_stack,
    preview_pieces,
)

DT = 0.02
GRID_OFFSETS = DT * np.arange(21)
TRAJECTORIES: dict[str, Trajectory] = {
    "hover": Hover(origin_ned_m=(1.0, 2.0, -3.0), yaw_rad=0.3),
    "waypoints": Waypoints(points_ned_m=((0, 0, 0), (2, 1, -1), (2, -1, -1.5)), yaws_rad=(0, 1, -0.5), dwell_s=0.5),
    "circle_ramped": Circle(radius_m=1.5, angular_speed_rad_s=0.8, ramp_s=2.0),
    "helix": Helix(radius_m=1.0, climb_rate_m_s=0.2),
    "figure_eight": FigureEight(),
    "tube_mpc_paper": TubeMpcPaperTrajectory(origin_ned_m=(0.5, -0.5, -1.0)),
    "pilambdad_square": PiLambdaDSquare(),
    "pilambdad_helix": PiLambdaDHelix(),
    "time_shifted": TimeShifted(TubeMpcPaperTrajectory(), 2.0),
}
# every tick of 0..75 s (all junction crossings and move ends) and a few before the start
TIMES = np.concatenate([np.arange(-0.5, 75.0, DT), [9.2499999, 9.25, 4.6, 5.0]])


def stack_of(pieces: tuple, n: int) -> np.ndarray:
    out = np.full(12 * n, np.nan)
    for p in pieces:
        out[12 * p.a : 12 * p.b] = p.table @ p.coords
    return out.reshape(n, 3, 4)


@pytest.mark.parametrize("name", sorted(TRAJECTORIES))
def test_preview_pieces_and_evaluate_preview_are_the_stack(name: str) -> None:
    traj = TRAJECTORIES[name]
    grid = PreviewGrid(GRID_OFFSETS)
    out = np.empty((21, 3, 4))
    linear = 0
    for t0 in TIMES:
        expected = evaluate_stack(traj, t0 + grid.offsets_s)
        # same doubles up to the rounding of angle addition and binomial expansion: 1e-12 m
        np.testing.assert_allclose(evaluate_preview(traj, t0, grid, out), expected, rtol=0, atol=1e-12)
        pieces = preview_pieces(traj, t0, grid)
        if pieces is not None:
            linear += 1
            assert pieces[0].a == 0 and pieces[-1].b == grid.n
            assert all(p.b == q.a for p, q in itertools.pairwise(pieces))
            np.testing.assert_allclose(stack_of(pieces, grid.n), expected, rtol=0, atol=1e-12)
    # only a ramp (σ not linear in t) has no linear form
    assert linear == len(TIMES) or name == "circle_ramped"


def test_pieces_are_reused_and_write_right_aligned_coordinates() -> None:
    buffer = np.zeros(40)
    grid = PreviewGrid(GRID_OFFSETS, buffer)
    traj = TubeMpcPaperTrajectory()
    first = preview_pieces(traj, 20.0, grid)
    second = preview_pieces(traj, 20.02, grid)
    assert first is not None and second is not None
    assert first[0] is second[0]  # one cached piece: consumers may key caches on it
    assert np.shares_memory(second[0].coords, buffer)
    k = second[0].coords.shape[0]
    np.testing.assert_array_equal(buffer[40 - k :], second[0].coords)
    crossing = preview_pieces(traj, 9.0, grid)  # 9.0..9.4 s crosses the 9.25 s junction
    assert crossing is not None and len(crossing) == 2
    k_last = crossing[1].coords.shape[0]
    # the piece after the junction keeps the slot a one-segment preview has
    np.testing.assert_array_equal(buffer[40 - k_last :], crossing[1].coords)


def test_a_plain_protocol_trajectory_has_a_preview_but_no_pieces() -> None:
    class Plain:
        duration_s = 1.0

        def sample(self, t_s: float) -> TrajectoryPoint:
            return TrajectoryPoint((t_s, 2.0 * t_s, -1.0), (1.0, 2.0, 0.0), (0.0, 0.0, 0.0), 0.1)

    grid = PreviewGrid(GRID_OFFSETS)
    assert preview_pieces(Plain(), 0.5, grid) is None
    stack = evaluate_preview(Plain(), 0.5, grid)
    np.testing.assert_allclose(stack[:, 0, 0], 0.5 + GRID_OFFSETS, atol=1e-15)


@settings(max_examples=50, deadline=None)
@given(st.floats(-1.0, 75.0), st.integers(1, 30), st.floats(0.005, 0.1))
def test_any_grid_gives_the_stack(t0: float, n: int, dt: float) -> None:
    grid = PreviewGrid(dt * np.arange(n))
    for traj in (TRAJECTORIES["tube_mpc_paper"], TRAJECTORIES["waypoints"]):
        expected = evaluate_stack(traj, t0 + grid.offsets_s)
        np.testing.assert_allclose(evaluate_preview(traj, t0, grid), expected, rtol=0, atol=1e-11)
        pieces = preview_pieces(traj, t0, grid)
        if pieces is not None:
            np.testing.assert_allclose(stack_of(pieces, n), expected, rtol=0, atol=1e-11)


def test_grid_and_output_errors_name_the_problem() -> None:
    with pytest.raises(ValueError, match="non-decreasing"):
        PreviewGrid([0.0, 0.2, 0.1])
    with pytest.raises(ValueError, match="coords_buffer"):
        PreviewGrid(GRID_OFFSETS, np.zeros(10, dtype=np.float32))
    with pytest.raises(ValueError, match="C-contiguous"):
        evaluate_preview(TubeMpcPaperTrajectory(), 1.0, PreviewGrid(GRID_OFFSETS), np.empty((21, 3, 5)))
