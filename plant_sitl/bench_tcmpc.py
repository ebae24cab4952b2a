"""Timing of the onboard attitude TCMPC (seed 000), the plant side of ``companion bench tcmpc_step``.

``python -m plant_sitl.bench_tcmpc [--seconds S] [--dump FILE.npz]`` flies the loop (SIM_INNER_LOOP 3, 10
Hildreth sweeps) in the kernel on ``tcmpc_handmade`` from hover through roll, pitch and yaw steps with a torque
gust, and times on every 20 ms sample:

* ``step``: the whole onboard sample as the kernel calls it (measure x and Omega_r, re-linearise, discretise,
  condense, Hildreth, clip, output), :meth:`TcmpcAttitudeLoop.update`, and ``step_min_of_replays``: the fastest
  of 15 runs of each sample from the same loop memory (its cost without the shared machine's preemptions);
* ``c_sample``: the C part alone (eq 4-13 + Hildreth, ``onboard/csrc/tcmpc.c``);
* ``numpy_step``: the numpy reference of the same sample (:meth:`TcmpcAttitudeLoop.qp` + HildrethSolver);
* ``hildreth``: the bare 10-sweep Hildreth solve of the sample's QP (cold start, C sweeps + ctypes);
* ``empc_step``, ``aempc_step``: the whole sample of the baselines of SIM_INNER_LOOP 8 (:mod:`.explicit_mpc`) on the
  same states and setpoints (their explicit gains: measure, one matrix-vector product, output).

It prints one JSON line of p50/p99 [us] and, with ``--dump``, writes the QPs (E, F, M, gamma) and Hildreth's
answers (10 sweeps cold, and the move the loop flew, warm-started) for the companion side, which solves them
with DAQP (the plant may not import it) and reports the distances. Timings are of this process on a shared
machine: the p99 includes whatever else the machine runs (the companion bench prints the load average).
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mavlink_bridge.frames import euler_to_quat, quat_to_euler
from plant_sitl.onboard.inner_loops.explicit_mpc import AEMPC, ExplicitMpcLoop, ExplicitMpcParams
from plant_sitl.onboard.inner_loops.hildreth import HildrethSolver
from plant_sitl.onboard.inner_loops.tcmpc_attitude import TcmpcAttitudeLoop, TcmpcAttitudeParams
from plant_sitl.physics.airframe import load_airframe
from plant_sitl.physics.kernel import EnvironmentInputs, ExternalLoopOutput, InnerLoopCommand, PlantState, Quadrotor


def _percentiles(samples_s: list[float]) -> dict[str, float]:
    us = np.array(samples_s) * 1e6
    return {"p50_us": float(np.median(us)), "p99_us": float(np.quantile(us, 0.99)), "min_us": float(us.min())}


def run(seconds: float = 12.0, dump: Path | None = None, replays: int = 15) -> dict[str, object]:
    """Fly, time, optionally dump; the summary dictionary (garbage collection off while flying).

    ``step`` is each sample's first run; ``step_min_of_replays`` the fastest of ``replays`` runs of the same
    sample from the same memory (the sample's cost without the shared machine's preemptions).
    """
    airframe = load_airframe("tcmpc_handmade")
    quad = Quadrotor(airframe)
    quad.reset((0.0, 0.0, -10.0), 0.0, rotor_speeds_rad_s=airframe.hover_rotor_speed_rad_s)
    loop = TcmpcAttitudeLoop(airframe, TcmpcAttitudeParams())
    loop.u1_prev_n = airframe.mass_kg * airframe.gravity_m_s2
    reference = TcmpcAttitudeLoop(airframe, TcmpcAttitudeParams(), use_c=False)
    quad.set_external_loop(loop)
    inner = loop.update
    times: dict[str, list[float]] = {
        "step": [], "step_min_of_replays": [], "c_sample": [], "numpy_step": [], "hildreth": [],
        "empc_step": [], "aempc_step": [],
    }  # fmt: skip
    baselines = {
        "empc_step": ExplicitMpcLoop(airframe, ExplicitMpcParams()),
        "aempc_step": ExplicitMpcLoop(airframe, ExplicitMpcParams(mode=AEMPC)),
    }
    qps: list[tuple[np.ndarray, ...]] = []
    flown: list[np.ndarray] = []
    cold: list[np.ndarray] = []
    bare = HildrethSolver(10)

    def timed(truth: PlantState, command: InnerLoopCommand, dt_s: float) -> ExternalLoopOutput:
        x_prev, u_prev = loop._x_prev, loop.u_prev.copy()
        memory = (loop._x_prev, loop.u_prev, loop.u1_prev_n, loop._c.lam.copy(), loop.clipped_moves)
        best = math.inf
        for k in range(replays):  # the same sample from the same memory: the cost without the machine's noise
            loop._x_prev, loop.u_prev, loop.u1_prev_n, loop.clipped_moves = memory[0], memory[1], memory[2], memory[4]
            loop._c.lam[:] = memory[3]
            t0 = time.perf_counter()
            out = inner(truth, command, dt_s)
            dt = time.perf_counter() - t0
            best = min(best, dt)
            if k == 0:
                times["step"].append(dt)
        times["step_min_of_replays"].append(best)
        flown.append(loop._c.z.copy())
        x, omega_r = loop.measure(truth)
        target = np.array(quat_to_euler(command.attitude_wxyz))
        reference._x_prev, reference.u_prev = x_prev, u_prev.copy()
        t0 = time.perf_counter()
        E, F, M, gamma = reference.qp(x, omega_r, target)
        reference.solver.set_inequalities(E, F, M, gamma)
        reference.solver.solve()
        times["numpy_step"].append(time.perf_counter() - t0)
        bare.set_inequalities(E, F, M, gamma)
        t0 = time.perf_counter()
        res = bare.solve()
        times["hildreth"].append(time.perf_counter() - t0)
        cold.append(res.x)
        qps.append((E, F, M, gamma))
        c = loop._c
        dx = np.zeros(x.shape[0]) if x_prev is None else x - x_prev
        lam = c.lam.copy()
        t0 = time.perf_counter()
        c.sample(x, dx, omega_r, target, u_prev, 10, 0.0)
        times["c_sample"].append(time.perf_counter() - t0)
        c.lam[:] = lam
        for name, baseline in baselines.items():
            t0 = time.perf_counter()
            baseline.update(truth, command, dt_s)
            times[name].append(time.perf_counter() - t0)
        return out

    loop.update = timed  # type: ignore[method-assign]
    hover = airframe.hover_thrust_normalized
    steps = ((10.0, 0.0, 0.0), (0.0, -10.0, 0.0), (0.0, 0.0, 15.0), (0.0, 0.0, 0.0))
    n_chunks = max(4, round(seconds / 0.02))
    gc.disable()
    for k in range(n_chunks):
        sp = steps[(k * len(steps)) // n_chunks]
        q = euler_to_quat(*(math.radians(a) for a in sp))
        gust = (0.02, -0.015, 0.004) if (k // 50) % 3 == 1 else (0.0, 0.0, 0.0)
        tilt = math.cos(math.radians(sp[0])) * math.cos(math.radians(sp[1]))
        cmd = InnerLoopCommand(attitude_wxyz=q, thrust_normalized=hover / tilt, armed=True)
        quad.advance(20, cmd, EnvironmentInputs(torque_disturbance_frd_n_m=gust))
    gc.enable()
    summary: dict[str, object] = {name: _percentiles(v) for name, v in times.items()}
    summary["replays"] = replays
    summary["samples"] = len(times["step"])
    summary["clipped_moves"] = loop.clipped_moves
    summary["qp_shape"] = {"variables": int(qps[0][0].shape[0]), "inequalities": int(qps[0][2].shape[0])}
    summary["active_samples"] = int(sum(1 for E, F, M, g in qps if np.any(M @ np.linalg.solve(E, -F) > g)))
    if dump is not None:
        np.savez(
            dump,
            E=np.stack([q[0] for q in qps]),
            F=np.stack([q[1] for q in qps]),
            M=np.stack([q[2] for q in qps]),
            gamma=np.stack([q[3] for q in qps]),
            hildreth10_cold=np.stack(cold),
            flown_warm=np.stack(flown),
        )
        summary["dump"] = str(dump)
    return summary


def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry (``python -m plant_sitl.bench_tcmpc``)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=12.0, help="simulated flight (50 samples per second)")
    ap.add_argument("--replays", type=int, default=15, help="runs of each sample for step_min_of_replays")
    ap.add_argument("--dump", type=Path, default=None, help="write the QPs and Hildreth's answers (.npz)")
    args = ap.parse_args(argv)
    print(json.dumps(run(args.seconds, args.dump, max(1, args.replays))))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
