"""Quaternion helpers against SciPy (scalar_first=True) and the ENU/FLU <-> NED/FRD conversions.

Regression cases: mavros#1586 / RVD#514 (attitude converted by re-ordering instead of R' = T R T')
and mavros#792 (x = 0.1 in ENU must go east). Tolerances: 1e-9 for double-precision algebra.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from mavlink_bridge.frames import (
    attitude_enu_flu_to_ned_frd,
    attitude_ned_frd_to_enu_flu,
    enu_to_ned,
    euler_to_quat,
    flu_to_frd,
    frd_to_flu,
    ned_to_enu,
    quat_conjugate,
    quat_multiply,
    quat_normalize,
    quat_rotate,
    quat_to_euler,
    rotation_matrix,
    yaw_of,
)
from mavlink_bridge.types import IDENTITY_WXYZ, Quat, Vec3

TOL = 1e-9

_component = st.floats(-1.0, 1.0, allow_nan=False)


@st.composite
def unit_quats(draw: st.DrawFn) -> Quat:
    q = (draw(_component), draw(_component), draw(_component), draw(_component))
    n = math.sqrt(sum(c * c for c in q))
    if n < 0.1:
        return IDENTITY_WXYZ
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


vectors = st.tuples(*(st.floats(-100.0, 100.0, allow_nan=False),) * 3)
angles = st.floats(-math.pi + 1e-6, math.pi - 1e-6)
# Away from gimbal lock so ZYX Euler angles are unique.
pitches = st.floats(-math.pi / 2 + 1e-3, math.pi / 2 - 1e-3)


def scipy_of(q: Quat) -> Rotation:
    return Rotation.from_quat(np.asarray(q), scalar_first=True)


def same_rotation(a: tuple[float, ...], b: tuple[float, ...], tol: float = TOL) -> bool:
    """q and -q are the same rotation."""
    dot = abs(sum(x * y for x, y in zip(a, b, strict=True)))
    return abs(dot - 1.0) < tol


@given(unit_quats(), vectors)
def test_quat_rotate_equals_rotation_matrix_and_scipy(q: Quat, v: Vec3) -> None:
    expected = rotation_matrix(q) @ np.asarray(v)
    np.testing.assert_allclose(quat_rotate(q, v), expected, atol=1e-9 * (1 + float(np.linalg.norm(v))))
    np.testing.assert_allclose(scipy_of(q).apply(v), expected, atol=1e-9 * (1 + float(np.linalg.norm(v))))


@given(unit_quats(), unit_quats())
def test_quat_multiply_composes_like_scipy(a: Quat, b: Quat) -> None:
    # a * b applies b first, then a: R(a*b) = R(a) R(b).
    ab = quat_multiply(a, b)
    np.testing.assert_allclose(rotation_matrix(ab), rotation_matrix(a) @ rotation_matrix(b), atol=TOL)
    assert same_rotation(ab, tuple(float(c) for c in (scipy_of(a) * scipy_of(b)).as_quat(scalar_first=True)))


@given(unit_quats())
def test_conjugate_is_inverse(q: Quat) -> None:
    assert same_rotation(quat_multiply(q, quat_conjugate(q)), IDENTITY_WXYZ)
    np.testing.assert_allclose(rotation_matrix(quat_conjugate(q)), rotation_matrix(q).T, atol=TOL)


@given(unit_quats(), st.floats(0.01, 100.0))
def test_normalize_restores_unit_norm(q: Quat, scale: float) -> None:
    n = quat_normalize(tuple(c * scale for c in q))  # type: ignore[arg-type]
    assert math.isclose(math.sqrt(sum(c * c for c in n)), 1.0, abs_tol=1e-12)
    assert same_rotation(n, q)


@pytest.mark.parametrize(
    "q", [(0.0, 0.0, 0.0, 0.0), (math.nan, 0.0, 0.0, 1.0), (math.inf, 0.0, 0.0, 0.0), (1e-12, 0.0, 0.0, 0.0)]
)
def test_normalize_rejects_degenerate(q: Quat) -> None:
    with pytest.raises(ValueError, match="cannot be normalised"):
        quat_normalize(q)


@given(angles, pitches, angles)
def test_euler_to_quat_matches_scipy_zyx(roll: float, pitch: float, yaw: float) -> None:
    expected = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_quat(scalar_first=True)
    assert same_rotation(euler_to_quat(roll, pitch, yaw), tuple(float(c) for c in expected))


@given(angles, pitches, angles)
def test_euler_round_trip(roll: float, pitch: float, yaw: float) -> None:
    r, p, y = quat_to_euler(euler_to_quat(roll, pitch, yaw))
    assert math.isclose(p, pitch, abs_tol=1e-6)
    # Near +-pi the angle may come back wrapped; compare on the circle.
    for got, want in ((r, roll), (y, yaw)):
        assert abs(math.remainder(got - want, 2 * math.pi)) < 1e-6


@given(unit_quats())
def test_quat_to_euler_matches_scipy(q: Quat) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # SciPy warns at gimbal lock
        yaw, pitch, roll = scipy_of(q).as_euler("ZYX")
    assume(abs(abs(pitch) - math.pi / 2) > 1e-3)  # gimbal lock: roll/yaw not unique
    got = quat_to_euler(q)
    for g, w in zip(got, (roll, pitch, yaw), strict=True):
        assert abs(math.remainder(g - w, 2 * math.pi)) < 1e-6
    assert abs(math.remainder(yaw_of(q) - yaw, 2 * math.pi)) < 1e-6


def test_rotation_matrix_of_yaw_90_maps_forward_to_east() -> None:
    q = euler_to_quat(0.0, 0.0, math.pi / 2)
    np.testing.assert_allclose(rotation_matrix(q) @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=TOL)
    np.testing.assert_allclose(quat_rotate(q, (1.0, 0.0, 0.0)), (0.0, 1.0, 0.0), atol=TOL)


# ENU/FLU <-> NED/FRD -----------------------------------------------------------------------------

T_NED_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
T_FLU_FRD = np.diag([1.0, -1.0, -1.0])


def test_x_enu_goes_east_mavros_792() -> None:
    assert enu_to_ned((0.1, 0.0, 0.0)) == (0.0, 0.1, 0.0)  # NED y is east
    assert enu_to_ned((0.0, 0.2, 0.0)) == (0.2, 0.0, 0.0)  # ENU north -> NED x
    assert enu_to_ned((0.0, 0.0, 3.0)) == (0.0, 0.0, -3.0)  # up -> negative down
    assert ned_to_enu((0.0, 0.1, 0.0)) == (0.1, 0.0, 0.0)


@given(vectors)
def test_vector_swaps_are_involutions_and_match_matrices(v: Vec3) -> None:
    assert ned_to_enu(enu_to_ned(v)) == v
    assert frd_to_flu(flu_to_frd(v)) == v
    np.testing.assert_array_equal(enu_to_ned(v), T_NED_ENU @ v)
    np.testing.assert_array_equal(flu_to_frd(v), T_FLU_FRD @ v)


def test_ros_yaw_zero_faces_east_so_px4_yaw_is_plus_90_mavros_1586() -> None:
    q_ned = attitude_enu_flu_to_ned_frd(IDENTITY_WXYZ)
    roll, pitch, yaw = quat_to_euler(q_ned)
    assert math.isclose(yaw, math.pi / 2, abs_tol=1e-9)
    assert abs(roll) < 1e-9 and abs(pitch) < 1e-9
    # Facing ENU north (ROS yaw +90) is PX4 yaw 0.
    q_north = tuple(float(c) for c in Rotation.from_euler("z", 90, degrees=True).as_quat(scalar_first=True))
    assert abs(yaw_of(attitude_enu_flu_to_ned_frd(q_north))) < 1e-9  # type: ignore[arg-type]


@pytest.mark.parametrize("theta_deg", [5.0, 20.0, 45.0, 80.0])
def test_nose_up_in_ros_is_nose_up_in_px4(theta_deg: float) -> None:
    theta = math.radians(theta_deg)
    # In FLU a positive rotation about +y (left) moves the nose down, so nose-up is negative.
    r_ros = Rotation.from_euler("ZYX", [0.0, -theta, 0.0])
    nose_enu = r_ros.apply([1.0, 0.0, 0.0])
    assert nose_enu[2] > 0.0  # really nose-up in ENU
    q_ned = attitude_enu_flu_to_ned_frd(tuple(float(c) for c in r_ros.as_quat(scalar_first=True)))  # type: ignore[arg-type]
    roll, pitch, yaw = quat_to_euler(q_ned)
    assert math.isclose(pitch, theta, abs_tol=1e-9)  # FRD: positive pitch is nose-up
    assert math.isclose(yaw, math.pi / 2, abs_tol=1e-9)
    assert abs(roll) < 1e-9
    nose_ned = quat_rotate(q_ned, (1.0, 0.0, 0.0))
    assert nose_ned[2] < 0.0  # nose points up = negative down


@given(unit_quats())
def test_attitude_conversion_is_t_r_t(q_enu_flu: Quat) -> None:
    q_ned_frd = attitude_enu_flu_to_ned_frd(q_enu_flu)
    expected = T_NED_ENU @ rotation_matrix(q_enu_flu) @ T_FLU_FRD
    np.testing.assert_allclose(rotation_matrix(q_ned_frd), expected, atol=1e-9)
    assert q_ned_frd[0] >= 0.0
    # Back again gives the same rotation.
    assert same_rotation(attitude_ned_frd_to_enu_flu(q_ned_frd), q_enu_flu)


@given(unit_quats(), vectors)
def test_converted_attitude_maps_the_same_physical_vector(q_enu_flu: Quat, v_flu: Vec3) -> None:
    # A body vector rotated into the world gives the same physical vector in either convention.
    q_ned_frd = attitude_enu_flu_to_ned_frd(q_enu_flu)
    via_ros = enu_to_ned(quat_rotate(q_enu_flu, v_flu))
    via_px4 = quat_rotate(q_ned_frd, flu_to_frd(v_flu))
    np.testing.assert_allclose(via_px4, via_ros, atol=1e-9 * (1 + float(np.linalg.norm(v_flu))))


def test_reordering_the_quaternion_is_not_the_conversion() -> None:
    # The mavros#1586 mistake: swapping x/y and negating z of the quaternion only changes the world
    # frame, not the body frame. A 30 deg ROS roll must stay a 30 deg roll to the right-hand side.
    r_ros = Rotation.from_euler("ZYX", [0.0, 0.0, math.radians(30)])
    q = tuple(float(c) for c in r_ros.as_quat(scalar_first=True))
    w, x, y, z = q
    wrong = (w, y, x, -z)
    right = attitude_enu_flu_to_ned_frd(q)  # type: ignore[arg-type]
    assert not same_rotation(wrong, right, tol=1e-6)
    roll, _, _ = quat_to_euler(right)
    # FLU roll +30 lifts the left wing; FRD roll +30 drops the right wing: the same motion.
    assert math.isclose(roll, math.radians(30), abs_tol=1e-9)
