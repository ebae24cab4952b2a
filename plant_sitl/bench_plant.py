"""Benchmark of the plant kernel (physics + PX4-like inner loop) against RotorPy's ``Multirotor.step``.

``python -m plant_sitl.bench_plant`` prints steps/s and the real-time factor at 1 kHz for calls of 20 steps
(one 50 Hz companion control period) and of 1 step, RotorPy 3's ``Multirotor.step`` (scipy ``solve_ivp``
RK45) at the same 1 ms step when ``rotorpy`` is importable, and the peak RSS of a fresh process that
imports ``plant_sitl`` and the pymavlink dialect (through ``mavlink_bridge.mavlink``) and runs the kernel.
Speed is measured here, never asserted in tests.
"""

from __future__ import annotations

import importlib
import math
import subprocess
import sys
import time
from typing import Any

from plant_sitl.physics.airframe import load_airframe
from plant_sitl.physics.kernel import InnerLoopCommand, Quadrotor

DT_S = 0.001

_RSS_SCRIPT = """
import resource
import mavlink_bridge.mavlink
from plant_sitl.physics.airframe import load_airframe
from plant_sitl.physics.kernel import InnerLoopCommand, Quadrotor
a = load_airframe("px4_sih_quad")
q = Quadrotor(a)
q.reset((0.0, 0.0, -10.0), rotor_speeds_rad_s=a.hover_rotor_speed_rad_s)
cmd = InnerLoopCommand(thrust_normalized=a.hover_thrust_normalized, armed=True)
for _ in range(5000):
    q.advance(20, cmd)
    q.snapshot()
peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
try:  # ru_maxrss of an exec'd child starts at the parent's peak on Linux; VmHWM is this image's own peak
    with open("/proc/self/status") as fh:
        peak_kb = next(int(line.split()[1]) for line in fh if line.startswith("VmHWM:"))
except (OSError, StopIteration):
    pass
print(peak_kb)
"""


def run(n_steps: int, steps_per_call: int = 20, airframe: str = "px4_sih_quad") -> dict[str, float]:
    """Fly ``n_steps`` of hover with a slow attitude wobble; returns steps/s and real-time factor at 1 kHz.

    Each call is ``advance(steps_per_call)`` followed by ``snapshot()``, as the vehicle loop does.
    """
    a = load_airframe(airframe)
    quad = Quadrotor(a, dt_s=DT_S)
    quad.reset((0.0, 0.0, -10.0), rotor_speeds_rad_s=a.hover_rotor_speed_rad_s)
    angle = math.radians(5.0)
    commands = [
        InnerLoopCommand(attitude_wxyz=(math.cos(0.5 * s * angle), math.sin(0.5 * s * angle), 0.0, 0.0),
                         thrust_normalized=a.hover_thrust_normalized, armed=True)
        for s in (1.0, -1.0)
    ]  # fmt: skip
    calls = max(1, n_steps // steps_per_call)
    start = time.perf_counter()
    for k in range(calls):
        quad.advance(steps_per_call, commands[(k * steps_per_call // 500) % 2])  # new setpoint every 0.5 s
        quad.snapshot()
    elapsed = time.perf_counter() - start
    steps = calls * steps_per_call
    rate = steps / elapsed
    return {"steps": float(steps), "seconds": elapsed, "steps_per_s": rate, "real_time_factor": rate * DT_S,
            "us_per_step": 1e6 / rate}  # fmt: skip


def rotorpy_steps_per_s(n_steps: int = 500) -> dict[str, float] | None:
    """RotorPy ``Multirotor.step`` at 1 ms with its PX4 SIH parameter set, or None if rotorpy is missing."""
    try:
        multirotor: Any = importlib.import_module("rotorpy.vehicles.multirotor")
        params: Any = importlib.import_module("rotorpy.vehicles.px4_sihsim_quadx_params")
    except ImportError:
        return None
    vehicle = multirotor.Multirotor(params.quad_params)
    state = dict(vehicle.initial_state)
    hover = math.sqrt(9.80665 / (4 * params.quad_params["k_eta"]))
    control = {"cmd_motor_speeds": [hover] * 4}
    start = time.perf_counter()
    for _ in range(n_steps):
        state = vehicle.step(state, control, DT_S)
    elapsed = time.perf_counter() - start
    rate = n_steps / elapsed
    return {"steps": float(n_steps), "seconds": elapsed, "steps_per_s": rate, "real_time_factor": rate * DT_S,
            "us_per_step": 1e6 / rate}  # fmt: skip


def peak_rss_mb() -> float:
    """Peak RSS (MB) of a fresh process importing plant_sitl + the MAVLink dialect and running the kernel."""
    out = subprocess.run([sys.executable, "-c", _RSS_SCRIPT], capture_output=True, text=True, check=True, timeout=120)
    return int(out.stdout.strip().splitlines()[-1]) / 1024.0


def main() -> None:
    """Print the benchmark table."""
    rows: list[tuple[str, dict[str, float] | None]] = [
        ("plant_sitl kernel, 20-step calls (50 Hz control)", run(400_000, 20)),
        ("plant_sitl kernel, 1-step calls", run(100_000, 1)),
        ("plant_sitl kernel, 1000-step calls", run(1_000_000, 1000)),
        ("RotorPy Multirotor.step (solve_ivp RK45)", rotorpy_steps_per_s()),
    ]
    print(f"{'implementation (dt = 1 ms, px4_sih_quad)':52s} {'steps/s':>12s} {'us/step':>9s} {'x real time':>12s}")
    for label, r in rows:
        if r is None:
            print(f"{label:52s} {'rotorpy not installed':>35s}")
        else:
            print(f"{label:52s} {r['steps_per_s']:12,.0f} {r['us_per_step']:9.3f} {r['real_time_factor']:12,.0f}")
    ours, rotorpy = rows[0][1], rows[3][1]
    if ours is not None and rotorpy is not None:
        print(f"speed-up over RotorPy (20-step calls): {ours['steps_per_s'] / rotorpy['steps_per_s']:,.0f}x")
    print(f"peak RSS, plant_sitl + pymavlink dialect + kernel: {peak_rss_mb():.1f} MB")


if __name__ == "__main__":
    main()
