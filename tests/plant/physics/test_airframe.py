from __future__ import annotations

import math
from pathlib import Path

import pytest

from mavlink_bridge import resources
from plant_sitl.onboard.inner_loops.px4_cascade import InnerLoopGains, alpha_filter_gain, butterworth2_coefficients
from plant_sitl.physics.airframe import AirframeError, airframes_dir, available_airframes, load_airframe

SHIPPED = ("asctec_pelican", "parrot_minidrone", "px4_sih_quad", "tcmpc_handmade", "tube_mpc_sim")


def test_all_shipped_airframes_load_and_can_hover() -> None:
    assert set(SHIPPED) <= set(available_airframes())
    for name in SHIPPED:
        a = load_airframe(name)
        assert a.name == name
        assert 0.3 < a.hover_thrust_normalized < 0.7, name
        # hover rotor speed reproduces the weight: 4 k_f w_h^2 = m g
        w_h = a.hover_rotor_speed_rad_s
        assert 4 * a.rotor.thrust_coefficient_n_s2 * w_h**2 == pytest.approx(a.mass_kg * a.gravity_m_s2, rel=1e-12)


def test_sih_airframe_reproduces_px4_sih_numbers() -> None:
    a = load_airframe("px4_sih_quad")
    assert a.mass_kg == 1.0 and a.inertia_kg_m2 == (0.025, 0.025, 0.030)
    assert a.max_rotor_thrust_n == pytest.approx(5.0, rel=1e-12)  # SIH_T_MAX
    assert a.max_rotor_torque_n_m == pytest.approx(0.1, rel=1e-12)  # SIH_Q_MAX
    assert a.hover_thrust_normalized == pytest.approx(9.80665 / 20.0, rel=1e-12)
    assert a.max_roll_torque_n_m == pytest.approx(2.0, rel=1e-12)  # L_ROLL * T_MAX * 2 (facts section 7)
    assert a.max_yaw_torque_n_m == pytest.approx(0.2, rel=1e-12)
    # every rotor offset along x and y is SIH_L_ROLL / SIH_L_PITCH = 0.2 m
    for x, y in a.rotor_positions_frd_m:
        assert abs(x) == pytest.approx(0.2) and abs(y) == pytest.approx(0.2)


def test_rotor_layout_follows_px4_numbering() -> None:
    (x0, y0), (x1, y1), (x2, y2), (x3, y3) = load_airframe("px4_sih_quad").rotor_positions_frd_m
    assert x0 > 0 < y0  # 0 front-right
    assert x1 < 0 > y1  # 1 rear-left
    assert x2 > 0 > y2  # 2 front-left
    assert x3 < 0 < y3  # 3 rear-right


def test_cheeseman_bennett_ground_effect() -> None:
    a = load_airframe("px4_sih_quad")
    r, k = a.rotor.rotor_radius_m, a.ground_effect.coefficient
    for h in (0.2, 0.5, 1.0, 3.0):
        assert a.ground_effect_gain(h) == pytest.approx(1.0 / (1.0 - k * (r / (4 * h)) ** 2), rel=1e-12)
    assert a.ground_effect_gain(0.0) == a.ground_effect.max_gain
    assert a.ground_effect_gain(0.001) == a.ground_effect.max_gain
    assert a.ground_effect_gain(100.0) == pytest.approx(1.0, abs=1e-5)


def test_pelican_ground_effect_is_six_percent_at_rotor_plane_height_0_19_m() -> None:
    a = load_airframe("asctec_pelican")
    assert a.mass_kg == 1.3
    assert a.ground_effect_gain(0.19) == pytest.approx(1.06, abs=1e-9)
    # seed 002: 3 cm ground clearance puts the rotor plane at 0.19 m
    assert a.ground_effect.rotor_plane_height_m + 0.03 == pytest.approx(0.19)


def _sih_text() -> str:
    return (airframes_dir() / "px4_sih_quad.toml").read_text()


@pytest.mark.parametrize(("suffix", "key"), [("\nbogus_key = 1\n", "bogus_key"), ("\n[extra]\nx = 1\n", "extra")])
def test_unknown_top_level_keys_are_rejected_naming_file_and_key(tmp_path: Path, suffix: str, key: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(_sih_text() + suffix)
    with pytest.raises(AirframeError) as err:
        load_airframe(path)
    assert str(path) in str(err.value) and key in str(err.value)


def test_loader_errors_name_file_and_key(tmp_path: Path) -> None:
    cases = {
        "mass_kg": lambda b: b.replace("mass_kg = 1.0", 'mass_kg = "heavy"'),
        "inertia_kg_m2": lambda b: b.replace("[0.025, 0.025, 0.030]", "[0.025, 0.025]"),
        "max_rotor_speed_rad_s": lambda b: b.replace("max_rotor_speed_rad_s = 600.0", "max_rotor_speed_rad_s = -1"),
        "rotor_spin": lambda b: b.replace("[rotor]\n", "[rotor]\nrotor_spin = 1\n"),
        "MC_ROLL_Q": lambda b: b.replace("MC_ROLL_P = 4.0", "MC_ROLL_Q = 4.0"),
        "MC_PITCH_P": lambda b: b.replace("MC_PITCH_P = 4.0", 'MC_PITCH_P = "fast"'),
        "cells": lambda b: b.replace("cells = 4", "cells = 4.5"),
        "ground_effect": lambda b: b.replace("[ground_effect]", "[ground_effect_x]"),
    }
    base = _sih_text()
    for key, edit in cases.items():
        path = tmp_path / f"{key}.toml"
        path.write_text(edit(base))
        with pytest.raises(AirframeError) as err:
            load_airframe(path)
        assert str(path) in str(err.value), (key, err.value)
        assert key in str(err.value), (key, err.value)


def test_missing_file_and_malformed_toml(tmp_path: Path) -> None:
    with pytest.raises(AirframeError, match="no_such_frame"):
        load_airframe("no_such_frame")
    bad = tmp_path / "x.toml"
    bad.write_text("mass_kg = = 1")
    with pytest.raises(AirframeError, match=r"x\.toml"):
        load_airframe(bad)


def test_inner_loop_gains_px4_names_and_runtime_change() -> None:
    g = InnerLoopGains()
    assert "MC_ROLLRATE_P" in g.px4_names() and g.as_px4_dict()["MC_YAW_WEIGHT"] == 0.4
    g2 = g.with_param("MC_ROLLRATE_P", 0.2)
    assert g2.mc_rollrate_p == 0.2 and g.mc_rollrate_p == 0.15
    with pytest.raises(KeyError):
        g.with_param("MC_NOPE", 1.0)
    with pytest.raises(ValueError, match=r"src.*MC_NOPE"):
        InnerLoopGains.from_dict({"MC_NOPE": 1.0}, "src")


def test_filter_coefficients() -> None:
    b0, b1, b2, a1, a2 = butterworth2_coefficients(1000.0, 40.0)
    assert (b0 + b1 + b2) / (1 + a1 + a2) == pytest.approx(1.0, rel=1e-12)  # unity DC gain
    assert butterworth2_coefficients(1000.0, 600.0) == (1.0, 0.0, 0.0, 0.0, 0.0)  # above Nyquist: bypass
    assert alpha_filter_gain(1000.0, 0.0) == 1.0
    dt, tau = 1e-3, 1.0 / (2 * math.pi * 2.0)
    assert alpha_filter_gain(1000.0, 2.0) == pytest.approx(dt / (dt + tau))


def test_airframes_come_from_the_shared_configs_locator(tmp_path: Path) -> None:
    """Airframes by name are read from mavlink_bridge.resources' configs folder (a wheel install, an override)."""
    folder = tmp_path / "configs" / "airframes"
    folder.mkdir(parents=True)
    text = (airframes_dir() / "px4_sih_quad.toml").read_text().replace('name = "px4_sih_quad"', 'name = "moved"')
    (folder / "moved.toml").write_text(text)
    resources.set_config_dir(tmp_path / "configs")
    try:
        assert airframes_dir() == folder.resolve()
        assert available_airframes() == ("moved",)
        assert load_airframe("moved").name == "moved"
        with pytest.raises(AirframeError, match="px4_sih_quad"):
            load_airframe("px4_sih_quad")
    finally:
        resources.set_config_dir(None)
