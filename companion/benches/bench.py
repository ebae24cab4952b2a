"""``companion bench`` / ``make bench``: benchmarks that print tables (never asserted in tests).

* ``mpc``     MPC step vs bare solver calls on the demo mission's QPs (companion.benches.bench_mpc).
* ``plant``   plant steps/s vs RotorPy, peak RSS (``python -m plant_sitl.bench_plant``, a
              separate process: the companion never imports the plant).
* ``loop``    closed loop over UDP in lockstep: the 60 s demo mission, MPC 50 Hz, physics
              1 kHz; wall time and real-time factor; two runs with one seed must match.
* ``idle``    real time: CPU share of an idle vehicle and of one hovering in Hold with a GCS client, its physics
              rate and 4 ms chunk lateness (companion.benches.bench_idle).
* ``latency`` real time (speed factor 1): telemetry-to-setpoint latency p50/p99.
* ``tube_step`` tube MPC step time on its scenario and the offline set computation (companion.benches.bench_tube_step).
* ``tube_mpc_paper`` seed 003's simulation table (companion.experiments.tube_mpc_003.bench_tube): 6 controllers x 20
  seeds over UDP in lockstep, plus its step scenario; ``tube_mpc_wind`` its wind as a sweep of force
  (bench_tube_wind_sweep); ``tube_mpc_flight`` its real-flight table (configs/scenarios/tube_mpc_flight.toml);
  none is part of ``all``.
* ``tcmpc_paper`` seed 000's simulation and attitude-rig experiments
  (companion.experiments.tcmpc_000.bench_tcmpc_paper): 5 scenarios x 3-4 controllers x 10 seeds over UDP in
  lockstep, ~15 min on 2 cores; not part of ``all``.
* ``tcmpc_step`` seed 000's onboard attitude TCMPC sample p50/p99 beside bare Hildreth and DAQP on the same QPs
  and Table 4's figures (companion.benches.bench_tcmpc_step; plant side ``python -m plant_sitl.bench_tcmpc``).
* ``lbmpc_step`` one LBMPC tick (dual EKF + QP) p50/p99 (companion.benches.bench_lbmpc_step).
* ``reliability`` issue 12's attack run as a bench (companion.benches.reliability): fuzz, floods, a lossy proxy
  flight, ``--soak-minutes``; its own options; ``all`` runs it ``--quick`` without the soak.
* ``ftmpc_paper`` seed 004 part 2 (companion.experiments.ftmpc_004.bench_ftmpc): FT-MPC + MHE vs plain MPC and the
  flatness re-plan flown with per-rotor SET_ACTUATOR_CONTROL_TARGET over UDP in lockstep; not part of ``all``.
  ``ftmpc_step`` (in ``all``): its t_f search time and FT-MPC / MHE step p50/p99.
* ``lbmpc``   seed 002's experiments over UDP in lockstep (companion.experiments.lbmpc_002.bench_lbmpc): ground effect,
  step response, mis-learning (~1 min), ball catching; ``--scenario`` picks one; not part of ``all``.
* ``pild``    seed 001's core (companion.benches.pild): the s^l operator's validation error and band, the PI^l-D
  step time on the companion and onboard (``python -m plant_sitl.bench_pild``), the GA tuning time of PI^l-D, PD
  and PID on both cores; part of ``all``.
* ``pild_paper`` seed 001's four scenarios (companion.experiments.pild_001.bench) over UDP in lockstep, ~10 min
  for 10 seeds on 2 cores; not part of ``all``.

The campaigns (``tube_mpc_paper``, ``tube_mpc_wind``, ``tube_mpc_flight``, ``lbmpc``) take ``--jobs N`` (flights at
a time, default one per core) and ``--scheduler tcp://HOST:8786`` (a Dask cluster) or ``--scheduler local``
(:mod:`companion.experiments.runner`).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from companion.benches.loop_floor import floor_breakdown, format_rows, read_vehicle_timing
from companion.commands_fly import fly_mission
from companion.controller_configs import configs_dir
from companion.reports.report import flight_metrics
from companion.runtime.mission_config import load_mission, parse_mission
from companion.runtime.sitl_process import start_sitl


def _rt_args(rt_priority: int | None) -> list[str]:
    return [] if rt_priority is None else ["--rt-priority", str(rt_priority)]


def bench_loop(seed: int = 7, rt_priority: int | None = None) -> dict[str, Any]:
    """Two lockstep runs of the demo mission with the same seed (both processes SCHED_FIFO if rt_priority)."""
    mission = load_mission(configs_dir() / "missions" / "tube_mpc_paper.toml")
    runs = []
    floors = []
    for _ in range(2):
        timing = Path(tempfile.mkdtemp(prefix="bench-loop-")) / "timing.json"
        with start_sitl(lockstep=True, params={"SIM_SEED": seed}, gcs=True,
                        extra_args=["--timing-report", str(timing), *_rt_args(rt_priority)]) as sitl:
            flight, stats = fly_mission(sitl.companion_url, mission, lockstep=True, progress=False,
                                        rt_priority=rt_priority)
            rss = sitl.peak_rss_mb()
        m = flight_metrics(flight, stats)
        m["vehicle_peak_rss_mb"] = rss
        runs.append(m)
        floors.append(floor_breakdown(flight, stats, read_vehicle_timing(timing)))
    a, b = runs
    keys = ("rmse_m", "max_error_m", "overshoot_percent", "samples", "fallbacks")
    identical = all(a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]) for k in keys)
    return {
        "mission_s": mission.tracking_duration_s,
        "sim_time_s": [r["sim_time_s"] for r in runs],
        "wall_time_s": [r["wall_time_s"] for r in runs],
        "real_time_factor": [r["real_time_factor"] for r in runs],
        "rmse_m": [r["rmse_m"] for r in runs],
        "identical_metrics": identical,
        "vehicle_peak_rss_mb": [r["vehicle_peak_rss_mb"] for r in runs],
        "result": [r["result"] for r in runs],
        "floor": floors,
        "load_avg_1m": os.getloadavg()[0],
    }


def bench_latency(
    duration_s: float = 10.0, *, busy_poll: bool = True, rt_priority: int | None = None
) -> dict[str, Any]:
    """Real-time flight: how long from fresh telemetry to the setpoint leaving."""
    mission = parse_mission(
        {
            "mission": {"name": "latency", "takeoff": "px4", "takeoff_altitude_m": 1.5, "hold_s": 0.5},
            "segment": [{"controller": "mpc", "duration_s": duration_s, "trajectory": {"name": "figure_eight"}}],
        },
        "<latency bench>",
    )
    with start_sitl(lockstep=False, speed_factor=1.0, extra_args=_rt_args(rt_priority)) as sitl:
        flight, stats = fly_mission(sitl.companion_url, mission, lockstep=False, progress=False, busy_poll=busy_poll,
                                    rt_priority=rt_priority)
    m = flight_metrics(flight, stats)
    return {"latency": m["latency"], "deadline_misses": m["deadline_misses"], "result": m["result"],
            "error": m["error"], "rmse_m": m["rmse_m"]}


def _print_table(title: str, rows: list[tuple[str, str]]) -> None:
    print(f"\n== {title}")
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"  {k.ljust(width)}  {v}")


def bench(
    which: str,
    *,
    quick: bool = False,
    seeds: int | None = None,
    report: Path | None = None,
    scenario: str = "all",
    seed: int | None = None,
    jobs: int | None = None,
    scheduler: str | None = None,
    argv: Sequence[str] = (),
    rt_priority: int | None = None,
) -> int:
    """Run the selected benchmarks and print their tables (``jobs`` / ``scheduler``: the campaigns' executor)."""
    status = 0
    if which == "reliability":
        from companion.benches import reliability

        return reliability.main(list(argv))
    if which == "lbmpc":
        from companion.experiments.lbmpc_002 import bench_lbmpc

        argv = ["--scenario", scenario, "--report", str(report or Path("runs/bench_lbmpc"))]
        argv += (["--seed", str(seed)] if seed is not None else []) + (["--quick"] if quick else [])
        argv += ["--seeds", str(seeds)] if seeds is not None else []
        argv += (["--jobs", str(jobs)] if jobs is not None else []) + (["--scheduler", scheduler] if scheduler else [])
        return bench_lbmpc.main(argv)
    if which in ("all", "lbmpc_step"):
        from companion.benches import bench_lbmpc_step

        print("\n== LBMPC step, dual EKF + QP (companion.benches.bench_lbmpc_step)")
        status |= bench_lbmpc_step.main(["--steps", "2000" if quick else "4000"])
    if which == "pild_paper":
        from companion.experiments.pild_001 import bench as pild_paper

        argv = ["--report", str(report or Path("runs/bench_pild_paper"))] + (["--seeds", str(seeds)] if seeds else [])
        argv += (["--jobs", str(jobs)] if jobs is not None else []) + (["--scheduler", scheduler] if scheduler else [])
        return pild_paper.main(argv)
    if which in ("all", "pild"):
        from companion.benches import pild

        print("\n== seed 001 PI^l-D: operator, step times, GA tuning time (companion.benches.pild)")
        status |= pild.main(["--skip-ga"] if quick else [])
        print("\n== seed 001 onboard PI^l-D attitude loop (python -m plant_sitl.bench_pild)")
        status |= subprocess.call([sys.executable, "-m", "plant_sitl.bench_pild"])
    if which in ("tube_mpc_paper", "tube_mpc_flight", "tube_mpc_wind"):
        from companion.experiments.runner import CampaignError
        from companion.experiments.tube_mpc_003 import bench_tube, bench_tube_wind_sweep

        folder = report or Path(f"runs/bench_{which}")
        try:
            if which == "tube_mpc_wind":  # seed 003's wind as a sweep of force (its own table)
                bench_tube_wind_sweep.run(seeds=seeds, report=folder, jobs=jobs, scheduler=scheduler)
                return 0
            scenario = "tube_mpc_paper" if which == "tube_mpc_paper" else "tube_mpc_flight"
            summary = bench_tube.run(scenario, seeds=seeds, report=folder, jobs=jobs, scheduler=scheduler)
        except CampaignError as exc:
            print(f"companion bench {which}: error: {exc}", file=sys.stderr)
            return 2
        return 0 if all(not r["errors"] for r in summary["results"].values()) else 1
    if which == "tcmpc_paper":
        from companion.experiments.tcmpc_000 import bench_tcmpc_paper

        argv = ["--report", str(report or bench_tcmpc_paper.DEFAULT_REPORT)]
        argv += (["--seeds", str(seeds)] if seeds is not None else []) + (["--jobs", str(jobs)] if jobs else [])
        argv += ["--scheduler", scheduler] if scheduler else []
        argv += ["--scenarios", scenario] if scenario != "all" else []
        return bench_tcmpc_paper.main(argv)
    if which == "ftmpc_paper":
        from companion.experiments.ftmpc_004 import bench_ftmpc

        argv = ["--report", str(report or Path("runs/bench_ftmpc_paper"))] + (["--seeds", str(seeds)] if seeds else [])
        argv += (["--jobs", str(jobs)] if jobs is not None else []) + (["--scheduler", scheduler] if scheduler else [])
        return bench_ftmpc.main(argv)
    if which in ("all", "ftmpc_step"):
        from companion.experiments.ftmpc_004 import bench_ftmpc_step

        print("\n== seed 004 t_f search and FT-MPC / MHE step (companion.experiments.ftmpc_004.bench_ftmpc_step)")
        status |= bench_ftmpc_step.main(["--repeats", "1" if quick else "3"])
    if which in ("all", "ftc_step", "ftc_paper"):  # seed 004 part 1: FTC controllers' step times; the campaign
        if which == "ftc_paper":
            from companion.experiments.ftc_004 import bench_ftc

            argv = ["--report", str(report or Path("runs/bench_ftc_paper"))]
            argv += (["--seeds", str(seeds)] if seeds else []) + (["--jobs", str(jobs)] if jobs is not None else [])
            argv += ["--scheduler", scheduler] if scheduler else []
            return bench_ftc.main(argv)
        from companion.experiments.ftc_004 import ftc_step

        print("\n== seed 004 FTC controllers and FDD step times (companion.experiments.ftc_004.ftc_step)")
        status |= ftc_step.main(["--steps", "1000" if quick else "4000"])
        from companion.benches import ftc_realtime

        _print_table("seed 004 onboard loops in real time (companion.benches.ftc_realtime)",
                     ftc_realtime.format_report(ftc_realtime.run(3.0 if quick else 8.0)))  # fmt: skip
    if which in ("all", "tcmpc_step"):
        from companion.benches import bench_tcmpc_step

        print("\n== onboard attitude TCMPC step, seed 000 (companion.benches.bench_tcmpc_step)")
        status |= bench_tcmpc_step.main(["--seconds", "6" if quick else "12"])
    if which in ("all", "tube_step"):
        from companion.benches import bench_tube_step

        print("\n== tube MPC step (companion.benches.bench_tube_step)")
        print(bench_tube_step.format_report(bench_tube_step.run(steps=1000 if quick else 3500)))
    if which in ("all", "plant"):
        print("\n== plant (python -m plant_sitl.bench_plant)")
        status |= subprocess.call([sys.executable, "-m", "plant_sitl.bench_plant"])
    if which in ("all", "mpc"):
        from companion.benches import bench_mpc

        print("\n== MPC step vs bare solver (companion.benches.bench_mpc)")
        bench_mpc.main(["--quick"] if quick else [])
    if which in ("all", "loop"):
        r = bench_loop(rt_priority=rt_priority)
        _print_table(
            "closed loop, lockstep over UDP (60 s tube-MPC paper mission, MPC 50 Hz, physics 1 kHz"
            + (f", SCHED_FIFO {rt_priority})" if rt_priority is not None else ")"),
            [
                ("wall time per run", ", ".join(f"{w:.2f} s" for w in r["wall_time_s"])),
                ("simulated time", ", ".join(f"{s:.1f} s" for s in r["sim_time_s"])),
                ("real-time factor", ", ".join(f"{x:.1f}x" for x in r["real_time_factor"])),
                ("RMSE", ", ".join(f"{x:.4f} m" for x in r["rmse_m"])),
                ("same seed -> identical metrics", str(r["identical_metrics"])),
                ("vehicle process peak RSS", ", ".join(f"{x:.0f} MB" for x in r["vehicle_peak_rss_mb"])),
                *format_rows(r["floor"]),
                ("load average (1 min) after the runs", f"{r['load_avg_1m']:.2f}"),
            ],
        )
        print(json.dumps(r))
    if which in ("all", "idle"):
        from companion.benches import bench_idle

        _print_table("real-time plant-sitl cost (companion.benches.bench_idle)",
                     bench_idle.format_report(bench_idle.run(5.0 if quick else 10.0, rt_priority=rt_priority)))
    if which in ("all", "latency"):
        for busy_poll in (True, False) if rt_priority is None else (False,):
            r = bench_latency(5.0 if quick else 10.0, busy_poll=busy_poll, rt_priority=rt_priority)
            lat = r["latency"]
            how = "busy poll (default)" if busy_poll else "sleeping in select (--no-busy-poll)"
            how += f", SCHED_FIFO {rt_priority}" if rt_priority is not None else ""
            _print_table(
                f"real time (speed factor 1): telemetry -> setpoint latency, {how}",
                [
                    ("p50", f"{lat['p50_us'] / 1000:.3f} ms"),
                    ("p99", f"{lat['p99_us'] / 1000:.3f} ms"),
                    ("max", f"{lat['max_us'] / 1000:.3f} ms"),
                    ("ticks measured", str(lat["count"])),
                    ("deadline misses", str(r["deadline_misses"])),
                    ("result", f"{r['result']} {r['error'] or ''}"),
                    ("load average (1 min)", f"{os.getloadavg()[0]:.2f}"),
                ],
            )
    if which == "all":
        from companion.benches import reliability

        status |= reliability.main(["--quick", "--only", "fuzz,floods,proxy"])
    return status


__all__ = ["bench", "bench_latency", "bench_loop"]
