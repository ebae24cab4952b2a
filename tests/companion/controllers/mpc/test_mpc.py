from __future__ import annotations

import math
import shutil
import tomllib
from pathlib import Path

import numpy as np
import pytest
from shipped_configs import attitude_limits, model_config, motion_limits

from companion.controller_configs import controller_config
from companion.controllers import CONTROLLERS, MpcController, make_controller
from companion.controllers.attitude_map import acceleration_to_attitude
from companion.controllers.base import ControlContext, ControllerConfigError
from companion.controllers.qp_solvers import QpProblem, QpResult, make_solver
from companion.estimators import make_estimator
from companion.physics import GRAVITY_M_S2
from companion.references import Circle, Hover, TrajectoryPoint, TubeMpcPaperTrajectory
from mavlink_bridge.resources import set_config_dir
from mavlink_bridge.types import AttitudeSetpoint, PositionTarget, VehicleState

CONFIGS = Path(__file__).resolve().parents[4] / "configs" / "controllers"


def vehicle(t: float, x: np.ndarray) -> VehicleState:
    return VehicleState(t, (x[0], x[1], x[2]), (x[3], x[4], x[5]), (1.0, 0.0, 0.0, 0.0))


def fly(ctrl: MpcController, traj, seconds: float, disturbance=(0.0, 0.0, 0.0), estimator=None):
    """Closed loop on the controller's own linear model; returns position errors (m)."""
    model = ctrl.model
    x = np.zeros(model.nx)
    x[:3] = traj.sample(0.0).position_ned_m
    errors = []
    applied = None
    for k in range(int(round(seconds / model.dt_s))):
        t = k * model.dt_s
        state = vehicle(t, x)
        w = (0.0, 0.0, 0.0)
        if estimator is not None:
            est = estimator.update(t, state, applied)
            state, w = est.state, est.disturbance_accel_ned_m_s2
        out = ctrl.step(ControlContext(t, state, traj, 0.5, w))
        assert out.fallback is None
        applied = out.acceleration_ned_m_s2
        errors.append(np.linalg.norm(x[:3] - np.array(traj.sample(t).position_ned_m)))
        x = model.step(x, np.array(applied), np.array(disturbance))
    return np.array(errors)


def test_tracks_the_tube_mpc_paper_trajectory_on_the_linear_model() -> None:
    traj = TubeMpcPaperTrajectory()
    errors = fly(MpcController(), traj, traj.duration_s)
    rmse = float(np.sqrt(np.mean(errors**2)))
    assert rmse < 0.05, rmse  # the paper's MPC: 0.141 m (with disturbances, on hardware)


def test_offset_free_with_the_kalman_disturbance_estimate() -> None:
    traj = Hover(origin_ned_m=(0.0, 0.0, -1.0))
    w = (0.6, -0.4, 0.3)  # steady wind / model error, m/s²
    nominal = fly(MpcController(), traj, 10.0, disturbance=w)
    offset_free = fly(MpcController(), traj, 10.0, disturbance=w, estimator=make_estimator("kalman"))
    assert nominal[-50:].mean() > 0.03  # the nominal MPC keeps a steady offset
    assert offset_free[-50:].max() < 0.005


def test_setpoint_kinds_and_log() -> None:
    ctx = ControlContext(1.0, vehicle(1.0, np.array([0.2, 0.0, -1.0, 0.0, 0.0, 0.0])), Hover((0.0, 0.0, -1.0)), 0.5)
    out = MpcController().step(ctx)
    assert isinstance(out.setpoint, AttitudeSetpoint)
    q = out.setpoint.attitude_wxyz
    assert q is not None and math.isclose(sum(c * c for c in q), 1.0, rel_tol=1e-12)
    assert out.acceleration_ned_m_s2[0] < 0.0  # 0.2 m north of the target: accelerate south
    for key in ("solve_time_s", "iterations", "qp_objective", "u0_n", "u0_e", "u0_d", "tilt_rad", "fallback"):
        assert math.isfinite(out.log[key])
    full = MpcController(MpcController.default_config(log_full_cost=True)).step(ctx).log
    assert full["cost"] >= full["qp_objective"] and full["cost"] >= 0.0  # the cost is a sum of squares
    target = MpcController(MpcController.default_config(setpoint="acceleration")).step(ctx).setpoint
    assert isinstance(target, PositionTarget) and target.acceleration_ned_m_s2 is not None


def context(t: float) -> ControlContext:
    return ControlContext(t, vehicle(t, np.array([0.1, 0.0, -1.0, 0.0, 0.0, 0.0])), Hover((0.0, 0.0, -1.0)), 0.5)


def test_forced_solver_failures_use_the_shifted_plan_then_lqr() -> None:
    ctrl = MpcController()
    dt = ctrl.config.dt_s
    ok = ctrl.step(context(0.0))
    assert ok.fallback is None
    plan = ctrl.last_plan
    assert plan is not None
    ctrl.fail_next_solve(12)
    outs = [ctrl.step(context(k * dt)) for k in range(1, 13)]
    assert [o.fallback for o in outs[:10]] == ["solver_failed:shifted_plan"] * 10
    np.testing.assert_allclose(outs[0].acceleration_ned_m_s2, plan.inputs[1], atol=1e-12)
    np.testing.assert_allclose(outs[9].acceleration_ned_m_s2, plan.inputs[10], atol=1e-12)
    assert [o.fallback for o in outs[10:]] == ["solver_failed:lqr"] * 2  # beyond max_plan_shift_steps
    assert ctrl.fallback_count == 12
    assert ctrl.fallback_counts == {"solver_failed:shifted_plan": 10, "solver_failed:lqr": 2}
    assert all(isinstance(o.setpoint, AttitudeSetpoint) for o in outs)
    assert ctrl.step(context(13 * dt)).fallback is None  # recovers


def test_first_tick_failure_goes_to_lqr() -> None:
    ctrl = MpcController()
    ctrl.fail_next_solve()
    out = ctrl.step(context(0.0))
    assert out.fallback == "solver_failed:lqr"
    assert out.acceleration_ned_m_s2[0] < 0.0


class ExplodingSolver:
    """A backend that fails in every way it can."""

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
    ctrl = MpcController(solver=ExplodingSolver(mode))
    outs = [ctrl.step(context(0.02 * k)) for k in range(5)]
    assert all(o.fallback is not None and o.fallback.endswith(":lqr") for o in outs)
    assert ctrl.fallback_count == 5


def test_non_finite_state_and_broken_reference_fall_back_to_hover() -> None:
    ctrl = MpcController()
    bad = ControlContext(0.0, VehicleState(0.0, (math.nan, 0.0, 0.0), (0.0, 0.0, 0.0), (1, 0, 0, 0)), Hover(), 0.5)
    out = ctrl.step(bad)
    assert out.fallback == "non_finite_state:hover"
    assert isinstance(out.setpoint, AttitudeSetpoint) and out.setpoint.thrust_normalized == 0.5

    class Broken:
        duration_s = 1.0

        def sample(self, t_s: float) -> TrajectoryPoint:
            raise ValueError("no reference")

    out = ctrl.step(ControlContext(0.0, vehicle(0.0, np.zeros(6)), Broken(), 0.5))
    assert out.fallback == "exception:hover"
    assert ctrl.fallback_count == 2


def test_lost_state_replays_the_plan_but_never_feeds_back_a_stale_state() -> None:
    ctrl = MpcController()
    assert ctrl.step(context(0.0)).fallback is None
    nan = VehicleState(0.0, (0.0, 0.0, math.nan), (0.0, 0.0, 0.0), (1, 0, 0, 0))
    labels = [ctrl.step(ControlContext(0.02 * k, nan, Hover(), 0.5)).fallback for k in range(1, 13)]
    assert labels[:10] == ["non_finite_state:shifted_plan"] * 10
    assert labels[10:] == ["non_finite_state:hover"] * 2  # not the LQR on the last good state


def test_velocity_limit_holds_in_closed_loop() -> None:
    ctrl = MpcController(MpcController.default_config(limits=motion_limits(max_velocity_horizontal_m_s=0.5)))
    model = ctrl.model
    x = np.zeros(6)
    traj = Hover(origin_ned_m=(5.0, 0.0, 0.0))
    speeds = []
    for k in range(300):
        out = ctrl.step(ControlContext(k * 0.02, vehicle(k * 0.02, x), traj, 0.5))
        x = model.step(x, np.array(out.acceleration_ned_m_s2))
        speeds.append(abs(x[3]))
    assert max(speeds) <= 0.5 + 1e-3
    assert max(speeds) > 0.49


def test_attitude_lag_model_tracks_a_circle_on_its_own_dynamics() -> None:
    ctrl = MpcController(MpcController.default_config(model=model_config(attitude_lag=True)))
    traj = Circle(radius_m=1.0, angular_speed_rad_s=0.8, ramp_s=2.0)
    model = ctrl.model
    x = np.zeros(model.nx)
    x[:3] = traj.sample(0.0).position_ned_m
    errors = []
    for k in range(600):
        t = k * 0.02
        # the tilt-acceleration states reach the controller as attitude and body rates
        tilt = acceleration_to_attitude((x[6], x[7], 0.0), 0.0, 0.5, attitude_limits()).setpoint.attitude_wxyz
        assert tilt is not None
        rates = (x[9] / GRAVITY_M_S2, -x[8] / GRAVITY_M_S2, 0.0)
        state = VehicleState(t, (x[0], x[1], x[2]), (x[3], x[4], x[5]), tilt, rates)
        out = ctrl.step(ControlContext(t, state, traj, 0.5))
        assert out.fallback is None
        u = np.array([out.log["u0_n"], out.log["u0_e"], out.log["u0_d"]])
        x = model.step(x, u)
        errors.append(np.linalg.norm(x[:3] - traj.sample(t + 0.02).position_ned_m))
    rmse = float(np.sqrt(np.mean(np.square(errors))))
    assert rmse < 0.05, rmse


def test_registry_and_config_files() -> None:
    assert {"mpc", "lqr", "pid", "tube_mpc", "lbmpc"} <= set(CONTROLLERS)
    for name in CONTROLLERS:  # every registered controller ships a config of the same name
        assert (CONFIGS / f"{name}.toml").is_file(), name
    for path in sorted(CONFIGS.glob("*.toml")):
        with open(path, "rb") as f:
            ctrl = make_controller(tomllib.load(f))
        assert ctrl.fallback_count == 0
    # the shipped file is the default
    assert MpcController().config == MpcController.from_config(controller_config("mpc")).config


def test_config_file_must_be_complete(tmp_path: Path) -> None:
    """The dataclasses have no defaults: a config folder whose file lacks a key names it (no silent fallback)."""
    shutil.copytree(CONFIGS.parent, tmp_path / "configs")
    path = tmp_path / "configs" / "controllers" / "mpc.toml"
    path.write_text(path.read_text().replace("max_jerk_m_s3 = 40.0", ""))
    set_config_dir(tmp_path / "configs")
    try:
        with pytest.raises(ControllerConfigError, match=r"mpc\.limits\.max_jerk_m_s3"):
            MpcController()
        with pytest.raises(ControllerConfigError, match="must be a number"):
            MpcController.default_config(limits={"max_jerk_m_s3": "fast"})
    finally:
        set_config_dir(None)


def test_config_errors_name_the_key() -> None:
    with pytest.raises(ControllerConfigError, match="'positon'"):
        MpcController.from_config({"weights": {"positon": [1.0, 1.0, 1.0]}})
    with pytest.raises(ControllerConfigError, match="horizon"):
        MpcController.from_config({"horizon": 10})
    with pytest.raises(ControllerConfigError, match="'gurobi'"):
        MpcController.from_config({"solver": "gurobi"})
    with pytest.raises(ControllerConfigError, match=r"weights\.position"):
        MpcController.from_config({"weights": {"position": [1.0, 2.0]}})
    with pytest.raises(ControllerConfigError, match="'fuzzy'"):
        make_controller({"controller": "fuzzy"})
    with pytest.raises(ControllerConfigError, match="controller"):
        make_controller({"horizon_steps": 10})
