"""``companion bench idle``: what a real-time ``plant-sitl`` costs when nothing happens (issue 15).

One vehicle process at speed factor 1 with its API and GCS links (PX4 SITL's defaults), measured
from ``/proc/<pid>/stat`` (user + system CPU time over wall time, as a share of one core):

1. idle: disarmed on the ground, no client (it still streams to its default remotes, as PX4 does);
2. hold: a GCS client (``udpin`` on the GCS link's remote port: HEARTBEAT 1 Hz, TIMESYNC 10 Hz,
   reading every stream of PX4's NORMAL profile) arms it, takes off and lets it hover in Hold.

At exit the vehicle writes its ``--timing-report`` (:mod:`plant_sitl.server.run_timing`): physics
steps per wall second and how late each 4 ms chunk started after it was due (p50 / p99 / max),
over the whole run. The load average is printed beside the figures: on a shared machine
they move with it. Numbers only, never asserted.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

from companion.benches.proc_stats import cpu_time_s
from companion.runtime.script_api import Drone
from companion.runtime.sitl_process import SitlProcess, start_sitl
from mavlink_bridge.vehicle_link import VehicleLink

GCS_SYSTEM_ID = 255  # QGroundControl's default
GCS_COMPONENT_ID = 190  # MAV_COMP_ID_MISSIONPLANNER


def _cpu_s(pid: int) -> float:
    """CPU time (utime + stime) of the vehicle in seconds; its process must still be running."""
    seconds = cpu_time_s(pid)
    if seconds is None:
        raise RuntimeError(f"vehicle process {pid} is gone: no CPU time to read")
    return seconds


def cpu_share(sitl: SitlProcess, seconds: float, idle: Any = time.sleep) -> dict[str, Any]:
    """Share of one core the vehicle used over ``seconds`` of wall time; ``idle(dt)`` is called meanwhile."""
    c0, w0 = _cpu_s(sitl.process.pid), time.monotonic()
    end = w0 + seconds
    while (left := end - time.monotonic()) > 0:
        idle(min(0.5, left))
    c1, w1 = _cpu_s(sitl.process.pid), time.monotonic()
    return {"cpu_percent": 100.0 * (c1 - c0) / (w1 - w0), "seconds": w1 - w0, "load_avg_1m": os.getloadavg()[0]}


def run(seconds: float = 10.0, settle_s: float = 2.0, rt_priority: int | None = None) -> dict[str, Any]:
    """Idle, then hovering in Hold with a GCS, in one vehicle process; its timing report at the end.

    ``rt_priority``: the vehicle runs under SCHED_FIFO at that priority (``plant-sitl --rt-priority``).
    """
    report_path = Path(tempfile.mkdtemp(prefix="bench-idle-")) / "timing.json"
    result: dict[str, Any] = {"rt_priority": rt_priority}
    rt = [] if rt_priority is None else ["--rt-priority", str(rt_priority)]
    with start_sitl(lockstep=False, gcs=True, extra_args=["--timing-report", str(report_path), *rt]) as sitl:
        time.sleep(settle_s)
        result["idle"] = cpu_share(sitl, seconds)
        if sitl.gcs_remote_port is None:
            raise RuntimeError("plant-sitl was started without its GCS link")
        gcs = VehicleLink.connect(f"udpin://127.0.0.1:{sitl.gcs_remote_port}", system_id=GCS_SYSTEM_ID,
                                  component_id=GCS_COMPONENT_ID)
        with gcs:
            drone = Drone(gcs)
            drone.wait_until_ready()
            drone.arm()
            drone.takeoff(2.0)
            gcs.wait_until(lambda: False, settle_s)
            result["hold"] = cpu_share(sitl, seconds, idle=lambda dt: gcs.wait_until(lambda: False, dt))
            state = gcs.state
            result["hold"]["altitude_m"] = -state.position_ned_m[2] if state is not None else float("nan")
            result["hold"]["gcs_messages"] = gcs.stats.rx_messages
    for _ in range(50):  # the report is written as the process exits
        if report_path.exists():
            break
        time.sleep(0.1)
    result["timing"] = json.loads(report_path.read_text()) if report_path.exists() else None
    return result


def format_report(r: dict[str, Any]) -> list[tuple[str, str]]:
    """Rows for the bench table."""
    rows = [
        ("idle, no client: CPU of one core", f"{r['idle']['cpu_percent']:.1f} % over {r['idle']['seconds']:.1f} s "
                                             f"(load avg {r['idle']['load_avg_1m']:.2f})"),
        ("hovering in Hold, GCS client", f"{r['hold']['cpu_percent']:.1f} % over {r['hold']['seconds']:.1f} s "
                                         f"(load avg {r['hold']['load_avg_1m']:.2f}, "
                                         f"{r['hold']['altitude_m']:.2f} m up)"),
    ]
    t = r.get("timing")
    if t is None:
        rows.append(("vehicle timing report", "missing"))
        return rows
    rt = t["realtime"]
    rows += [
        ("physics rate (whole run)", f"{rt['physics_rate_hz']:.1f} Hz ({rt['steps']} steps in {rt['wall_s']:.2f} s)"),
        ("4 ms chunk lateness p50 / p99 / max",
         " / ".join(f"{1e3 * (rt[k] or 0.0):.3f} ms" for k in ("lateness_p50_s", "lateness_p99_s", "lateness_max_s"))),
        ("loop iterations / waits", f"{t['loop_iterations']} / {t['waits']} ({rt['chunks']} chunks)"),
    ]
    return rows


__all__ = ["cpu_share", "format_report", "run"]
