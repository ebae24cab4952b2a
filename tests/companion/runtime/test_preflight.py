"""Pre-flight checks without a vehicle: preflight.py, script_check.py, telemetry_guard.py and ``companion check``.

Every bad input names the file, the key (or script line) and what is allowed; ``companion check`` exits 2
for it and 0 for the shipped missions. The telemetry guard rejects clock jumps and non-finite states and
declares the estimate untrusted after ``max_untrusted_s`` without a trusted sample.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from companion.cli import EXIT_CONFIG, EXIT_OK, main
from companion.controller_configs import configs_dir
from companion.runtime.mission_config import MissionError, load_mission
from companion.runtime.preflight import check_mission, check_rate_hz, load_checked_mission
from companion.runtime.script_check import DryDrone, ScriptCheckError, dry_run
from companion.runtime.telemetry_guard import TelemetryGuard
from mavlink_bridge.types import VehicleState

MISSION = """
[mission]
name = "pre"
[[segment]]
controller = "{controller}"
duration_s = 5.0
[segment.trajectory]
name = "{trajectory}"
{extra}
"""


def mission_file(tmp_path: Path, controller: str = "mpc", trajectory: str = "circle", extra: str = "") -> Path:
    path = tmp_path / "m.toml"
    path.write_text(MISSION.format(controller=controller, trajectory=trajectory, extra=extra))
    return path


@pytest.mark.parametrize("name", ["figure_eight", "tube_mpc_paper"])
def test_shipped_missions_pass_the_checks(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check", str(configs_dir() / "missions" / f"{name}.toml")]) == EXIT_OK
    assert ": ok" in capsys.readouterr().out


def test_unknown_controller_names_file_segment_and_the_known_ones(tmp_path: Path) -> None:
    path = mission_file(tmp_path, controller="mcp")
    load_mission(path)  # the schema alone accepts it ...
    with pytest.raises(MissionError, match=r"m\.toml: segment\[0\]\.controller 'mcp'.*known: .*mpc"):
        load_checked_mission(path)  # ... the pre-flight check does not


def test_bad_controller_config_value_fails_before_flight(tmp_path: Path) -> None:
    path = mission_file(tmp_path, extra='[segment.controller_config]\nno_such_key = 1\n')
    with pytest.raises(MissionError, match=r"segment\[0\]"):
        load_checked_mission(path)


def test_unknown_trajectory_names_the_allowed_ones(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check", str(mission_file(tmp_path, trajectory="circel"))]) == EXIT_CONFIG
    err = capsys.readouterr().err
    assert "m.toml: segment[0].trajectory" in err and "'circel'" in err and "'circle'" in err


def test_event_after_the_last_segment_is_an_error(tmp_path: Path) -> None:
    path = mission_file(tmp_path, extra='[[event]]\ntime_s = 9.0\nparam = "SIM_WIND_N"\nvalue = 1.0\n')
    with pytest.raises(MissionError, match=r"event\[0\]\.time_s = 9 .*never fire"):
        check_mission(load_mission(path))


def test_directory_and_missing_file_are_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check", str(tmp_path)]) == EXIT_CONFIG
    assert "is a directory" in capsys.readouterr().err
    assert main(["check", str(tmp_path / "nope.toml")]) == EXIT_CONFIG
    assert "not found" in capsys.readouterr().err


@pytest.mark.parametrize("value", [math.nan, math.inf, -50.0, 0.0, 1.0, 5000.0])
def test_bad_rates_are_refused(value: float) -> None:
    with pytest.raises(ValueError, match="rate must be"):
        check_rate_hz(value)
    assert check_rate_hz(50) == 50.0


TYPO_SCRIPT = """
def main(drone):
    drone.wait_until_ready()
    drone.arm()
    drone.takeoff(altitude_m=1.5)
    drone.fly("mpc", {"name": "circel"}, duration_s=10)
    drone.land()
"""


def test_script_typo_is_found_by_the_dry_run_with_its_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    script = tmp_path / "typo.py"
    script.write_text(TYPO_SCRIPT)
    assert main(["check", str(script)]) == EXIT_CONFIG
    err = capsys.readouterr().err
    assert f"{script}:6: drone.fly" in err and "'circel'" in err and "'circle'" in err


@pytest.mark.parametrize(
    ("body", "match"),
    [
        ("drone.arm(); drone.takeoff(altitude_m=float('nan'))", "altitude_m must be a finite number > 0"),
        ("drone.takeoff(altitude_m=0)", "altitude_m must be a finite number > 0"),
        ("drone.set_param('A_VERY_LONG_PARAMETER_NAME', 1)", "PX4 parameter name"),
        ("drone.set_param('SIM_WIND_N', float('inf'))", "SIM_WIND_N must be a finite number"),
        ("drone.fly('mpc', {'name': 'hover'}, duration_s=-1)", r"duration_s must be > 0"),
        ("drone.fly('pdi', {'name': 'hover'}, duration_s=1)", r"controller 'pdi'.*known"),
        ("drone.fly('mpc', {'name': 'hover'}, duration_s=1, origin='moon')", "origin must be 'start' or 'home'"),
        ("drone.fly('mpc', {'name': 'circle', 'radius': 1}, duration_s=1)", "unknown key 'radius'"),
        ("drone.vehicle.no_such_thing", "AttributeError"),
    ],
)
def test_dry_run_checks_every_call(tmp_path: Path, body: str, match: str) -> None:
    script = tmp_path / "s.py"
    script.write_text(f"def main(drone):\n    {body}\n")
    with pytest.raises(ScriptCheckError, match=match) as info:
        dry_run(script, _load(script))
    assert f"{script}:2" in str(info.value)


def test_dry_run_records_a_good_script_and_answers_reads(tmp_path: Path) -> None:
    script = tmp_path / "good.py"
    script.write_text(
        "def main(drone):\n"
        "    drone.wait_until_ready()\n    drone.arm()\n    drone.takeoff(altitude_m=1.2)\n"
        "    assert drone.vehicle.state.position_ned_m[2] == -1.2 and drone.vehicle.status.armed\n"
        "    f = drone.fly('mpc', {'name': 'hover'}, duration_s=2.0)\n"
        "    assert len(f.record) == 0 and f.phase.name == 'DONE' and f.controller_fallbacks() == 0\n"
        "    drone.land()\n"
    )
    drone = dry_run(script, _load(script))
    assert isinstance(drone, DryDrone)
    assert drone.calls == ["wait_until_ready", "arm", "takeoff", "fly mpc on hover for 2 s", "land"]


def _load(script: Path):  # type: ignore[no-untyped-def]
    from companion.runtime.script_api import load_script

    entry = load_script(script)
    assert not isinstance(entry, str), entry
    return entry


def test_run_refuses_a_typo_before_opening_any_link(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Port 1 on loopback cannot be bound by a test: if the run got as far as connecting it would exit 3."""
    script = tmp_path / "typo.py"
    script.write_text(TYPO_SCRIPT)
    assert main(["run", str(script), "--connect", "udpin://127.0.0.1:1"]) == EXIT_CONFIG
    assert "nothing flown" in capsys.readouterr().err


def _state(t: float, x: float = 0.0) -> VehicleState:
    return VehicleState(t, (x, 0.0, -1.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))


def test_guard_rejects_a_clock_jump_and_keeps_the_wall_clock_pace() -> None:
    g = TelemetryGuard(max_jump_s=0.5, max_untrusted_s=0.5)
    assert g.vehicle_time(10.0, 100.0) == 10.0
    assert g.state(_state(10.0), 10.0) == _state(10.0)
    assert g.vehicle_time(10.02, 100.02) == pytest.approx(10.02)
    assert g.vehicle_time(94.04, 100.04) == pytest.approx(10.04)  # 84 s ahead: extrapolated instead
    assert g.state(_state(10.04, x=50.0), 10.04) == _state(10.0)  # that tick's sample is not used
    assert g.time_jumps == 1
    # the clock comes back (the link counts it as a reset): that tick is not trusted either
    assert g.vehicle_time(10.06, 100.06, clock_resets=1) == pytest.approx(10.06)
    assert g.time_jumps == 2
    assert g.vehicle_time(10.08, 100.08, clock_resets=1) == pytest.approx(10.08)
    assert g.state(_state(10.08, x=0.1), 10.08) == _state(10.08, x=0.1)
    assert g.untrusted_reason(10.08) is None


def test_guard_rejects_nan_states_and_gives_up_after_max_untrusted_s() -> None:
    g = TelemetryGuard(max_untrusted_s=0.5)
    good = _state(1.0)
    assert g.state(good, 1.0) is good
    bad = VehicleState(1.1, (math.nan, 0.0, -1.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))
    for i in range(5):
        assert g.state(bad, 1.1 + 0.1 * i) is good
    assert g.bad_states == 5 and g.untrusted_reason(1.5) is None
    reason = g.untrusted_reason(1.7)
    assert reason is not None and "5 non-finite states" in reason
    assert g.state(_state(1.8), 1.8) == _state(1.8) and g.untrusted_reason(1.9) is None


def test_guard_leaves_a_stale_clock_alone() -> None:
    """No new stamped sample for a while is the link's liveness business, not a clock jump."""
    g = TelemetryGuard(max_jump_s=0.5)
    assert g.vehicle_time(5.0, 50.0) == 5.0
    assert g.vehicle_time(5.0, 50.9) == 5.0  # same sample, 0.9 s later
    assert g.vehicle_time(5.92, 50.92) == pytest.approx(5.92)
    assert g.time_jumps == 0
