"""``companion bench tcmpc_step``: the onboard attitude TCMPC's sample time beside seed 000's Table 4.

The plant side (``python -m plant_sitl.bench_tcmpc``, a separate process: the companion never imports the
plant) flies the loop on ``tcmpc_handmade`` and times the whole onboard sample (measure, re-linearise,
discretise, condense, 10 Hildreth sweeps, output), its C part, its numpy reference and the bare Hildreth solve,
and dumps the QPs. This side solves the same QPs with DAQP (the exact dual active-set solver of
``companion/controllers/qp_solvers.py``), times it, and reports Hildreth's distance to DAQP's optimum after 10
sweeps (cold start, and the move the loop flew warm-started). Paper figures [paper Table 4, "iteration time"
per control signal on an ARM A53]: TCMPC 45 us, AEMPC 88 us, EMPC 149 us. Goal (issue 16): whole step p99 <=
100 us on this machine.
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

from companion.controllers.qp_solvers import DaqpSolver, QpProblem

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
