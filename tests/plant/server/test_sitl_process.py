"""``plant-sitl`` as a process on loopback UDP: argument errors, ports, two clients, lockstep.

Real-time tests are short and use ``--speed-factor``; fixed PX4 ports (14540/14580, 18570/14550)
are never bound here: ``-i`` port arithmetic is checked in process with a recording stand-in for
UdpLink. Lockstep runs use a client written against mavlink_bridge (the same protocol the
companion uses); this file doubles as that client's script (``python test_sitl_process.py
lockstep-client ...``) so it can be run, and killed, as a process.
"""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import sys
import time
from typing import Any, ClassVar

import pytest
from conftest import (
    REPO,
    SitlProcess,
    free_udp_port,
    free_udp_ports,
    run_plant_sitl,
    script_env,
    start_sitl,
    udp_vehicle_link,
)
from px4_clients import read_line

from mavlink_bridge import commands
from mavlink_bridge.link import MemoryLink
from mavlink_bridge.mavlink import mavlink2 as M
from mavlink_bridge.types import AttitudeSetpoint, FlightMode, PositionTarget
from mavlink_bridge.vehicle_link import VehicleLink

pytestmark = pytest.mark.sitl
CONTROL_PERIOD_S = 0.02


# Argument errors -----------------------------------------------------------------------------
def _main_exit(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    """cli.main in process (what the console script runs): (exit code, stderr). Binds only free ports."""
    from plant_sitl import cli

    a, g = free_udp_ports(2)
    argv = [
        "--api-bind",
        f"127.0.0.1:{a}",
        "--gcs-bind",
        f"127.0.0.1:{g}",
        "--api-remote",
        "127.0.0.1:9",
        "--gcs-remote",
        "127.0.0.1:9",
        "--duration",
        "0.01",
        "--speed-factor",
        "10",
        *args,
    ]  # args win
    try:
        code = cli.main(argv)
    except SystemExit as exc:  # argparse errors
        code = int(exc.code or 0)
    return code, capsys.readouterr().err


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--airframe", "no_such_frame"], "no_such_frame"),
        (["--param", "NO_SUCH_PARAM=1"], "NO_SUCH_PARAM"),
        (["--param", "COM_OF_LOSS_T=banana"], "COM_OF_LOSS_T"),
        (["--param", "COM_OF_LOSS_T=99"], "COM_OF_LOSS_T"),  # PX4 range 0..60
        (["--param", "NOEQUALS"], "NAME=VALUE"),
        (["--home", "47.3,8.5"], "LAT,LON,ALT"),
        (["--home", "95,8.5,400"], "latitude"),
        (["--api-bind", "127.0.0.1:notaport"], "HOST:PORT"),
        (["--signing-key", "abcd"], "64 hex digits"),
        (["--signing-key", "zz" * 32], "--signing-key"),
        (["--speed-factor", "0"], "speed factor"),
        (["--physics-dt", "0.003"], "whole multiple"),
    ],
)
def test_bad_arguments_exit_2_with_a_clear_message(
    args: list[str], needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    code, err = _main_exit(args, capsys)
    assert code == 2, err
    assert needle.lower() in err.lower(), err
    assert "Traceback" not in err


def test_bad_airframe_from_the_console_script() -> None:
    a, g = free_udp_ports(2)
    result = run_plant_sitl(
        "--airframe",
        "no_such_frame",
        "--api-bind",
        f"127.0.0.1:{a}",
        "--gcs-bind",
        f"127.0.0.1:{g}",
        "--duration",
        "0.1",
    )
    assert result.returncode == 2 and "no_such_frame" in result.stderr and "Traceback" not in result.stderr


def test_port_in_use_exits_3() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", 0))
        port = busy.getsockname()[1]
        result = run_plant_sitl(
            "--api-bind", f"127.0.0.1:{port}", "--api-remote", "127.0.0.1:9", "--no-gcs", "--duration", "0.1"
        )
    assert result.returncode == 3, result.stderr
    assert str(port) in result.stderr and "Traceback" not in result.stderr


class _RecordingUdpLink(MemoryLink):
    """Stands in for UdpLink in cli: records where it would bind and send, binds nothing."""

    made: ClassVar[list[dict[str, Any]]] = []

    def __init__(
        self, *, system_id: int, component_id: int, bind: tuple[str, int], remote: tuple[str, int], peer_policy: Any
    ) -> None:
        super().__init__(system_id, component_id)
        self.local_port = bind[1]
        self.remote = remote
        _RecordingUdpLink.made.append({"sysid": system_id, "bind": bind, "remote": remote})


@pytest.mark.parametrize(
    ("instance", "api", "gcs", "sysid"),
    [
        (0, (("0.0.0.0", 14580), ("127.0.0.1", 14540)), (("0.0.0.0", 18570), ("127.0.0.1", 14550)), 1),
        (1, (("0.0.0.0", 14581), ("127.0.0.1", 14541)), (("0.0.0.0", 18571), ("127.0.0.1", 14550)), 2),
        (10, (("0.0.0.0", 14590), ("127.0.0.1", 14549)), (("0.0.0.0", 18580), ("127.0.0.1", 14550)), 11),
    ],
)
def test_instance_offsets_ports_and_system_id_like_px4(
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    instance: int,
    api: tuple[Any, Any],
    gcs: tuple[Any, Any],
    sysid: int,
) -> None:
    from plant_sitl import cli

    _RecordingUdpLink.made = []
    monkeypatch.setattr(cli, "UdpLink", _RecordingUdpLink)
    assert cli.main(["-i", str(instance), "--duration", "0.05", "--speed-factor", "50"]) == 0
    made = _RecordingUdpLink.made
    assert [(m["bind"], m["remote"]) for m in made] == [api, gcs]
    assert {m["sysid"] for m in made} == {sysid}
    assert f"sysid {sysid}" in capsys.readouterr().out


# Two clients ---------------------------------------------------------------------------------
@pytest.mark.parametrize("sitl_process", [["--speed-factor", "2", "--seed", "3"]], indirect=True)
def test_gcs_sees_heartbeat_and_telemetry_while_the_api_client_flies(sitl_process: SitlProcess) -> None:
    api = sitl_process.api_link(liveness_timeout_s=2.0)
    gcs = sitl_process.gcs_link(liveness_timeout_s=2.0)
    try:
        gcs.poll()  # the GCS talks first, so the vehicle's GCS link locks onto it
        api.wait_for_vehicle(timeout_s=10.0)
        assert api.run_set_param("MIS_TAKEOFF_ALT", 3.0) == pytest.approx(3.0)
        api.run_command(commands.arm())
        api.run_command(commands.takeoff())
        assert api.wait_until(lambda: api.state is not None and api.state.position_ned_m[2] < -2.7, 20.0)
        t0 = time.monotonic()
        assert gcs.wait_until(lambda: time.monotonic() - t0 > 1.0, 3.0)
        tel = gcs.telemetry
        assert tel.heartbeat is not None and tel.heartbeat.autopilot == M.MAV_AUTOPILOT_PX4
        assert tel.status is not None and tel.status.armed and tel.status.in_air
        gp = tel.global_position
        assert gp is not None and gp.relative_altitude_m > 2.5
        assert tel.count("ATTITUDE") > 30 and tel.count("LOCAL_POSITION_NED") > 30  # 50 Hz SITL extras
        assert tel.count("HIGHRES_IMU") == 0 and tel.count("ODOMETRY") == 0  # ONBOARD-only streams
        assert api.telemetry.count("ODOMETRY") > 0
    finally:
        api.close()
        gcs.close()


# Lockstep ------------------------------------------------------------------------------------
def run_lockstep_script(api: VehicleLink, clock: list[float], end_s: float, *, announce: Any = None) -> None:
    """Fly a fixed script in lockstep: hover setpoint, OFFBOARD at 0.5 s, arm at 0.7 s, climb, then hold.

    Every action depends only on vehicle time, so two runs with the same seed must give the same telemetry.
    """
    streamer = api.make_streamer()
    hover = AttitudeSetpoint((1.0, 0.0, 0.0, 0.0), 0.0)
    climb = PositionTarget(position_ned_m=(0.0, 0.0, -3.0), yaw_rad=0.0)
    last_ns = -1
    done: set[str] = set()
    deadline = time.monotonic() + 60.0
    while clock[0] < end_s:
        assert time.monotonic() < deadline, "lockstep script took too long"
        request = api.wait_for_step(timeout_s=5.0)
        assert request is not None, "no step request from the vehicle"
        if request.time_ns <= last_ns:  # a resend of a request we already granted
            api.lockstep.pending_request = None
            continue
        last_ns = request.time_ns
        t = clock[0] = request.time_s
        if t >= 0.5 and "offboard" not in done:
            done.add("offboard")
            api.set_mode(FlightMode.OFFBOARD)
        if t >= 0.7 and "arm" not in done:
            done.add("arm")
            api.arm()
        streamer.publish(climb if t >= 0.7 else hover, int(t * 1000))
        if announce is not None:
            announce(t, api)
        api.lockstep.grant(t + CONTROL_PERIOD_S)


class _Recorder:
    """Wraps a VehicleLink's dispatch to record stamped telemetry (vehicle time, values)."""

    def __init__(self, api: VehicleLink) -> None:
        self.rows: list[tuple[Any, ...]] = []
        original = api._dispatch

        def dispatch(msg: Any, now_s: float) -> None:
            kind = msg.get_type()
            if kind == "LOCAL_POSITION_NED":
                self.rows.append((kind, msg.time_boot_ms, msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz))
            elif kind == "ATTITUDE_QUATERNION":
                self.rows.append((kind, msg.time_boot_ms, msg.q1, msg.q2, msg.q3, msg.q4))
            elif kind == "HEARTBEAT":
                self.rows.append((kind, msg.base_mode, msg.custom_mode))
            original(msg, now_s)

        api._dispatch = dispatch  # type: ignore[method-assign]


def lockstep_run(seed: int) -> list[tuple[Any, ...]]:
    client_port = free_udp_port()
    with start_sitl(
        "--lockstep", "--seed", str(seed), "--no-gcs", "--grant-timeout", "3", api_remote_port=client_port
    ) as sitl:
        clock = [0.0]
        api = udp_vehicle_link(client_port, sitl.api_port, lockstep=True, clock=lambda: clock[0])
        recorder = _Recorder(api)
        try:
            run_lockstep_script(api, clock, 6.0)
        finally:
            api.close()
        assert sitl.alive()
    return recorder.rows


def test_lockstep_runs_with_the_same_seed_give_identical_telemetry() -> None:
    first = lockstep_run(11)
    second = lockstep_run(11)
    positions = [r for r in first if r[0] == "LOCAL_POSITION_NED"]
    assert len(positions) >= 170  # 30 Hz over 6 s of vehicle time
    assert min(r[4] for r in positions) < -1.0  # it really flew (climbing to 3 m)
    assert any(r[0] == "HEARTBEAT" and r[2] == 393216 and r[1] & 128 for r in first)  # armed in OFFBOARD
    n = min(len(first), len(second))
    assert n >= 0.98 * max(len(first), len(second))
    assert first[:n] == second[:n]  # bit-identical, not just close


def _gcs_watch(gcs: VehicleLink, seconds: float, until: Any = None) -> None:
    end = time.monotonic() + seconds
    gcs.wait_until(lambda: time.monotonic() > end or (until is not None and until()), seconds + 1.0)


def test_killed_lockstep_client_vehicle_free_runs_and_fails_over() -> None:
    client_port = free_udp_port()
    with start_sitl(
        "--lockstep",
        "--seed",
        "5",
        "--speed-factor",
        "2",
        "--grant-timeout",
        "1",
        "--param",
        "COM_FAIL_ACT_T=1",
        api_remote_port=client_port,
    ) as sitl:
        gcs = sitl.gcs_link(liveness_timeout_s=3.0)
        client = subprocess.Popen(
            [sys.executable, __file__, "lockstep-client", str(client_port), str(sitl.api_port)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=REPO,
            env=script_env(),
        )
        try:
            gcs.poll()
            # The client prints one line when it has flown 4 s in OFFBOARD; then we kill it.
            line = read_line(client, 40.0, "client")
            if not line.startswith("OFFBOARD"):
                client.kill()
                _, err = client.communicate(timeout=5.0)
                raise AssertionError(f"lockstep client: {line}\n{err[-3000:]}")
            _gcs_watch(gcs, 0.3)
            os.kill(client.pid, signal.SIGKILL)
            client.wait(5.0)
            # The vehicle waits for the grant (frozen), then free-runs after --grant-timeout (1 s wall).
            _gcs_watch(gcs, 0.3)
            frozen_s = gcs.telemetry.vehicle_time_s
            assert frozen_s is not None and frozen_s >= 4.0
            loss_t = float(gcs.run_get_param("COM_OF_LOSS_T"))  # scaled by the speed factor, as PX4's rcS does
            assert loss_t == pytest.approx(2.0)
            left: list[float] = []

            def left_offboard() -> bool:
                texts = [t.text for t in gcs.telemetry.status_texts if "offboard control lost" in t.text]
                if texts and not left:
                    left.append(gcs.telemetry.vehicle_time_s or math.nan)
                return bool(left) and gcs.status is not None and gcs.status.mode != FlightMode.OFFBOARD

            assert gcs.wait_until(left_offboard, 15.0), "the vehicle never left OFFBOARD"
            after = left[0] - frozen_s
            # Last setpoint at the frozen time or one control period before it; 20 ms telemetry resolution.
            assert loss_t - CONTROL_PERIOD_S - 0.03 <= after <= loss_t + 0.03, after
            print(
                f"\nlockstep client killed at vehicle t={frozen_s:.3f} s; left OFFBOARD {after:.3f} s later "
                f"(COM_OF_LOSS_T {loss_t:g} s)"
            )
            # Then Hold for COM_FAIL_ACT_T and Return: airborne, no crash.
            assert gcs.wait_until(lambda: gcs.status is not None and gcs.status.mode == FlightMode.RTL, 10.0)
            gp = gcs.telemetry.global_position
            assert gp is not None and gp.relative_altitude_m > 2.0
            assert gcs.status.armed  # type: ignore[union-attr]
        finally:
            if client.poll() is None:
                client.kill()
                client.wait(5.0)
            gcs.close()



def _lockstep_client_main(client_port: int, vehicle_port: int) -> None:
    """Subprocess entry: fly the lockstep script until killed, announcing after 4 s in OFFBOARD."""
    clock = [0.0]
    api = udp_vehicle_link(client_port, vehicle_port, lockstep=True, clock=lambda: clock[0])
    said: list[float] = []

    def announce(t: float, link: VehicleLink) -> None:
        status = link.status
        if not said and t >= 4.7 and status is not None and status.mode == FlightMode.OFFBOARD and status.armed:
            said.append(t)
            print(f"OFFBOARD t={t:.3f}", flush=True)

    run_lockstep_script(api, clock, math.inf, announce=announce)


if __name__ == "__main__" and len(sys.argv) == 4 and sys.argv[1] == "lockstep-client":
    _lockstep_client_main(int(sys.argv[2]), int(sys.argv[3]))
