"""Benchmark: one LBMPC tick (dual-EKF update + the three axis QPs), p50/p99/max over a closed loop.

The plant is the nominal LBMPC model itself with a +6 % thrust gain (seed 002's ground effect) and
measurement noise, flying seed 002 §VI-B's steps (x = −1 m ↔ +1 m every 3.5 s) at 40 Hz, so the oracle
learns and the Hessian changes every tick. Only :meth:`LbmpcController.step` is timed (wall clock, and
the thread's CPU time, which other processes on a loaded machine do not inflate; the learned
model's prediction and Hessian, the solver set-ups and solves, the EKF, the setpoint); the goal is
p99 ≤ 1 ms (seed 002 needed 25 ms on a 1.6 GHz Atom with LSSOL).

Run: ``.venv/bin/python -m companion.benches.bench_lbmpc_step [--steps 4000] [--solver daqp]``.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Sequence

import numpy as np

from companion.controller_configs import controller_config
from companion.controllers.base import ControlContext
from companion.controllers.lbmpc.lbmpc import LbmpcController
from companion.references import Waypoints
from mavlink_bridge.frames import euler_to_quat
from mavlink_bridge.types import VehicleState


def run(steps: int = 4000, solver: str = "daqp", warmup: int = 100, seed: int = 0) -> dict[str, np.ndarray]:
    """Fly the benchmark loop; per-tick times (s) of step(), its QP and EKF parts, and the solver."""
    ctrl = LbmpcController.from_config(controller_config("lbmpc", {"solver": solver}))
    m = ctrl.model
    dt = ctrl.config.dt_s
    b_true = m.B.copy()
    b_true[8:10, 2] *= 1.06
    rng = np.random.default_rng(seed)
    noise = np.array([0.003, 0.002, 0.003, 0.002, 0.003])
    points = [(-1.0, 0.0, -1.0), (1.0, 0.0, -1.0)] * (steps // 280 + 2)
    ref = Waypoints(points_ned_m=tuple(points), max_speed_m_s=50.0, max_accel_m_s2=500.0, dwell_s=3.5)
    x = m.equilibrium((-1.0, 0.0, -1.0))
    times: dict[str, list[float]] = {"step": [], "cpu": [], "qp": [], "ekf": [], "solver": []}
    for i in range(steps + warmup):
        t = i * dt
        yn = m.C @ x + rng.normal(size=5) * noise
        state = VehicleState(
            t, (yn[0], yn[2], yn[4]), (x[1], x[5], x[9]), euler_to_quat(yn[3], yn[1], 0.0), (x[7], x[3], 0.0)
        )
        c0 = time.thread_time()
        t0 = time.perf_counter()
        out = ctrl.step(ControlContext(t, state, ref))
        elapsed = time.perf_counter() - t0
        cpu = time.thread_time() - c0
        u = np.array([out.log["u_pitch_rad"], out.log["u_roll_rad"], out.log["u_thrust"]])
        x = m.A @ x + b_true @ u + m.k
        if i >= warmup:
            times["step"].append(elapsed)
            times["cpu"].append(cpu)
            times["qp"].append(out.log.get("qp_time_s", math.nan))
            times["ekf"].append(out.log.get("ekf_time_s", math.nan))
            times["solver"].append(out.log.get("solve_time_s", math.nan))
    result = {k: np.array(v) for k, v in times.items()}
    result["thrust_gain_ratio"] = np.array([ctrl.thrust_gain_ratio])
    result["fallbacks"] = np.array([ctrl.fallback_count])
    return result


def main(argv: Sequence[str] | None = None) -> int:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=4000, help="timed ticks (>= 2000)")
    parser.add_argument("--solver", default="daqp")
    args = parser.parse_args(argv)
    steps = max(2000, args.steps)
    r = run(steps, args.solver)
    print(f"LBMPC step, N = 15, 40 Hz, solver {args.solver}, {steps} ticks (closed loop, learning on)")
    print(f"{'part':<28}{'p50 [us]':>10}{'p99 [us]':>10}{'max [us]':>10}")
    for key, label in (
        ("step", "step() = EKF + QP + setpoint"),
        ("cpu", "  its thread CPU time"),
        ("qp", "  QP build + 3 solves"),
        ("ekf", "  dual-EKF update"),
        ("solver", "  solver-reported solve"),
    ):
        v = 1e6 * r[key]
        print(f"{label:<28}{np.percentile(v, 50):>10.1f}{np.percentile(v, 99):>10.1f}{v.max():>10.1f}")
    p99 = 1e3 * float(np.percentile(r["step"], 99))
    print(f"goal p99 <= 1 ms: {'met' if p99 <= 1.0 else 'NOT met'} ({p99:.3f} ms); seed 002: 25 ms on an Atom N270")
    ratio, fallbacks = float(r["thrust_gain_ratio"][0]), int(r["fallbacks"][0])
    print(f"learned thrust gain ratio {ratio:.4f} (plant 1.06), fallbacks {fallbacks}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
