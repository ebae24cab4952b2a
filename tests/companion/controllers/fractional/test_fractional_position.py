"""Seed 001's position loops as the companion controller 'pild' (PI^λ-D, PD, PID laws) and the setpoint steps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.controller_configs import controller_config
from companion.controllers import ControlContext, make_controller
from companion.controllers.base import ControllerConfigError
from companion.controllers.fractional.config import PildConfig
from companion.controllers.fractional.pild import IntegerPid, PidGains
from companion.controllers.fractional.position import PildPositionController
from companion.controllers.fractional.position_config import write_position_configs
from companion.references import TrajectoryConfigError, evaluate_stack, from_config
from companion.references.shapes import Hover
from mavlink_bridge.fractional import PiLambdaD, PildGains
from mavlink_bridge.types import VehicleState


def _ctx(
    position: tuple[float, float, float], reference_ned: tuple[float, float, float], t: float = 0.0
) -> ControlContext:
    state = VehicleState(
        time_s=t, position_ned_m=position, velocity_ned_m_s=(0.0, 0.0, 0.0), attitude_wxyz=(1.0, 0.0, 0.0, 0.0)
    )
    return ControlContext(t, state, Hover(origin_ned_m=reference_ned, hold_s=100.0), hover_thrust_normalized=0.55)


def test_the_shipped_configs_are_table_2_and_the_two_baselines_of_the_same_controller() -> None:
    c = make_controller(controller_config("pild"))
    assert isinstance(c, PildPositionController) and c.config.law == "pild"
    x = c.config.pild.x
    assert (x.kp, x.ki, x.lam, x.kd) == (3.959, 0.055, 0.120, 1.225)
    z = c.config.pild.z
    assert (z.kp, z.ki, z.lam, z.kd) == (4.002, 0.062, 0.124, 0.832)
    for name, law in (("fractional/pild_pd", "pd"), ("fractional/pild_pid", "pid")):
        b = make_controller(controller_config(name))
        assert isinstance(b, PildPositionController) and b.config.law == law
    with pytest.raises(ControllerConfigError, match=r"pild\.law must be one of"):
        make_controller(controller_config("pild", {"law": "pi"}))


def test_each_axis_runs_its_law_on_the_error_and_sends_the_acceleration_it_stands_for() -> None:
    c = make_controller(controller_config("pild", {"derivative_input": "position"}))
    out = c.step(_ctx((0.0, 0.0, -1.0), (0.1, -0.05, -1.02)))
    law_x = PiLambdaD(PildGains(3.959, 0.055, 0.120, 1.225), dt=0.02)
    law_z = PiLambdaD(PildGains(4.002, 0.062, 0.124, 0.832), dt=0.02)
    assert out.log["u_x_rad"] == pytest.approx(law_x.step(0.1, 0.0, 0.02), rel=1e-12)
    assert out.log["u_z_n"] == pytest.approx(law_z.step(0.02, 1.0, 0.02), rel=1e-12)  # z is up
    # eq. 14: a_north = g u_x, a_down = -u_z / m
    assert out.acceleration_ned_m_s2[0] == pytest.approx(9.80665 * out.log["u_x_rad"], rel=1e-6)
    assert out.acceleration_ned_m_s2[2] == pytest.approx(-out.log["u_z_n"] / 0.0695, rel=1e-6)
    assert out.acceleration_ned_m_s2[1] < 0.0 and out.fallback is None


def test_the_horizontal_command_is_limited_by_the_tilt_cone_keeping_its_direction() -> None:
    c = make_controller(controller_config("pild"))
    out = c.step(_ctx((0.0, 0.0, -1.0), (3.0, 4.0, -1.0)))  # u = 3.959 * (3, 4) rad: far past 35 deg
    a_n, a_e, a_d = out.acceleration_ned_m_s2
    assert a_e / a_n == pytest.approx(4.0 / 3.0, rel=1e-6)
    assert math.hypot(a_n, a_e) == pytest.approx((9.80665 - a_d) * math.tan(math.radians(35.0)), rel=1e-3)


def test_the_baseline_laws_and_the_velocity_derivative() -> None:
    c = make_controller(controller_config("fractional/pild_pd"))
    state = VehicleState(
        time_s=0.0,
        position_ned_m=(0.0, 0.0, -1.0),
        velocity_ned_m_s=(0.5, 0.0, 0.0),
        attitude_wxyz=(1.0, 0.0, 0.0, 0.0),
    )
    ctx = ControlContext(0.0, state, Hover(origin_ned_m=(0.2, 0.0, -1.0), hold_s=100.0), hover_thrust_normalized=0.55)
    out = c.step(ctx)
    g = c.config.pd.x
    ref = IntegerPid(PidGains(g.kp, 0.0, g.kd, g.eta), dt=0.02)
    assert out.log["u_x_rad"] == pytest.approx(ref.step(0.2, 0.0, 0.02, rate=-0.5), rel=1e-12)  # ė = ṙ − v


def test_a_non_finite_state_is_a_counted_level_hover() -> None:
    c = make_controller(controller_config("pild"))
    out = c.step(_ctx((math.nan, 0.0, -1.0), (0.0, 0.0, -1.0)))
    assert out.fallback == "non_finite:hover" and c.fallback_count == 1


def test_tuned_gains_become_pild_controller_configs(tmp_path) -> None:  # type: ignore[no-untyped-def]
    tuned = PildConfig(baselines={"pd": {a: PidGains(1.0, 0.0, 0.5) for a in ("x", "y", "z")}})
    paths = write_position_configs(tmp_path / "t", tuned)
    assert [p.name for p in paths] == ["t_pild.toml", "t_pd.toml"]
    c = make_controller(controller_config(str(paths[1])))
    assert c.config.law == "pd" and c.config.pd.x.kp == 1.0 and c.config.pild.x.kp == 3.959


def test_setpoint_steps_hold_each_point_from_its_time_and_refuse_bad_tables() -> None:
    tr = from_config(
        {"name": "setpoint_steps", "points_ned_m": [[0, 0, -1], [1, 0, -1]], "times_s": [0, 2],
         "yaws_rad": [0.0, 0.5], "end_s": 4.0}
    )  # fmt: skip
    s = evaluate_stack(tr, np.array([1.99, 2.0, 3.5]))
    assert s[0, 0].tolist() == [0.0, 0.0, -1.0, 0.0] and s[1, 0].tolist() == [1.0, 0.0, -1.0, 0.5]
    assert np.all(s[:, 1:] == 0.0)  # a hold: no velocity or acceleration feed-forward
    with pytest.raises(TrajectoryConfigError, match="times_s must start at 0 and increase"):
        from_config({"name": "setpoint_steps", "points_ned_m": [[0, 0, 0], [1, 0, 0]], "times_s": [0, 0], "end_s": 1})


def test_companion_tune_pild_writes_the_six_loop_file_and_the_pild_controller_configs(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from companion.cli import main

    out = tmp_path / "tuned.toml"
    argv = ["tune", "pild", "--out", str(out), "--population", "4", "--generations", "1", "--workers", "1"]
    assert main([*argv, "--kinds", "pild,pd"]) == 0
    assert out.is_file()
    for law in ("pild", "pd"):
        c = make_controller(controller_config(str(tmp_path / f"tuned_{law}.toml")))
        assert c.config.law == law
    assert main([*argv, "--kinds", "nope"]) == 2
