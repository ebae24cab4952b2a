"""Qball-X4 model of seed 004 §2 (companion/ftc/qball_model.py) and its airframe file."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.ftc.qball_model import (
    QballModel,
    QballModelError,
    check_alpha,
    load_qball_airframe,
    parse_qball_airframe,
    qball_airframe_path,
)


@pytest.fixture(scope="module")
def model() -> QballModel:
    return QballModel(load_qball_airframe())


def _raw() -> dict:
    with qball_airframe_path().open("rb") as fh:
        return tomllib.load(fh)


def test_airframe_file_holds_the_quoted_qball_values() -> None:
    p = load_qball_airframe()
    assert (p.mass_kg, p.arm_length_m, p.inertia_kg_m2) == (1.4, 0.2, (0.03, 0.03, 0.04))
    assert (p.motor_gain_n, p.motor_bandwidth_rad_s, p.max_thrust_n) == (120.0, 15.0, 8.0)
    assert p.max_pwm == pytest.approx(8.0 / 120.0)
    assert p.hover_thrust_per_rotor_n == pytest.approx(1.4 * 9.81 / 4)
    assert _raw()["geometry"] == "+"


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (lambda d: d.__setitem__("geometry", "x"), "geometry"),
        (lambda d: d.__setitem__("mass_kg", -1.0), "mass_kg"),
        (lambda d: d.__setitem__("wings", 2), "wings"),
        (lambda d: d["motor_first_order"].pop("gain_n"), "gain_n"),
        (lambda d: d["motor_first_order"].__setitem__("bandwidth_rad_s", "fast"), "bandwidth_rad_s"),
        (lambda d: d["drag"].__setitem__("linear_n_s_m", [0.1, 0.1]), "linear_n_s_m"),
        (lambda d: d.pop("drag"), "drag"),
        (lambda d: d.__setitem__("battery", 3), "battery"),  # a plant-only key must still be a table
    ],
)
def test_bad_airframe_is_a_named_error(edit, needle: str) -> None:
    data = _raw()
    edit(data)
    with pytest.raises(QballModelError, match=needle):
        parse_qball_airframe(data, "test.toml")


def test_plant_only_tables_are_ignored_by_the_companion_model() -> None:
    data = _raw()
    assert {"propeller", "ground_effect", "battery"} <= data.keys()  # the plant flies the same file
    bare = {k: v for k, v in data.items() if k not in ("propeller", "ground_effect", "battery")}
    assert parse_qball_airframe(bare, "bare.toml") == parse_qball_airframe(data, "full.toml")


def test_missing_file_is_a_named_error(tmp_path) -> None:
    with pytest.raises(QballModelError, match="not found"):
        load_qball_airframe(tmp_path / "nope.toml")


@pytest.mark.parametrize("alpha", [(1, 1, 1), (1.2, 1, 1, 1), (-0.1, 1, 1, 1), (float("nan"), 1, 1, 1)])
def test_bad_alpha_is_a_named_error(alpha) -> None:
    with pytest.raises(QballModelError, match="alpha"):
        check_alpha(alpha)


def test_mixer_and_allocation_are_inverse(model: QballModel) -> None:
    assert model.p.mixer() @ model.p.allocation() == pytest.approx(np.eye(4), abs=1e-12)


def test_hover_is_an_equilibrium(model: QballModel) -> None:
    x = model.hover_state((1.0, 2.0, 3.0))
    u = np.full(4, model.p.hover_thrust_per_rotor_n / model.p.motor_gain_n)
    assert np.max(np.abs(model.derivative(x, u, np.ones(4)))) < 1e-12


def test_geometry_signs_follow_section_2_3(model: QballModel) -> None:
    x = model.hover_state()
    h = model.p.hover_thrust_per_rotor_n
    acc = model.body_accelerations(x, np.array([h + 0.1, h - 0.1, h, h]))  # back > front: pitch up (+x)
    assert acc[3] > 0 and abs(acc[4]) < 1e-12
    acc = model.body_accelerations(x, np.array([h, h, h + 0.1, h - 0.1]))  # left > right: +phi
    assert acc[4] > 0 and abs(acc[3]) < 1e-12
    x[3] = 0.1  # pitched: accelerates along +x (eq. 4: m x'' = u_z cos(phi) sin(theta) ...)
    assert model.body_accelerations(x, np.full(4, h))[0] > 0
    x[3], x[4] = 0.0, 0.1  # rolled: accelerates along -y
    assert model.body_accelerations(x, np.full(4, h))[1] < 0


@settings(max_examples=30, deadline=None)
@given(
    alpha=st.lists(st.floats(0.05, 1.0), min_size=4, max_size=4),
    pwm=st.lists(st.floats(0.0, 8.0 / 120.0), min_size=4, max_size=4),
)
def test_motors_settle_at_alpha_k_u(model: QballModel, alpha: list[float], pwm: list[float]) -> None:
    """Eq. 7 with eq. 65: after 1 s (15 time constants) T_i = alpha_i K u_i whatever the body does."""
    x = model.hover_state((0.0, 0.0, 50.0))
    for _ in range(20):
        x = model.step(x, np.array(pwm), np.array(alpha), 0.05)
    assert x[12:16] == pytest.approx(np.array(alpha) * 120.0 * np.array(pwm), abs=1e-5)


def test_first_order_motor_reaches_63_percent_at_one_time_constant(model: QballModel) -> None:
    x = model.hover_state((0.0, 0.0, 50.0))
    x[12:16] = 0.0
    u = np.full(4, 0.05)
    x = model.step(x, u, np.ones(4), 1.0 / 15.0, substeps=40)
    assert x[12] == pytest.approx(120 * 0.05 * (1 - np.exp(-1.0)), rel=1e-6)


def test_pwm_is_clipped_to_the_motor_range(model: QballModel) -> None:
    x = model.hover_state((0.0, 0.0, 50.0))
    for _ in range(40):
        x = model.step(x, np.array([1.0, -1.0, 0.0, 0.0]), np.ones(4), 0.05)
    assert x[12] == pytest.approx(8.0, abs=1e-4) and x[13] == pytest.approx(0.0, abs=1e-6)


def test_linearised_input_matrix_scales_with_alpha(model: QballModel) -> None:
    alpha = np.array([0.9, 0.7, 0.8, 1.0])
    _, b_healthy = model.linearised(np.ones(4), 0.02)
    _, b_fault = model.linearised(alpha, 0.02)
    assert b_fault == pytest.approx(b_healthy * alpha, rel=1e-6, abs=1e-12)
    a, _ = model.linearised(alpha, 0.02)
    assert np.all(np.abs(np.linalg.eigvals(a)) <= 1.0 + 1e-9)  # hover is marginally stable, motors damped
