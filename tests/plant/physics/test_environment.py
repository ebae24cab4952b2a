from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plant_sitl.physics.airframe import load_airframe
from plant_sitl.physics.environment import (
    AxisDisturbance,
    Battery,
    DisturbanceConfig,
    DisturbanceModel,
    Environment,
    EnvironmentConfig,
    Gust,
    SensorNoise,
    SensorNoiseConfig,
    TurbulenceConfig,
    WindConfig,
    WindModel,
    dryden_scales,
)
from plant_sitl.physics.kernel import CALM, PlantState

AIRFRAME = load_airframe("px4_sih_quad")
TURBULENT = WindConfig(
    mean_ned_m_s=(3.0, 4.0, 0.0),
    turbulence=TurbulenceConfig(wind_speed_at_6m_m_s=10.0, altitude_m=10.0, airspeed_m_s=20.0, update_period_s=0.05),
)
SEED003 = DisturbanceConfig(
    force_ned_n=(AxisDisturbance(0.5, 0.1, 0.0, 0.1, 0.6),) * 3,  # seed 003: 0.5 sin(0.1 t) + N(0, 0.1)
    torque_frd_n_m=(AxisDisturbance(0.02, 2.0, 0.5, 0.01, 0.025),) * 3,
)


def _state() -> PlantState:
    return PlantState(1.0, (1.0, 2.0, -3.0), (0.1, 0.2, 0.3), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.1),
                      (400.0,) * 4, (0.5,) * 4, (0.0, 0.0, -9.8), False)  # fmt: skip


def test_same_seed_same_environment_different_seed_different() -> None:
    cfg = EnvironmentConfig(wind=TURBULENT, disturbance=SEED003)
    runs = []
    for seed in (7, 7, 8):
        env = Environment(cfg, AIRFRAME, seed=seed)
        runs.append([env.inputs(0.02 * k) for k in range(200)])
    assert runs[0] == runs[1]
    assert runs[0] != runs[2]


def test_values_depend_on_time_only_not_on_the_query_pattern() -> None:
    fine = WindModel(TURBULENT, np.random.default_rng(3))
    coarse = WindModel(TURBULENT, np.random.default_rng(3))
    a = [fine.sample(k / 1000) for k in range(2001)]
    b = [coarse.sample(k / 10) for k in range(21)]
    assert [a[100 * k] for k in range(21)] == b
    d_fine = DisturbanceModel(SEED003, np.random.default_rng(5))
    d_coarse = DisturbanceModel(SEED003, np.random.default_rng(5))
    fine_samples = [d_fine.sample(k / 1000) for k in range(1001)]
    assert [fine_samples[50 * k] for k in range(21)] == [d_coarse.sample(k / 20) for k in range(21)]


def test_dryden_turbulence_has_the_mil_f_8785c_intensity() -> None:
    (lu, _lv, lw), (su, sv, sw) = dryden_scales(10.0, 10.0)
    assert lw == pytest.approx(10.0) and sw == pytest.approx(1.0)  # L_w = h, sigma_w = 0.1 W20
    assert su == sv and su > sw and lu > lw
    model = WindModel(TURBULENT, np.random.default_rng(11))
    turb = np.array([model.sample(0.05 * k).turbulence_ned_m_s for k in range(20000)])
    c, s = 0.6, 0.8  # mean wind heading: u along (3, 4)/5
    u, v = turb[:, 0] * c + turb[:, 1] * s, -turb[:, 0] * s + turb[:, 1] * c
    # 1000 s of record; the u/v correlation time L/V = 3.4 s -> ~5 % statistical scatter
    assert np.std(u) == pytest.approx(su, rel=0.15)
    assert np.std(v) == pytest.approx(sv, rel=0.15)
    assert np.std(turb[:, 2]) == pytest.approx(sw, rel=0.1)
    assert abs(np.mean(turb[:, 2])) < 0.1


def test_one_minus_cosine_gust() -> None:
    wind = WindModel(WindConfig(mean_ned_m_s=(1.0, 0.0, 0.0), gusts=(Gust(2.0, 1.0, (0.0, 4.0, -2.0)),)),
                     np.random.default_rng(0))  # fmt: skip
    assert wind.sample(1.9).total_ned_m_s == (1.0, 0.0, 0.0)
    assert wind.sample(2.5).gust_ned_m_s == pytest.approx((0.0, 4.0, -2.0))
    assert wind.sample(2.25).gust_ned_m_s == pytest.approx((0.0, 2.0, -1.0))
    assert wind.sample(3.1).total_ned_m_s == (1.0, 0.0, 0.0)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), bound=st.floats(0.01, 2.0), sigma=st.floats(0.0, 5.0))
def test_disturbance_never_exceeds_its_bound(seed: int, bound: float, sigma: float) -> None:
    axis = AxisDisturbance(1.0, 3.0, 0.0, sigma, bound)
    model = DisturbanceModel(DisturbanceConfig((axis,) * 3, (axis,) * 3), np.random.default_rng(seed))
    for k in range(300):
        d = model.sample(0.01 * k)
        assert max(abs(v) for v in (*d.force_ned_n, *d.torque_frd_n_m)) <= bound


def test_seed_003_disturbance_statistics() -> None:
    axis = AxisDisturbance(0.5, 0.1, 0.0, 0.1)
    model = DisturbanceModel(DisturbanceConfig((axis,) * 3), np.random.default_rng(1))
    t = np.arange(20000) * 0.01
    x = np.array([model.sample(ti).force_ned_n[0] for ti in t])
    residual = x - 0.5 * np.sin(0.1 * t)
    assert np.std(residual) == pytest.approx(0.1, rel=0.05)
    assert abs(np.mean(residual)) < 0.01


def test_sensor_noise_changes_reports_only() -> None:
    truth = _state()
    assert SensorNoise(SensorNoiseConfig(), np.random.default_rng(0)).apply(truth) is truth
    noise = SensorNoise(SensorNoiseConfig(0.1, 0.05, 0.01, 0.02, 0.3), np.random.default_rng(0))
    reports = [noise.apply(truth) for _ in range(4000)]
    assert truth == _state()
    pos = np.array([r.position_ned_m for r in reports])
    assert np.std(pos, axis=0) == pytest.approx([0.1] * 3, rel=0.1)
    assert np.std([r.body_rates_frd_rad_s[2] for r in reports]) == pytest.approx(0.02, rel=0.1)
    assert all(math.isclose(sum(c * c for c in r.attitude_wxyz), 1.0, abs_tol=1e-12) for r in reports)
    angle = np.array([2 * math.acos(min(1.0, r.attitude_wxyz[0])) for r in reports])
    assert np.sqrt(np.mean(angle**2)) == pytest.approx(0.01 * math.sqrt(3), rel=0.1)


def test_sensor_noise_draws_the_generator_stream_in_order_across_its_blocks() -> None:
    """The buffered draws are the same numbers as one ``standard_normal(15)`` per report (the earlier code)."""
    truth, cfg = _state(), SensorNoiseConfig(0.1, 0.05, 0.01, 0.02, 0.3)
    noise, reference = SensorNoise(cfg, np.random.default_rng(3)), np.random.default_rng(3)
    for _ in range(2 * SensorNoise._BLOCK + 7):  # over two refills
        r, n = noise.apply(truth), reference.standard_normal(15)
        assert r.position_ned_m == tuple(p + 0.1 * e for p, e in zip(truth.position_ned_m, n[0:3], strict=True))
        assert r.velocity_ned_m_s == tuple(v + 0.05 * e for v, e in zip(truth.velocity_ned_m_s, n[3:6], strict=True))
        assert r.body_rates_frd_rad_s == tuple(
            g + 0.02 * e for g, e in zip(truth.body_rates_frd_rad_s, n[9:12], strict=True))
        assert r.specific_force_frd_m_s2 == tuple(
            f + 0.3 * e for f, e in zip(truth.specific_force_frd_m_s2, n[12:15], strict=True))


def test_battery_discharges_under_hover_load() -> None:
    battery = Battery.for_airframe(AIRFRAME)
    p = AIRFRAME.battery
    assert battery.status.voltage_v == pytest.approx(p.cells * p.full_cell_voltage_v)
    hover = (AIRFRAME.hover_rotor_speed_rad_s,) * 4
    battery.draw(1.0, hover)
    first = battery.status
    assert 3.0 < first.current_a < 40.0  # a 1 kg quad hovers on ~80 W aero power
    assert first.voltage_v < p.cells * p.full_cell_voltage_v  # sag I R
    for _ in range(59):
        battery.draw(1.0, hover)
        last = battery.status
    assert last.consumed_mah == pytest.approx(60 * first.current_a / 3.6, rel=0.02)
    assert last.remaining_fraction < first.remaining_fraction < 1.0
    assert last.voltage_v < first.voltage_v


def test_calm_environment_gives_the_calm_inputs_object() -> None:
    env = Environment(EnvironmentConfig(), AIRFRAME)
    assert env.inputs(1.0) is CALM


def test_config_from_dict_rejects_unknown_keys_naming_source_and_key() -> None:
    text = """
    seed = 3
    [wind]
    mean_ned_m_s = [1.0, 0.0, 0.0]
    gusts = [{ start_s = 2.0, duration_s = 1.0, peak_ned_m_s = [0.0, 3.0, 0.0] }]
    [wind.turbulence]
    wind_speed_at_6m_m_s = 5.0
    [disturbance.force_ned_n.x]
    amplitude = 0.5
    angular_frequency_rad_s = 0.1
    noise_std = 0.1
    bound = 1.0
    [sensor_noise]
    gyro_rad_s = 0.01
    """
    cfg = EnvironmentConfig.from_dict(tomllib.loads(text), "scenario.toml")
    assert cfg.seed == 3 and cfg.wind.gusts[0].peak_ned_m_s == (0.0, 3.0, 0.0)
    assert cfg.disturbance.force_ned_n[0].bound == 1.0 and cfg.disturbance.force_ned_n[1].bound == math.inf
    for bad, key in (
        ({"wnd": {}}, "wnd"),
        ({"wind": {"turbulence": {"sigma": 1.0}}}, "sigma"),
        ({"disturbance": {"force_ned_n": {"w": {}}}}, "'w'"),
        ({"disturbance": {"force_ned_n": {"x": {"amp": 1.0}}}}, "amp"),
        ({"sensor_noise": {"gyro_rad_s": "big"}}, "gyro_rad_s"),
        ({"seed": -1}, "seed"),
    ):
        with pytest.raises(ValueError) as err:
            EnvironmentConfig.from_dict(bad, "scenario.toml")
        assert "scenario.toml" in str(err.value) and key in str(err.value)
