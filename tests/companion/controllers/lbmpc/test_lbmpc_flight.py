"""LBMPC flown on the in-process SITL vehicle (conftest SimRig, simulated time) with the AscTec Pelican
airframe of seed 002: PX4 take-off to 1 m, a hover, then a 1 m step north, at the paper's 40 Hz."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from conftest import SimRig

from companion.controllers.lbmpc.lbmpc import LbmpcController
from companion.runtime.flight import Flight, Phase, TickInfo
from companion.runtime.mission_config import parse_mission

RATE_HZ = 40.0


def test_lbmpc_hovers_and_tracks_a_one_metre_step(make_rig: Callable[..., SimRig]) -> None:
    rig = make_rig({"SIM_SEED": 5}, airframe="asctec_pelican")
    mission = parse_mission(
        {
            "mission": {"name": "lbmpc_step", "takeoff": "px4", "takeoff_altitude_m": 1.0, "prime_s": 1.0},
            "segment": [
                {
                    "controller": "lbmpc",
                    "duration_s": 4.0,
                    "origin": "home",
                    "trajectory": {"name": "hover", "origin_ned_m": [0.0, 0.0, -1.0], "hold_s": 100.0},
                },
                {
                    "controller": "lbmpc",
                    "duration_s": 5.0,
                    "origin": "home",
                    "trajectory": {"name": "hover", "origin_ned_m": [1.0, 0.0, -1.0], "hold_s": 100.0},
                },
            ],
        },
        "<lbmpc flight>",
    )
    truth: list[tuple[int, float, float, float, float]] = []

    def record(flight: Flight, now_s: float, info: TickInfo) -> None:
        # the tick that enters TRACK still carries the PRIME output (computed before the segment's reset)
        if info.phase is Phase.TRACK and info.output is not None and flight.tracking_time_s > 1e-9:
            p = rig.truth.position_ned_m
            ratio = info.output.log.get("thrust_gain_ratio", np.nan)
            truth.append((flight.segment_index, flight.tracking_time_s, p[0], p[2], ratio))

    flight = Flight(rig.api, mission, on_tick=record, rate_hz=RATE_HZ)
    period = 1.0 / RATE_HZ
    end = rig.now + 60.0
    while not flight.done and rig.now < end:
        rig.api.poll()
        info = flight.tick(rig.now)
        if info.setpoint is not None:
            rig.streamer.publish(info.setpoint, int(rig.now * 1000))
        rig.step(period)
    assert flight.phase is Phase.DONE, flight.error
    assert all(isinstance(c, LbmpcController) for c in flight.controllers)
    assert flight.controller_fallbacks() == 0
    assert rig.vehicle.counters.setpoints_rejected == 0
    a = np.array(truth)
    hover, step = a[a[:, 0] == 0], a[a[:, 0] == 1]
    # hover: within 5 cm of (0, -1) after the first second
    settled = hover[hover[:, 1] > 1.0]
    assert np.max(np.abs(settled[:, 2])) < 0.05 and np.max(np.abs(settled[:, 3] + 1.0)) < 0.05
    # step to x = 1 m: there within 3 s, little overshoot, the altitude held meanwhile
    t0 = step[0, 1]
    late = step[step[:, 1] > t0 + 3.0]
    assert np.max(np.abs(late[:, 2] - 1.0)) < 0.05
    assert np.max(step[:, 2]) < 1.25
    assert np.max(np.abs(step[:, 3] + 1.0)) < 0.15
    # the learned thrust mapping stays near 1 out of ground effect (the model file is the plant's)
    assert np.all(np.abs(a[:, 4] - 1.0) < 0.1)
