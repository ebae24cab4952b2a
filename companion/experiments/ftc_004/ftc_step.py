"""Step times of seed 004's controllers and FDD (``companion bench ftc_step``, part of ``make bench``).

Each controller of :mod:`companion.ftc` is timed on a recorded closed-loop flight (the measurement sequence of a
1 m square with an 18 % thrust loss, :func:`companion.ftc.ftc_flight.fly`): its attitude part (``inner``, the
part that runs onboard at 200 Hz, a 5 ms budget) and its position part (``outer``, the companion's 50 Hz, a
20 ms budget), and the FDD's update (50 Hz). Printed: mean and 99th percentile in µs and the share of the period
the mean uses. Nothing is asserted: timings are machine-dependent and belong in a benchmark.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from companion.ftc.fdd import QballFdd
from companion.ftc.ftc_flight import AttitudeSetpoint, FlightSetup, FtcController, fly
from companion.ftc.gs_pid import GsPid
from companion.ftc.mrac import AltitudeMrac
from companion.ftc.qball_model import QballParams, load_qball_airframe
from companion.ftc.references import Square

INNER_PERIOD_S, OUTER_PERIOD_S = 0.005, 0.02


def _controllers(p: QballParams) -> dict[str, Callable[[], FtcController]]:
    from companion.ftc.smc_bsc import Backstepping, IntegralSmc

    return {
        "gs_pid": lambda: GsPid(p),
        "mit": lambda: AltitudeMrac(p, "mit"),
        "cmrac": lambda: AltitudeMrac(p, "cmrac"),
        "mmrac": lambda: AltitudeMrac(p, "mmrac"),
        "lqr": lambda: AltitudeMrac(p, "lqr"),
        "ismc": lambda: IntegralSmc(p),
        "backstepping_5_30": lambda: Backstepping(p, 5.0, 30.0),
    }


def _stats(ns: list[int]) -> dict[str, float]:
    a = np.asarray(ns, dtype=float) / 1000.0
    return {"mean_us": float(a.mean()), "p99_us": float(np.percentile(a, 99)), "n": float(a.size)}


def run(steps: int = 2000) -> dict[str, Any]:
    """Time every controller part and the FDD over ``steps`` recorded measurements."""
    p = load_qball_airframe()
    ref = Square(1.0, 5.0)
    rec = fly(p, GsPid(p), ref, FlightSetup(steps * INNER_PERIOD_S, 5.0, (0.82,) * 4), seed=1)
    ys = np.hstack([rec.position_m, rec.angles_rad, np.zeros((rec.t_s.size, 6))])
    ys[1:, 6:9] = np.diff(rec.position_m, axis=0) / INNER_PERIOD_S
    ys[1:, 9:12] = np.diff(rec.angles_rad, axis=0) / INNER_PERIOD_S
    out: dict[str, Any] = {"steps": steps}
    ones = np.ones(4)
    for name, make in _controllers(p).items():
        ctl = make()
        sp = AttitudeSetpoint(p.mass_kg * p.gravity_m_s2, np.zeros(3))
        t_in, t_out = [], []
        for k in range(ys.shape[0]):
            t = k * INNER_PERIOD_S
            if k % 4 == 0:
                t0 = time.perf_counter_ns()
                sp = ctl.outer(t, ys[k], ref(t), ones, OUTER_PERIOD_S)
                t_out.append(time.perf_counter_ns() - t0)
            t0 = time.perf_counter_ns()
            ctl.inner(t, ys[k], sp, ones, INNER_PERIOD_S)
            t_in.append(time.perf_counter_ns() - t0)
        out[name] = {"inner": _stats(t_in), "outer": _stats(t_out)}
    fdd = QballFdd(p, OUTER_PERIOD_S)
    t_f = []
    for k in range(4, ys.shape[0], 4):
        t0 = time.perf_counter_ns()
        fdd.update(k * INNER_PERIOD_S, ys[k - 4], rec.pwm[k - 4], ys[k])
        t_f.append(time.perf_counter_ns() - t0)
    out["fdd"] = _stats(t_f)
    return out


def format_report(r: dict[str, Any]) -> str:
    """The printed table."""
    lines = ["part                       mean [µs]   p99 [µs]   share of its period"]
    for name, v in r.items():
        if name in ("steps", "fdd"):
            continue
        for part, period in (("inner", INNER_PERIOD_S), ("outer", OUTER_PERIOD_S)):
            s = v[part]
            where = "onboard 200 Hz" if part == "inner" else "companion 50 Hz"
            lines.append(f"{name + ' ' + part:26s} {s['mean_us']:9.1f} {s['p99_us']:10.1f}   "
                         f"{100 * s['mean_us'] * 1e-6 / period:5.2f} % ({where})")  # fmt: skip
    s = r["fdd"]
    lines.append(f"{'fdd update':26s} {s['mean_us']:9.1f} {s['p99_us']:10.1f}   "
                 f"{100 * s['mean_us'] * 1e-6 / OUTER_PERIOD_S:5.2f} % (companion 50 Hz)")  # fmt: skip
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """CLI."""
    ap = argparse.ArgumentParser(prog="python -m companion.experiments.ftc_004.ftc_step", description=__doc__)
    ap.add_argument("--steps", type=int, default=2000, help="inner steps (200 Hz) of the recorded flight")
    args = ap.parse_args(list(argv or []))
    print(format_report(run(max(args.steps, 40))))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

__all__ = ["format_report", "main", "run"]
