"""``companion bench tcmpc_step``: the onboard attitude TCMPC's sample time beside seed 000's Table 4.

The plant side (``python -m plant_sitl.bench_tcmpc``, a separate process: the companion never imports the
plant) flies the loop on ``tcmpc_handmade`` and times the whole onboard sample (measure, re-linearise,
discretise, condense, 10 Hildreth sweeps, output), its C part, its numpy reference and the bare Hildreth solve,
and dumps the QPs. This side solves the same QPs with DAQP (the exact dual active-set solver of
``companion/controllers/qp_solvers.py``), times it, and reports Hildreth's distance to DAQP's optimum after 10
sweeps (cold start, and the move the loop flew warm-started). Paper figures [paper Table 4, "iteration time"
per control signal on an ARM A53]: TCMPC 45 us, AEMPC 88 us, EMPC 149 us. Goal (issue 16): whole step p99 <=
100 us on this machine. The rows of the baselines (SIM_INNER_LOOP 8: EMPC, AEMPC, explicit gains) come from the
same plant run; the companion's position TCMPC (``companion/controllers/tcmpc_position.py``, Ts = 0.2 s) is timed
here on a point-mass flight of waypoint legs (reference preview + QP set-up + DAQP solve per sample, and the whole
controller tick that samples). Goal (issue 16): position step p99 <= 1 ms.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from companion.controllers import make_controller
from companion.controllers.base import ControlContext
from companion.controllers.qp_solvers import DaqpSolver, QpProblem
from companion.controllers.tcmpc_position import TcmpcPositionController
from companion.references import from_config
from mavlink_bridge.types import VehicleState

PAPER_TABLE_4_US = {"TCMPC": 45.0, "AEMPC": 88.0, "EMPC": 149.0}


def _daqp_all(data: Any) -> tuple[np.ndarray, list[float]]:
    """DAQP on every dumped QP (setup + solve each: H changes every sample); answers and times."""
    xs, times = [], []
    for E, F, M, gamma in zip(data["E"], data["F"], data["M"], data["gamma"], strict=True):
        n = E.shape[0]
        lower = np.concatenate((np.full(n, -np.inf), np.full(M.shape[0], -1e30)))
        upper = np.concatenate((np.full(n, np.inf), gamma))
        t0 = time.perf_counter()
        solver = DaqpSolver()
        solver.setup(QpProblem(E, F, M, lower, upper))
        res = solver.solve()
        times.append(time.perf_counter() - t0)
        xs.append(res.x if res.status_ok else np.full(n, np.nan))
    return np.array(xs), times


def position_step_times(seconds: float = 120.0, replays: int = 15) -> dict[str, dict[str, float]]:
    """The position TCMPC on a point mass through waypoint legs, ticked at 50 Hz: its 5 Hz samples timed [us].

    ``position_tick_min_of_replays``: the fastest of ``replays`` + 1 runs of each sampling tick from the same
    controller memory (as the onboard step's replays).
    """
    ctrl = make_controller({"controller": "tcmpc_position"})
    assert isinstance(ctrl, TcmpcPositionController)
    points = [[0.0, 0.0, -1.0], [6.0, 0.0, -1.0], [6.0, 4.0, -3.0], [0.0, 4.0, -1.0], [0.0, 0.0, -1.0]]
    ref = from_config({"name": "waypoints", "points_ned_m": points, "max_speed_m_s": 3.0, "max_accel_m_s2": 2.0})
    x = np.array([0.0, 0.0, -1.0, 0.0, 0.0, 0.0])
    sample_s, tick_s, best_s = [], [], []
    dt = 0.02
    memory = ("_u_prev", "_x_prev", "_t_sample", "_held", "_last_yaw")
    for k in range(int(seconds / dt)):
        t = k * dt
        state = VehicleState(t, (x[0], x[1], x[2]), (x[3], x[4], x[5]), (1.0, 0.0, 0.0, 0.0))
        ctx = ControlContext(t % ref.duration_s, state, ref, 0.45)
        before = [getattr(ctrl, m) for m in memory]
        t0 = time.perf_counter()
        out = ctrl.step(ctx)
        took = time.perf_counter() - t0
        if out.log.get("sample") == 1.0:
            sample_s.append(ctrl.last_sample_s)
            tick_s.append(took)
            after, best = [getattr(ctrl, m) for m in memory], took
            for _ in range(replays):  # the same tick from the same memory: its cost without the machine's noise
                for m, v in zip(memory, before, strict=True):
                    setattr(ctrl, m, v)
                t0 = time.perf_counter()
                ctrl.step(ctx)
                best = min(best, time.perf_counter() - t0)
            for m, v in zip(memory, after, strict=True):
                setattr(ctrl, m, v)
            best_s.append(best)
        x[3:] += np.array(out.acceleration_ned_m_s2) * dt
        x[:3] += x[3:] * dt
    res = {}
    for name, v in (("position_sample", sample_s), ("position_tick", tick_s), ("position_tick_min_of_replays", best_s)):
        us = np.array(v) * 1e6
        res[name] = {"p50_us": float(np.median(us)), "p99_us": float(np.quantile(us, 0.99)), "n": float(us.size)}
    return res


def _stats(values: np.ndarray) -> str:
    v = values[np.isfinite(values)]
    return f"p50 {np.median(v):.3g}  p99 {np.quantile(v, 0.99):.3g}  max {v.max():.3g}"


def run(seconds: float = 12.0) -> dict[str, Any]:
    """Plant timings + DAQP on the same QPs; the summary."""
    with tempfile.TemporaryDirectory() as tmp:
        dump = Path(tmp) / "tcmpc_qps.npz"
        out = subprocess.run(
            [sys.executable, "-m", "plant_sitl.bench_tcmpc", "--seconds", str(seconds), "--dump", str(dump)],
            capture_output=True,
            text=True,
            timeout=600,
            check=True,
        )
        plant = json.loads(out.stdout.strip().splitlines()[-1])
        with np.load(dump) as data:
            exact, daqp_times = _daqp_all(data)
            cold = data["hildreth10_cold"]
            flown = data["flown_warm"]
            M, gamma = data["M"], data["gamma"]
    dist_cold = np.linalg.norm(cold - exact, axis=1)
    dist_flown = np.linalg.norm(flown - exact, axis=1)
    viol = np.max(np.einsum("kmn,kn->km", M, cold) - gamma, axis=1).clip(min=0.0)
    daqp_us = np.array(daqp_times) * 1e6
    return {
        "plant": plant,
        "daqp": {"p50_us": float(np.median(daqp_us)), "p99_us": float(np.quantile(daqp_us, 0.99))},
        "distance_cold": dist_cold,
        "distance_flown": dist_flown,
        "violation_cold": viol,
        "position": position_step_times(),
        "load_average": os.getloadavg(),
    }


def format_report(r: dict[str, Any]) -> str:
    """The table."""
    p = r["plant"]
    rows = [
        ("whole onboard step (update: measure + eq 4-13 + Hildreth 10 + output)", p["step"]),
        (f"  the same, fastest of {p['replays']} runs of each sample", p["step_min_of_replays"]),
        ("  its C part (tcmpc.c: re-linearise, discretise, condense, Hildreth 10)", p["c_sample"]),
        ("  numpy reference of the same sample (tcmpc_model + HildrethSolver)", p["numpy_step"]),
        ("bare Hildreth, 10 sweeps, cold (same QPs)", p["hildreth"]),
        ("DAQP setup + solve (same QPs, exact)", r["daqp"]),
        ("EMPC whole onboard step (SIM_INNER_LOOP 8, BMPC_MODE 0: explicit gain)", p["empc_step"]),
        ("AEMPC whole onboard step (BMPC_MODE 1: Laguerre, explicit gain)", p["aempc_step"]),
        ("position TCMPC sample, companion (preview + QP set-up + DAQP), Ts 0.2 s", r["position"]["position_sample"]),
        ("  the whole controller tick that samples (+ attitude map)", r["position"]["position_tick"]),
        ("  the same, fastest of 16 runs of each sampling tick", r["position"]["position_tick_min_of_replays"]),
    ]
    width = max(len(k) for k, _ in rows)
    lines = [
        f"  QP: {p['qp_shape']['variables']} moves x {p['qp_shape']['inequalities']} inequalities; "
        f"{p['samples']} samples, {p['active_samples']} with a constraint active; clipped moves {p['clipped_moves']}",
        f"  {'':{width}}  {'p50 us':>9} {'p99 us':>9}",
    ]
    for name, t in rows:
        lines.append(f"  {name.ljust(width)}  {t['p50_us']:9.1f} {t['p99_us']:9.1f}")
    lines.append(
        "  seed 000 Table 4, per control signal (ARM A53): "
        + ", ".join(f"{k} {v:.0f} us" for k, v in PAPER_TABLE_4_US.items())
    )
    for key, what in (("step", "as run"), ("step_min_of_replays", "fastest of the replays")):
        p99 = p[key]["p99_us"]
        lines.append(f"  goal whole step p99 <= 100 us, {what}: {'met' if p99 <= 100.0 else 'NOT met'} ({p99:.1f} us)")
    for key, what in (("position_tick", "as run"), ("position_tick_min_of_replays", "fastest of the replays")):
        p99 = r["position"][key]["p99_us"]
        verdict = "met" if p99 <= 1000.0 else "NOT met"
        lines.append(f"  goal position step p99 <= 1 ms, {what}: {verdict} ({p99:.1f} us)")
    lines.append("  Hildreth's distance |dU - dU*| to DAQP's optimum [N, N m], over the samples:")
    lines.append(f"    10 sweeps cold:                {_stats(r['distance_cold'])}")
    lines.append(f"    flown (10 sweeps, warm start): {_stats(r['distance_flown'])}")
    lines.append(f"    10 sweeps cold, worst constraint violation: {_stats(r['violation_cold'])}")
    la = r["load_average"]
    lines.append(f"  machine load average {la[0]:.1f} / {la[1]:.1f} / {la[2]:.1f} on {os.cpu_count()} CPUs")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry."""
    ap = argparse.ArgumentParser(description="onboard TCMPC sample time vs seed 000 Table 4")
    ap.add_argument("--seconds", type=float, default=12.0, help="simulated flight (50 samples per second)")
    args = ap.parse_args(argv)
    print(format_report(run(args.seconds)))
    return 0


__all__ = ["PAPER_TABLE_4_US", "format_report", "main", "run"]
