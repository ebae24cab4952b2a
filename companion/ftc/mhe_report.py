"""α-MHE figures on data from the §2 model with known faults: convergence over random draws and step time.

* :func:`fault_draw_run` flies the cascaded PD (:class:`companion.ftc.qball_sim.HoverPd`, no fault
  compensation) in hover at (2, 3, 4) m with sensor noise, steps α at ``fault_time_s`` and runs the MHE
  on the noisy measurements; the convergence time is the first time after the fault from which every
  |α̂_i − α_i| stays ≤ ``tolerance`` to the end of the run.
* :func:`bench_mhe_step` times whole :meth:`AlphaMhe.step` calls (window build + QP) and prints p50/p99.

Run: ``python -m companion.ftc.mhe_report [--draws N]``.
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import dataclass

import numpy as np

from companion.ftc.mhe import AlphaMhe, MheConfig
from companion.ftc.qball_model import QballParams, load_qball_airframe
from companion.ftc.qball_sim import HoverPd, SensorNoise, simulate

CHAPTER_ALPHA = (0.9, 0.7, 0.8, 1.0)
"""§4.5: the faults at t = 5 s."""


@dataclass(frozen=True)
class DrawResult:
    """One fault draw: truth, final estimate, convergence time after the fault (inf: never)."""

    alpha_true: tuple[float, ...]
    alpha_final: tuple[float, ...]
    convergence_s: float
    max_error_from_1s: float
    rms_error_from_1s: float
    max_error_before_fault: float


def fault_draw_run(
    params: QballParams,
    alpha: tuple[float, float, float, float],
    *,
    seed: int,
    fault_time_s: float = 2.0,
    after_fault_s: float = 2.0,
    tolerance: float = 0.05,
    config: MheConfig | None = None,
    noise: SensorNoise | None = None,
) -> DrawResult:
    """Fly one draw and score the MHE on it."""
    cfg = config or MheConfig()
    mhe = AlphaMhe(params, cfg)
    pd = HoverPd(params)
    target = np.array([2.0, 3.0, 4.0])
    estimates: list[np.ndarray] = []

    def hook(k: int, y: np.ndarray, u_prev: np.ndarray) -> None:
        estimates.append(mhe.step(y, u_prev if k > 0 else None).alpha)

    rec = simulate(
        params,
        lambda y, k: pd.pwm(y, target),
        duration_s=fault_time_s + after_fault_s,
        dt_s=cfg.dt_s,
        fault_time_s=fault_time_s,
        alpha_after=alpha,
        noise=noise,
        seed=seed,
        on_step=hook,
    )
    est = np.asarray(estimates)
    err = np.abs(est - rec.alpha).max(axis=1)
    k_fault = int(round(fault_time_s / cfg.dt_s))
    settle = int(round(1.0 / cfg.dt_s))  # the first second fills the window from a cold start
    after = err[k_fault:]
    bad = np.nonzero(after > tolerance)[0]
    conv = 0.0 if bad.size == 0 else (float("inf") if bad[-1] == after.size - 1 else (bad[-1] + 1) * cfg.dt_s)
    late = np.abs(est - rec.alpha)[k_fault + int(round(1.0 / cfg.dt_s)) :]
    return DrawResult(
        tuple(float(a) for a in alpha),
        tuple(float(a) for a in est[-1]),
        conv,
        float(late.max()) if late.size else float("nan"),
        float(np.sqrt(np.mean(late**2))) if late.size else float("nan"),
        float(err[settle:k_fault].max()),
    )


def random_alphas(n: int, seed: int, low: float = 0.6) -> list[tuple[float, float, float, float]]:
    """``n`` draws of four independent α_i ~ U[low, 1] (a multi-rotor partial loss, as in §4.5)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        a = rng.uniform(low, 1.0, 4)
        out.append((float(a[0]), float(a[1]), float(a[2]), float(a[3])))
    return out


def bench_mhe_step(params: QballParams, steps: int = 1500, config: MheConfig | None = None) -> tuple[float, float]:
    """Wall-clock p50 and p99 (µs) of whole MHE steps on a faulty hover run (prints them and CPU time)."""
    cfg = config or MheConfig()
    mhe = AlphaMhe(params, cfg)
    pd = HoverPd(params)
    target = np.array([2.0, 3.0, 4.0])
    times: list[float] = []
    cpu: list[float] = []

    def hook(k: int, y: np.ndarray, u_prev: np.ndarray) -> None:
        t0, c0 = time.perf_counter_ns(), time.thread_time_ns()
        mhe.step(y, u_prev if k > 0 else None)
        times.append((time.perf_counter_ns() - t0) / 1e3)
        cpu.append((time.thread_time_ns() - c0) / 1e3)

    simulate(params, lambda y, k: pd.pwm(y, target), duration_s=steps * cfg.dt_s, dt_s=cfg.dt_s, on_step=hook)
    t = np.asarray(times[cfg.window + 1 :])
    c = np.asarray(cpu[cfg.window + 1 :])
    p50, p99 = float(np.percentile(t, 50)), float(np.percentile(t, 99))
    print(
        f"MHE step (window {cfg.window}, {cfg.solver}): wall p50 {p50:.0f} / p99 {p99:.0f} us, thread CPU p50 "
        f"{np.percentile(c, 50):.0f} / p99 {np.percentile(c, 99):.0f} us over {t.size} steps "
        f"(load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs)"
    )
    return p50, p99


def main(argv: list[str] | None = None) -> None:
    """Print convergence over the draws, the chapter's case and the step-time benchmark."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=20)
    ap.add_argument("--seed", type=int, default=4)
    args = ap.parse_args(argv)
    if args.draws < 1:
        ap.error("--draws must be >= 1")
    params = load_qball_airframe()
    chapter = fault_draw_run(params, CHAPTER_ALPHA, seed=args.seed, fault_time_s=5.0, after_fault_s=3.0)
    print(
        f"chapter alpha {CHAPTER_ALPHA} at t = 5 s: converged (|err| <= 0.05) {chapter.convergence_s:.2f} s after the "
        f"fault; from 1 s after it max |err| {chapter.max_error_from_1s:.4f}, RMS {chapter.rms_error_from_1s:.4f}; "
        f"final {np.round(chapter.alpha_final, 3)}"
    )
    results = [
        fault_draw_run(params, a, seed=args.seed + i) for i, a in enumerate(random_alphas(args.draws, args.seed))
    ]
    conv = np.array([r.convergence_s for r in results])
    post = np.array([r.max_error_from_1s for r in results])
    rms = np.array([r.rms_error_from_1s for r in results])
    pre = np.array([r.max_error_before_fault for r in results])
    print(
        f"{args.draws} draws alpha_i ~ U[0.6, 1]: convergence p50 {np.median(conv):.2f} s, max {conv.max():.2f} s; "
        f"from 1 s after the fault max |err| {post.max():.4f}, RMS {np.sqrt(np.mean(rms**2)):.4f}; "
        f"before the fault max |err| {pre.max():.4f}"
    )
    bench_mhe_step(params)


if __name__ == "__main__":
    main()
