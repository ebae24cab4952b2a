"""FT-MPC of seed 004 §3.5 (companion/ftc/ft_mpc.py) in closed loop on the §2 model (Fig. 11's claim)."""

from __future__ import annotations

import numpy as np
import pytest

from companion.ftc.ft_mpc import FtMpc, FtMpcConfig
from companion.ftc.ftmpc_report import run_scenario
from companion.ftc.qball_model import load_qball_airframe

P = load_qball_airframe()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ft_mpc_with_mhe_removes_the_steady_error_the_faults_leave_the_plain_mpc(seed: int) -> None:
    plain = run_scenario(P, "plain", seed=seed)
    ft = run_scenario(P, "ft_mhe", seed=seed)
    assert plain.steady_position_error_m > 0.05  # the faults leave the plain MPC off target (Fig. 11 top right)
    assert ft.steady_position_error_m <= 0.5 * plain.steady_position_error_m
    assert ft.steady_position_error_m < 0.02
    assert ft.final_alpha_estimate == pytest.approx((0.9, 0.7, 0.8, 1.0), abs=0.05)


def test_fault_free_plain_mpc_reaches_the_hover_point() -> None:
    r = run_scenario(P, "plain", seed=3, alpha=(1.0, 1.0, 1.0, 1.0))
    assert r.steady_position_error_m < 0.02 and r.steady_attitude_error_rad < 0.02


def test_known_alpha_matches_the_mhe_variant() -> None:
    known = run_scenario(P, "ft_known_alpha", seed=4)
    est = run_scenario(P, "ft_mhe", seed=4)
    assert known.steady_position_error_m < 0.02
    assert est.steady_position_error_m == pytest.approx(known.steady_position_error_m, abs=0.01)


def test_trim_follows_alpha_and_bad_input_gives_the_trim() -> None:
    mpc = FtMpc(P)
    hover = P.hover_thrust_per_rotor_n / P.motor_gain_n
    assert mpc.trim_pwm() == pytest.approx(np.full(4, hover))
    mpc.set_alpha(np.array([0.9, 0.7, 0.8, 1.0]))
    assert mpc.trim_pwm() == pytest.approx(hover / np.array([0.9, 0.7, 0.8, 1.0]))
    mpc.set_alpha(np.array([0.5, 0.5]))
    assert "ignored bad alpha" in mpc.last_status
    state = np.zeros(12)
    state[4] = np.nan
    u = mpc.step(state, np.array([0.0, 0.0, 1.0, 0.0]))
    assert "bad state" in mpc.last_status and u == pytest.approx(mpc.trim_pwm())
    u = mpc.step(np.zeros(12), np.array([0.0, 0.0, 1.0, 0.0]))
    assert mpc.last_status == "ok" and np.all(u >= 0) and np.all(u <= P.max_pwm)


def test_config_errors_are_named() -> None:
    with pytest.raises(ValueError, match="horizon"):
        FtMpcConfig(horizon=0)
    with pytest.raises(ValueError, match="weights"):
        FtMpcConfig(r_pwm=0.0)
    with pytest.raises(ValueError, match="max_position_error_m"):
        FtMpcConfig(max_position_error_m=0.0)
