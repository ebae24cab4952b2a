"""Seed 004 §4.5 (Fig. 11) on the §2 model: plain MPC vs FT-MPC with known α vs FT-MPC with the α MHE.

Scenario: from rest at (0, 0, 0) to hover at (x, y, z) = (2, 3, 4) m, ψ = 0; at t = 5 s the faults
α = (0.9, 0.7, 0.8, 1.0); 50 Hz control; sensor noise of :class:`SensorNoise`. Steady state = the last
3 s of a 15 s run. In-process model only (no MAVLink, no lockstep: the lead wires the flight version).

Run: ``python -m companion.ftc.ftmpc_report [--seeds N]``.
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import dataclass
from typing import Literal

import numpy as np

from companion.ftc.ft_mpc import FtMpc, FtMpcConfig
from companion.ftc.mhe import AlphaMhe, MheConfig
from companion.ftc.qball_model import QballParams, load_qball_airframe
from companion.ftc.qball_sim import simulate

REFERENCE = np.array([2.0, 3.0, 4.0, 0.0])
CHAPTER_ALPHA = (0.9, 0.7, 0.8, 1.0)
Mode = Literal["plain", "ft_known_alpha", "ft_mhe"]
MODES: tuple[Mode, ...] = ("plain", "ft_known_alpha", "ft_mhe")


@dataclass(frozen=True)
class ScenarioResult:
    """Steady-state errors of one run and the per-step controller (+ MHE) times in µs."""

    mode: str
    steady_position_error_m: float
    steady_attitude_error_rad: float
    final_alpha_estimate: tuple[float, ...]
    step_times_us: np.ndarray
    step_cpu_us: np.ndarray


def run_scenario(
    params: QballParams,
    mode: Mode,
    *,
    seed: int = 0,
    duration_s: float = 15.0,
    fault_time_s: float = 5.0,
    alpha: tuple[float, float, float, float] = CHAPTER_ALPHA,
    steady_window_s: float = 3.0,
) -> ScenarioResult:
    """Fly one controller variant through the §4.5 scenario."""
    cfg = FtMpcConfig()
    mpc = FtMpc(params, cfg)
    mhe = AlphaMhe(params, MheConfig(dt_s=cfg.dt_s))
    times: list[float] = []
    cpu: list[float] = []
    pending = [0, 0]

    def hook(k: int, y: np.ndarray, u_prev: np.ndarray) -> None:
        t0, c0 = time.perf_counter_ns(), time.thread_time_ns()
        if mode == "ft_mhe":
            mpc.set_alpha(mhe.step(y, u_prev if k > 0 else None).alpha)
        elif mode == "ft_known_alpha" and k * cfg.dt_s >= fault_time_s:
            mpc.set_alpha(np.asarray(alpha))
        pending[0], pending[1] = time.perf_counter_ns() - t0, time.thread_time_ns() - c0

    def controller(y: np.ndarray, k: int) -> np.ndarray:
        t0, c0 = time.perf_counter_ns(), time.thread_time_ns()
        u = mpc.step(y, REFERENCE)
        times.append((time.perf_counter_ns() - t0 + pending[0]) / 1e3)
        cpu.append((time.thread_time_ns() - c0 + pending[1]) / 1e3)
        return u

    rec = simulate(
        params,
        controller,
        duration_s=duration_s,
        dt_s=cfg.dt_s,
        fault_time_s=fault_time_s,
        alpha_after=alpha,
        start_m=(0.0, 0.0, 0.0),
        seed=seed,
        on_step=hook,
    )
    k0 = int(round((duration_s - steady_window_s) / cfg.dt_s))
    pos_err = np.linalg.norm(rec.states[k0:, 0:3] - REFERENCE[:3], axis=1)
    att_err = np.linalg.norm(rec.states[k0:, 3:6] - np.array([0.0, 0.0, REFERENCE[3]]), axis=1)
    return ScenarioResult(
        mode,
        float(pos_err.mean()),
        float(att_err.mean()),
        tuple(float(a) for a in mpc.alpha),
        np.asarray(times),
        np.asarray(cpu),
    )


def _ci95(values: np.ndarray) -> tuple[float, float]:
    m = float(np.mean(values))
    half = 1.96 * float(np.std(values, ddof=1)) / np.sqrt(values.size) if values.size > 1 else float("nan")
    return m, half


def main(argv: list[str] | None = None) -> None:
    """Print steady-state errors per mode (mean ± 95 % CI over seeds) and the step-time percentiles."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    args = ap.parse_args(argv)
    if args.seeds < 1:
        ap.error("--seeds must be >= 1")
    params = load_qball_airframe()
    print(f"seed 004 §4.5 on the model: (0,0,0) -> (2,3,4) m, alpha {CHAPTER_ALPHA} at 5 s, {args.seeds} seeds")
    errors: dict[str, np.ndarray] = {}
    for mode in MODES:
        results = [run_scenario(params, mode, seed=s) for s in range(args.seeds)]
        pos = np.array([r.steady_position_error_m for r in results])
        att = np.array([r.steady_attitude_error_rad for r in results])
        errors[mode] = pos
        times = np.concatenate([r.step_times_us for r in results])
        cpu = np.concatenate([r.step_cpu_us for r in results])
        (pm, ph), (am, ah) = _ci95(pos), _ci95(att)
        print(
            f"{mode:15s} steady position error {pm:.4f} ± {ph:.4f} m, attitude {am:.4f} ± {ah:.4f} rad; "
            f"step wall p50 {np.percentile(times, 50):.0f} / p99 {np.percentile(times, 99):.0f} us, "
            f"thread CPU p50 {np.percentile(cpu, 50):.0f} / p99 {np.percentile(cpu, 99):.0f} us; "
            f"alpha used {np.round(results[0].final_alpha_estimate, 3)}"
        )
    ratio = errors["ft_mhe"] / errors["plain"]
    print(f"FT-MPC + MHE / plain MPC steady position error: {np.mean(ratio):.4f} (max over seeds {ratio.max():.4f})")
    print(f"load average while measuring: {' '.join(f'{v:.2f}' for v in os.getloadavg())} on {os.cpu_count()} CPUs")


if __name__ == "__main__":
    main()
