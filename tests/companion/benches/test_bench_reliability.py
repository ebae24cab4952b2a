"""A bounded run of ``companion bench reliability`` (issue 12) against real plant-sitl processes.

~20 k fuzz inputs over both ports (a tenth of them against a vehicle holding a signing key), a
1.5 s flood of each port and a short companion flight through the lossy proxy, all on 127.0.0.1.
Behaviour only: no vehicle crash, no traceback in its stderr, no mode or arming change without a
valid command, the listener heard every vehicle, every input was sent and counted, and the run
folder holds the JSON and Markdown. Rates and real-time factors are printed by the bench, never
asserted here (they depend on what else the machine runs).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from companion.benches import reliability
from companion.benches.reliability_listener import statustext_category, window
from companion.benches.reliability_proxy import LossyProxy
from companion.benches.reliability_traffic import flood_datagrams
from mavlink_bridge.fuzz import CATEGORIES

FUZZ_INPUTS = 20_000
# The module fixture starts 4 vehicles, observers and senders: ~40-50 s at load 8-16 on 2 cores, and
# once over the suite's 120 s per-test limit while a bench soak ran beside it. A bound, not a timing.
pytestmark = pytest.mark.timeout(300)


@pytest.fixture(scope="module")
def bench_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, dict, Path]:  # type: ignore[type-arg]
    out = tmp_path_factory.mktemp("bench_reliability")
    argv = ["--fuzz-inputs", str(FUZZ_INPUTS), "--fuzz-rate", "20000", "--flood-seconds", "1.5",
            "--flight-seconds", "3", "--observe-seconds", "1", "--no-flood-flight", "--only", "fuzz,floods,proxy",
            "--out", str(out)]  # fmt: skip
    code = reliability.main(argv)
    results = json.loads((out / "results.json").read_text())
    return code, results, out


def test_no_crash_no_exception_no_unasked_mode_change(bench_run: tuple[int, dict, Path]) -> None:  # type: ignore[type-arg]
    code, results, _ = bench_run
    t = results["totals"]
    assert t["vehicles"] == 4
    assert t["listeners_ready"], "the observer never heard a vehicle HEARTBEAT"
    assert t["crashes"] == 0
    assert t["tracebacks"] == 0 and t["handler_errors"] == 0
    assert t["unauthorised_transitions"] == []
    assert code == 0


def test_every_input_was_sent_and_counted(bench_run: tuple[int, dict, Path]) -> None:  # type: ignore[type-arg]
    _, results, _ = bench_run
    plain, signed = results["fuzz"], results["fuzz_signed"]
    assert plain["inputs_sent"] + signed["inputs_sent"] == FUZZ_INPUTS
    assert sum(plain["categories"].values()) == plain["inputs_sent"]
    assert set(plain["categories"]) == set(CATEGORIES)
    assert plain["distinct_msg_ids"] > 200  # the whole dialect, not a handful of messages
    assert signed["signed_vehicle"] and not plain["signed_vehicle"]
    for flood in results["floods"]["floods"].values():
        assert flood["achieved"]["sent"] > 0


def test_the_proxy_flight_ran_through_an_impaired_link(bench_run: tuple[int, dict, Path]) -> None:  # type: ignore[type-arg]
    _, results, _ = bench_run
    flight = results["proxy_flight"]["flight"]
    assert flight["result"] in ("ok", "aborted"), flight  # it flew; "exception" means it never started
    proxy = flight["proxy"]
    assert proxy["to_vehicle"]["in"] > 0 and proxy["to_companion"]["in"] > 0
    assert sum(d["dropped"] for d in proxy.values()) > 0


def test_the_run_folder_has_json_and_markdown(bench_run: tuple[int, dict, Path]) -> None:  # type: ignore[type-arg]
    _, results, out = bench_run
    md = (out / "results.md").read_text()
    assert "| mode/arming changes without a valid command | 0 |" in md
    assert "companion bench reliability --fuzz-inputs 20000" in md
    assert results["command"].startswith("companion bench reliability")


# Pieces, without processes -------------------------------------------------------------------
def test_statustext_categories_ignore_values_and_control_bytes() -> None:
    a = statustext_category("Offboard setpoint rejected: thrust nan outside [0, 1]")
    b = statustext_category("Offboard setpoint rejected: thrust 2.5 outside [0, 1]\x1b[2J")
    assert a == b == "Offboard setpoint rejected: thrust # outside [#,"


def test_window_reports_rate_and_real_time_factor_per_whole_second() -> None:
    # 3 s of ATTITUDE at 10 Hz whose clock advances 0.5 s per wall second, then a silent second.
    stats = {"attitude": {100: [10, 0, 900], 101: [10, 1000, 1400], 102: [10, 1500, 1900]}, "statustext": {},
             "transitions": [{"t": 101.5, "from": [False, 0], "to": [True, 0]}]}  # fmt: skip
    w = window(stats, 100.0, 104.0)
    assert w["seconds"] == 3  # 101, 102, 103
    assert w["attitude_hz_min"] == 0 and w["attitude_hz_mean"] == pytest.approx(20 / 3)
    assert w["rtf_min"] == 0.0 and w["rtf_mean"] == pytest.approx(1 / 3)  # 0.5, 0.5, then frozen
    assert w["transitions"] == stats["transitions"]


def test_flood_pool_kinds_and_a_bad_kind_is_a_named_error() -> None:
    assert all(len(d) <= 60 for d in flood_datagrams(1, 256, "mixed"))
    assert len(set(flood_datagrams(1, 256, "junk"))) > 100  # distinct bad frames, not one repeated
    with pytest.raises(ValueError, match="flood kind"):
        flood_datagrams(1, 8, "huge")


def test_bad_arguments_exit_2_or_are_rejected(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        reliability.main(["--loss", "1.5", "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert reliability.main(["--only", "fuzz,nope", "--out", str(tmp_path)]) == 2
    assert "unknown phases ['nope']" in capsys.readouterr().err
    with pytest.raises(ValueError, match="probability"):
        LossyProxy(1, 2, 3, loss=-0.1, dup=0.0, reorder=0.0, seed=1)
