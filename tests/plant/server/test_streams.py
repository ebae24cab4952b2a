"""Stream scheduling: PX4 default rates, cadence over simulated time, SET_MESSAGE_INTERVAL."""

from __future__ import annotations

from collections import Counter

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mavlink_bridge.mavlink import mavlink2 as M
from plant_sitl.server.streams import (
    NORMAL_RATES_HZ,
    ONBOARD_RATES_HZ,
    REQUESTABLE,
    STREAMABLE,
    Profile,
    StreamScheduler,
    message_id,
    message_name_of,
)
from plant_sitl.server.telemetry_messages import VehicleSnapshot, build

STEP_S = 0.004  # the SIH step (250 Hz)


def count_over(
    scheduler: StreamScheduler, duration_s: float, step_s: float = STEP_S, start_s: float = 0.0
) -> Counter[str]:
    counts: Counter[str] = Counter()
    for k in range(round(duration_s / step_s)):
        counts.update(scheduler.due(start_s + k * step_s))
    return counts


# px4_mavlink_facts.md §2: ONBOARD (API link) and NORMAL + SITL extras (GCS link).
@pytest.mark.parametrize(
    ("name", "hz"),
    [
        ("HEARTBEAT", 1.0),
        ("ATTITUDE", 100.0),
        ("ATTITUDE_QUATERNION", 50.0),
        ("LOCAL_POSITION_NED", 30.0),
        ("GLOBAL_POSITION_INT", 50.0),
        ("ODOMETRY", 30.0),
        ("HIGHRES_IMU", 50.0),
        ("SYS_STATUS", 5.0),
        ("EXTENDED_SYS_STATE", 5.0),
        ("BATTERY_STATUS", 0.5),
        ("HOME_POSITION", 0.5),
        ("TIMESYNC", 10.0),
        ("ATTITUDE_TARGET", 10.0),
        ("SYSTEM_TIME", 1.0),
        ("VFR_HUD", 10.0),
    ],
)
def test_onboard_default_rates(name: str, hz: float) -> None:
    assert ONBOARD_RATES_HZ[name] == hz
    assert StreamScheduler(Profile.ONBOARD).interval_us(name) == round(1e6 / hz)


@pytest.mark.parametrize(
    ("name", "hz"),
    [
        ("HEARTBEAT", 1.0),
        ("ATTITUDE", 50.0),
        ("ATTITUDE_QUATERNION", 50.0),
        ("LOCAL_POSITION_NED", 50.0),
        ("GLOBAL_POSITION_INT", 50.0),
        ("ATTITUDE_TARGET", 50.0),
        ("POSITION_TARGET_LOCAL_NED", 50.0),
        ("SYS_STATUS", 1.0),
        ("EXTENDED_SYS_STATE", 1.0),
        ("VFR_HUD", 4.0),
        ("GPS_RAW_INT", 5.0),
    ],
)
def test_normal_default_rates(name: str, hz: float) -> None:
    assert NORMAL_RATES_HZ[name] == hz


def test_normal_profile_has_no_onboard_only_streams() -> None:
    for name in ("ODOMETRY", "HIGHRES_IMU", "TIMESYNC", "SYSTEM_TIME"):
        assert name not in NORMAL_RATES_HZ
        assert StreamScheduler(Profile.NORMAL).interval_us(name) == -1


@pytest.mark.parametrize("profile", list(Profile))
def test_every_stream_is_sent_at_its_rate(profile: Profile) -> None:
    scheduler = StreamScheduler(profile)
    counts = count_over(scheduler, 10.0)
    rates = ONBOARD_RATES_HZ if profile is Profile.ONBOARD else NORMAL_RATES_HZ
    for name, hz in rates.items():
        # Over 10 s: rate*10 messages, +1 for the one at t = 0.
        assert abs(counts[name] - hz * 10.0) <= 1.0, (name, counts[name])


def test_every_stream_is_due_at_start() -> None:
    scheduler = StreamScheduler(Profile.ONBOARD)
    assert set(scheduler.due(0.0)) == set(ONBOARD_RATES_HZ)
    assert scheduler.due(0.0) == []  # not twice at the same instant


def test_a_rate_above_the_step_rate_is_capped_without_bursts() -> None:
    # 100 Hz ATTITUDE on a 20 ms loop: one per call, never a burst of catch-up messages.
    scheduler = StreamScheduler(Profile.ONBOARD)
    per_call = [scheduler.due(k * 0.02).count("ATTITUDE") for k in range(100)]
    assert max(per_call) == 1
    assert sum(per_call) == 100


def test_no_burst_after_a_pause() -> None:
    scheduler = StreamScheduler(Profile.ONBOARD)
    count_over(scheduler, 1.0)
    burst = scheduler.due(5.0)  # the vehicle was paused for 4 s
    assert Counter(burst)["ATTITUDE"] == 1
    assert count_over(scheduler, 1.0, start_s=5.0 + STEP_S)["ATTITUDE"] == pytest.approx(100, abs=1)


@given(st.sampled_from(sorted(ONBOARD_RATES_HZ)), st.sampled_from([0.002, 0.004, 0.005, 0.01]))
def test_cadence_is_independent_of_the_step(name: str, step_s: float) -> None:
    hz = ONBOARD_RATES_HZ[name]
    counts = count_over(StreamScheduler(Profile.ONBOARD), 4.0, step_s)
    achievable = min(hz, 1.0 / step_s)
    assert abs(counts[name] - achievable * 4.0) <= 1.0 + 0.02 * achievable * 4.0


# SET_MESSAGE_INTERVAL -------------------------------------------------------------------------------


def test_positive_interval_sets_the_rate() -> None:
    scheduler = StreamScheduler(Profile.ONBOARD)
    assert scheduler.set_interval("ATTITUDE", 20_000, now_s=0.0)  # 50 Hz
    assert scheduler.interval_us("ATTITUDE") == 20_000
    assert count_over(scheduler, 10.0)["ATTITUDE"] == pytest.approx(500, abs=1)


def test_interval_can_enable_a_stream_off_by_default() -> None:
    scheduler = StreamScheduler(Profile.NORMAL)
    assert scheduler.interval_us("ODOMETRY") == -1
    assert scheduler.set_interval("ODOMETRY", 100_000, now_s=2.0)
    counts = count_over(scheduler, 10.0, start_s=2.0)
    assert counts["ODOMETRY"] == pytest.approx(100, abs=1)


def test_zero_restores_the_default() -> None:
    scheduler = StreamScheduler(Profile.ONBOARD)
    scheduler.set_interval("ATTITUDE", 1_000_000, now_s=0.0)
    assert scheduler.set_interval("ATTITUDE", 0, now_s=0.0)
    assert scheduler.interval_us("ATTITUDE") == 10_000
    # A stream with no default on this profile is turned off by 0.
    normal = StreamScheduler(Profile.NORMAL)
    normal.set_interval("ODOMETRY", 100_000, now_s=0.0)
    assert normal.set_interval("ODOMETRY", 0, now_s=0.0)
    assert normal.interval_us("ODOMETRY") == -1


def test_negative_stops_the_stream() -> None:
    scheduler = StreamScheduler(Profile.ONBOARD)
    assert scheduler.set_interval("ATTITUDE", -1, now_s=0.0)
    assert scheduler.interval_us("ATTITUDE") == -1
    assert count_over(scheduler, 2.0)["ATTITUDE"] == 0
    assert scheduler.set_interval("ATTITUDE", -1, now_s=0.0)  # stopping twice is fine


def test_heartbeat_cannot_be_changed() -> None:
    scheduler = StreamScheduler(Profile.ONBOARD)
    for interval in (100_000, 0, -1):
        assert not scheduler.set_interval("HEARTBEAT", interval, now_s=0.0)
    assert scheduler.interval_us("HEARTBEAT") == 1_000_000


def test_unknown_message_is_refused() -> None:
    scheduler = StreamScheduler(Profile.ONBOARD)
    assert not scheduler.set_interval("AUTOPILOT_VERSION", 100_000, now_s=0.0)
    assert not scheduler.set_interval("NOT_A_MESSAGE", 100_000, now_s=0.0)


def test_new_interval_starts_now() -> None:
    scheduler = StreamScheduler(Profile.ONBOARD)
    count_over(scheduler, 1.0)
    scheduler.set_interval("SYS_STATUS", 500_000, now_s=1.0)
    assert "SYS_STATUS" in scheduler.due(1.0)
    assert "SYS_STATUS" not in scheduler.due(1.2)
    assert "SYS_STATUS" in scheduler.due(1.5)


# Names and ids ----------------------------------------------------------------------------------------


def test_message_ids_round_trip() -> None:
    assert message_id("HEARTBEAT") == 0 and message_id("ATTITUDE") == M.MAVLINK_MSG_ID_ATTITUDE
    for name in REQUESTABLE:
        if hasattr(M, f"MAVLINK_MSG_ID_{name}"):
            assert message_name_of(message_id(name)) == name
    assert message_name_of(60000) is None


def test_every_streamable_message_can_be_built() -> None:
    # TIMESYNC is the lockstep/timesync module's business; every other stream has a builder.
    snapshot = VehicleSnapshot(time_s=1.0)
    for name in sorted(STREAMABLE - {"TIMESYNC"}):
        msg = build(name, snapshot)
        assert msg is not None, name
        assert msg.get_type() == name
