"""The mission-script API (companion/runtime/script_api.py) against a lockstep plant-sitl process.

A tiny script waits until ready, arms, takes off, flies a 2 s hover with the MPC and lands; it writes
what it saw to a JSON file next to it. Errors in scripts become exit codes with a message.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from companion.runtime.script_api import run_script
from companion.runtime.sitl_process import start_sitl

pytestmark = pytest.mark.sitl

HOVER_SCRIPT = """
import json
from pathlib import Path

OUT = Path(__file__).with_suffix(".json")


def main(drone):
    drone.wait_until_ready()
    drone.set_param("MIS_TAKEOFF_ALT", 1.2)
    drone.arm()
    drone.takeoff()  # MIS_TAKEOFF_ALT: must return only once up there
    s = drone.vehicle.state
    took_off_to = -s.position_ned_m[2]
    flight = drone.fly("mpc", {"name": "hover"}, duration_s=2.0)
    after_fly = drone.vehicle.status.mode.value
    drone.land()
    st = drone.vehicle.status
    OUT.write_text(json.dumps({
        "took_off_to": took_off_to,
        "samples": len(flight.record),
        "phase": flight.phase.name,
        "fallbacks": flight.controller_fallbacks(),
        "after_fly_mode": after_fly,
        "armed_at_end": st.armed,
        "landed_state": int(st.landed_state),
        "altitude_at_end": -drone.vehicle.state.position_ned_m[2],
    }))
"""


def write(tmp_path: Path, text: str, name: str = "mission_script.py") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_hover_script_flies_and_lands(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    script = write(tmp_path, HOVER_SCRIPT)
    with start_sitl(lockstep=True, params={"SIM_SEED": 2}) as sitl:
        rc = run_script(script, sitl.companion_url, lockstep=True)
        assert rc == 0, capsys.readouterr().err + sitl.stderr_text()
    out = json.loads(script.with_suffix(".json").read_text())
    assert out["took_off_to"] == pytest.approx(1.2, abs=0.16)
    assert out["phase"] == "DONE" and out["samples"] == pytest.approx(100, abs=1) and out["fallbacks"] == 0
    assert out["after_fly_mode"] in ("offboard", "hold")  # Hold is commanded right after; the heartbeat may lag
    assert out["armed_at_end"] is False and out["landed_state"] == 1  # ON_GROUND
    assert out["altitude_at_end"] < 0.1


def test_refused_command_is_exit_1(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    script = write(tmp_path, "def main(drone):\n    drone.wait_until_ready()\n    drone.takeoff(altitude_m=1.0)\n")
    with start_sitl(lockstep=True) as sitl:
        rc = run_script(script, sitl.companion_url, lockstep=True)
    err = capsys.readouterr().err
    assert rc == 1
    assert "takeoff" in err and "TEMPORARILY_REJECTED" in err and "disarmed" in err


def test_no_vehicle_is_exit_3(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from companion.runtime.sitl_process import free_udp_port

    script = write(tmp_path, "def main(drone):\n    drone.wait_until_ready(timeout_s=0.3)\n")
    url = f"udpin://127.0.0.1:{free_udp_port()}"
    assert run_script(script, url, lockstep=True) == 3
    err = capsys.readouterr().err
    assert url in err and "no PX4 HEARTBEAT" in err


def test_missing_script_is_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert run_script(tmp_path / "absent.py", "udpin://127.0.0.1:1", lockstep=True) == 2
    assert "absent.py not found" in capsys.readouterr().err


def test_script_without_main_is_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    script = write(tmp_path, "x = 1\n", "no_main.py")
    assert run_script(script, "udpin://127.0.0.1:1", lockstep=True) == 2
    assert "no_main.py has no main(drone) function" in capsys.readouterr().err
