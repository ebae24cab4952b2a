"""The companion's loops (companion/runtime/loop.py).

run_lockstep is driven against an in-process SitlVehicle in lockstep: the companion's end of a
MemoryLink pair "pumps" the vehicle whenever it runs dry, doing what plant_sitl.server.runner does (take the
grant, integrate to it, send telemetry and the next step request). Everything is in simulated time,
so a dead vehicle is simply one that stops being pumped.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from companion.runtime.flight import Flight, Phase, TickInfo
from companion.runtime.loop import LoopStats, ProgressBar, run_lockstep, run_realtime
from companion.runtime.mission_config import Mission, parse_mission
from mavlink_bridge.link import MemoryLink
from mavlink_bridge.types import Address
from mavlink_bridge.vehicle_link import VehicleLink
from plant_sitl.server.streams import Profile
from plant_sitl.server.vehicle import SitlVehicle, VehicleConfig

TRACK_S = 2.0


class PumpedLink(MemoryLink):
    """A MemoryLink end that calls ``pump()`` before reporting itself empty."""

    pump: Callable[[], None] | None = None

    def _read(self, timeout_s: float) -> bytes | None:
        if not self._inbox and self.pump is not None:
            self.pump()
        return super()._read(timeout_s)


class LockstepRig:
    """A lockstep SitlVehicle behind a VehicleLink(lockstep=True) whose clock is the vehicle's."""

    def __init__(self, params: dict[str, Any] | None = None) -> None:
        config = VehicleConfig(params={"SIM_SEED": 5, **(params or {})})
        companion_end, vehicle_end = PumpedLink.pair((1, 191), (1, 1))
        assert isinstance(companion_end, PumpedLink)
        self.companion_end = companion_end
        self.vehicle = SitlVehicle(config, [(vehicle_end, Profile.ONBOARD)])
        self.alive = True
        self.grants: list[float] = []
        self.companion_end.pump = self._pump
        self.link = VehicleLink(
            self.companion_end,
            vehicle=Address(1, 1),
            url="memory://lockstep-sitl",
            clock=lambda: self.vehicle.time_s,
            lockstep=True,
        )
        self.vehicle.send_heartbeat()
        self.vehicle.send_step_request()

    def pump_once(self) -> None:
        """What the vehicle does next (the loop has stopped reading)."""
        self._pump()

    def _pump(self) -> None:
        if not self.alive:
            return
        self.vehicle.poll()
        granted = self.vehicle.take_grant()
        if granted is not None:
            self.grants.append(granted / 1e9)
            self.vehicle.advance_to(granted / 1e9)
            self.vehicle.send_step_request()

    def close(self) -> None:
        self.link.close()
        self.vehicle.close()


@pytest.fixture
def lockstep() -> Iterator[LockstepRig]:
    rig = LockstepRig()
    yield rig
    rig.close()


def hover_mission(track_s: float = TRACK_S) -> Mission:
    return parse_mission(
        {
            "mission": {
                "name": "loop_unit",
                "takeoff": "px4",
                "takeoff_altitude_m": 1.0,
                "prime_s": 1.0,
                "hold_s": 0.2,
            },
            "segment": [{"controller": "pid", "duration_s": track_s, "trajectory": {"name": "hover"}}],
        },
        "<loop test>",
    )


def phase_log() -> tuple[list[tuple[float, Phase, str | None]], Callable[[Flight, float, TickInfo], None]]:
    seen: list[tuple[float, Phase, str | None]] = []

    def on_tick(flight: Flight, now_s: float, info: TickInfo) -> None:
        if not seen or seen[-1][1] is not info.phase:
            seen.append((now_s, info.phase, flight.error))

    return seen, on_tick


def test_lockstep_flies_the_mission(lockstep: LockstepRig) -> None:
    flight = Flight(lockstep.link, hover_mission())
    calls: list[float] = []
    stats = run_lockstep(lockstep.link, flight, progress=lambda f, t: calls.append(t))
    lockstep.pump_once()  # the vehicle takes the last grant
    assert flight.phase is Phase.DONE, flight.error
    assert stats.link_lost is None and stats.stream_stopped is None and stats.deadline_misses == 0
    # one tick per step request, each granted one period ahead of the request
    assert stats.ticks == len(calls) == len(lockstep.grants)
    assert lockstep.grants == pytest.approx([t + 0.02 for t in calls], abs=1e-9)
    assert all(b - a == pytest.approx(0.02, abs=1e-9) for a, b in itertools.pairwise(calls))
    assert stats.sim_time_s == pytest.approx(calls[-1] - calls[0], abs=1e-9)
    assert stats.setpoints_sent == lockstep.vehicle.counters.setpoints_accepted > TRACK_S * 50
    assert len(stats.tick_time_s) == stats.ticks
    assert stats.real_time_factor > 0 and stats.latency_s == []
    assert len(flight.record) == pytest.approx(TRACK_S * 50, abs=1)
    assert not lockstep.vehicle.commander.armed


def test_lockstep_rate(lockstep: LockstepRig) -> None:
    flight = Flight(lockstep.link, hover_mission(1.0), rate_hz=25.0)
    stats = run_lockstep(lockstep.link, flight, rate_hz=25.0)
    lockstep.pump_once()
    assert flight.phase is Phase.DONE, flight.error
    steps = {round(b - a, 9) for a, b in itertools.pairwise(lockstep.grants)}
    assert steps == {0.04}
    assert len(flight.record) == pytest.approx(25, abs=1)
    assert stats.ticks == len(lockstep.grants)


def test_vehicle_gone_aborts_naming_the_link(lockstep: LockstepRig) -> None:
    seen, on_tick = phase_log()
    flight = Flight(lockstep.link, hover_mission(), on_tick=on_tick)

    def kill_mid_track(f: Flight, t: float) -> None:
        if f.phase is Phase.TRACK and f.tracking_time_s >= 1.0:
            lockstep.alive = False

    stats = run_lockstep(lockstep.link, flight, link_timeout_s=0.05, progress=kill_mid_track)
    expected = "no lockstep step request from memory://lockstep-sitl for 0.1 s: vehicle lost"
    assert stats.link_lost == expected
    assert flight.phase is Phase.ABORT and flight.error == expected
    # the tick logger (the MCAP log) sees the ABORT and why, after the last TRACK tick
    assert [p for _, p, _ in seen][-2:] == [Phase.TRACK, Phase.ABORT]
    assert seen[-1][2] == expected


def test_mission_time_limit(lockstep: LockstepRig) -> None:
    flight = Flight(lockstep.link, hover_mission())
    stats = run_lockstep(lockstep.link, flight, max_time_s=1.0)
    assert flight.phase is Phase.ABORT and flight.error == "mission exceeded 1 s"
    assert stats.sim_time_s == pytest.approx(1.02, abs=1e-9)


def test_realtime_without_a_vehicle_is_bounded() -> None:
    """No telemetry at all: the timer fallback still ticks, and the time limit ends the run."""
    ours, _ = MemoryLink.pair((1, 191), (1, 1))
    with VehicleLink(ours, url="memory://nobody") as link:
        flight = Flight(link, hover_mission())
        stats = run_realtime(link, flight, max_time_s=0.1)
    assert flight.phase is Phase.ABORT and flight.error == "mission exceeded 0 s"
    assert stats.ticks >= 2 and stats.setpoints_sent == 0 and stats.latency_s == []


def test_progress_bar(capsys: pytest.CaptureFixture[str], lockstep: LockstepRig) -> None:
    flight = Flight(lockstep.link, hover_mission())
    bar = ProgressBar(TRACK_S, enabled=True, width=10)
    bar(flight, 0.0)
    flight._track_start_s, flight._now = 0.0, 1.0  # half-way through tracking
    flight.phase = Phase.TRACK
    bar(flight, 1.0)
    bar.close()
    err = capsys.readouterr().err
    assert "[..........]   0.0%" in err and "WAIT_VEHICLE" in err
    assert "[#####.....]  50.0%" in err and "TRACK" in err and "t=   1.00 s" in err
    assert err.endswith("\n")
    quiet = ProgressBar(TRACK_S, enabled=False)
    quiet(flight, 1.0)
    quiet.close()
    assert capsys.readouterr().err == ""


def test_loop_stats_real_time_factor() -> None:
    assert math.isnan(LoopStats().real_time_factor)
    assert LoopStats(sim_time_s=6.0, wall_time_s=2.0).real_time_factor == 3.0
