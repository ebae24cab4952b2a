"""MCAP flight logs: round trip, NaN -> null, truncated and never-closed files."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mavlink_bridge.flight_log import FlightLog, read_log


def write_sample(path: Path, n: int = 30) -> list[tuple[str, float, dict[str, object]]]:
    expected = []
    with FlightLog(path, source="test") as log:
        for i in range(n):
            topic = ("state", "setpoint", "status")[i % 3]
            record = {"i": i, "x": i * 0.5, "v": [1.0, -2.0, float(i)], "mode": "offboard", "ok": True}
            log.write(topic, i * 0.004, record)
            expected.append((topic, i * 0.004, record))
        assert log.records == n
    return expected


def test_write_read_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "logs" / "run.mcap"  # parent directories are created
    expected = write_sample(path)
    got = list(read_log(path))
    assert len(got) == len(expected)
    for (topic, t, record), (etopic, et, erecord) in zip(got, expected, strict=True):
        assert topic == etopic
        assert math.isclose(t, et, abs_tol=1e-9)
        assert record == erecord


def test_mcap_reader_accepts_our_file(tmp_path: Path) -> None:
    from mcap.reader import make_reader

    path = tmp_path / "run.mcap"
    write_sample(path, 9)
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == 9
    assert {c.topic for c in summary.channels.values()} == {"state", "setpoint", "status"}


def test_nan_and_inf_become_null(tmp_path: Path) -> None:
    path = tmp_path / "nan.mcap"
    with FlightLog(path) as log:
        log.write("t", 1.0, {"a": math.nan, "b": [math.inf, 1.0, -math.inf], "c": {"d": (math.nan, 2.0)}})
    [(_, _, record)] = list(read_log(path))
    assert record == {"a": None, "b": [None, 1.0, None], "c": {"d": [None, 2.0]}}


def test_odd_values_do_not_raise(tmp_path: Path) -> None:
    path = tmp_path / "odd.mcap"
    with FlightLog(path) as log:
        odd: dict[Any, Any] = {
            1: "int key",
            "np": np.float32(1.5),
            "nan32": np.float32("nan"),
            "arr": np.array([1.0, np.nan]),
            "i64": np.int64(3),
            "obj": object(),
        }
        log.write("t", math.nan, odd)
        log.write("t", -5.0, {"neg_time": True})
    records = list(read_log(path))
    assert len(records) == 2
    (_, t0, r0), (_, t1, _) = records
    assert t0 == 0.0 and t1 == 0.0  # non-finite and negative times are clamped to 0
    assert r0["1"] == "int key" and r0["np"] == 1.5 and r0["nan32"] is None
    assert r0["arr"] == [1.0, None] and r0["i64"] == 3 and isinstance(r0["obj"], str)


def test_truncated_file_reads_complete_records_before_the_cut(tmp_path: Path) -> None:
    path = tmp_path / "full.mcap"
    expected = write_sample(path, 40)
    data = path.read_bytes()
    cut_path = tmp_path / "cut.mcap"
    previous = 0
    for cut in range(0, len(data) + 1, 7):  # bounded: every 7th byte of a ~4 kB file
        cut_path.write_bytes(data[:cut])
        got = list(read_log(cut_path))  # never raises
        assert got == [(t, logged_time(s), r) for (t, s, r) in expected[: len(got)]]
        assert len(got) >= previous  # more bytes never give fewer records
        previous = len(got)
    assert previous == len(expected)


def logged_time(t: float) -> float:
    return int(t * 1e9) / 1e9


def test_file_of_a_killed_process_reads_up_to_the_last_flush(tmp_path: Path) -> None:
    path = tmp_path / "died.mcap"
    log = FlightLog(path, flush_interval_s=1e9)
    for i in range(10):
        log.write("state", i * 0.1, {"i": i})
    log.flush()
    # The process "dies" here: no close(), no footer. Another reader opens the file.
    got = list(read_log(path))
    assert [r["i"] for _, _, r in got] == list(range(10))
    log.close()


def test_flush_interval_zero_flushes_every_record(tmp_path: Path) -> None:
    path = tmp_path / "eager.mcap"
    log = FlightLog(path, flush_interval_s=0.0)
    log.write("state", 0.0, {"i": 0})
    log.write("state", 0.1, {"i": 1})
    assert [r["i"] for _, _, r in read_log(path)] == [0, 1]
    log.close()


def test_write_after_close_is_ignored(tmp_path: Path) -> None:
    path = tmp_path / "closed.mcap"
    log = FlightLog(path)
    log.write("t", 0.0, {"i": 0})
    log.close()
    log.close()  # idempotent
    log.write("t", 1.0, {"i": 1})
    log.flush()
    assert [r["i"] for _, _, r in read_log(path)] == [0]


def test_empty_and_garbage_files_read_as_empty(tmp_path: Path) -> None:
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    assert list(read_log(empty)) == []
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"this is not an mcap file at all")
    assert list(read_log(garbage)) == []


json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**53), 2**53)
    | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=20),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=8), children, max_size=4),
    max_leaves=12,
)


@settings(max_examples=40, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    st.lists(
        st.tuples(st.text(min_size=1, max_size=10), st.dictionaries(st.text(max_size=8), json_values, max_size=5)),
        max_size=10,
    )
)
def test_any_json_record_round_trips(tmp_path: Path, records: list[tuple[str, dict[str, object]]]) -> None:
    path = tmp_path / "h.mcap"
    with FlightLog(path) as log:
        for i, (topic, record) in enumerate(records):
            log.write(topic, i * 0.01, record)
    got = list(read_log(path))
    assert [(t, r) for t, _, r in got] == records
