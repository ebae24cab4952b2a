"""companion.runtime.sitl_process: plant-sitl as a subprocess on free loopback ports, always stopped, stderr kept."""

from __future__ import annotations

import socket
import subprocess
from pathlib import Path

import pytest

from companion.runtime.sitl_process import free_udp_port, free_udp_ports, start_sitl
from mavlink_bridge.vehicle_link import VehicleLink

pytestmark = pytest.mark.sitl


def test_free_ports_are_distinct_and_bindable() -> None:
    ports = free_udp_ports(6)
    assert len(set(ports)) == 6
    socks = []
    try:
        for p in [*ports, free_udp_port()]:
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            socks.append(s)
            s.bind(("127.0.0.1", p))
    finally:
        for s in socks:
            s.close()


def test_vehicle_answers_on_the_given_url_and_stops() -> None:
    with start_sitl(lockstep=True, gcs=True) as sitl:
        assert sitl.companion_url.startswith("udpin://127.0.0.1:")
        assert sitl.gcs_port is not None and sitl.gcs_remote_port is not None
        assert len({sitl.api_port, sitl.gcs_port, sitl.gcs_remote_port, int(sitl.companion_url.rsplit(":", 1)[1])}) == 4
        with VehicleLink.connect(sitl.companion_url, lockstep=True) as v:
            hb = v.wait_for_vehicle(20.0)  # a lockstep vehicle waiting for its first grant still beats
            assert hb is not None
        proc = sitl.process
    assert proc.poll() == 0  # SIGTERM: a clean exit


def test_no_gcs_ports_without_gcs() -> None:
    with start_sitl(lockstep=True) as sitl:
        assert sitl.gcs_port is None and sitl.gcs_remote_port is None
        assert sitl.process.poll() is None


def test_stopped_even_when_the_block_raises() -> None:
    procs: list[subprocess.Popen[bytes]] = []
    with pytest.raises(RuntimeError, match="inside"), start_sitl(lockstep=True) as sitl:
        procs.append(sitl.process)
        raise RuntimeError("inside")
    assert procs[0].poll() is not None
    assert not Path(sitl.stderr_path).exists()  # the stderr file is cleaned up


def test_kill_and_stderr_of_a_failed_start() -> None:
    with start_sitl(lockstep=True, airframe="no_such_airframe") as sitl:
        assert sitl.process.wait(20.0) == 2
        assert "no_such_airframe" in sitl.stderr_text()
        sitl.kill()  # already gone: a no-op
        assert sitl.stop() == 2


def test_kill_is_sigkill() -> None:
    with start_sitl(lockstep=True) as sitl:
        sitl.kill()
        assert sitl.process.returncode == -9
        assert sitl.stop() == -9
