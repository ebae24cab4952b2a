"""plant_sitl.physics.ball: the thrown ball's physics, the throw distribution, and its hook in the vehicle."""

from __future__ import annotations

import math
import socket
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mavlink_bridge.zenoh_bridge import MocapSubscriber, ZenohEndpoints, position_key
from plant_sitl.parameters.param_defaults import default_table
from plant_sitl.parameters.params import ParameterTable
from plant_sitl.physics.ball import (
    GRAVITY_M_S2,
    SUBSTEPS,
    BallProperties,
    BallSim,
    ThrowDistribution,
    acceleration,
    make_throw,
    rk4_step,
)

G = GRAVITY_M_S2
H = 1.0 / (120 * SUBSTEPS)


def fly(p: tuple[float, float, float], v: tuple[float, float, float], t_s: float, k_d: float, k_l: float = 0.0,
        spin: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> tuple[Any, Any]:
    for _ in range(round(t_s / H)):
        p, v = rk4_step(p, v, H, G, k_d, k_l, spin)
    return p, v


def energy(p: Any, v: Any) -> float:
    """Mechanical energy per unit mass (down is positive, so height is -p[2])."""
    return 0.5 * (v[0] ** 2 + v[1] ** 2 + v[2] ** 2) - G * p[2]


def test_properties_of_the_paper_ball() -> None:
    b = BallProperties()
    assert b.mass_kg == 0.006 and b.diameter_m == 0.033
    assert b.drag_per_m == pytest.approx(1.204 * 0.5 * math.pi * 0.033**2 / 4 / (2 * 0.006))
    # terminal speed sqrt(g / k_D) ~ 15 m/s for this heavier-than-ping-pong ball
    assert math.sqrt(G / b.drag_per_m) == pytest.approx(15.1, abs=0.2)


def test_no_drag_is_the_analytic_parabola() -> None:
    p0, v0 = (1.0, -2.0, -1.3), (-2.0, 1.5, -5.0)
    t = 1.2
    p, v = fly(p0, v0, t, 0.0)
    expected = (p0[0] + v0[0] * t, p0[1] + v0[1] * t, p0[2] + v0[2] * t + 0.5 * G * t * t)
    np.testing.assert_allclose(p, expected, atol=1e-9)  # RK4 is exact for constant acceleration
    np.testing.assert_allclose(v, (v0[0], v0[1], v0[2] + G * t), atol=1e-9)


def test_drag_slows_the_ball_and_shortens_the_throw() -> None:
    b = BallProperties()
    p0, v0 = (0.0, 0.0, -1.3), (3.0, 0.0, -5.0)
    p_free, v_free = fly(p0, v0, 1.0, 0.0)
    p_drag, v_drag = fly(p0, v0, 1.0, b.drag_per_m)
    assert p_drag[0] < p_free[0] - 0.05  # a 6 g ball loses several centimetres over 1 s
    assert math.hypot(*v_drag) < math.hypot(*v_free)
    assert energy(p_drag, v_drag) < energy(p_free, v_free)


vec = st.tuples(*(st.floats(-12.0, 12.0) for _ in range(3)))


@settings(max_examples=60, deadline=None)
@given(v0=vec, c_d=st.floats(0.01, 2.0), c_l=st.floats(0.0, 0.5), axis=vec)
def test_energy_never_increases_with_drag(v0: Any, c_d: float, c_l: float, axis: Any) -> None:
    n = math.sqrt(sum(a * a for a in axis))
    spin = (1.0, 0.0, 0.0) if n < 1e-6 else (axis[0] / n, axis[1] / n, axis[2] / n)
    b = BallProperties(drag_coefficient=c_d)
    p, v = (0.0, 0.0, -2.0), v0
    e = energy(p, v)
    for _ in range(240):  # 0.5 s
        p, v = rk4_step(p, v, H, G, b.drag_per_m, b.lift_per_m(c_l), spin)
        e_new = energy(p, v)
        assert e_new <= e + 1e-12 * max(1.0, abs(e))
        e = e_new


@given(v=vec, axis=vec)
def test_magnus_force_does_no_work(v: Any, axis: Any) -> None:
    n = math.sqrt(sum(a * a for a in axis))
    if n < 1e-6:
        return
    spin = (axis[0] / n, axis[1] / n, axis[2] / n)
    a = np.array(acceleration(v, G, 0.0, 0.01, spin)) - (0.0, 0.0, G)
    assert abs(float(a @ np.array(v))) <= 1e-9 * max(1.0, float(np.dot(v, v)) ** 1.5)


def test_topspin_pushes_down() -> None:
    b = BallProperties()
    v = (5.0, 0.0, 0.0)
    spin = (0.0, -1.0, 0.0)  # u x e_D for u = north
    a = acceleration(v, G, 0.0, b.lift_per_m(0.2), spin)
    assert a[2] > G and abs(a[0]) < 1e-12 and abs(a[1]) < 1e-12


@pytest.mark.parametrize("c_l", [0.0, 0.2])
def test_a_throw_crosses_the_aim_plane_where_and_when_it_was_aimed(c_l: float) -> None:
    dist = ThrowDistribution(max_lift_coefficient=c_l)
    b = BallProperties()
    for index in range(5):
        th = make_throw(11, index, dist, b)
        p, v = fly(th.launch_position_ned_m, th.launch_velocity_ned_m_s, th.aim_flight_time_s, b.drag_per_m,
                   b.lift_per_m(th.lift_coefficient), th.spin_axis_ned)
        np.testing.assert_allclose(p, th.aim_crossing_ned_m, atol=1e-4)
        assert v[2] > 0.0  # coming down through the plane
        assert 1.1 - H <= th.aim_flight_time_s <= 1.5 + H


def test_throws_follow_the_stated_distribution() -> None:
    dist, b = ThrowDistribution(), BallProperties()
    throws = [make_throw(3, i, dist, b) for i in range(40)]
    for th in throws:
        c, p = th.aim_crossing_ned_m, th.launch_position_ned_m
        assert math.hypot(c[0], c[1]) <= dist.reach_m + 1e-12 and c[2] == dist.aim_ned_m[2]
        assert 2.5 <= math.hypot(p[0], p[1]) <= 3.5
        assert 1.0 <= -p[2] <= 1.6
        assert 4.0 < math.hypot(*th.launch_velocity_ned_m_s) < 10.0  # a human toss
        assert th.lift_coefficient == 0.0
    assert make_throw(3, 7, dist, b) == throws[7]  # a throw depends on (seed, index) only
    assert make_throw(4, 7, dist, b) != throws[7]


# The vehicle hook ----------------------------------------------------------------------------------
class RecordingLog:
    def __init__(self) -> None:
        self.records: list[tuple[str, float, dict[str, Any]]] = []

    def write(self, topic: str, time_s: float, record: dict[str, Any]) -> None:
        self.records.append((topic, time_s, record))

    def topic(self, name: str) -> list[tuple[float, dict[str, Any]]]:
        return [(t, r) for tp, t, r in self.records if tp == name]


def free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def ball_sim(port: int, **params: float) -> tuple[BallSim, ParameterTable, RecordingLog]:
    table = default_table()
    table.apply_overrides({"SIM_BALL_EN": 1, "SIM_BALL_ZPORT": port, **params}, "test")
    log = RecordingLog()
    return BallSim(table, log), table, log  # type: ignore[arg-type]


def run(sim: BallSim, t0: float, t1: float) -> None:
    for k in range(round((t1 - t0) / 0.004)):  # the vehicle's 4 ms chunks
        sim.step(t0 + (k + 1) * 0.004)


def test_a_throw_is_released_by_parameter_and_published_until_it_lands() -> None:
    port = free_tcp_port()
    keys = [position_key("ball"), position_key("ball", truth=True)]
    with MocapSubscriber(ZenohEndpoints.listen_on(port), keys) as sub:
        sim, table, log = ball_sim(port, SIM_BALL_SEED=5)
        try:
            run(sim, 0.0, 1.0)
            assert not sim.flying and log.topic("/ball/truth") == []
            table.set("SIM_BALL_THROW", 2)
            assert sim.flying
            run(sim, 1.0, 4.0)
        finally:
            sim.close()
        throw = log.topic("/ball/throw")
        assert len(throw) == 1 and throw[0][1]["index"] == 2 and throw[0][1]["release_time_s"] == pytest.approx(1.0)
        truth = log.topic("/ball/truth")
        times = np.array([t for t, _ in truth])
        np.testing.assert_allclose(np.diff(times), 1 / 120, atol=1e-9)  # the 120 Hz grid
        assert [r["sequence"] for _, r in truth] == list(range(120, 120 + len(truth)))
        landed = log.topic("/ball/landed")
        assert len(landed) == 1 and landed[0][1]["position_ned_m"][2] >= 0.0 and not sim.flying
        assert 1.1 < times[-1] - times[0] < 1.8
        # measured = truth + ~1 mm noise
        err = np.array([np.subtract(r["measured_ned_m"], r["position_ned_m"]) for _, r in truth])
        assert 0.0005 < float(err.std()) < 0.002
        assert sub.wait_for_time(position_key("ball"), times[-1] - 1e-9, 5.0)
        assert sub.wait_for_time(position_key("ball", truth=True), times[-1] - 1e-9, 5.0)
        got = sub.take(position_key("ball"))
        # This burst publishes a whole flight in milliseconds of wall time; the publisher drops
        # rather than blocks when its queue is full (congestion control DROP), so on a busy
        # machine some samples of the burst may be missing: what arrives is in order, unaltered,
        # and the last one is there (paced by lockstep, the feed is 2-3 samples per tick).
        published = {r["sequence"]: r for _, r in truth}
        sequences = [s.sequence for s in got]
        assert sequences == sorted(set(sequences)) and set(sequences) <= set(published)
        assert sequences[-1] == truth[-1][1]["sequence"] and len(sequences) >= len(truth) // 2
        for sample in got:
            assert sample.position_ned_m == tuple(published[sample.sequence]["measured_ned_m"])


def test_the_ball_flies_on_without_zenoh() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        sim, table, log = ball_sim(int(busy.getsockname()[1]), SIM_BALL_ZLISTEN=1)  # listening fails: port taken
        table.set("SIM_BALL_THROW", 0)
        run(sim, 0.0, 2.0)  # no exception into the vehicle
        sim.close()
    assert len(log.topic("/ball/truth")) > 100 and sim.faults == 0


def test_disabled_ball_does_nothing() -> None:
    table = default_table()
    log = RecordingLog()
    sim = BallSim(table, log)  # type: ignore[arg-type]
    table.set("SIM_BALL_THROW", 0)
    run(sim, 0.0, 0.5)
    assert not sim.flying and log.records == []


def test_the_vehicle_steps_the_ball_in_simulated_time(make_rig: Any) -> None:
    """SitlVehicle: PARAM_SET SIM_BALL_THROW over MAVLink releases a ball whose samples reach zenoh."""
    port = free_tcp_port()
    with MocapSubscriber(ZenohEndpoints.listen_on(port), [position_key("ball")]) as sub:
        rig = make_rig({"SIM_BALL_EN": 1, "SIM_BALL_ZPORT": port, "SIM_BALL_SEED": 9})
        rig.step(0.5)
        release = rig.now
        rig.set_param("SIM_BALL_THROW", 4)
        rig.step(2.0)
        assert sub.wait_for_time(position_key("ball"), release + 1.0, 5.0)
        samples = sub.take(position_key("ball"))
        assert len(samples) > 120
        assert samples[0].time_s == pytest.approx(math.ceil(release * 120 - 1e-9) / 120, abs=0.01)
        assert all(s.time_s <= rig.now for s in samples)
