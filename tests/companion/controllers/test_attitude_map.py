from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shipped_configs import attitude_limits, motion_limits

from companion.controllers.attitude_map import (
    acceleration_bounds,
    acceleration_to_attitude,
    disturbance_rectangle,
)
from companion.physics import GRAVITY_M_S2 as G
from mavlink_bridge.frames import quat_rotate, quat_to_euler, yaw_of

LIMITS = attitude_limits(max_tilt_deg=35.0, thrust_min=0.12, thrust_max=1.0)
HOVER = 0.45


def thrust_direction(q: tuple[float, float, float, float]) -> np.ndarray:
    """Body −z in NED: the direction the rotors push."""
    return np.array(quat_rotate(q, (0.0, 0.0, -1.0)))


def test_hover_is_level_at_hover_thrust() -> None:
    cmd = acceleration_to_attitude((0.0, 0.0, 0.0), 0.0, HOVER, LIMITS)
    assert cmd.setpoint.attitude_wxyz == pytest.approx((1.0, 0.0, 0.0, 0.0), abs=1e-12)
    assert cmd.setpoint.thrust_normalized == pytest.approx(HOVER)
    assert cmd.tilt_rad == pytest.approx(0.0, abs=1e-12)
    assert not cmd.saturated


@pytest.mark.parametrize("yaw", [-3.0, -1.2, 0.0, 0.7, 2.5])
def test_yaw_is_respected(yaw: float) -> None:
    q = acceleration_to_attitude((0.0, 0.0, 0.0), yaw, HOVER, LIMITS).setpoint.attitude_wxyz
    assert yaw_of(q) == pytest.approx(yaw, abs=1e-12)
    roll, pitch, _ = quat_to_euler(q)
    assert roll == pytest.approx(0.0, abs=1e-12) and pitch == pytest.approx(0.0, abs=1e-12)


def test_north_acceleration_pitches_nose_down() -> None:
    a = 2.0
    cmd = acceleration_to_attitude((a, 0.0, 0.0), 0.0, HOVER, LIMITS)
    roll, pitch, yaw = quat_to_euler(cmd.setpoint.attitude_wxyz)
    assert pitch == pytest.approx(-math.atan2(a, G), abs=1e-12)  # NED/FRD: nose down is negative pitch
    assert roll == pytest.approx(0.0, abs=1e-12) and yaw == pytest.approx(0.0, abs=1e-12)
    assert cmd.setpoint.thrust_normalized == pytest.approx(math.hypot(a, G) / G * HOVER, rel=1e-12)
    np.testing.assert_allclose(cmd.acceleration_ned_m_s2, (a, 0.0, 0.0), atol=1e-12)


def test_east_acceleration_rolls_right() -> None:
    roll, pitch, _ = quat_to_euler(acceleration_to_attitude((0.0, 1.5, 0.0), 0.0, HOVER, LIMITS).setpoint.attitude_wxyz)
    assert roll == pytest.approx(math.atan2(1.5, G), abs=1e-12)
    assert pitch == pytest.approx(0.0, abs=1e-12)


def test_thrust_points_up_along_body_minus_z() -> None:
    accel = (1.0, -2.0, -1.5)  # north, west, climbing
    cmd = acceleration_to_attitude(accel, 0.4, HOVER, LIMITS)
    f = np.array(accel) - np.array([0.0, 0.0, G])  # specific thrust, gravity down in NED
    np.testing.assert_allclose(thrust_direction(cmd.setpoint.attitude_wxyz), f / np.linalg.norm(f), atol=1e-12)
    assert thrust_direction(cmd.setpoint.attitude_wxyz)[2] < 0.0  # up is −down
    assert cmd.setpoint.thrust_normalized == pytest.approx(np.linalg.norm(f) / G * HOVER, rel=1e-12)
    assert yaw_of(cmd.setpoint.attitude_wxyz) == pytest.approx(0.4, abs=1e-12)


def test_climb_increases_thrust_level() -> None:
    cmd = acceleration_to_attitude((0.0, 0.0, -2.0), 0.0, HOVER, LIMITS)
    assert cmd.setpoint.thrust_normalized == pytest.approx((G + 2.0) / G * HOVER)
    assert cmd.tilt_rad == pytest.approx(0.0, abs=1e-12)


def test_tilt_limit_shrinks_only_the_horizontal_part() -> None:
    cmd = acceleration_to_attitude((30.0, 0.0, 0.0), 0.0, HOVER, LIMITS)
    assert cmd.tilt_rad == pytest.approx(math.radians(35.0), abs=1e-12)
    assert cmd.saturated
    an, _ae, ad = cmd.acceleration_ned_m_s2
    assert ad == pytest.approx(0.0, abs=1e-12)  # altitude priority: vertical kept
    assert an == pytest.approx(G * math.tan(math.radians(35.0)), rel=1e-12)
    assert cmd.setpoint.thrust_normalized == pytest.approx(HOVER / math.cos(math.radians(35.0)), rel=1e-12)


def test_thrust_is_clipped_to_the_limits() -> None:
    down = acceleration_to_attitude((0.0, 0.0, 30.0), 0.0, HOVER, LIMITS)  # "fall faster than g"
    assert down.setpoint.thrust_normalized == pytest.approx(LIMITS.thrust_min)
    assert thrust_direction(down.setpoint.attitude_wxyz)[2] < 0.0  # still pushing up, never inverted
    up = acceleration_to_attitude((0.0, 0.0, -50.0), 0.0, HOVER, LIMITS)
    assert up.setpoint.thrust_normalized == pytest.approx(LIMITS.thrust_max)
    full = acceleration_to_attitude((5.0, 0.0, -50.0), 0.0, HOVER, LIMITS)
    assert full.setpoint.thrust_normalized == pytest.approx(LIMITS.thrust_max)
    assert full.tilt_rad == pytest.approx(0.0, abs=1e-12)  # no thrust left for the horizontal part


@pytest.mark.parametrize(
    ("accel", "yaw", "hover"),
    [
        ((math.nan, 0.0, 0.0), 0.3, HOVER),
        ((0.0, math.inf, 0.0), 0.3, HOVER),
        ((0.0, 0.0, 0.0), math.nan, HOVER),
        ((1.0, 0.0, 0.0), 0.0, math.nan),
    ],
)
def test_non_finite_input_gives_a_valid_level_setpoint(
    accel: tuple[float, float, float], yaw: float, hover: float
) -> None:
    cmd = acceleration_to_attitude(accel, yaw, hover, LIMITS)
    q = cmd.setpoint.attitude_wxyz
    assert math.isclose(sum(c * c for c in q), 1.0, rel_tol=1e-12)
    assert 0.0 <= cmd.setpoint.thrust_normalized <= 1.0
    if not math.isfinite(hover):
        assert cmd.setpoint.thrust_normalized > 0.0  # PX4's default hover thrust
    else:
        assert cmd.tilt_rad == 0.0 and cmd.setpoint.thrust_normalized == pytest.approx(hover)


finite = st.floats(-60.0, 60.0, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(finite, finite, finite, st.floats(-math.pi, math.pi), st.floats(0.1, 0.9), st.floats(5.0, 60.0))
def test_output_is_always_valid_and_within_limits(
    an: float, ae: float, ad: float, yaw: float, hover: float, tilt_deg: float
) -> None:
    limits = attitude_limits(max_tilt_deg=tilt_deg)
    cmd = acceleration_to_attitude((an, ae, ad), yaw, hover, limits)
    q = cmd.setpoint.attitude_wxyz
    assert math.isclose(sum(c * c for c in q), 1.0, rel_tol=1e-9)
    assert limits.thrust_min - 1e-12 <= cmd.setpoint.thrust_normalized <= limits.thrust_max + 1e-12
    assert cmd.tilt_rad <= math.radians(tilt_deg) + 1e-9
    # the achieved acceleration is what the attitude and thrust produce
    f = thrust_direction(q) * cmd.setpoint.thrust_normalized / hover * G
    np.testing.assert_allclose(f + np.array([0.0, 0.0, G]), cmd.acceleration_ned_m_s2, atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(st.floats(0.15, 0.8), st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_acceleration_box_is_realisable_without_saturation(hover: float, sn: float, se: float, sd: float) -> None:
    lo, hi = acceleration_bounds(hover, LIMITS, motion_limits())
    a = tuple(lo[i] + s * (hi[i] - lo[i]) for i, s in enumerate((sn, se, sd)))
    cmd = acceleration_to_attitude(a, 0.0, hover, LIMITS)
    np.testing.assert_allclose(cmd.acceleration_ned_m_s2, a, atol=1e-9)


def test_acceleration_bounds_follow_tilt_and_thrust() -> None:
    lo, hi = acceleration_bounds(0.5, LIMITS)
    down = G * (1.0 - 0.12 / 0.5)  # minimum thrust
    assert hi[0] == pytest.approx((G - down) * math.tan(math.radians(35.0)) / math.sqrt(2.0))
    assert lo[2] == pytest.approx(-(G * 2.0 * math.cos(math.radians(35.0)) - G))  # full thrust, full tilt
    assert hi[2] == pytest.approx(down)
    capped_lo, capped_hi = acceleration_bounds(0.5, LIMITS, motion_limits(max_accel_horizontal_m_s2=1.0))
    assert capped_hi[0] == 1.0 and capped_lo[1] == -1.0


@settings(max_examples=300, deadline=None)
@given(st.floats(0.1, 20.0), st.floats(0.0, 30.0), st.floats(0.0, 30.0))
def test_disturbance_rectangle_is_inscribed_with_equal_margins(radius: float, need_n: float, need_e: float) -> None:
    h_n, h_e = disturbance_rectangle(radius, need_n, need_e)
    assert h_n**2 + h_e**2 == pytest.approx(radius**2, rel=1e-9)  # a corner on the circle: inscribed, no waste
    if need_n**2 + need_e**2 <= radius**2 * (1.0 - 1e-9):  # the cone can hold the push: equal room beyond it
        assert h_n - need_n == pytest.approx(h_e - need_e, abs=1e-9 * radius)
        assert h_n >= need_n - 1e-12 and h_e >= need_e - 1e-12
        square = radius / math.sqrt(2.0)  # no other rectangle leaves more room on its tighter axis
        assert min(h_n - need_n, h_e - need_e) >= min(square - need_n, square - need_e) - 1e-9 * radius
    elif need_n**2 + need_e**2 > radius**2 * (1.0 + 1e-9):  # it cannot: the rectangle points along the push
        assert h_n * need_e == pytest.approx(h_e * need_n, abs=1e-9 * radius * radius)


def test_disturbance_box_makes_room_along_the_push_and_stays_realisable() -> None:
    limits = attitude_limits(max_tilt_deg=55.0, horizontal_box="disturbance")
    motion = motion_limits(max_accel_horizontal_m_s2=10.5, max_accel_down_m_s2=2.5)
    square_lo, square_hi = acceleration_bounds(0.4, attitude_limits(max_tilt_deg=55.0), motion, (8.2, 0.0, 0.0))
    assert square_hi[0] == pytest.approx((G - 2.5) * math.tan(math.radians(55.0)) / math.sqrt(2.0))  # 7.4: ŵ ignored
    assert acceleration_bounds(0.4, limits, motion) == (square_lo, square_hi)  # no estimate: the square
    assert acceleration_bounds(0.4, limits, motion, (0.0, 0.0, 3.0)) == (square_lo, square_hi)  # vertical: no effect
    lo, hi = acceleration_bounds(0.4, limits, motion, (8.2, -0.3, 1.0))  # seed 003's wind + its periodic term
    assert hi[0] > 10.0 > 8.2 + 1.5 and hi[1] > 0.3 + 1.5  # room for the tube's K S (1.5 m/s^2) on both axes
    assert lo[2:] == square_lo[2:] and hi[2:] == square_hi[2:]
    for corner in ((lo[0], lo[1], hi[2]), (hi[0], lo[1], hi[2]), (lo[0], hi[1], hi[2])):  # weakest thrust
        cmd = acceleration_to_attitude(corner, 0.0, 0.4, limits)
        np.testing.assert_allclose(cmd.acceleration_ned_m_s2, corner, atol=1e-9)
    with pytest.raises(ValueError, match="horizontal_box"):
        attitude_limits(horizontal_box="circle")
