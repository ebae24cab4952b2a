"""Issue 14, the user's side, real processes: bad input flies nothing, Ctrl-C ends in Hold, spoofed time refused.

Each test runs the real ``companion`` console script against a real-time ``plant-sitl`` process and watches
the vehicle from its GCS link (HEARTBEAT: armed flag and PX4 mode) for the whole run:

* every bad input of the issue exits non-zero with a message naming what was wrong, and the vehicle never arms;
* SIGINT / SIGTERM during tracking: exit 130, the vehicle in HOLD (or LAND with ``--on-interrupt land``), the
  results table printed, the MCAP log readable to its end with the interruption as the last phase;
* a relay between vehicle and companion (same addresses, so the peer lock passes it, as a MAVLink router
  would) injects LOCAL_POSITION_NED stamped 84 s ahead: once, the segment still runs its full length and the
  jump is counted; continuously, the companion declares the telemetry untrusted and puts the vehicle in Hold.

All waits are bounded; the relay and the processes stop by themselves at the end of each test.
"""

from __future__ import annotations

import json
import math
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import GCS_CLIENT, udp_vehicle_link

from companion.cli import build_parser
from companion.runtime.sitl_process import SitlProcess, free_udp_port, start_sitl
from mavlink_bridge.flight_log import read_log
from mavlink_bridge.mavlink import mavlink2 as M
from mavlink_bridge.mavlink import new_codec
from mavlink_bridge.types import Address, FlightMode
from mavlink_bridge.vehicle_link import VehicleLink

pytestmark = pytest.mark.sitl
COMPANION = str(Path(sys.executable).with_name("companion"))


def mission_text(duration_s: float, extra: str = "") -> str:
    return f"""
[mission]
name = "safety"
takeoff = "px4"
takeoff_altitude_m = 1.0
prime_s = 1.0
hold_s = 0.5

[[segment]]
controller = "pid"
duration_s = {duration_s}
[segment.trajectory]
name = "circle"
radius_m = 0.5
angular_speed_rad_s = 0.8
{extra}
"""


class Watch:
    """The vehicle seen from its GCS link: whether it ever armed, and every mode seen."""

    def __init__(self, gcs: VehicleLink) -> None:
        self.gcs = gcs
        self.armed_ever = False
        self.modes: list[FlightMode] = []

    def _look(self) -> None:
        st = self.gcs.status
        if st is not None:
            self.armed_ever |= st.armed
            if not self.modes or self.modes[-1] != st.mode:
                self.modes.append(st.mode)

    def until(self, predicate: object, timeout_s: float) -> bool:
        def check() -> bool:
            self._look()
            return bool(predicate())  # type: ignore[operator]

        return self.gcs.wait_until(check, timeout_s)

    def process(self, proc: subprocess.Popen[str], timeout_s: float) -> tuple[int, str, str]:
        """Watch until ``proc`` exits (bounded); its exit code and output."""
        ok = self.until(lambda: proc.poll() is not None, timeout_s)
        if not ok:
            proc.kill()
        out, err = proc.communicate(timeout=10)
        assert ok, f"companion did not exit within {timeout_s} s\n{out}\n{err}"
        return proc.returncode, out, err

    def tracking_for(self, proc: subprocess.Popen[str], seconds: float) -> None:
        """Until the vehicle has been in OFFBOARD for ``seconds`` (bounded); fails if ``proc`` exits first."""

        def offboard() -> bool:
            st = self.gcs.status
            return (st is not None and st.mode == FlightMode.OFFBOARD) or proc.poll() is not None

        assert self.until(offboard, 90.0) and proc.poll() is None, proc.communicate(timeout=10)
        t0 = self.gcs.clock()
        self.until(lambda: self.gcs.clock() - t0 > seconds, seconds + 1.0)

    def fresh_status_after(self, wall_s: float, timeout_s: float = 5.0) -> FlightMode:
        """Mode of the first HEARTBEAT received after ``wall_s`` (on the GCS link's clock)."""
        assert self.until(lambda: self.gcs.status is not None and self.gcs.status.time_s > wall_s, timeout_s)
        st = self.gcs.status
        assert st is not None
        return st.mode


@pytest.fixture
def rt_sitl() -> Iterator[tuple[SitlProcess, Watch]]:
    with start_sitl(lockstep=False, gcs=True, params={"SIM_SEED": 3}) as sitl:
        assert sitl.gcs_port is not None and sitl.gcs_remote_port is not None
        with udp_vehicle_link(sitl.gcs_remote_port, sitl.gcs_port, own=Address(*GCS_CLIENT), timesync=False) as gcs:
            gcs.wait_for_vehicle(20.0)
            yield sitl, Watch(gcs)


def popen(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([COMPANION, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            stdin=subprocess.DEVNULL)


# Help -------------------------------------------------------------------------------------------
def _walk(parser: object, path: str = "companion") -> Iterator[tuple[str, object, object]]:
    import argparse

    assert isinstance(parser, argparse.ArgumentParser)
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _walk(sub, f"{path} {name}")
        elif not isinstance(action, argparse._HelpAction):
            yield path, parser, action


def test_every_option_has_help_that_shows_its_default() -> None:
    import argparse

    seen = 0
    for path, parser, action in _walk(build_parser()):
        assert isinstance(parser, argparse.ArgumentParser) and isinstance(action, argparse.Action)
        name = "/".join(action.option_strings) or action.dest
        assert action.help and action.help.strip(), f"{path} {name} has no help text"
        if action.default not in (None, argparse.SUPPRESS) and (action.option_strings or action.nargs == "?"):
            text = parser.formatter_class(prog=path)._get_help_string(action)  # type: ignore[attr-defined]
            assert text is not None and "%(default)" in text, f"{path} {name}: help does not show its default"
        seen += 1
    assert seen > 50  # fly, run, check, demo, bench, identify, sign-setup


# Bad input: nothing flown -----------------------------------------------------------------------
TYPO_SCRIPT = """
def main(drone):
    drone.wait_until_ready()
    drone.arm()
    drone.takeoff(altitude_m=1.5)
    drone.fly("mpc", {"name": "circel"}, duration_s=10)
    drone.land()
"""


def test_bad_inputs_exit_non_zero_and_the_vehicle_never_arms(rt_sitl: tuple[SitlProcess, Watch],
                                                             tmp_path: Path) -> None:
    sitl, watch = rt_sitl
    good = tmp_path / "good.toml"
    good.write_text(mission_text(3.0))
    unknown_event = tmp_path / "event.toml"
    unknown_event.write_text(mission_text(3.0, '[[event]]\ntime_s = 1.0\nparam = "SIM_WINDX"\nvalue = 3.0\n'))
    typo = tmp_path / "typo.py"
    typo.write_text(TYPO_SCRIPT)
    url = ["--connect", sitl.companion_url]
    cases = [
        (["fly", "--mission", str(good), "--rate-hz", "nan", *url], 2, "rate must be a finite number"),
        (["fly", "--mission", str(good), "--rate-hz", "-50", *url], 2, "between 2 and 1000 Hz, got -50"),
        (["fly", "--mission", str(good), "--rate-hz", "0", *url], 2, "between 2 and 1000 Hz, got 0"),
        (["fly", "--mission", str(tmp_path), *url], 2, "is a directory, not a mission file"),
        (["fly", "--mission", str(good), "--controller", "mcp", *url], 2, "controller 'mcp'"),
        (["run", str(typo), *url], 2, "typo.py:6: drone.fly: segment[0].trajectory: unknown trajectory name 'circel'"),
        (["fly", "--mission", str(unknown_event), "--vehicle-timeout", "20", *url], 1, "SIM_WINDX"),
    ]
    for argv, code, message in cases:
        started = time.monotonic()
        rc, out, err = watch.process(popen(*argv), 60.0)
        assert rc == code, (argv, out, err)
        assert message in err, (argv, err)
        assert "Traceback" not in err, err
        assert not watch.armed_ever, f"{argv}: the vehicle armed"
        if code == 2:
            assert time.monotonic() - started < 20.0  # refused up front, not after a flight attempt
    assert watch.modes and all(m != FlightMode.OFFBOARD for m in watch.modes)


# Ctrl-C -----------------------------------------------------------------------------------------
@pytest.mark.parametrize(("sig", "action", "expected"), [(signal.SIGINT, "hold", FlightMode.HOLD),
                                                          (signal.SIGTERM, "land", FlightMode.LAND)])
def test_signal_during_tracking_leaves_the_vehicle_in_hold_and_the_log_complete(
    rt_sitl: tuple[SitlProcess, Watch], tmp_path: Path, sig: signal.Signals, action: str, expected: FlightMode
) -> None:
    sitl, watch = rt_sitl
    mission = tmp_path / "long.toml"
    mission.write_text(mission_text(30.0))
    report = tmp_path / "run"
    proc = popen("fly", "--mission", str(mission), "--connect", sitl.companion_url, "--report", str(report),
                 "--no-busy-poll", "--on-interrupt", action, "--vehicle-timeout", "20")
    try:
        watch.tracking_for(proc, 2.0)  # a couple of seconds of tracking
        proc.send_signal(sig)
        rc, out, err = watch.process(proc, 30.0)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert rc == 130, out + err
    assert "Traceback" not in err, err
    assert f"interrupted by {sig.name}" in err and f"commanded {action}: vehicle in {expected.value}" in err, err
    assert "result" in out and "aborted" in out  # the partial result table
    mode = watch.fresh_status_after(watch.gcs.clock())
    st = watch.gcs.status
    assert st is not None
    if action == "hold":
        assert mode == FlightMode.HOLD and st.armed, f"vehicle in {mode} (armed {st.armed}) after the companion exited"
    else:  # still landing, or landed from 1 m and auto-disarmed already (PX4 then reports Hold on the ground)
        assert mode == FlightMode.LAND or not st.armed, f"vehicle in {mode} (armed {st.armed}) after the exit"
    records = list(read_log(report / "companion.mcap"))  # readable to its end: the file was closed properly
    phases = [r for topic, _, r in records if topic == "/companion/phase"]
    assert phases[-1]["phase"] == "ABORT" and phases[-1]["error"] == f"interrupted by {sig.name}"
    last_topic, _, last = records[-1]
    assert last_topic == "/companion/safe_stop" and last["outcome"] == f"vehicle in {expected.value}", last
    assert any(p["phase"] == "TRACK" for p in phases)
    metrics = json.loads((report / "metrics.json").read_text())["pid"]
    assert metrics["result"] == "aborted" and metrics["samples"] > 50


# Spoofed telemetry ------------------------------------------------------------------------------
class SpoofingRelay:
    """Forwards vehicle <-> companion datagrams; injects spoofed frames toward the companion when armed."""

    def __init__(self, vehicle_side_port: int, vehicle_api_port: int) -> None:
        self.vside = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vside.bind(("127.0.0.1", vehicle_side_port))
        self.cside = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.cside.bind(("127.0.0.1", 0))
        self.companion_port = free_udp_port()
        self.vehicle = ("127.0.0.1", vehicle_api_port)
        self.codec = new_codec(1, 1)  # claims to be the autopilot
        self.spoof_ahead_s: float | None = None
        self.spoof_count = 0  # how many to send; -1: until stopped
        self.spoof_nan = False  # spoof a NaN position (at the real time) instead of a time jump
        self.sent_spoofs = 0
        self._latest_ms = 0
        self._parser = new_codec(255, 0)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        deadline = time.monotonic() + 240.0
        while not self._stop.is_set() and time.monotonic() < deadline:
            ready, _, _ = select.select([self.vside, self.cside], [], [], 0.01)
            for sock in ready:
                data = sock.recv(65535)
                if sock is self.vside:
                    self._note_time(data)
                    self.cside.sendto(data, ("127.0.0.1", self.companion_port))
                else:
                    self.vside.sendto(data, self.vehicle)
            if self.spoof_ahead_s is not None and self._latest_ms and self.sent_spoofs != self.spoof_count:
                t_ms = self._latest_ms + int(self.spoof_ahead_s * 1000)
                x = math.nan if self.spoof_nan else 0.0
                t_ms = self._latest_ms if self.spoof_nan else t_ms
                frame = M.MAVLink_local_position_ned_message(t_ms, x, 0.0, -1.0, 0.0, 0.0, 0.0).pack(self.codec)
                self.cside.sendto(frame, ("127.0.0.1", self.companion_port))
                self.sent_spoofs += 1

    def _note_time(self, data: bytes) -> None:
        try:
            for msg in self._parser.parse_buffer(data) or ():
                if msg.get_type() == "LOCAL_POSITION_NED":
                    self._latest_ms = int(msg.time_boot_ms)
        except Exception:  # a relay forwards what it cannot parse
            pass

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self.vside.close()
        self.cside.close()


@pytest.mark.parametrize("continuous", [False, True])
def test_spoofed_time_jump_is_rejected(rt_sitl: tuple[SitlProcess, Watch], tmp_path: Path, continuous: bool) -> None:
    sitl, watch = rt_sitl
    mission = tmp_path / "spoof.toml"
    duration_s = 8.0
    mission.write_text(mission_text(duration_s))
    report = tmp_path / "run"
    relay = SpoofingRelay(int(sitl.companion_url.rsplit(":", 1)[1]), sitl.api_port)
    proc = popen("fly", "--mission", str(mission), "--connect", f"udpin://127.0.0.1:{relay.companion_port}",
                 "--report", str(report), "--no-busy-poll", "--vehicle-timeout", "20")
    try:
        watch.tracking_for(proc, 2.0)
        relay.spoof_count = -1 if continuous else 1
        relay.spoof_ahead_s = 84.0
        rc, out, err = watch.process(proc, 60.0)
    finally:
        relay.close()
        if proc.poll() is None:
            proc.kill()
    assert relay.sent_spoofs >= 1
    assert "Traceback" not in err, err
    metrics = json.loads((report / "metrics.json").read_text())["pid"]
    assert metrics["telemetry_rejected"]["time_jumps"] >= 1, metrics
    if not continuous:
        assert rc == 0, out + err
        assert metrics["result"] == "ok"
        # the segment ran its whole length on the vehicle's clock (50 Hz), not cut at the spoofed time
        assert metrics["samples"] >= 0.8 * duration_s * 50, metrics["samples"]
        assert metrics["sim_time_s"] < duration_s + 20.0
    else:
        assert rc == 1, out + err
        assert "telemetry untrusted" in err and "commanded hold: vehicle in hold" in err, err
        assert metrics["result"] == "aborted"
        assert watch.fresh_status_after(watch.gcs.clock()) == FlightMode.HOLD


# companion run: the same results as fly, without -v ---------------------------------------------
HOVER_SCRIPT = """
def main(drone):
    drone.wait_until_ready()
    drone.arm()
    drone.takeoff(altitude_m=1.0)
    drone.fly("pid", {"name": "hover"}, duration_s=2.0)
    drone.land()
"""


def test_run_prints_the_results_table_without_verbose(tmp_path: Path) -> None:
    script = tmp_path / "hover.py"
    script.write_text(HOVER_SCRIPT)
    report = tmp_path / "run"
    with start_sitl(lockstep=True, params={"SIM_SEED": 2}) as sitl:
        r = subprocess.run([COMPANION, "run", str(script), "--connect", sitl.companion_url, "--lockstep",
                            "--report", str(report)], capture_output=True, text=True, timeout=120,
                           stdin=subprocess.DEVNULL)
    assert r.returncode == 0, r.stdout + r.stderr
    lines = r.stdout.splitlines()
    assert lines[0].split() == ["metric", "fly", "1"]
    rows = {line[:18].strip(): line[18:].split() for line in lines[2:] if len(line) > 18}
    assert rows["result"] == ["ok"] and rows["RMSE"][1] == "m"
    assert "result ok: 1 segment(s) flown" in r.stdout
    assert json.loads((report / "metrics.json").read_text())["fly 1"]["samples"] == pytest.approx(100, abs=2)


LONG_SCRIPT = """
def main(drone):
    drone.wait_until_ready()
    drone.arm()
    drone.takeoff(altitude_m=1.0)
    drone.fly("pid", {"name": "circle", "radius_m": 0.5, "angular_speed_rad_s": 0.8}, duration_s=30.0)
    drone.land()
"""


def test_sigint_during_a_script_leaves_the_vehicle_in_hold(rt_sitl: tuple[SitlProcess, Watch], tmp_path: Path) -> None:
    sitl, watch = rt_sitl
    script = tmp_path / "long.py"
    script.write_text(LONG_SCRIPT)
    proc = popen("run", str(script), "--connect", sitl.companion_url)
    try:
        watch.tracking_for(proc, 2.0)
        proc.send_signal(signal.SIGINT)
        rc, out, err = watch.process(proc, 30.0)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert rc == 130, out + err
    assert "Traceback" not in err, err
    assert "interrupted by SIGINT; commanded hold: vehicle in hold" in err, err
    assert out.splitlines()[0].split() == ["metric", "fly", "1"] and "aborted" in out
    assert watch.fresh_status_after(watch.gcs.clock()) == FlightMode.HOLD


def test_spoofed_nan_position_is_never_flown(rt_sitl: tuple[SitlProcess, Watch], tmp_path: Path) -> None:
    """A burst of NaN positions (1 s at ~100 Hz, between the real 50 Hz ones): rejected and counted; the run
    either rides it out on the last trusted state or, if no trusted state came for 0.5 s, ends in Hold."""
    sitl, watch = rt_sitl
    mission = tmp_path / "nan.toml"
    mission.write_text(mission_text(6.0))
    report = tmp_path / "run"
    relay = SpoofingRelay(int(sitl.companion_url.rsplit(":", 1)[1]), sitl.api_port)
    proc = popen("fly", "--mission", str(mission), "--connect", f"udpin://127.0.0.1:{relay.companion_port}",
                 "--report", str(report), "--no-busy-poll", "--vehicle-timeout", "20")
    try:
        watch.tracking_for(proc, 1.0)
        relay.spoof_nan, relay.spoof_count, relay.spoof_ahead_s = True, 100, 0.0
        rc, _out, err = watch.process(proc, 60.0)
    finally:
        relay.close()
        if proc.poll() is None:
            proc.kill()
    assert relay.sent_spoofs == 100
    assert "Traceback" not in err, err
    metrics = json.loads((report / "metrics.json").read_text())["pid"]
    assert metrics["telemetry_rejected"]["non_finite_states"] >= 1, metrics
    assert metrics["rmse_m"] is not None and math.isfinite(metrics["rmse_m"])  # no NaN reached the record
    if rc == 0:
        assert metrics["result"] == "ok"
    else:
        assert rc == 1 and "telemetry untrusted" in err and "commanded hold: vehicle in hold" in err, err
