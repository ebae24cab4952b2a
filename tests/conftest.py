"""Shared fixtures for integration tests against the SITL vehicle (usable by any test module).

Two ways to get a vehicle:

* **In process, simulated time** — :class:`SimRig` (fixture ``rig``): a :class:`SitlVehicle` on
  :class:`MemoryLink` pairs, an API link (PX4 ONBOARD profile, the 14580 -> 14540 link) and a GCS
  link (NORMAL profile). Time moves only in :meth:`SimRig.step`, so tests are deterministic and
  run ~15x faster than real time. ``rig.api`` is a :class:`VehicleLink` whose clock is the
  vehicle's simulated time and whose idle function steps the vehicle, so its blocking layer
  (``run_command``, ``run_set_param``, ``wait_until``) works unchanged. Messages that reach the
  client ends are recorded with the vehicle time they arrived at (``rig.api_log``,
  ``rig.gcs_log``).
* **As a process, real time** — :func:`start_sitl` (context manager) and the ``sitl_process``
  fixture start ``plant-sitl`` on free loopback UDP ports, wait (bounded) for its start-up line,
  always stop it, and print its stderr if the test body raised. :func:`free_udp_port` gives a
  port nobody is bound to; :func:`udp_vehicle_link` opens a :class:`VehicleLink` that talks to a
  running SITL.

Nothing here sleeps except while waiting (bounded) for a subprocess.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Generator, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import pytest

from mavlink_bridge import commands
from mavlink_bridge.commands import Command, PendingCommand
from mavlink_bridge.link import MemoryLink, PeerPolicy, UdpLink
from mavlink_bridge.mavlink import MAVLinkMessage
from mavlink_bridge.types import Address, FlightMode, Setpoint
from mavlink_bridge.vehicle_link import VehicleLink
from plant_sitl.server.streams import Profile
from plant_sitl.server.vehicle import SitlVehicle, VehicleConfig

REPO = Path(__file__).resolve().parents[1]
PLANT_SITL = str(Path(sys.executable).with_name("plant-sitl"))
API_CLIENT = (1, 191)  # companion: the vehicle's system id, MAV_COMP_ID_ONBOARD_COMPUTER
GCS_CLIENT = (255, 190)  # QGC's identity

SetpointSource = Setpoint | Callable[["SimRig"], Setpoint | None] | None


# In-process rig --------------------------------------------------------------------------------
class RecordingMemoryLink(MemoryLink):
    """A MemoryLink end that records every message it hands out, with the time from ``clock``."""

    def __init__(self, system_id: int, component_id: int) -> None:
        super().__init__(system_id, component_id)
        self.clock: Callable[[], float] = lambda: 0.0
        self.log: list[tuple[float, MAVLinkMessage]] = []
        self.recording = True

    def recv(self, timeout_s: float = 0.0) -> MAVLinkMessage | None:
        msg = super().recv(timeout_s)
        if msg is not None and self.recording:
            self.log.append((self.clock(), msg))
        return msg

    def recv_all(self) -> list[MAVLinkMessage]:
        msgs = super().recv_all()
        if self.recording:
            now = self.clock()
            self.log.extend((now, m) for m in msgs)
        return msgs


class SimRig:
    """A SitlVehicle on in-memory links, advanced in simulated time.

    Args:
        params: Parameter overrides (as ``--param`` would give them).
        signing_key: Enable MAVLink 2 signing on the vehicle (the clients do not sign).
        **config: Other :class:`VehicleConfig` fields.
    """

    def __init__(
        self, params: dict[str, Any] | None = None, *, signing_key: bytes | None = None, **config: Any
    ) -> None:
        self.config = VehicleConfig(params=dict(params or {}), signing_key=signing_key, **config)
        vehicle_id = (self.config.system_id, self.config.component_id)
        veh_api, api_end = RecordingMemoryLink.pair(vehicle_id, (self.config.system_id, API_CLIENT[1]))
        veh_gcs, gcs_end = RecordingMemoryLink.pair(vehicle_id, GCS_CLIENT)
        self.api_link = cast(RecordingMemoryLink, api_end)
        self.gcs_link = cast(RecordingMemoryLink, gcs_end)
        self.vehicle_links = (veh_api, veh_gcs)
        self.vehicle = SitlVehicle(self.config, [(veh_api, Profile.ONBOARD), (veh_gcs, Profile.NORMAL)])
        self.dt_s = self.config.physics_dt_s
        for link in (self.api_link, self.gcs_link):
            link.clock = lambda: self.vehicle.time_s
        self.api = VehicleLink(
            self.api_link,
            vehicle=Address(*vehicle_id),
            url="memory://sitl-api",
            clock=lambda: self.vehicle.time_s,
            idle=self.step,
        )
        self.streamer = self.api.make_streamer()

    # Time ------------------------------------------------------------------------------------
    @property
    def now(self) -> float:
        """Vehicle (simulated) time in seconds."""
        return self.vehicle.time_s

    def step(self, dt_s: float) -> None:
        """Let the vehicle handle its input, then advance by dt_s (at least one physics step)."""
        self.vehicle.poll()
        n = max(1, math.ceil(dt_s / self.dt_s - 1e-6))
        self.vehicle.advance_to(self.vehicle.time_s + n * self.dt_s)

    def run(
        self,
        duration_s: float,
        setpoint: SetpointSource = None,
        *,
        rate_hz: float = 50.0,
        until: Callable[[], bool] | None = None,
    ) -> bool:
        """Run for duration_s, publishing `setpoint` (value or ``f(rig)``) at rate_hz; stop early if ``until()``."""
        end = self.now + duration_s - 1e-9
        period = 1.0 / rate_hz
        while self.now < end:
            self.tick(setpoint, period)
            if until is not None and until():
                return True
        return until is None

    def tick(self, setpoint: SetpointSource, period_s: float) -> None:
        """One client loop iteration: publish, let the vehicle run one period, read telemetry."""
        sp = setpoint(self) if callable(setpoint) else setpoint
        if sp is not None:
            self.streamer.publish(sp, int(self.now * 1000))
        self.step(period_s)
        self.api.poll()

    def wait_until(
        self, predicate: Callable[[], bool], timeout_s: float, setpoint: SetpointSource = None, *, rate_hz: float = 50.0
    ) -> bool:
        """Run (streaming `setpoint`) until predicate() holds or timeout_s of simulated time passes."""
        self.api.poll()
        if predicate():
            return True
        return self.run(timeout_s, setpoint, rate_hz=rate_hz, until=predicate)

    # Commands --------------------------------------------------------------------------------
    def command(self, cmd: Command, setpoint: SetpointSource = None, *, timeout_s: float = 5.0) -> PendingCommand:
        """Send a command and run (streaming `setpoint`) until its final ACK; returns the handle."""
        pending = self.api.send_command(cmd)
        self.wait_until(lambda: pending.done, timeout_s, setpoint)
        assert pending.done, f"{pending.describe()} not done after {timeout_s} s"
        return pending

    def set_mode(self, mode: FlightMode, setpoint: SetpointSource = None) -> PendingCommand:
        """DO_SET_MODE as MAVSDK sends it."""
        return self.command(commands.set_mode(mode, armed=self.vehicle.commander.armed), setpoint)

    def set_param(self, name: str, value: float) -> float:
        """PARAM_SET over MAVLink (INT32 for int values), waiting for the echo."""
        return float(self.api.run_set_param(name, value))

    def mode(self) -> FlightMode:
        """The vehicle's mode (ground truth, not telemetry)."""
        return self.vehicle.commander.mode

    def wait_mode(self, mode: FlightMode, timeout_s: float, setpoint: SetpointSource = None) -> bool:
        """Run until the vehicle is in `mode`."""
        return self.wait_until(lambda: self.mode() == mode, timeout_s, setpoint)

    def takeoff(self, altitude_m: float = 2.5, *, timeout_s: float = 20.0, settle: bool = True) -> None:
        """MAVSDK's sequence: set MIS_TAKEOFF_ALT, arm, NAV_TAKEOFF (all NaN); wait for Hold at altitude.

        With ``settle`` it also waits until the vehicle is within 0.1 m and 0.1 m/s of the hover point.
        """
        self.set_param("MIS_TAKEOFF_ALT", float(altitude_m))
        assert self.command(commands.arm()).accepted
        assert self.command(commands.takeoff()).accepted
        assert self.wait_until(
            lambda: self.mode() == FlightMode.HOLD and abs(self.altitude_m - altitude_m) < 0.3, timeout_s
        ), f"takeoff did not reach {altitude_m} m in Hold: mode {self.mode()}, altitude {self.altitude_m:.2f} m"
        if settle:
            assert self.wait_until(
                lambda: abs(self.altitude_m - altitude_m) < 0.1 and math.hypot(*self.truth.velocity_ned_m_s) < 0.1,
                10.0,
            ), f"did not settle at {altitude_m} m: altitude {self.altitude_m:.2f} m"

    def start_offboard(self, setpoint: SetpointSource, *, warmup_s: float = 0.5) -> PendingCommand:
        """Stream `setpoint` for warmup_s, then switch to OFFBOARD while streaming."""
        self.run(warmup_s, setpoint)
        pending = self.set_mode(FlightMode.OFFBOARD, setpoint)
        assert pending.accepted, pending.describe()
        return pending

    # Observation -----------------------------------------------------------------------------
    @property
    def truth(self) -> Any:
        """Ground-truth plant state (position_ned_m, velocity_ned_m_s, attitude_wxyz, ...)."""
        return self.vehicle.plant.snapshot()

    @property
    def altitude_m(self) -> float:
        """True height above home."""
        return -float(self.truth.position_ned_m[2])

    @property
    def api_log(self) -> list[tuple[float, MAVLinkMessage]]:
        """(vehicle time, message) for everything the API client has read."""
        return self.api_link.log

    @property
    def gcs_log(self) -> list[tuple[float, MAVLinkMessage]]:
        """(vehicle time, message) the GCS end has read; call :meth:`drain_gcs` first."""
        return self.gcs_link.log

    def drain_gcs(self) -> list[MAVLinkMessage]:
        """Read everything waiting on the GCS end."""
        return self.gcs_link.recv_all()

    def api_messages(self, msg_type: str, since_s: float = -math.inf) -> list[MAVLinkMessage]:
        """API-link messages of one type read after since_s (an answer to something sent at t is stamped > t)."""
        return [m for t, m in self.api_log if t > since_s and m.get_type() == msg_type]

    def statustexts(self, since_s: float = -math.inf) -> list[str]:
        """STATUSTEXT texts on the API link since since_s, long ones reassembled from their chunks."""
        texts: list[str] = []
        parts: dict[int, list[str]] = {}
        for m in self.api_messages("STATUSTEXT", since_s):
            chunk_id = int(getattr(m, "id", 0) or 0)
            if chunk_id == 0:
                texts.append(str(m.text))
                continue
            parts.setdefault(chunk_id, []).append(str(m.text))
            if len(str(m.text)) < 50:
                texts.append("".join(parts.pop(chunk_id)))
        return texts

    def close(self) -> None:
        """Close the vehicle (log and links)."""
        self.vehicle.close()


@pytest.fixture
def rig() -> Iterator[SimRig]:
    """A fresh default vehicle on in-memory links, at t = 0, with a VehicleLink client on the API link."""
    r = SimRig()
    yield r
    r.close()


@pytest.fixture
def make_rig() -> Iterator[Callable[..., SimRig]]:
    """Factory for rigs with parameters: ``make_rig({"COM_OF_LOSS_T": 0.5}, signing_key=...)``."""
    made: list[SimRig] = []

    def factory(params: dict[str, Any] | None = None, **config: Any) -> SimRig:
        r = SimRig(params, **config)
        made.append(r)
        return r

    yield factory
    for r in made:
        r.close()


# Subprocess ----------------------------------------------------------------------------------
def free_udp_port() -> int:
    """A loopback UDP port that is free right now (the kernel picks it; it may be reused later)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def free_udp_ports(n: int) -> list[int]:
    """n distinct free loopback UDP ports (all held while picking, so they differ)."""
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        return [int(s.getsockname()[1]) for s in socks]
    finally:
        for s in socks:
            s.close()


def udp_port_is_free(port: int) -> bool:
    """True if nobody is bound to UDP port on 0.0.0.0 / 127.0.0.1."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("0.0.0.0", port))
        except OSError:
            return False
    return True


@dataclass
class SitlProcess:
    """A running ``plant-sitl`` and its loopback ports.

    The vehicle binds ``api_port`` / ``gcs_port`` and sends to ``api_remote_port`` /
    ``gcs_remote_port``, where a client should bind (see :func:`udp_vehicle_link`).
    """

    proc: subprocess.Popen[bytes]
    api_port: int
    api_remote_port: int
    gcs_port: int
    gcs_remote_port: int
    workdir: Path
    args: list[str] = field(default_factory=list)

    def stdout(self) -> str:
        """Everything the process printed on stdout so far."""
        return (self.workdir / "stdout.txt").read_text(errors="replace")

    def stderr(self) -> str:
        """Everything the process printed on stderr so far."""
        return (self.workdir / "stderr.txt").read_text(errors="replace")

    def alive(self) -> bool:
        """The process is still running."""
        return self.proc.poll() is None

    def stop(self, timeout_s: float = 5.0) -> int:
        """SIGTERM, wait up to timeout_s, then SIGKILL; returns the exit code."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout_s)
        return int(self.proc.returncode)

    def api_link(self, **options: Any) -> VehicleLink:
        """A VehicleLink bound on api_remote_port, talking to the vehicle's API port."""
        return udp_vehicle_link(self.api_remote_port, self.api_port, **options)

    def gcs_link(self, **options: Any) -> VehicleLink:
        """A VehicleLink as a GCS (255/190) bound on gcs_remote_port, talking to the GCS port."""
        options.setdefault("own", Address(*GCS_CLIENT))
        return udp_vehicle_link(self.gcs_remote_port, self.gcs_port, **options)


def udp_vehicle_link(bind_port: int, remote_port: int, *, own: Address | None = None, **options: Any) -> VehicleLink:
    """A VehicleLink on a UDP socket bound to 127.0.0.1:bind_port that sends to 127.0.0.1:remote_port.

    ``own`` defaults to the companion identity (1/191); other options go to :class:`VehicleLink`.
    """
    own = own or Address(*API_CLIENT)
    link = UdpLink(
        system_id=own.system_id,
        component_id=own.component_id,
        bind=("127.0.0.1", bind_port),
        remote=("127.0.0.1", remote_port),
        peer_policy=PeerPolicy.FIXED,
    )
    return VehicleLink(link, own=own, url=f"udp://127.0.0.1:{bind_port}", **options)


def _has_option(args: list[str], name: str) -> bool:
    return any(a == name or a.startswith(name + "=") for a in args)


@contextlib.contextmanager
def start_sitl(
    *args: str,
    api_remote_port: int | None = None,
    gcs_remote_port: int | None = None,
    ready_timeout_s: float = 20.0,
    wait_ready: bool = True,
) -> Iterator[SitlProcess]:
    """Run ``plant-sitl *args`` on free loopback ports; always stopped on exit.

    ``--api-bind/--api-remote/--gcs-bind/--gcs-remote`` are added unless given in args. With
    wait_ready it waits (at most ready_timeout_s) for the start-up line, and raises with the
    process's stderr if it exits first. If the body raises, stderr is printed (pytest shows it).
    """
    argv = list(args)
    api_port, gcs_port = free_udp_ports(2)
    api_remote = api_remote_port or free_udp_port()
    gcs_remote = gcs_remote_port or free_udp_port()
    for name, port in (
        ("--api-bind", api_port),
        ("--api-remote", api_remote),
        ("--gcs-bind", gcs_port),
        ("--gcs-remote", gcs_remote),
    ):
        if not _has_option(argv, name) and not (name.startswith("--gcs") and "--no-gcs" in argv):
            argv += [name, f"127.0.0.1:{port}"]
    workdir = Path(tempfile.mkdtemp(prefix="plant-sitl-"))
    with open(workdir / "stdout.txt", "wb") as out, open(workdir / "stderr.txt", "wb") as err:
        proc = subprocess.Popen(
            [PLANT_SITL, *argv],
            stdout=out,
            stderr=err,
            stdin=subprocess.DEVNULL,
            cwd=REPO,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
    sitl = SitlProcess(proc, api_port, api_remote, gcs_port, gcs_remote, workdir, argv)
    try:
        if wait_ready:
            deadline = time.monotonic() + ready_timeout_s
            while "plant-sitl:" not in sitl.stdout():
                if not sitl.alive():
                    raise RuntimeError(f"plant-sitl {' '.join(argv)} exited with {proc.returncode}:\n{sitl.stderr()}")
                if time.monotonic() > deadline:
                    raise TimeoutError(f"plant-sitl did not start within {ready_timeout_s} s:\n{sitl.stderr()}")
                time.sleep(0.02)  # bounded wait for a subprocess to come up
        yield sitl
    except BaseException:
        print(f"--- plant-sitl {' '.join(argv)} (exit {proc.poll()}) stderr ---\n{sitl.stderr()}")
        raise
    finally:
        sitl.stop()
        shutil.rmtree(workdir, ignore_errors=True)


def script_env() -> dict[str, str]:
    """The environment for a test file run as a script (``python tests/plant/server/test_x.py ...``).

    A script's ``sys.path[0]`` is its own folder, so ``tests/`` goes on PYTHONPATH for its ``from conftest import``
    (as pytest's ``pythonpath = ["tests"]`` does for the test run).
    """
    tests = str(REPO / "tests")
    return dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (tests, os.environ.get("PYTHONPATH")) if p))


def run_plant_sitl(*args: str, timeout_s: float = 20.0) -> subprocess.CompletedProcess[str]:
    """Run ``plant-sitl *args`` to completion (for argument errors); bounded by timeout_s."""
    return subprocess.run(
        [PLANT_SITL, *args], capture_output=True, text=True, timeout=timeout_s, cwd=REPO, stdin=subprocess.DEVNULL
    )


@pytest.hookimpl(wrapper=True, tryfirst=True)
def pytest_runtest_makereport(
    item: pytest.Item, call: pytest.CallInfo[None]
) -> Generator[None, pytest.TestReport, pytest.TestReport]:
    """Keep each phase's report on the item, so fixtures can tell whether the test failed."""
    report = yield
    setattr(item, f"rep_{report.when}", report)
    return report


@pytest.fixture
def sitl_process(request: pytest.FixtureRequest) -> Iterator[SitlProcess]:
    """``plant-sitl`` on free loopback ports, real time; its stderr is printed if the test fails.

    Extra CLI args via indirect parametrization:
    ``@pytest.mark.parametrize("sitl_process", [["--speed-factor", "2"]], indirect=True)``.
    """
    args = list(getattr(request, "param", None) or ["--seed", "1"])
    with start_sitl(*args) as sitl:
        yield sitl
        report = getattr(request.node, "rep_call", None)
        if report is not None and report.failed:
            print(f"--- plant-sitl {' '.join(sitl.args)} stderr ---\n{sitl.stderr()}")


__all__ = [
    "API_CLIENT",
    "GCS_CLIENT",
    "PLANT_SITL",
    "RecordingMemoryLink",
    "SimRig",
    "SitlProcess",
    "free_udp_port",
    "free_udp_ports",
    "run_plant_sitl",
    "script_env",
    "start_sitl",
    "udp_port_is_free",
    "udp_vehicle_link",
]
