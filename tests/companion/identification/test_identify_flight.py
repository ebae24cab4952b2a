"""The identification maneuvers (companion/identification/identify_flight.py): schedule, open-loop commands, windows.

No vehicle here: the flight itself is tested against plant-sitl in tests/companion/identification/test_identify.py.
"""

from __future__ import annotations

import itertools
import math

import pytest

from companion.identification.identify_flight import (
    IdentifyConfigError,
    IdentifyPlan,
    Sample,
    build_schedule,
    maneuver_window,
    windows,
)

PLAN = IdentifyPlan()


def test_schedule_order_and_timing() -> None:
    sched = build_schedule(PLAN)
    kinds = [(m.kind, m.sign, m.purpose) for m in sched]
    assert kinds == [
        ("roll", 1.0, "fit"), ("pitch", 1.0, "fit"), ("roll", -1.0, "fit"), ("pitch", -1.0, "fit"),
        ("thrust", 1.0, "fit"), ("thrust", -1.0, "fit"),
        ("roll", 1.0, "validate"), ("pitch", -1.0, "validate"), ("thrust", -1.0, "validate"),
    ]  # fmt: skip
    assert sched[0].start_s == PLAN.settle_s
    for a, b in itertools.pairwise(sched):
        assert b.start_s == pytest.approx(a.end_s)
        assert a.end_s - a.excitation_end_s == pytest.approx(PLAN.recover_s)
    assert sched[0].excitation_end_s - sched[0].start_s == pytest.approx(2.2)  # 0.4 + 1.0 + 0.8
    assert sched[4].excitation_end_s - sched[4].start_s == pytest.approx(2.4)  # 4 x 0.5 + 0.4


def test_angle_step_is_trim_plus_minus_the_step_for_its_duration() -> None:
    m = build_schedule(PLAN)[2]  # roll, -5 deg
    trim = math.radians(0.3)
    t0 = m.start_s
    assert m.override(PLAN, t0 - 0.01, trim) is None
    assert m.override(PLAN, t0, trim) == trim
    assert m.override(PLAN, t0 + 0.41, trim) == pytest.approx(trim - math.radians(5.0))
    assert m.override(PLAN, t0 + 1.39, trim) == pytest.approx(trim - math.radians(5.0))
    assert m.override(PLAN, t0 + 1.41, trim) == trim
    assert m.override(PLAN, m.excitation_end_s, trim) is None  # back to the hold controller


def test_thrust_doublet_has_zero_net_impulse() -> None:
    m = build_schedule(PLAN)[4]
    dt = 0.001
    ts = [m.start_s + k * dt for k in range(int((m.excitation_end_s - m.start_s) / dt))]
    values = [m.override(PLAN, t, 0.5) for t in ts]
    assert all(v is not None for v in values)
    impulse = sum((v - 0.5) * dt for v in values if v is not None)
    assert abs(impulse) < 1e-3 * PLAN.thrust_step
    assert max(v for v in values if v is not None) == pytest.approx(0.55)
    assert min(v for v in values if v is not None) == pytest.approx(0.45)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("angle_step_deg", 15.0, "angle_step_deg must be in"),
        ("thrust_step", 0.3, "thrust_step must be in"),
        ("takeoff_altitude_m", 0.2, "takeoff_altitude_m"),
        ("fit_steps_per_axis", 0, "fit_steps_per_axis"),
        ("max_tilt_deg", 12.0, "max_tilt_deg"),
        ("altitude_window_m", (0.2, 1.0), "altitude_window_m"),
    ],
)
def test_unsafe_plans_are_refused(field: str, value: object, message: str) -> None:
    with pytest.raises(IdentifyConfigError, match=message):
        IdentifyPlan(**{field: value})  # type: ignore[arg-type]


def sample(k: int, maneuver: int, roll_cmd: float = 0.0, measured_lag_s: float = 0.0) -> Sample:
    t = 0.025 * k
    return Sample(t, t - measured_lag_s, maneuver, roll_cmd, 0.0, 0.5, 0.001 * k, 0.0, 0.01, 0.0, (0.0, 0.0, -2.0), 0.0)


def test_window_starts_with_the_command_flown_before_it() -> None:
    samples = [sample(k, -1) for k in range(10)] + [sample(k, 3, roll_cmd=0.1) for k in range(10, 20)]
    samples += [sample(k, -1) for k in range(20, 25)]
    w = maneuver_window(samples, 3, "roll")
    assert w is not None
    assert list(w.command) == [0.0] + [0.1] * 10
    assert w.command_time_s[0] == pytest.approx(0.225) and w.measured_time_s[0] == pytest.approx(0.25)
    assert len(w.measured) == 11  # the tick after the excitation shows its last command
    assert w.initial_rate == 0.01


def test_window_with_stale_telemetry_goes_back_far_enough_and_drops_duplicates() -> None:
    samples = [sample(k, 3 if 10 <= k < 20 else -1, measured_lag_s=0.03) for k in range(25)]
    # Two ticks on the same telemetry message.
    samples[12] = sample(12, 3, measured_lag_s=0.055)
    w = maneuver_window(samples, 3, "roll")
    assert w is not None
    assert w.command_time_s[0] < w.measured_time_s[0]
    assert len(set(w.measured_time_s.tolist())) == len(w.measured_time_s)


def test_incomplete_maneuvers_are_skipped() -> None:
    samples = [sample(k, -1) for k in range(5)] + [sample(k, 0) for k in range(5, 7)]
    assert maneuver_window(samples, 0, "roll") is None
    assert windows(samples, build_schedule(PLAN), "roll", "fit") == []


def test_two_ticks_on_one_vehicle_time_keep_the_later_command() -> None:
    """Real time: the loop's timer fallback ticks without fresh telemetry, on the same vehicle time."""
    samples = [sample(k, 3 if 10 <= k < 20 else -1, roll_cmd=0.01 * k) for k in range(25)]
    samples[15] = sample(14, 3, roll_cmd=0.5)  # stamped like tick 14, sent after it
    w = maneuver_window(samples, 3, "roll")
    assert w is not None
    assert all(d > 0 for d in w.command_time_s[1:] - w.command_time_s[:-1])
    k = list(w.command_time_s).index(pytest.approx(0.35))
    assert w.command[k] == 0.5
