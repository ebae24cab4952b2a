"""Tube MPC (companion/controllers/tube/tube_mpc.py): the error x − x̄ stays in S for every disturbance in
W, the closed loop on the linear model tracks the seed-003 trajectory without violating a constraint
and with a smaller maximum error than the plain MPC, fallbacks like the MPC's, nominal-state policy,
config. ``python tests/companion/controllers/tube/test_tube_mpc.py`` prints the step-time benchmark (not asserted)."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shipped_configs import attitude_limits, model_config, motion_limits, tracking_weights, tube_config

from companion.controller_configs import controller_config
from companion.controllers import CONTROLLERS, MpcController, make_controller
from companion.controllers.attitude_map import (
    acceleration_bounds,
    acceleration_to_attitude,
)
from companion.controllers.base import ControlContext, ControllerConfigError
from companion.controllers.qp_solvers import QpProblem, QpResult, make_solver
from companion.controllers.tube.invariant_sets import TubeSetError
from companion.controllers.tube.tube_mpc import TubeMpcController
from companion.experiments.scenario_config import load_scenario
from companion.references import Hover, TrajectoryPoint, TubeMpcPaperTrajectory
from mavlink_bridge.types import AttitudeSetpoint, PositionTarget, VehicleState

DT = 0.02
CTRL = TubeMpcController()  # the sets are cached; one instance serves the read-only tests
TRAJ = TubeMpcPaperTrajectory()


def vehicle(t: float, x: np.ndarray) -> VehicleState:
    return VehicleState(t, (x[0], x[1], x[2]), (x[3], x[4], x[5]), (1.0, 0.0, 0.0, 0.0))


def w_half_widths(ctrl: TubeMpcController) -> np.ndarray:
    """W in the 6-D layout [p_n, p_e, p_d, v_n, v_e, v_d] (the axis boxes)."""
    w = np.zeros(6)
    for j, tube in enumerate(ctrl.tube.axes):
        w[[j, j + 3]] = tube.rpi.half_widths
    return w


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    vertex_share=st.floats(0.0, 1.0),
    steps=st.integers(1, 400),
)
def test_error_stays_in_the_tube_for_any_disturbance_in_w(seed: int, vertex_share: float, steps: int) -> None:
    """x⁺ = A x + B(ū + K(x − x̄)) + w against x̄⁺ = A x̄ + B ū: x − x̄ ∈ S at every step."""
    ctrl = CTRL
    A, B, K = ctrl.model.A, ctrl.model.B, ctrl.tube_gain
    rng = np.random.default_rng(seed)
    half = w_half_widths(ctrl)
    # worst cases sit on W's vertices: a share of the steps are bang-bang, the rest uniform
    signs = rng.choice([-1.0, 1.0], (steps, 6))
    uniform = rng.uniform(-1.0, 1.0, (steps, 6))
    w = np.where(rng.random((steps, 1)) < vertex_share, signs, uniform) * half
    x_bar = rng.uniform(-1.0, 1.0, 6)
    x = x_bar.copy()  # x̄ is initialised at the measured state
    for k in range(steps):
        u_bar = rng.uniform(-2.0, 2.0, 3)
        x = A @ x + B @ (u_bar + K @ (x - x_bar)) + w[k]
        x_bar = A @ x_bar + B @ u_bar
        assert ctrl.in_tube(x - x_bar), (k, x - x_bar)


def fly(ctrl: Any, seconds: float, accel_bound: float, seed: int = 0) -> dict[str, float]:
    """Closed loop on the linear model with a bounded random disturbance acceleration |w_j| ≤ bound.

    The disturbance is the seed-003 shape: a slow sinusoid plus noise (σ₁ = 0.5 sin(0.1t) + N),
    clipped to the bound.
    """
    rng = np.random.default_rng(seed)
    model = ctrl.model
    cfg = ctrl.config
    x = np.zeros(6)
    x[:3] = TRAJ.sample(0.0).position_ned_m
    u_lo, u_hi = (np.array(b) for b in acceleration_bounds(0.5, cfg.attitude, cfg.limits))
    v_lo, v_hi = (np.array(b) for b in cfg.limits.velocity_box())
    phase = rng.uniform(0.0, 2.0 * math.pi, 3)
    errors, violations, not_in_tube, slack = [], 0, 0, 0.0
    for k in range(int(round(seconds / DT))):
        t = k * DT
        out = ctrl.step(ControlContext(t, vehicle(t, x), TRAJ, 0.5))
        assert out.fallback is None
        u = np.array(out.acceleration_ned_m_s2)
        violations += int(np.any(u < u_lo - 1e-9) or np.any(u > u_hi + 1e-9))
        not_in_tube += int(out.log.get("in_tube", 1.0) != 1.0)
        slack = max(slack, out.log["slack"])
        errors.append(np.linalg.norm(x[:3] - TRAJ.sample(t).position_ned_m))
        w = np.clip(
            accel_bound * (0.7 * np.sin(0.1 * t + phase) + rng.uniform(-0.3, 0.3, 3)), -accel_bound, accel_bound
        )
        x = model.step(x, u, w)
        violations += int(np.any(x[3:] < v_lo - 1e-9) or np.any(x[3:] > v_hi + 1e-9))
    e = np.array(errors)
    return {
        "max_m": float(e.max()),
        "rmse_m": float(np.sqrt(np.mean(e**2))),
        "violations": float(violations),
        "not_in_tube": float(not_in_tube),
        "slack": slack,
    }


def test_tracks_the_paper_trajectory_without_violations_and_beats_the_plain_mpc() -> None:
    bound = 1.0  # = the config's disturbance + mismatch bound: every w lies in W
    tube = TubeMpcController()
    tube_run = fly(tube, TRAJ.duration_s, bound)
    mpc_run = fly(MpcController(), TRAJ.duration_s, bound)
    print(f"\ntube MPC: {tube_run}\nplain MPC: {mpc_run}")
    assert tube_run["violations"] == 0 and tube_run["slack"] < 1e-9
    assert tube_run["not_in_tube"] == 0 and tube.tube_exits == 0 and tube.reinit_counts == {"start": 1}
    assert tube_run["max_m"] < mpc_run["max_m"]  # measured 0.16 m vs 0.38 m
    # the error bound the tube promises: the nominal tracks closely, x − x̄ ∈ S adds at most h_S(e_p)
    assert tube_run["max_m"] < 0.05 + float(np.linalg.norm(tube.tube.position_margin))


def test_active_velocity_limit_holds_under_disturbance_where_the_plain_mpc_breaks_it() -> None:
    limits = motion_limits(max_velocity_horizontal_m_s=1.0)  # the Lissajous leg needs 1.26 m/s east
    tube_run = fly(TubeMpcController(TubeMpcController.default_config(limits=limits)), 40.0, 1.0)
    mpc_run = fly(MpcController(MpcController.default_config(limits=limits)), 40.0, 1.0)
    print(f"\nv_max 1 m/s: tube {tube_run}\nplain MPC {mpc_run}")
    assert tube_run["violations"] == 0
    assert mpc_run["violations"] > 0  # the nominal MPC has no margin for w


def test_nominal_state_policy() -> None:
    ctrl = TubeMpcController()
    traj = Hover((0.0, 0.0, -1.0))
    assert ctrl.nominal_state is None
    x = np.array([0.1, 0.0, -1.0, 0.0, 0.0, 0.0])
    out = ctrl.step(ControlContext(0.0, vehicle(0.0, x), traj, 0.5))
    assert out.log["tube_error_norm"] == 0.0 and out.log["in_tube"] == 1.0
    nominal = ctrl.nominal_state
    assert nominal is not None
    ubar = np.array([out.log["ubar_n"], out.log["ubar_e"], out.log["ubar_d"]])
    ctrl.step(ControlContext(DT, vehicle(DT, x), traj, 0.5))
    np.testing.assert_allclose(ctrl.nominal_state, ctrl.model.A @ nominal + ctrl.model.B @ ubar, atol=1e-12)
    # a jump far outside S re-initialises x̄ at the measurement
    jumped = x + np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    out = ctrl.step(ControlContext(2 * DT, vehicle(2 * DT, jumped), traj, 0.5))
    assert out.log["in_tube"] == 0.0 and out.log["tube_error_norm"] > 0.9
    np.testing.assert_allclose(ctrl.nominal_state, jumped)
    # a gap longer than max_plan_shift_steps does too, and so does reset()
    ctrl.step(ControlContext(5.0, vehicle(5.0, x), traj, 0.5))
    ctrl.reset()
    assert ctrl.nominal_state is None
    ctrl.step(ControlContext(6.0, vehicle(6.0, x), traj, 0.5))
    assert ctrl.reinit_counts == {"start": 2, "left_tube": 1, "time_gap": 1}
    assert ctrl.tube_exits == 1


def test_never_reinitialises_with_an_infinite_scale() -> None:
    ctrl = TubeMpcController(TubeMpcController.default_config(tube=tube_config(reinit_scale=math.inf)))
    traj = Hover((0.0, 0.0, -1.0))
    x = np.array([0.0, 0.0, -1.0, 0.0, 0.0, 0.0])
    ctrl.step(ControlContext(0.0, vehicle(0.0, x), traj, 0.5))
    out = ctrl.step(ControlContext(DT, vehicle(DT, x + np.array([0.5, 0, 0, 0, 0, 0])), traj, 0.5))
    assert out.log["in_tube"] == 0.0 and ctrl.reinit_counts == {"start": 1}
    assert out.log["u0_n"] < out.log["ubar_n"] - 2.0  # K e pulls back: 0.5 m × 6.8 /s²


def test_applied_input_is_nominal_plus_feedback_minus_estimate_through_the_attitude_map() -> None:
    ctrl = TubeMpcController()
    traj = Hover((0.0, 0.0, -1.0))
    w_hat = (0.3, -0.2, 0.1)
    x = np.array([0.0, 0.0, -1.0, 0.0, 0.0, 0.0])
    first = ctrl.step(ControlContext(0.0, vehicle(0.0, x), traj, 0.5, w_hat))
    x_bar = ctrl.nominal_state
    assert x_bar is not None
    ubar_first = np.array([first.log["ubar_n"], first.log["ubar_e"], first.log["ubar_d"]])
    x_meas = x + np.array([0.02, -0.01, 0.0, 0.05, 0.0, -0.02])
    out = ctrl.step(ControlContext(DT, vehicle(DT, x_meas), traj, 0.5, w_hat))
    x_bar = ctrl.model.A @ x_bar + ctrl.model.B @ ubar_first
    ubar = np.array([out.log["ubar_n"], out.log["ubar_e"], out.log["ubar_d"]])
    expected = ubar - np.array(w_hat) + ctrl.tube_gain @ (x_meas - x_bar)
    u = np.array([out.log["u0_n"], out.log["u0_e"], out.log["u0_d"]])
    np.testing.assert_allclose(u, expected, atol=1e-12)
    np.testing.assert_allclose(out.acceleration_ned_m_s2, u, atol=1e-12)  # inside the box: realised as is
    assert out.log["in_tube"] == 1.0
    # seed 003 §3.1's attitude solver is acceleration_to_attitude on the applied input
    cmd = acceleration_to_attitude(tuple(u), 0.0, 0.5, attitude_limits())
    assert isinstance(out.setpoint, AttitudeSetpoint)
    assert out.setpoint.attitude_wxyz == pytest.approx(cmd.setpoint.attitude_wxyz, abs=1e-12)
    assert out.setpoint.thrust_normalized == pytest.approx(cmd.setpoint.thrust_normalized, abs=1e-12)
    # the nominal input box is U ⊖ K S shifted by ŵ (the nominal plans the net acceleration)
    lo, hi = acceleration_bounds(0.5, attitude_limits(), motion_limits())
    for j, axis in enumerate("ned"):
        margin = ctrl.input_margin[j]
        assert out.log[f"tube_u_lo_{axis}"] == pytest.approx(lo[j] + margin + w_hat[j], abs=1e-12)
        assert out.log[f"tube_u_hi_{axis}"] == pytest.approx(hi[j] - margin + w_hat[j], abs=1e-12)
        assert out.log[f"tube_v_hi_{axis}"] == pytest.approx(ctrl.velocity_bounds[1][j], abs=1e-12)


@pytest.mark.parametrize("limited", ["applied", "nominal"])
def test_the_jerk_limit_holds_the_whole_applied_input_unless_told_nominal(limited: str) -> None:
    """Issue 13: the linear MPC's jerk limit holds its whole input; "applied" gives the tube the same limit."""
    jerk = 10.0  # 0.2 m/s^2 a tick at 50 Hz
    cfg = TubeMpcController.default_config(
        limits=motion_limits(max_jerk_m_s3=jerk), tube=tube_config(rate_limited_input=limited)
    )
    ctrl = TubeMpcController(cfg)
    traj = Hover((0.0, 0.0, -1.0))
    x = np.array([0.0, 0.0, -1.0, 0.0, 0.0, 0.0])
    inputs = [np.array(ctrl.step(ControlContext(0.0, vehicle(0.0, x), traj, 0.5)).acceleration_ned_m_s2)]
    # an error inside S and a jump of the estimate: K e and -w_hat step by ~0.6 m/s^2 on every axis
    x_meas = x + np.array([0.05, -0.05, 0.05, 0.05, -0.05, 0.05])
    for k in (1, 2):
        ctx = ControlContext(k * DT, vehicle(k * DT, x_meas), traj, 0.5, (0.3, -0.3, 0.3))
        out = ctrl.step(ctx)
        assert out.fallback is None and out.log["in_tube"] == 1.0
        inputs.append(np.array(out.acceleration_ned_m_s2))
    steps = np.abs(np.diff(inputs, axis=0)).max(axis=1)
    if limited == "applied":
        assert steps.max() <= jerk * DT + 1e-9, steps
    else:  # only u_bar is limited: the feedback and the estimate pass through at once
        assert steps[0] > 2.0 * jerk * DT, steps


def test_a_bad_rate_limited_input_is_named() -> None:
    with pytest.raises(ValueError, match="rate_limited_input"):
        tube_config(rate_limited_input="both")


def test_offset_free_with_an_exact_disturbance_estimate() -> None:
    ctrl = TubeMpcController()
    traj = Hover((0.0, 0.0, -1.0))
    w = np.array([0.6, -0.4, 0.3])
    x = np.array([0.0, 0.0, -1.0, 0.0, 0.0, 0.0])
    for k in range(250):
        out = ctrl.step(ControlContext(k * DT, vehicle(k * DT, x), traj, 0.5, tuple(w)))
        x = ctrl.model.step(x, np.array(out.acceleration_ned_m_s2), w)
    assert np.abs(x[:3] - (0.0, 0.0, -1.0)).max() < 1e-6
    assert ctrl.tube_exits == 0


def test_an_estimate_beyond_the_design_bound_degrades_that_axis_instead_of_drifting() -> None:
    """ŵ_n = 2.5 m/s² leaves U ⊖ K S shifted by ŵ without 0: north runs on the full box."""
    ctrl = TubeMpcController()
    traj = Hover((0.0, 0.0, -1.0))
    w = np.array([2.5, 0.0, 0.0])
    x = np.array([0.0, 0.0, -1.0, 0.0, 0.0, 0.0])
    for k in range(250):
        out = ctrl.step(ControlContext(k * DT, vehicle(k * DT, x), traj, 0.5, tuple(w)))
        x = ctrl.model.step(x, np.array(out.acceleration_ned_m_s2), w)
    assert out.log["tube_degraded_axes"] == 1.0
    lo, _ = acceleration_bounds(0.5, attitude_limits(), motion_limits())
    assert out.log["tube_u_lo_n"] == pytest.approx(lo[0] + 2.5, abs=1e-12)
    assert out.log["tube_u_lo_e"] == pytest.approx(lo[1] + ctrl.input_margin[1], abs=1e-12)
    assert np.abs(x[:3] - (0.0, 0.0, -1.0)).max() < 1e-3  # holds: −2.5 m/s² is inside the full box


def context(t: float) -> ControlContext:
    return ControlContext(t, vehicle(t, np.array([0.1, 0.0, -1.0, 0.0, 0.0, 0.0])), Hover((0.0, 0.0, -1.0)), 0.5)


def test_forced_failures_replay_the_nominal_plan_then_lqr_then_recover() -> None:
    ctrl = TubeMpcController()
    assert ctrl.step(context(0.0)).fallback is None
    ctrl.fail_next_solve(12)
    outs = [ctrl.step(context(k * DT)) for k in range(1, 13)]
    assert [o.fallback for o in outs[:10]] == ["solver_failed:shifted_plan"] * 10
    assert [o.fallback for o in outs[10:]] == ["solver_failed:lqr"] * 2
    assert ctrl.fallback_counts == {"solver_failed:shifted_plan": 10, "solver_failed:lqr": 2}
    assert all(isinstance(o.setpoint, AttitudeSetpoint) for o in outs)
    out = ctrl.step(context(13 * DT))
    assert out.fallback is None and ctrl.reinit_counts["fallback"] == 2  # x̄ := x after each LQR tick


def test_first_tick_failure_goes_to_lqr() -> None:
    ctrl = TubeMpcController()
    ctrl.fail_next_solve()
    out = ctrl.step(context(0.0))
    assert out.fallback == "solver_failed:lqr" and out.acceleration_ned_m_s2[0] < 0.0


class ExplodingSolver:
    name = "exploding"

    def __init__(self, mode: str) -> None:
        self.mode = mode
        self.inner = make_solver("daqp")

    def setup(self, problem: QpProblem) -> None:
        self.inner.setup(problem)

    def update(self, f: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
        if self.mode == "raise":
            raise RuntimeError("segfault-ish")
        self.inner.update(f, lower, upper)

    def solve(self) -> QpResult:
        result = self.inner.solve()
        if self.mode == "nan":
            return result._replace(x=np.full_like(result.x, np.nan))
        return result._replace(status_ok=False, status="infeasible")

    def reset(self) -> None:
        self.inner.reset()


@pytest.mark.parametrize("mode", ["raise", "nan", "status"])
def test_injected_failing_solver_never_raises(mode: str) -> None:
    ctrl = TubeMpcController(solver=ExplodingSolver(mode))
    outs = [ctrl.step(context(DT * k)) for k in range(5)]
    assert all(o.fallback is not None and o.fallback.endswith(":lqr") for o in outs)


def test_bad_state_or_reference_fall_back_without_raising() -> None:
    ctrl = TubeMpcController()
    nan = VehicleState(0.0, (math.nan, 0.0, 0.0), (0.0, 0.0, 0.0), (1, 0, 0, 0))
    assert ctrl.step(ControlContext(0.0, nan, Hover(), 0.5)).fallback == "non_finite_state:hover"

    class Broken:
        duration_s = 1.0

        def sample(self, t_s: float) -> TrajectoryPoint:
            raise ValueError("no reference")

    assert ctrl.step(ControlContext(0.0, vehicle(0.0, np.zeros(6)), Broken(), 0.5)).fallback == "exception:hover"
    # a lost state replays the plan, then hovers: never the LQR on a stale state
    ctrl = TubeMpcController()
    assert ctrl.step(context(0.0)).fallback is None
    lost = VehicleState(0.0, (0.0, 0.0, math.nan), (0.0, 0.0, 0.0), (1, 0, 0, 0))
    labels = [ctrl.step(ControlContext(DT * k, lost, Hover(), 0.5)).fallback for k in range(1, 13)]
    assert labels[:10] == ["non_finite_state:shifted_plan"] * 10
    assert labels[10:] == ["non_finite_state:hover"] * 2


def test_acceleration_setpoint_kind() -> None:
    out = TubeMpcController(TubeMpcController.default_config(setpoint="acceleration")).step(context(0.0))
    assert isinstance(out.setpoint, PositionTarget) and out.setpoint.acceleration_ned_m_s2 is not None


def test_registry_config_file_and_errors() -> None:
    assert CONTROLLERS["tube_mpc"] == TubeMpcController.from_config
    ctrl = make_controller(controller_config("tube_mpc"))
    assert isinstance(ctrl, TubeMpcController) and ctrl.config == TubeMpcController().config  # the file is the default
    with pytest.raises(ControllerConfigError, match="gain_positon"):
        make_controller(controller_config("tube_mpc", {"tube": {"gain_positon": [1.0, 1.0, 1.0]}}))
    with pytest.raises(ControllerConfigError, match="attitude_lag"):
        TubeMpcController(TubeMpcController.default_config(model=model_config(attitude_lag=True)))
    with pytest.raises(ControllerConfigError, match="not 'tube_mpc'"):
        TubeMpcController.from_config({"controller": "mpc"})


def test_disturbance_too_large_for_the_constraints_is_named() -> None:
    # the seed's σ₁ ≈ 0.5 N sin + noise on 0.318 kg → ~2.5 m/s²: more than the 35° tilt box leaves
    paper = {"tube": {"disturbance_accel_m_s2": [2.5, 2.5, 2.5], "model_mismatch_accel_m_s2": [0.0, 0.0, 0.0]}}
    with pytest.raises(TubeSetError, match=r"axis 'n': velocity bound|axis 'n': acceleration bound"):
        make_controller(controller_config("tube_mpc", paper))
    with pytest.raises(TubeSetError, match=r"axis 'd': velocity bound \[-2, 0.3\] m/s"):
        TubeMpcController(TubeMpcController.default_config(limits=motion_limits(max_velocity_down_m_s=0.3)))
    with pytest.raises(TubeSetError, match=r"axis 'n': acceleration bound .* m/s\^2"):
        TubeMpcController(TubeMpcController.default_config(limits=motion_limits(max_accel_horizontal_m_s2=1.2)))


class _StackOnly:
    """The same reference without ``preview_pieces``: the controller samples it as a stack."""

    def __init__(self, inner: TubeMpcPaperTrajectory) -> None:
        self._inner = inner
        self.duration_s = inner.duration_s

    def sample(self, t_s: float) -> TrajectoryPoint:
        return self._inner.sample(t_s)

    def evaluate_stack(self, t_s: np.ndarray) -> np.ndarray:
        return self._inner.evaluate_stack(t_s)


def test_the_preview_pieces_path_gives_the_stack_path_s_results_to_1e_9() -> None:
    """update_from_pieces (cached per-segment maps) vs the sampled stack: same u, ū, x̄ on every tick."""
    fast, slow = TubeMpcController(), TubeMpcController()
    stack_only = _StackOnly(TRAJ)
    rng = np.random.default_rng(3)
    x = np.zeros(6)
    worst = 0.0
    for k in range(1500):  # 30 s: take-off, the point-to-point leg, its blend and the Lissajous leg
        t = k * DT
        w_hat = tuple(0.4 * np.sin(0.1 * t + np.arange(3)))
        a = fast.step(ControlContext(t, vehicle(t, x), TRAJ, 0.45, w_hat))
        b = slow.step(ControlContext(t, vehicle(t, x), stack_only, 0.45, w_hat))
        assert a.fallback is None and b.fallback is None
        keys = [key for key in b.log if key != "solve_time_s"]
        worst = max(worst, *(abs(a.log[key] - b.log[key]) for key in keys))
        worst = max(worst, *(abs(p - q) for p, q in zip(a.acceleration_ned_m_s2, b.acceleration_ned_m_s2, strict=True)))
        x = fast.model.step(x, np.array(a.acceleration_ned_m_s2), rng.uniform(-0.5, 0.5, 3))
    assert worst < 1e-9


def test_the_log_keeps_the_nominal_state() -> None:
    ctrl = TubeMpcController()
    x = np.array([0.3, -0.2, -1.0, 0.1, 0.0, 0.0])
    ctrl.step(ControlContext(0.0, vehicle(0.0, x), TRAJ, 0.5))
    before = ctrl.nominal_state
    out = ctrl.step(ControlContext(DT, vehicle(DT, x), TRAJ, 0.5))
    logged = [out.log[f"xbar_{k}"] for k in ("n", "e", "d", "vn", "ve", "vd")]
    after = ctrl.nominal_state
    assert before is not None and after is not None
    assert np.allclose(logged, after, atol=0.0)  # the x̄ this tick used (it advances at the next one)
    assert not np.allclose(logged, before)  # x̄ moved with the nominal input


_ENTRY = load_scenario("tube_mpc_paper").controller("tube_mpc")
PAPER = controller_config(str(_ENTRY.config_path), _ENTRY.overrides)  # tube_mpc.toml + the scenario's overrides
PAPER_CTRL = make_controller(PAPER)


def test_the_scenario_s_tube_config_builds_with_the_paper_s_drag_and_its_hover_thrust() -> None:
    ctrl = PAPER_CTRL
    assert isinstance(ctrl, TubeMpcController)
    assert ctrl.model.drag_per_s == pytest.approx(0.602 / 0.318, rel=1e-3)
    assert ctrl.config.tube.design_hover_thrust == pytest.approx(0.40)
    # U ⊖ K S at the design hover thrust: the vertical box of a 55° tilt limit holds the margin there ...
    lo, hi = acceleration_bounds(0.40, ctrl.config.attitude, ctrl.config.limits)
    assert lo[2] + ctrl.input_margin[2] < 0.0 < hi[2] - ctrl.input_margin[2]
    # ... and not at PX4's default 0.5 (the check names the axis)
    paper_tube = dict(PAPER["tube"], design_hover_thrust=0.5)
    with pytest.raises(TubeSetError, match=r"axis 'd': acceleration bound"):
        make_controller({**PAPER, "tube": paper_tube})
    with pytest.raises(ControllerConfigError, match="design_hover_thrust"):
        make_controller({**PAPER, "tube": dict(PAPER["tube"], design_hover_thrust=1.2)})


def test_the_scenario_s_disturbance_box_holds_the_wind_and_its_periodic_term() -> None:
    """Seed 003's 3.5 m/s wind (6.6 m/s²) plus 0.5 N on 0.318 kg: 8.2 m/s² north, more than the square's 7.4."""
    w = np.array([8.2, 0.3, 0.5])
    traj = Hover((0.0, 0.0, -2.5))
    drift = {}
    for box in ("disturbance", "square"):
        ctrl = make_controller({**PAPER, "attitude": dict(PAPER["attitude"], horizontal_box=box)})
        assert isinstance(ctrl, TubeMpcController)
        x = np.array([0.0, 0.0, -2.5, 0.0, 0.0, 0.0])
        for k in range(250):
            out = ctrl.step(ControlContext(k * DT, vehicle(k * DT, x), traj, 0.40, tuple(w)))
            x = ctrl.model.step(x, np.array(out.acceleration_ned_m_s2), w)
        drift[box] = float(np.abs(x[:3] - (0.0, 0.0, -2.5)).max())
        if box == "disturbance":
            assert out.log["u_box_n"] > 10.0 and out.log["u0_n"] == pytest.approx(-8.2, abs=1e-3)
            assert out.log["tube_degraded_axes"] == 0.0  # U ⊖ K S + ŵ still holds 0 on every axis
    assert drift["disturbance"] < 1e-3 < 1.0 < drift["square"]


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), vertex_share=st.floats(0.0, 1.0), steps=st.integers(1, 400))
def test_the_scenario_s_error_stays_in_its_tube_for_any_disturbance_in_w(
    seed: int, vertex_share: float, steps: int
) -> None:
    """The property for the scenario's tube (drag in A, its W and K), through step() itself.

    The vehicle is the controller's own model with u the applied input and w ∈ W (W's box
    on the ZOH model, drawn at its vertices or uniformly); x̄ starts at x; e = x − x̄ must
    stay in S on every tick, so the controller never logs an exit.
    """
    ctrl = PAPER_CTRL
    assert isinstance(ctrl, TubeMpcController)
    ctrl.reset()
    rng = np.random.default_rng(seed)
    half = w_half_widths(ctrl)
    signs = rng.choice([-1.0, 1.0], (steps, 6))
    w = np.where(rng.random((steps, 1)) < vertex_share, signs, rng.uniform(-1.0, 1.0, (steps, 6))) * half
    x = np.zeros(6)
    x[:3] = TRAJ.sample(10.0).position_ned_m
    exits = ctrl.tube_exits
    for k in range(steps):
        t = 10.0 + k * DT  # on the Lissajous leg
        out = ctrl.step(ControlContext(t, vehicle(t, x), TRAJ, 0.40))
        assert out.fallback is None and out.log["in_tube"] == 1.0, (k, out.log["tube_error_norm"])
        x = ctrl.model.A @ x + ctrl.model.B @ np.array(out.acceleration_ned_m_s2) + ctrl.model.d + w[k]
    assert ctrl.tube_exits == exits


def benchmark_step(steps: int = 3500, repeats: int = 3) -> dict[str, float]:
    """Step time (µs) of the tube MPC and the plain MPC on the recorded paper-trajectory loop."""
    report: dict[str, float] = {}
    stiff = tracking_weights(position=(50.0, 50.0, 50.0), velocity=(5.0, 5.0, 5.0))
    runs = {"tube_mpc": TubeMpcController, "mpc": MpcController}
    for name, factory in runs.items():
        samples = []
        for _ in range(repeats):
            ctrl = factory()
            rng = np.random.default_rng(0)
            x = np.zeros(6)
            for k in range(steps):
                t = k * DT
                ctx = ControlContext(t, vehicle(t, x), TRAJ, 0.5)
                t0 = time.perf_counter_ns()
                out = ctrl.step(ctx)
                samples.append(time.perf_counter_ns() - t0)
                w = np.clip(0.7 * np.sin(0.1 * t + np.arange(3)) + rng.uniform(-0.3, 0.3, 3), -1.0, 1.0)
                x = ctrl.model.step(x, np.array(out.acceleration_ned_m_s2), w)
        us = np.array(samples) / 1e3
        for q in (50, 99):
            report[f"{name}_p{q}_us"] = float(np.percentile(us, q))
        report[f"{name}_max_us"] = float(us.max())
    for name, ctrl in (
        ("tube_mpc", TubeMpcController()),
        ("mpc", MpcController()),
        ("mpc_stiff", MpcController(MpcController.default_config(weights=stiff))),
    ):
        run = fly(ctrl, TRAJ.duration_s, 1.0)
        report[f"{name}_max_error_m"] = run["max_m"]
        report[f"{name}_rmse_m"] = run["rmse_m"]
        report[f"{name}_violations"] = run["violations"]
    return report


if __name__ == "__main__":
    for key, value in benchmark_step().items():
        print(f"{key:28s} {value:10.4f}")
