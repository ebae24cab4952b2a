"""The onboard PI^λ-D attitude loop of seed 001 (SIM_INNER_LOOP 4), the plant side of ``companion bench pild``.

``python -m plant_sitl.bench_pild [--seconds S] [--motor-tau S]`` flies the loop in the kernel on
``parrot_minidrone`` from hover through 10° roll, pitch and yaw steps (one per channel, from level) and prints
one table and one JSON line:

* ``update``: one 200 Hz sample as the kernel calls it (:meth:`PildAttitudeLoop.update`: Euler angles, three
  PI^λ-D laws with 17 Oustaloup sections each, torques to mixer units), p50 / p99 in µs;
* per channel, the step's overshoot (%) and 2 % settling time (s) beside Table 3's ψ (5.22 %, 0.5 s), at the
  airframe's motor time constant and at ``--motor-tau`` (default 7.5 ms, the scenarios' reading of §III-E).

Timings are of this process on a shared machine (the p99 includes whatever else runs).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from collections.abc import Sequence

import numpy as np

from mavlink_bridge.frames import euler_to_quat, quat_to_euler
from plant_sitl.onboard.inner_loops.pild_attitude import CHANNELS, PildAttitudeGains, PildAttitudeLoop
from plant_sitl.physics.airframe import Airframe, load_airframe
from plant_sitl.physics.kernel import InnerLoopCommand, Quadrotor

PHYSICS_STEPS_PER_SAMPLE = 5  # 1 kHz kernel, 200 Hz loop
STEP_DEG = 10.0


def _timed_loop(airframe: Airframe, samples: list[float]) -> PildAttitudeLoop:
    """A loop whose update appends its own wall time to ``samples``."""
    loop = PildAttitudeLoop(airframe, PildAttitudeGains())
    update = loop.update

    def timed(truth, command, dt_s):  # type: ignore[no-untyped-def]
        t0 = time.perf_counter()
        out = update(truth, command, dt_s)
        samples.append(time.perf_counter() - t0)
        return out

    loop.update = timed  # type: ignore[method-assign]
    return loop


def step_response(airframe: Airframe, axis: int, seconds: float, samples: list[float]) -> tuple[float, float]:
    """Overshoot % and 2 % settling time of a 10° step on ``axis`` from hover."""
    quad = Quadrotor(airframe)
    quad.reset((0.0, 0.0, -10.0), 0.0, rotor_speeds_rad_s=airframe.hover_rotor_speed_rad_s)
    quad.set_external_loop(_timed_loop(airframe, samples))
    angles = [0.0, 0.0, 0.0]
    angles[axis] = math.radians(STEP_DEG)
    cmd = InnerLoopCommand(
        attitude_wxyz=euler_to_quat(*angles), thrust_normalized=airframe.hover_thrust_normalized, armed=True
    )
    n = int(round(seconds * 200))
    y = np.empty(n)
    for k in range(n):
        quad.advance(PHYSICS_STEPS_PER_SAMPLE, cmd)
        y[k] = quat_to_euler(quad.snapshot().attitude_wxyz)[axis] / angles[axis]
    t = np.arange(1, n + 1) * 0.005
    outside = np.nonzero(np.abs(y - 1.0) > 0.02)[0]
    settle = 0.0 if outside.size == 0 else (math.inf if outside[-1] == n - 1 else float(t[outside[-1] + 1]))
    return max(0.0, float(y.max()) - 1.0) * 100.0, settle


def main(argv: Sequence[str] | None = None) -> int:
    """Print the table and the JSON line."""
    p = argparse.ArgumentParser(prog="python -m plant_sitl.bench_pild", description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=3.0, help="length of each step response")
    p.add_argument("--motor-tau", type=float, default=0.0075, help="second motor time constant to fly (s)")
    args = p.parse_args(list(argv) if argv is not None else None)
    base = load_airframe("parrot_minidrone")
    samples: list[float] = []
    out: dict[str, object] = {}
    for tau in (base.rotor.motor_time_constant_s, args.motor_tau):
        frame = dataclasses.replace(base, rotor=dataclasses.replace(base.rotor, motor_time_constant_s=tau))
        for axis, name in enumerate(CHANNELS):
            overshoot, settle = step_response(frame, axis, args.seconds, samples)
            out[f"{name}_tau{tau * 1e3:g}ms"] = {"overshoot_percent": overshoot, "settling_time_s": settle}
            print(f"  10 deg {name:5s} step, motor tau {tau * 1e3:4.1f} ms: overshoot {overshoot:5.1f} %, "
                  f"settling {settle:.3f} s (Table 3 psi: 5.22 %, 0.50 s)")  # fmt: skip
    us = np.array(samples) * 1e6
    out["update_us"] = {"p50": float(np.percentile(us, 50)), "p99": float(np.percentile(us, 99)), "count": len(us)}
    print(f"  onboard PI^l-D update (3 channels, 17 Oustaloup sections each): p50 {np.percentile(us, 50):.1f} us, "
          f"p99 {np.percentile(us, 99):.1f} us over {len(us)} samples (200 Hz budget 5000 us)")  # fmt: skip
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
