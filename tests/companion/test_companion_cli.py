"""The ``companion`` command line (companion/cli.py): exit codes and messages a user sees.

0 success; 1 aborted flight (the message says why); 2 bad arguments or configuration (naming the
file/key or the URL); 3 no link or no vehicle. A few cases run the real console script as a process;
the rest call :func:`companion.cli.main` in process.
"""

from __future__ import annotations

import json
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import GCS_CLIENT, udp_vehicle_link

from companion.cli import EXIT_ABORTED, EXIT_CONFIG, EXIT_LINK, EXIT_OK, build_parser, main
from companion.controller_configs import configs_dir
from companion.runtime.sitl_process import free_udp_port, start_sitl
from mavlink_bridge import commands, resources
from mavlink_bridge.types import Address, FlightMode

COMPANION = str(Path(sys.executable).with_name("companion"))

SHORT = """
[mission]
name = "cli_short"
takeoff = "px4"
takeoff_altitude_m = 1.0
prime_s = 1.0
hold_s = 0.5

[[segment]]
controller = "mpc"
duration_s = 3.0
[segment.trajectory]
name = "circle"
radius_m = 0.5
angular_speed_rad_s = 0.8
"""


@pytest.fixture
def short_mission(tmp_path: Path) -> Path:
    path = tmp_path / "cli_short.toml"
    path.write_text(SHORT)
    return path


def run_cli(*args: str, timeout_s: float = 60.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [COMPANION, *args], capture_output=True, text=True, timeout=timeout_s, stdin=subprocess.DEVNULL
    )


# Parser ----------------------------------------------------------------------------------------
def test_parser_defaults() -> None:
    p = build_parser()
    a = p.parse_args(["fly", "--mission", "m.toml"])
    assert (a.connect, a.controller, a.estimator, a.lockstep, a.rate_hz, a.report, a.vehicle_timeout) == (
        "udpin://0.0.0.0:14540",
        None,
        "kalman",
        False,
        50.0,
        None,
        15.0,
    )
    d = p.parse_args(["demo"])
    assert (d.report, d.mission, d.airframe, d.seed) == (Path("runs/demo"), None, "px4_sih_quad", 1)
    r = p.parse_args(["run", "s.py", "--lockstep"])
    assert r.script == Path("s.py") and r.lockstep
    assert p.parse_args(["bench"]).which == "all"


@pytest.mark.parametrize(
    "argv", [[], ["fly"], ["fly", "--mission", "m.toml", "--estimator", "magic"], ["bench", "everything"]]
)
def test_bad_arguments_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == EXIT_CONFIG
    assert "usage: companion" in capsys.readouterr().err


# Configuration errors: exit 2, naming what is wrong -------------------------------------------------
def test_bad_url_exit_2_names_the_url(short_mission: Path) -> None:
    r = run_cli("fly", "--mission", str(short_mission), "--connect", "udp:/127.0.0.1:14540")
    assert r.returncode == EXIT_CONFIG, r.stderr
    assert "udp:/127.0.0.1:14540" in r.stderr and r.stderr.startswith("companion: ")
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize(
    "url", ["tcp://127.0.0.1:5760", "udpin://127.0.0.1:99999", "udpin://127.0.0.1", "serial:///dev/ttyACM0"]
)
def test_malformed_urls_exit_2(url: str, short_mission: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["fly", "--mission", str(short_mission), "--connect", url]) == EXIT_CONFIG
    assert url in capsys.readouterr().err


def test_bad_mission_exit_2_names_file_and_key(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(SHORT.replace("radius_m", "radius"))
    assert main(["fly", "--mission", str(bad), "--connect", "udpin://127.0.0.1:1"]) == EXIT_CONFIG
    err = capsys.readouterr().err
    assert str(bad) in err and "segment[0].trajectory" in err and "'radius'" in err


def test_unknown_controller_exit_2(short_mission: Path, capsys: pytest.CaptureFixture[str]) -> None:
    url = f"udpin://127.0.0.1:{free_udp_port()}"
    assert main(["fly", "--mission", str(short_mission), "--connect", url, "--controller", "warp_drive"]) == EXIT_CONFIG
    err = capsys.readouterr().err
    known = ", ".join(sorted(p.stem for p in (configs_dir() / "controllers").glob("*.toml")))
    assert "warp_drive" in err and str(short_mission) in err and f"known: {known}" in err


def test_config_dir_replaces_the_shipped_configs(
    short_mission: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    own = tmp_path / "my_configs"
    (own / "controllers").mkdir(parents=True)
    (own / "controllers" / "mpc.toml").write_bytes((configs_dir() / "controllers" / "mpc.toml").read_bytes())
    shutil.copytree(configs_dir() / "estimators", own / "estimators")  # the flight's estimator defaults
    url = f"udpin://127.0.0.1:{free_udp_port()}"
    try:
        code = main(["--config-dir", str(own), "fly", "--mission", str(short_mission), "--connect", url,
                     "--controller", "lqr"])  # fmt: skip
    finally:
        resources.set_config_dir(None)
    assert code == EXIT_CONFIG
    err = capsys.readouterr().err
    assert str(own / "controllers" / "lqr.toml") in err and "known: mpc)" in err


def test_a_missing_config_dir_exit_2_names_it(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--config-dir", str(tmp_path / "nope"), "demo", "--report", str(tmp_path / "r")]) == EXIT_CONFIG
    assert f"--config-dir {tmp_path / 'nope'}: no such folder" in capsys.readouterr().err


# Link errors: exit 3 -------------------------------------------------------------------------------
def test_missing_vehicle_exit_3_within_the_timeout(short_mission: Path) -> None:
    url = f"udpin://127.0.0.1:{free_udp_port()}"
    start = time.perf_counter()
    r = run_cli("fly", "--mission", str(short_mission), "--connect", url, "--vehicle-timeout", "1")
    took = time.perf_counter() - start
    assert r.returncode == EXIT_LINK, r.stderr
    assert url in r.stderr and "within 1 s" in r.stderr and "heard no heartbeat" in r.stderr
    print(f"\nmissing vehicle: exit 3 after {took:.2f} s wall (1 s vehicle timeout + interpreter start)")


def test_port_in_use_exit_3(short_mission: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        url = f"udpin://127.0.0.1:{s.getsockname()[1]}"
        assert main(["fly", "--mission", str(short_mission), "--connect", url]) == EXIT_LINK
    assert "cannot bind" in capsys.readouterr().err


# Flights ---------------------------------------------------------------------------------------
def test_refused_arm_exit_1_with_reason(short_mission: Path) -> None:
    """A ground station put the vehicle in Land before the companion came up: PX4 will not arm there."""
    with start_sitl(lockstep=True, gcs=True, params={"SIM_SEED": 1}) as sitl:
        assert sitl.gcs_port is not None and sitl.gcs_remote_port is not None
        with udp_vehicle_link(sitl.gcs_remote_port, sitl.gcs_port, own=Address(*GCS_CLIENT), timesync=False) as gcs:
            gcs.wait_for_vehicle(20.0)
            gcs.run_command(commands.set_mode(FlightMode.LAND, armed=False), timeout_s=10.0)
        r = run_cli("fly", "--mission", str(short_mission), "--connect", sitl.companion_url, "--lockstep")
    assert r.returncode == EXIT_ABORTED, r.stderr
    assert "companion: mission aborted: arm refused" in r.stderr
    assert "TEMPORARILY_REJECTED" in r.stderr and "Arming denied" in r.stderr
    assert "result" in r.stdout and "aborted" in r.stdout  # the table still prints


def test_fly_with_controller_override_and_report(
    short_mission: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    report = tmp_path / "run"
    with start_sitl(lockstep=True, params={"SIM_SEED": 1}) as sitl:
        rc = main(
            [
                "fly",
                "--mission",
                str(short_mission),
                "--connect",
                sitl.companion_url,
                "--lockstep",
                "--controller",
                "lqr",
                "--report",
                str(report),
                "--vehicle-timeout",
                "20",
            ]
        )
    out = capsys.readouterr().out
    assert rc == EXIT_OK, out
    assert out.splitlines()[0].split() == ["metric", "lqr"]
    assert f"run folder: {report}" in out
    data = json.loads((report / "metrics.json").read_text())
    assert data["lqr"]["result"] == "ok" and data["lqr"]["samples"] == pytest.approx(150, abs=2)
    assert {"companion.mcap", "path_3d.png", "error.png"} <= {p.name for p in report.iterdir()}


def test_demo_with_a_short_mission(short_mission: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``make demo`` end to end (with a 3 s mission instead of the 60 s default)."""
    report = tmp_path / "demo"
    rc = main(["demo", "--mission", str(short_mission), "--report", str(report), "--seed", "4"])
    out = capsys.readouterr().out
    assert rc == EXIT_OK, out
    assert "plant-sitl (px4_sih_quad, lockstep, seed 4) + companion (mpc) over UDP" in out
    files = {p.name for p in report.iterdir()}
    assert files >= {
        "metrics.json",
        "companion.mcap",
        "vehicle.mcap",
        "path_3d.png",
        "error.png",
        "attitude_thrust.png",
        "solve_time.png",
    }
    assert json.loads((report / "metrics.json").read_text())["mpc"]["result"] == "ok"


def test_run_missing_script_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", str(tmp_path / "nope.py"), "--connect", "udpin://127.0.0.1:1"]) == EXIT_CONFIG
    assert "nope.py not found" in capsys.readouterr().err
