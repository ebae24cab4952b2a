"""``companion bench tube_step``: the tube MPC's step time on its scenario, and its offline set computation.

Method (as :mod:`companion.benches.bench_mpc`): the scenario's tube controller
(``configs/scenarios/tube_mpc_paper.toml``
→ ``configs/controllers/tube_mpc_paper.toml``) flies the scenario's reference in closed loop against its own
linear prediction model for ``steps`` ticks (3500 = the 70 s mission), with the scenario's disturbance
σ = a sin(ω t) + N(0, s²) per axis (force / mass, clipped to ε_D / √3 as plant_sitl does) and a disturbance
estimate that lags it (a first-order filter, so the tightened bounds move every tick as in flight). The recorded
contexts are then replayed ``repeats`` times from ``reset()``; each tick's time is ``perf_counter_ns`` around
``step()``, reported as the per-tick minimum over the replays (removes preemptions of a shared machine, keeps the
cost of hard QPs) and, unfiltered, as the median of the replays' p99. The scenario's linear MPC replays the same
contexts for comparison.

Offline: the mRPI sets and the controller's set-up, cold (the set cache emptied) and warm (cached).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from companion.benches.bench_mpc import replay_step_times, single_threaded_blas
from companion.controller_configs import controller_config
from companion.controllers import make_controller
from companion.controllers.base import ControlContext, Controller
from companion.controllers.tube import invariant_sets
from companion.controllers.tube.invariant_sets import translational_tube
from companion.controllers.tube.tube_mpc import AXES, TubeMpcController
from companion.experiments.scenario_config import Scenario, load_scenario
from companion.references import Trajectory, from_config
from mavlink_bridge.types import VehicleState

GOAL_P99_US = 1000.0
"""Issue 4's bar for the tube MPC step p99."""


def _build(scenario: Scenario, label: str) -> Controller:
    entry = scenario.controller(label)
    return make_controller(controller_config(str(entry.config_path), entry.overrides))


def _disturbance(scenario: Scenario, steps: int, dt_s: float, seed: int, mass_kg: float) -> np.ndarray:
    """(steps, 3) m/s²: the plant's σ law at the scenario's SIM_DIST_* parameters, one draw per tick."""
    p = scenario.vehicle_params
    amp, omega, sigma = (float(p.get(k, 0.0)) for k in ("SIM_DIST_AMP", "SIM_DIST_OMG", "SIM_DIST_SIG"))
    bound = float(p.get("SIM_DIST_F_BND", 0.0)) / math.sqrt(3.0)
    t = dt_s * np.arange(steps)[:, None]
    force = amp * np.sin(omega * t) + sigma * np.random.default_rng(seed).standard_normal((steps, 3))
    return np.clip(force, -bound, bound) / mass_kg if bound > 0.0 else np.zeros((steps, 3))


def record(
    scenario: Scenario, steps: int = 3500, seed: int = 0, mass_kg: float = 0.318
) -> tuple[list[ControlContext], float]:
    """Closed-loop contexts of the tube controller on its linear model; also the loop's RMSE (m)."""
    ctrl = _build(scenario, "tube_mpc")
    assert isinstance(ctrl, TubeMpcController)
    model, dt = ctrl.model, ctrl.config.dt_s
    hover = ctrl.config.tube.design_hover_thrust
    traj: Trajectory = from_config(scenario.mission.segments[0].trajectory)
    w = _disturbance(scenario, steps, dt, seed, mass_kg)
    x = np.zeros(model.nx)
    x[:3] = traj.sample(0.0).position_ned_m
    w_hat = np.zeros(3)
    lag = dt / 1.0  # the estimate follows the disturbance with a 1 s time constant
    contexts, errors = [], []
    for k in range(steps):
        t = k * dt
        state = VehicleState(t, (x[0], x[1], x[2]), (x[3], x[4], x[5]), (1.0, 0.0, 0.0, 0.0))
        ctx = ControlContext(t, state, traj, hover, (float(w_hat[0]), float(w_hat[1]), float(w_hat[2])))
        out = ctrl.step(ctx)
        contexts.append(ctx)
        errors.append(float(np.linalg.norm(x[:3] - np.array(traj.sample(t).position_ned_m))))
        x = model.step(x, np.array(out.acceleration_ned_m_s2), w[k])
        w_hat += lag * (w[k] - w_hat)
    return contexts, float(np.sqrt(np.mean(np.square(errors))))


def time_steps(ctrl: Controller, contexts: Sequence[ControlContext], repeats: int) -> dict[str, float]:
    """p50/p99/max (µs) of the per-tick minimum over ``repeats`` replays, and the median raw p99."""
    best, raw_p99 = replay_step_times(ctrl, contexts, max(1, repeats))
    us = best / 1e3
    return {
        "p50_us": float(np.percentile(us, 50)),
        "p99_us": float(np.percentile(us, 99)),
        "max_us": float(us.max()),
        "raw_p99_us": raw_p99,
        "steps": float(len(contexts)),
    }


def offline_times(scenario: Scenario, repeats: int = 5) -> dict[str, float]:
    """Median ms of: the three axis tubes (cold cache), the controller set-up cold, and warm."""
    entry = scenario.controller("tube_mpc")
    table = controller_config(str(entry.config_path), entry.overrides)
    ctrl = make_controller(table)
    assert isinstance(ctrl, TubeMpcController)
    tc = ctrl.config.tube
    bound = np.add(tc.disturbance_accel_m_s2, tc.model_mismatch_accel_m_s2)
    weights = (np.array(tc.gain_position), np.array(tc.gain_velocity), np.array(tc.gain_input))
    sets, cold, warm = [], [], []
    for _ in range(repeats):
        invariant_sets._CACHE.clear()
        t0 = time.perf_counter()
        translational_tube(ctrl.model, bound, weights, tc.epsilon, AXES)
        sets.append(time.perf_counter() - t0)
        invariant_sets._CACHE.clear()
        t0 = time.perf_counter()
        make_controller(table)
        cold.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        make_controller(table)
        warm.append(time.perf_counter() - t0)
    rpi = ctrl.tube.axes[0].rpi
    return {
        "sets_ms": 1e3 * float(np.median(sets)),
        "setup_cold_ms": 1e3 * float(np.median(cold)),
        "setup_warm_ms": 1e3 * float(np.median(warm)),
        "s": float(rpi.s),
        "alpha": rpi.alpha,
        "epsilon": rpi.epsilon,
    }


def run(scenario_name: str = "tube_mpc_paper", steps: int = 3500, repeats: int = 3, seed: int = 0) -> dict[str, Any]:
    """The benchmark as a dict (see the module docstring)."""
    single_threaded_blas()
    scenario = load_scenario(scenario_name)
    contexts, rmse = record(scenario, steps, seed)
    report: dict[str, Any] = {"scenario": scenario.name, "closed_loop_rmse_m": rmse}
    for label in ("tube_mpc", "mpc"):
        ctrl = _build(scenario, label)
        for ctx in contexts[:200]:  # warm caches and the solver's active set
            ctrl.step(ctx)
        report[label] = time_steps(ctrl, contexts, repeats)
        report[label]["fallbacks"] = float(ctrl.fallback_count)
    report["offline"] = offline_times(scenario)
    report["goal_p99_us"] = GOAL_P99_US
    report["goal_met"] = bool(report["tube_mpc"]["p99_us"] <= GOAL_P99_US)
    return report


def format_report(report: dict[str, Any]) -> str:
    """The printed table."""
    off = report["offline"]
    lines = [
        f"Tube MPC step time, scenario {report['scenario']}: {report['tube_mpc']['steps']:.0f} steps of its reference "
        f"on the linear model with the scenario's disturbance (closed-loop RMSE {report['closed_loop_rmse_m']:.3f} m)",
        f"{'controller':<10} {'p50 [us]':>9} {'p99 [us]':>9} {'max [us]':>9} {'raw p99 [us]':>13} {'fallbacks':>10}",
        "(per-tick minimum over the replays; raw p99: median over the replays of each replay's p99)",
    ]
    for label in ("tube_mpc", "mpc"):
        r = report[label]
        lines.append(
            f"{label:<10} {r['p50_us']:9.1f} {r['p99_us']:9.1f} {r['max_us']:9.1f} {r['raw_p99_us']:13.1f} "
            f"{r['fallbacks']:10.0f}"
        )
    lines.append(
        f"offline: mRPI sets of the 3 axes {off['sets_ms']:.1f} ms (s = {off['s']:.0f}, alpha = {off['alpha']:.2e}, "
        f"epsilon = {off['epsilon']:.1e}); controller set-up {off['setup_cold_ms']:.1f} ms cold, "
        f"{off['setup_warm_ms']:.1f} ms with the sets cached"
    )
    verdict = "met" if report["goal_met"] else "NOT met"
    lines.append(f"goal {verdict}: tube MPC step p99 {report['tube_mpc']['p99_us']:.1f} us <= {GOAL_P99_US:.0f} us")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Print the benchmark (``python -m companion.benches.bench_tube_step``)."""
    del argv
    print(format_report(run()))
    return 0


__all__ = ["GOAL_P99_US", "format_report", "main", "offline_times", "record", "run", "time_steps"]


if __name__ == "__main__":
    raise SystemExit(main())
