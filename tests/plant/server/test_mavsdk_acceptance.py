"""Acceptance: MAVSDK (native 4.x binding, ``mavsdk`` package) flies ``plant-sitl`` like a PX4 SITL.

MAVSDK-Python 4.x is a ctypes binding of the C++ core (``libcmavsdk.so``) with a blocking API
(``Mavsdk(Configuration)``, ``add_any_connection``, ``first_autopilot``, plugins constructed on
the System) and an asyncio wrapper in ``mavsdk.asyncio``; the blocking one is used here.

Real time with ``--speed-factor 2`` (COM_OF_LOSS_T is scaled to 2 s of vehicle time, as PX4's
rcS does). MAVSDK listens on ``udpin://127.0.0.1:PORT`` (MAVSDK's docs use 0.0.0.0; the
project runs loopback only), the vehicle's ``--api-remote``. PORT is 14540, the acceptance
criterion's port, when it is free, otherwise a free port (another SITL or test may hold 14540).
Meanwhile a MAVLink client (mavlink_bridge, i.e. pymavlink) on the GCS port watches HEARTBEAT
and telemetry. Every wait is bounded. This file is also the MAVSDK client script run, and
killed, as a subprocess in the offboard-loss test.

If MAVSDK could not run here, the tests fail (they are not skipped) with the reason.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import pytest
from conftest import REPO, SitlProcess, free_udp_port, script_env, start_sitl, udp_port_is_free
from px4_clients import read_line

from mavlink_bridge.link import wait_any
from mavlink_bridge.types import FlightMode

pytestmark = pytest.mark.sitl
SPEED = 2.0
ACCEPTANCE_PORT = 14540


def mavsdk_port() -> int:
    # The acceptance criterion names 14540 (PX4's offboard API port); use it only when nobody holds it.
    return ACCEPTANCE_PORT if udp_port_is_free(ACCEPTANCE_PORT) else free_udp_port()


def wait_for(predicate: Callable[[], bool], timeout_s: float, what: str, step_s: float = 0.02) -> None:
    """Poll (wall clock) until predicate holds; fail naming what did not happen."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
        time.sleep(step_s)  # real-time subprocess under test: wall time is inherent here


def sim(seconds: float) -> float:
    """Wall seconds for `seconds` of vehicle time."""
    return seconds / SPEED


# The MAVSDK side -----------------------------------------------------------------------------
class MavsdkPilot:
    """MAVSDK connected to the vehicle as a companion computer."""

    def __init__(self, port: int) -> None:
        from mavsdk import ComponentType, Configuration, Mavsdk
        from mavsdk.plugins.action import Action
        from mavsdk.plugins.offboard import Offboard
        from mavsdk.plugins.param import Param
        from mavsdk.plugins.telemetry import Telemetry

        self.mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER))
        result = self.mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        assert int(result) == 0, f"MAVSDK add_any_connection: {result!r}"
        self.system = self.mavsdk.first_autopilot(10.0)
        assert self.system is not None, "MAVSDK found no autopilot within 10 s"
        self.action = Action(self.system)
        self.offboard = Offboard(self.system)
        self.telemetry = Telemetry(self.system)
        self.param = Param(self.system)

    def mode(self) -> str:
        return str(self.telemetry.flight_mode().name)

    def ned(self) -> Any:
        return self.telemetry.position_velocity_ned()

    def wait_healthy(self) -> Any:
        def ok() -> bool:
            h = self.telemetry.health()
            return bool(h.is_global_position_ok and h.is_local_position_ok and h.is_home_position_ok and h.is_armable)

        wait_for(ok, 10.0, "MAVSDK health OK (global, local, home, armable)")
        return self.telemetry.health()

    def take_off(self, altitude_m: float) -> None:
        self.action.set_takeoff_altitude(altitude_m)  # PARAM_SET MIS_TAKEOFF_ALT, waits for the echo
        assert self.action.get_takeoff_altitude() == pytest.approx(altitude_m)
        self.action.arm()
        wait_for(lambda: self.telemetry.armed(), 3.0, "armed in telemetry")
        self.action.takeoff()
        wait_for(lambda: self.mode() == "TAKEOFF", 3.0, "Takeoff mode")
        wait_for(
            lambda: self.mode() == "HOLD" and -self.ned().position.down_m > altitude_m - 0.3,
            sim(20.0),
            f"Hold at {altitude_m} m",
        )

    def start_offboard_position(self, north: float, east: float, down: float) -> None:
        from mavsdk.plugins.offboard import PositionNedYaw

        self.offboard.set_position_ned(PositionNedYaw(north, east, down, 0.0))
        self.offboard.start()
        wait_for(lambda: self.mode() == "OFFBOARD", 3.0, "Offboard mode")

    def close(self) -> None:
        self.mavsdk.destroy()


# The GCS side --------------------------------------------------------------------------------
@dataclass
class GcsWatch:
    """A GCS-port MAVLink client polled in a thread while MAVSDK's blocking calls run."""

    sitl: SitlProcess
    modes: list[FlightMode] = field(default_factory=list)
    max_alt_m: float = 0.0
    texts: list[tuple[float, str]] = field(default_factory=list)  # (vehicle time, text)

    def __post_init__(self) -> None:
        self.link = self.sitl.gcs_link(liveness_timeout_s=3.0)
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, name="gcs-watch", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        seen_texts = 0
        while not self._stop.is_set():
            with self._lock:
                self.link.poll()
                status = self.link.status
                if status is not None and (not self.modes or self.modes[-1] != status.mode):
                    self.modes.append(status.mode)
                gp = self.link.telemetry.global_position
                if gp is not None:
                    self.max_alt_m = max(self.max_alt_m, gp.relative_altitude_m)
                texts = self.link.telemetry.status_texts
                for text in list(texts)[seen_texts:]:
                    self.texts.append((self.link.telemetry.vehicle_time_s or math.nan, text.text))
                seen_texts = len(texts)
            wait_any([self.link.link], 0.01)

    def read(self, fn: Callable[[Any], Any]) -> Any:
        with self._lock:
            return fn(self.link)

    def vehicle_time(self) -> float:
        return float(self.read(lambda link: link.telemetry.vehicle_time_s or math.nan))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self.link.close()


def test_mavsdk_flies_takeoff_offboard_position_velocity_attitude_land() -> None:
    t_start = time.monotonic()
    port = mavsdk_port()
    with start_sitl("--speed-factor", str(SPEED), "--seed", "8", api_remote_port=port) as sitl:
        gcs = GcsWatch(sitl)
        pilot = MavsdkPilot(port)
        try:
            from mavsdk.plugins.offboard import Attitude, PositionNedYaw, VelocityNedYaw

            health = pilot.wait_healthy()
            assert health.is_gyrometer_calibration_ok and health.is_accelerometer_calibration_ok
            hover = pilot.param.get_param_float("MPC_THR_HOVER")
            assert 0.3 < hover < 0.7
            pilot.take_off(3.0)

            # Position: 4 m north.
            pilot.start_offboard_position(0.0, 0.0, -3.0)
            pilot.offboard.set_position_ned(PositionNedYaw(4.0, 0.0, -3.0, 0.0))

            def at_target() -> bool:
                pv = pilot.ned()
                return abs(pv.position.north_m - 4.0) < 0.3 and abs(pv.velocity.north_m_s) < 0.3

            wait_for(at_target, sim(12.0), "position 4 m north")
            p = pilot.ned().position
            assert (p.north_m, p.east_m, p.down_m) == pytest.approx((4.0, 0.0, -3.0), abs=0.35)

            # Velocity: 1 m/s east (PX4's velocity loop against SIH drag reaches ~80 % in a few seconds).
            pilot.offboard.set_velocity_ned(VelocityNedYaw(0.0, 1.0, 0.0, 0.0))
            time.sleep(sim(3.0))
            v = pilot.ned().velocity
            assert 0.6 < v.east_m_s < 1.1 and abs(v.north_m_s) < 0.25 and abs(v.down_m_s) < 0.25, vars(v)

            # Attitude + thrust: pitch -10 deg at hover thrust accelerates north.
            v0 = pilot.ned().velocity.north_m_s
            pilot.offboard.set_attitude(Attitude(0.0, -10.0, 0.0, hover))
            time.sleep(sim(2.0))
            euler = pilot.telemetry.attitude_euler()
            v1 = pilot.ned().velocity.north_m_s
            assert euler.pitch_deg == pytest.approx(-10.0, abs=2.0)
            assert v1 - v0 > 0.8, (v0, v1)

            # Back to a position, stop offboard (MAVSDK: DO_SET_MODE Hold), land, auto-disarm.
            here = pilot.ned().position
            pilot.offboard.set_position_ned(PositionNedYaw(here.north_m, here.east_m, -3.0, 0.0))
            time.sleep(sim(2.0))
            pilot.offboard.stop()
            wait_for(lambda: pilot.mode() == "HOLD", 3.0, "Hold after offboard stop")
            pilot.action.land()
            wait_for(lambda: pilot.mode() == "LAND", 3.0, "Land mode")
            wait_for(lambda: not pilot.telemetry.armed(), sim(20.0), "auto-disarm after landing")
            assert not pilot.telemetry.in_air() and -pilot.ned().position.down_m < 0.2

            # The GCS saw it all.
            counts = gcs.read(lambda link: link.telemetry.message_counts)
            assert counts.get("HEARTBEAT", 0) >= 10 and counts.get("GLOBAL_POSITION_INT", 0) > 200
            assert counts.get("ATTITUDE", 0) > 200 and counts.get("LOCAL_POSITION_NED", 0) > 200
            assert gcs.max_alt_m > 2.7
            for mode in (FlightMode.TAKEOFF, FlightMode.OFFBOARD, FlightMode.HOLD, FlightMode.LAND):
                assert mode in gcs.modes, gcs.modes
            print(
                f"\nMAVSDK acceptance flight on port {port}: {time.monotonic() - t_start:.1f} s wall "
                f"(speed factor {SPEED:g}); GCS modes {[m.value for m in gcs.modes]}"
            )
        finally:
            pilot.close()
            gcs.close()


def test_killed_mavsdk_client_vehicle_leaves_offboard_within_com_of_loss_t() -> None:
    port = mavsdk_port()
    args = ["--speed-factor", str(SPEED), "--seed", "9", "--param", "COM_FAIL_ACT_T=1", "--param", "RTL_RETURN_ALT=5"]
    with start_sitl(*args, api_remote_port=port) as sitl:
        gcs = GcsWatch(sitl)
        client = subprocess.Popen(
            [sys.executable, __file__, "mavsdk-client", str(port)],
            cwd=REPO,
            env=script_env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            loss_t = float(gcs.read(lambda link: link.run_get_param("COM_OF_LOSS_T", timeout_s=3.0)))
            assert loss_t == pytest.approx(1.0 * SPEED)  # PX4's rcS scaling by the speed factor
            line = read_line(client, 40.0, "MAVSDK client")
            assert line.startswith("OFFBOARD"), f"{line}\n{_drain(client)}"
            time.sleep(sim(1.0))  # MAVSDK is streaming the position setpoint at 20 Hz
            assert gcs.read(lambda link: link.status.mode) == FlightMode.OFFBOARD
            os.kill(client.pid, signal.SIGKILL)
            killed_at = gcs.vehicle_time()
            client.wait(5.0)

            def lost() -> bool:
                return any("offboard control lost" in text for _, text in gcs.texts)

            wait_for(lost, sim(loss_t) + 2.0, "the offboard-loss failsafe")
            lost_at = next(t for t, text in gcs.texts if "offboard control lost" in text)
            after = lost_at - killed_at
            # MAVSDK's last setpoint left at most 50 ms of wall time (0.1 s of vehicle time) before the kill.
            assert loss_t - 0.1 - 0.05 <= after <= loss_t + 0.05, after
            wait_for(lambda: gcs.read(lambda link: link.status.mode) != FlightMode.OFFBOARD, 1.0, "mode change")
            wait_for(lambda: gcs.read(lambda link: link.status.mode) == FlightMode.RTL, sim(3.0), "Return")
            time.sleep(sim(2.0))
            status, gp = gcs.read(lambda link: (link.status, link.telemetry.global_position))
            assert status.armed and gp.relative_altitude_m > 2.0  # returning in the air, no crash
            print(
                f"\nMAVSDK killed at vehicle t={killed_at:.2f} s; offboard loss detected {after:.3f} s later "
                f"(COM_OF_LOSS_T {loss_t:g} s); modes {[m.value for m in gcs.modes]}"
            )
        finally:
            if client.poll() is None:
                client.kill()
                client.wait(5.0)
            gcs.close()



def _drain(proc: subprocess.Popen[str]) -> str:
    if proc.poll() is None:
        proc.kill()
    out, err = proc.communicate(timeout=5.0)
    return f"client exit {proc.returncode}\nstdout: {out}\nstderr: {err[-3000:]}"


def _mavsdk_client_main(port: int) -> None:
    """Subprocess: take off, go OFFBOARD with a position setpoint, say so, and keep streaming until killed."""
    pilot = MavsdkPilot(port)
    pilot.wait_healthy()
    pilot.take_off(4.0)
    pilot.start_offboard_position(0.0, 0.0, -4.0)
    print("OFFBOARD", flush=True)
    while True:
        time.sleep(1.0)  # MAVSDK resends the setpoint from its own thread


if __name__ == "__main__" and len(sys.argv) == 3 and sys.argv[1] == "mavsdk-client":
    _mavsdk_client_main(int(sys.argv[2]))
