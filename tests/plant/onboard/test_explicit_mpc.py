"""Seed 000's MPC baselines: EMPC / AEMPC (SIM_INNER_LOOP 8) and the unconstrained MPC (TCMPC_CONSTR 0).

* The explicit gain is the minimiser of the predicted cost, checked against a direct simulation of the
  augmented model (least squares on the stacked errors); the Laguerre functions are orthonormal.
* Attitude steps on the attitude rig (SIM_ATT_RIG) with each baseline.
* TCMPC_CONSTR 0 moves by ``-E^-1 F`` of the TCMPC's own QP and passes the rate bound the TCMPC keeps.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavlink_bridge.frames import euler_to_quat, quat_to_euler
from plant_sitl.onboard.inner_loops.explicit_mpc import (
    AEMPC,
    EMPC,
    ExplicitMpcLoop,
    ExplicitMpcParams,
    explicit_gain,
    laguerre_basis,
    move_parameterisation,
)
from plant_sitl.onboard.inner_loops.registry import plugin
from plant_sitl.onboard.inner_loops.tcmpc_attitude import TcmpcAttitudeLoop, TcmpcAttitudeParams
from plant_sitl.onboard.inner_loops.tcmpc_model import continuous_model, discretise
from plant_sitl.physics.airframe import load_airframe
from plant_sitl.physics.kernel import InnerLoopCommand, Quadrotor

AIRFRAME = load_airframe("tcmpc_handmade")


def test_laguerre_functions_are_orthonormal_and_start_at_sqrt_beta() -> None:
    for alpha in (0.0, 0.3, 0.5):
        basis = laguerre_basis(alpha, 3, 400)
        assert basis.T @ basis == pytest.approx(np.eye(3), abs=1e-9)
        assert basis[0, 0] == pytest.approx(math.sqrt(1 - alpha**2))


@pytest.mark.parametrize("mode", [EMPC, AEMPC])
def test_the_explicit_move_minimises_the_predicted_cost(mode: int) -> None:
    loop = ExplicitMpcLoop(AIRFRAME, ExplicitMpcParams(mode=mode))
    n_pred, n_ctrl = (80, 5) if mode == EMPC else (15, 3)
    a, b = continuous_model(loop.model, (0.0, 0.0, 0.0), 0.0)
    ad, bd = discretise(a, b, loop.ts_s)
    s, r = move_parameterisation(mode, loop.params, n_pred, n_ctrl)
    rng = np.random.default_rng(3)
    dx0, e0 = rng.normal(size=9) * 0.1, rng.normal(size=3) * 0.2

    def errors(theta: np.ndarray) -> np.ndarray:  # velocity-form simulation of the predicted angle errors
        dx, e, out = dx0.copy(), e0.copy(), []
        for i in range(n_pred):
            dx = ad @ dx + bd @ (s[i] @ theta)
            e = e + dx[[0, 2, 4]]
            out.append(e)
        return np.concatenate(out)

    n_theta = s.shape[2]
    base = errors(np.zeros(n_theta))
    cols = np.column_stack([errors(np.eye(n_theta)[k]) - base for k in range(n_theta)])
    chol = np.linalg.cholesky(r)
    theta = np.linalg.lstsq(np.vstack((cols, chol.T)), -np.concatenate((base, np.zeros(n_theta))), rcond=None)[0]
    gain = explicit_gain(ad, bd, s, r)
    assert -gain @ np.concatenate((dx0, e0)) == pytest.approx(s[0] @ theta, rel=1e-7, abs=1e-10)
    assert np.array_equal(gain, loop.gain)


def _rig_step(loop: object, axis: int, step_deg: float, seconds: float = 3.0) -> tuple[float, float, list[float]]:
    quad = Quadrotor(AIRFRAME)
    quad.reset((0.0, 0.0, -1.0), 0.0, rotor_speeds_rad_s=AIRFRAME.hover_rotor_speed_rad_s)
    quad.set_attitude_rig(True)
    quad.set_external_loop(loop)  # type: ignore[arg-type]
    hover = AIRFRAME.hover_thrust_normalized
    quad.advance(1000, InnerLoopCommand(thrust_normalized=hover, armed=True))
    sp = [0.0, 0.0, 0.0]
    sp[axis] = math.radians(step_deg)
    cmd = InnerLoopCommand(attitude_wxyz=euler_to_quat(*sp), thrust_normalized=hover, armed=True)
    peak, rates = 0.0, []
    for _ in range(int(seconds / 0.02)):
        quad.advance(20, cmd)
        s = quad.snapshot()
        peak = max(peak, quat_to_euler(s.attitude_wxyz)[axis] / sp[axis])
        rates.append(abs(s.body_rates_frd_rad_s[axis]))
    final = quat_to_euler(quad.snapshot().attitude_wxyz)[axis]
    return peak, math.degrees(final - sp[axis]), rates


@pytest.mark.parametrize(("mode", "axis", "step_deg"), [(EMPC, 0, 10.0), (EMPC, 2, 15.0), (AEMPC, 1, -10.0)])
def test_the_baselines_fly_attitude_steps_on_the_rig(mode: int, axis: int, step_deg: float) -> None:
    loop = ExplicitMpcLoop(AIRFRAME, ExplicitMpcParams(mode=mode))
    assert loop.rate_hz == pytest.approx(20.0 if mode == EMPC else 50.0)
    peak, final_error_deg, _ = _rig_step(loop, axis, step_deg)
    assert peak < 1.2 and abs(final_error_deg) < 0.2


def test_the_unconstrained_mpc_moves_by_the_qps_unconstrained_optimum_and_passes_the_rate_bound() -> None:
    free = TcmpcAttitudeLoop(AIRFRAME, TcmpcAttitudeParams(tcmpc_constrained=False))
    x = np.array([0.2, 0.5, -0.1, -0.4, 0.3, 0.9, 0.1, -0.05, 0.02])
    target = np.array([-0.3, 0.4, 1.5])
    E, F, _, _ = free.qp(x, 150.0, target)
    z = np.linalg.solve(E, -F)
    assert free.step(x, 150.0, target) == pytest.approx(z[:3], rel=1e-8)  # the C sample, no clip
    assert np.abs(z[:3]).max() > 0.5  # a move the constrained loop may not make
    _, _, rates_free = _rig_step(TcmpcAttitudeLoop(AIRFRAME, TcmpcAttitudeParams(tcmpc_constrained=False)), 2, 60)
    _, _, rates_con = _rig_step(TcmpcAttitudeLoop(AIRFRAME, TcmpcAttitudeParams()), 2, 60)
    assert max(rates_free) > 1.3 and max(rates_con) < 1.05  # eq 13: |r| <= 1 rad/s


def test_sim_inner_loop_8_is_the_baseline_and_bmpc_mode_switches_it_in_flight() -> None:
    entry = plugin(8)
    quad = Quadrotor(AIRFRAME)
    entry.select(quad, ExplicitMpcParams())
    loop = quad.external_loop
    assert isinstance(loop, ExplicitMpcLoop) and loop.rate_hz == pytest.approx(20.0)
    entry.configure(quad, ExplicitMpcParams(mode=AEMPC))
    assert quad.external_loop is loop and loop.rate_hz == pytest.approx(50.0)
    with pytest.raises(ValueError, match="AEMPC_LAMBDA"):
        ExplicitMpcParams(aempc_lambda=-1.0)
