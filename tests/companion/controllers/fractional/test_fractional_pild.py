"""PI^λ-D and the integer baselines (seed 001, eq. 17-18), the loop models (eq. 32) and pild.toml."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from companion.controllers.fractional.config import (
    PildConfig,
    PildConfigError,
    load_pild_config,
    write_pild_config,
)
from companion.controllers.fractional.operator import OustaloupOperator
from companion.controllers.fractional.pild import (
    PAPER_TABLE2,
    IntegerPid,
    PidGains,
    PiLambdaD,
    PildGains,
    PildInputError,
)
from companion.controllers.fractional.plant_model import (
    SoiPlant,
    airframe_loops,
    input_limits,
    paper_loops,
    simulate_step,
    with_input_limits,
)


def test_structure_pi_lambda_on_error_derivative_on_output() -> None:
    g = PildGains(kp=2.0, ki=0.5, lam=0.4, t_df=0.3, eta=0.01)
    c = PiLambdaD(g)
    reference = OustaloupOperator(-0.4)
    dt = 0.005
    tau = g.eta * g.t_df
    d_prev = 0.0
    y_prev = None
    rng = np.random.default_rng(1)
    for _ in range(300):
        e, y = rng.normal(), rng.normal()
        y_prev = y if y_prev is None else y_prev
        d = (tau * d_prev + g.t_df * (y - y_prev)) / (tau + dt)
        expected = g.kp * e + g.ki * reference.step(e) - d
        assert c.step(e, y, dt) == pytest.approx(expected, rel=1e-12, abs=1e-12)
        d_prev, y_prev = d, y


def test_no_derivative_kick_on_a_setpoint_step() -> None:
    c = PiLambdaD(PildGains(kp=1.0, ki=0.0, lam=0.5, t_df=1.0))
    c.step(0.0, 0.0)
    assert c.step(1.0, 0.0) == pytest.approx(1.0)  # the step changes e, not y: P only
    pid = IntegerPid(PidGains(kp=1.0, ki=0.0, kd=1.0))
    pid.step(0.0, 0.0)
    assert pid.step(1.0, 0.0) > 10.0  # the baseline differentiates the error: it kicks
    on_y = IntegerPid(PidGains(kp=1.0, ki=0.0, kd=1.0, derivative_on="measurement"))
    on_y.step(0.0, 0.0)
    assert on_y.step(1.0, 0.0) == pytest.approx(1.0)
    assert on_y.step(1.0, 0.1) < 0.0  # rising y is damped


def test_fractional_integral_removes_a_constant_disturbance_slowly() -> None:
    # lam = 1 is the ordinary integral: a constant error of 1 integrates to t.
    c = PiLambdaD(PildGains(kp=0.0, ki=1.0, lam=1.0, t_df=0.0))
    out = [c.step(1.0, 0.0) for _ in range(2001)]
    assert out[-1] == pytest.approx(10.0, rel=0.01)
    half = PiLambdaD(PildGains(kp=0.0, ki=1.0, lam=0.5, t_df=0.0))
    out = [half.step(1.0, 0.0) for _ in range(2001)]
    assert out[-1] == pytest.approx(10.0**0.5 / math.gamma(1.5), rel=0.01)


def test_reset_repeats_the_response() -> None:
    c = PiLambdaD(PAPER_TABLE2["x"])
    a = [c.step(math.cos(0.01 * k), math.sin(0.02 * k)) for k in range(200)]
    c.reset()
    b = [c.step(math.cos(0.01 * k), math.sin(0.02 * k)) for k in range(200)]
    assert a == b


@pytest.mark.parametrize("bad", [{"error": math.nan}, {"measurement": math.inf}, {"dt": 0.0}, {"dt": math.nan}])
def test_bad_step_inputs_are_named_errors(bad: dict[str, float]) -> None:
    args = {"error": 0.1, "measurement": 0.0, "dt": 0.005} | bad
    for c in (PiLambdaD(PAPER_TABLE2["z"]), IntegerPid(PidGains(1.0, 0.1, 0.1))):
        with pytest.raises(PildInputError, match=next(iter(bad))):
            c.step(args["error"], args["measurement"], args["dt"])


@pytest.mark.parametrize("kwargs", [{"kp": -1.0}, {"lam": 2.0}, {"t_df": math.nan}, {"eta": -0.1}])
def test_bad_gains_are_named_errors(kwargs: dict[str, float]) -> None:
    with pytest.raises(PildInputError, match=next(iter(kwargs))):
        PildGains(**({"kp": 1.0, "ki": 0.1, "lam": 0.5, "t_df": 0.1} | kwargs))


def test_table2_gains_close_the_model_loops() -> None:
    loops = paper_loops()
    print()
    for name, gains in PAPER_TABLE2.items():
        r = simulate_step(PiLambdaD(gains), loops[name], 10.0 if name in ("x", "y", "z") else 3.0)
        print(
            f"  Table 2 {name:5s} on eq. 32: overshoot {r.overshoot_percent():6.2f} %,"
            f" settling {r.settling_time_s():.3f} s"
        )
        assert not r.diverged
        assert r.settling_time_s() < 3.0
        assert abs(r.y[-1] - 1.0) < 0.02


def test_an_unstable_loop_is_flagged_diverged() -> None:
    r = simulate_step(PiLambdaD(PildGains(kp=40.0, ki=0.0, lam=0.5, t_df=0.1)), paper_loops()["x"], 20.0)
    assert r.diverged and math.isinf(r.itae()) and math.isinf(r.overshoot_percent())


def test_airframe_loops_read_the_minidrone() -> None:
    loops = airframe_loops()
    assert loops["yaw"].gain == pytest.approx(1.0 / 1.366e-4)
    assert loops["z"].gain == pytest.approx(1.0 / 0.0695)
    assert paper_loops()["yaw"].gain == 12320.0


def test_default_config_is_table2_and_round_trips(tmp_path: Path) -> None:
    config = load_pild_config()
    assert dict(config.pild) == PAPER_TABLE2
    assert config.sample_time_s == 0.005
    baselines = {
        "pd": {"x": PidGains(1.0, 0.0, 0.5)},
        "pid": {"z": PidGains(1.0, 0.2, 0.3)},
        "pid_y": {"yaw": PidGains(0.1, 0.01, 0.002, derivative_on="measurement")},
    }
    tuned = PildConfig(pild=config.pild, baselines=baselines)
    path = write_pild_config(tmp_path / "tuned.toml", tuned, header="tuned\nby test")
    again = load_pild_config(path)
    assert dict(again.pild) == dict(tuned.pild)
    assert {k: dict(v) for k, v in again.baselines.items()} == baselines


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ('controller = "pid"\n', "controller"),
        ("sample_time_s = -1\n", "sample_time_s"),
        ("[pild.x]\nkp = 1\n", "missing"),
        ("[pild.w]\nkp = 1\n", "unknown loops"),
        ("bogus = 1\n", "unknown top-level"),
    ],
)
def test_bad_config_is_a_named_error(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(PildConfigError, match=match):
        load_pild_config(path)


def test_bad_gain_in_config_names_the_table(tmp_path: Path) -> None:
    base = (Path(__file__).resolve().parents[4] / "configs" / "controllers" / "fractional" / "pild.toml").read_text()
    path = tmp_path / "neg.toml"
    path.write_text(base.replace("kp = 4.002", "kp = -4.002"))
    with pytest.raises(PildConfigError, match=r"pild\.z.*kp"):
        load_pild_config(path)


def test_input_limits_clamp_the_model_input() -> None:
    limits = input_limits()
    assert limits["z"] == pytest.approx(0.5525, rel=1e-3)  # 4 k_f (w_max^2 - w_hover^2) of the minidrone
    assert limits["roll"] == pytest.approx(0.01713, rel=1e-3)
    plants = with_input_limits(paper_loops(), limits)
    free = simulate_step(PiLambdaD(PAPER_TABLE2["z"]), paper_loops()["z"], 5.0)
    held = simulate_step(PiLambdaD(PAPER_TABLE2["z"]), plants["z"], 5.0)
    assert np.max(np.abs(free.u)) > limits["z"] and np.max(np.abs(held.u)) <= limits["z"]
    assert held.settling_time_s() > free.settling_time_s()
    with pytest.raises(ValueError, match="input_limit"):
        SoiPlant("z", 1.0, 0.05, input_limit=0.0)
