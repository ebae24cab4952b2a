"""Issue 12 hole 1 and signing end to end, through real UDP on 127.0.0.1 against ``plant-sitl``.

* a signed force-disarm recorded on the GCS link and replayed to the API port while the vehicle
  hovers is refused: it stays armed in the air (one signing state for the whole vehicle);
* a signed frame 70 s old (a new stream) is refused, one 30 s old is accepted (spec window);
* after a restart with the key file, frames signed before the restart are refused (persisted
  timestamp), a fresh signed command works;
* the script API (``companion run``) signs with a key; without one its PARAM_SET is dropped;
* ``companion sign-setup`` provisions a vehicle started with a missing key file, unsigned
  commands are then refused, and a signed lockstep ``companion fly`` completes.
"""

from __future__ import annotations

import socket
import struct
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from conftest import start_sitl

from companion.cli import EXIT_ABORTED, EXIT_LINK, EXIT_OK, main
from companion.runtime.script_api import run_script
from companion.runtime.sitl_process import start_sitl as start_companion_sitl
from mavlink_bridge import commands
from mavlink_bridge.errors import CommandTimeout
from mavlink_bridge.mavlink import mavlink2 as M
from mavlink_bridge.mavlink import new_codec
from mavlink_bridge.signing import LinkSigning, SigningState, read_key_file, write_key_file
from mavlink_bridge.vehicle_link import VehicleLink

pytestmark = pytest.mark.sitl

KEY = bytes(range(7, 39))
ARM = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)

SHORT = """
[mission]
name = "signed_short"
takeoff = "px4"
takeoff_altitude_m = 1.0
prime_s = 1.0
hold_s = 0.5

[[segment]]
controller = "mpc"
duration_s = 2.0
[segment.trajectory]
name = "hover"
"""


def signed(vehicle: VehicleLink, key: bytes = KEY) -> VehicleLink:
    vehicle.link.attach_signing(SigningState(key), allow_unsigned=lambda i: i in (0, 109))
    return vehicle


def signer(link_id: int, *, age_s: float = 0.0, system: tuple[int, int] = (1, 191)) -> Any:
    """A sender on its own stream whose clock is age_s behind."""
    codec = new_codec(*system)
    codec.signing = LinkSigning(SigningState(KEY, clock=lambda: time.time() - age_s), link_id)
    return codec


def timestamp_of(frame: bytes) -> int:
    low, high = struct.unpack("<IH", frame[-12:-6])
    return int(low + (high << 32))


def inject(port: int, *frames: bytes) -> None:
    """Send frames from a socket of their own (an attacker on the network)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for f in frames:
            s.sendto(f, ("127.0.0.1", port))


def stays(vehicle: VehicleLink, predicate: Callable[[], bool], duration_s: float) -> bool:
    """predicate() held at every poll for duration_s (bounded)."""
    held = True

    def broken() -> bool:
        nonlocal held
        held = held and predicate()
        return not held

    vehicle.wait_until(broken, duration_s)
    return held


def armed(vehicle: VehicleLink) -> bool:
    return vehicle.status is not None and vehicle.status.armed


def altitude_m(vehicle: VehicleLink) -> float:
    return -vehicle.state.position_ned_m[2] if vehicle.state is not None else 0.0


@pytest.fixture
def key_file(tmp_path: Path) -> Path:
    path = tmp_path / "secret"
    write_key_file(path, KEY, 0)
    return path


def test_a_force_disarm_recorded_on_the_gcs_link_and_replayed_to_the_api_port_is_refused_in_flight(
    key_file: Path,
) -> None:
    with start_sitl("--speed-factor", "2", "--seed", "1", "--signing-key-file", str(key_file)) as sitl:
        recorded: list[bytes] = []
        with signed(sitl.gcs_link(timesync=False)) as gcs:
            write = gcs.link._write  # type: ignore[attr-defined]
            gcs.link._write = lambda data: (recorded.append(bytes(data)), write(data))[1]  # type: ignore[attr-defined]
            gcs.wait_for_vehicle(10.0)
            recorded.clear()
            gcs.run_command(commands.disarm(force=True), retries=0)  # on the ground: accepted, no effect
        disarm = next(d for d in recorded if d[7:10] == bytes([M.MAVLINK_MSG_ID_COMMAND_LONG, 0, 0]))
        assert struct.unpack("<f", disarm[14:18])[0] == commands.FORCE_MAGIC  # param2 = 21196
        with signed(sitl.api_link(timesync=False)) as api:
            api.wait_for_vehicle(10.0)
            api.run_set_param("MIS_TAKEOFF_ALT", 2.0)
            api.run_command(commands.arm())
            api.run_command(commands.takeoff())
            assert api.wait_until(lambda: altitude_m(api) > 1.7 and api.status is not None and api.status.in_air, 30.0)
            inject(sitl.api_port, disarm, disarm, disarm)
            assert stays(api, lambda: armed(api) and altitude_m(api) > 1.5, 2.0), "the replayed disarm was obeyed"
            # Control: a fresh signed force-disarm on the API link is obeyed (so the frame was a real threat).
            api.run_command(commands.disarm(force=True))
            assert api.wait_until(lambda: not armed(api), 3.0)


def test_a_signed_frame_70_s_old_is_refused_and_30_s_old_accepted(key_file: Path) -> None:
    with start_sitl("--seed", "1", "--no-gcs", "--signing-key-file", str(key_file)) as sitl, signed(
        sitl.api_link(timesync=False)
    ) as api:
        api.wait_for_vehicle(10.0)
        # Up for more than 10 s: a local timestamp that only counted frames sent (pymavlink, one link)
        # would now be within a minute of a 70 s old frame, which is how the attack run got one in.
        assert stays(api, lambda: not armed(api), 11.0)
        inject(sitl.api_port, bytes(ARM.pack(signer(5, age_s=70.0))))
        assert stays(api, lambda: not armed(api), 1.5)
        inject(sitl.api_port, bytes(ARM.pack(signer(6, age_s=30.0))))
        assert api.wait_until(lambda: armed(api), 3.0)


def test_after_a_restart_with_the_key_file_frames_from_before_are_refused(key_file: Path) -> None:
    with start_sitl("--seed", "1", "--no-gcs", "--signing-key-file", str(key_file)) as sitl, signed(
        sitl.api_link(timesync=False)
    ) as api:
        api.wait_for_vehicle(10.0)
        delivered = bytes(ARM.pack(signer(5)))
        inject(sitl.api_port, delivered)
        assert api.wait_until(lambda: armed(api), 3.0)
        api.run_command(commands.disarm())
        captured = bytes(ARM.pack(signer(9)))  # signed but never delivered: an attacker kept it
        assert api.wait_until(lambda: not armed(api), 3.0)
    saved = read_key_file(key_file)[1]
    assert saved > timestamp_of(captured) > timestamp_of(delivered)
    with start_sitl("--seed", "1", "--no-gcs", "--signing-key-file", str(key_file)) as sitl, signed(
        sitl.api_link(timesync=False)
    ) as api:
        api.wait_for_vehicle(10.0)
        inject(sitl.api_port, delivered, captured)
        assert stays(api, lambda: not armed(api), 1.5)
        api.run_command(commands.arm())  # a fresh signed command works
        assert api.wait_until(lambda: armed(api), 3.0)


def test_sign_setup_then_unsigned_commands_are_refused_and_a_signed_flight_completes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    vehicle_key, companion_key = tmp_path / "vehicle.secret", tmp_path / "companion.key"
    mission = tmp_path / "short.toml"
    mission.write_text(SHORT)
    extra = ["--signing-key-file", str(vehicle_key)]
    with start_companion_sitl(lockstep=True, params={"SIM_SEED": 1}, extra_args=extra) as sitl:
        assert main(["sign-setup", "--connect", sitl.companion_url, "--generate", str(companion_key)]) == EXIT_OK
        out = capsys.readouterr().out
        assert "verified" in out and "signed with the new key" in out
        assert read_key_file(vehicle_key)[0] == read_key_file(companion_key)[0]
        with VehicleLink.connect(sitl.companion_url, timesync=False) as unsigned:
            unsigned.wait_for_vehicle(10.0)  # HEARTBEAT is on the unsigned allowlist
            with pytest.raises(CommandTimeout):
                unsigned.run_command(commands.arm(), ack_timeout_s=0.5, retries=0, timeout_s=2.0)
        argv = ["fly", "--mission", str(mission), "--connect", sitl.companion_url, "--lockstep",
                "--signing-key-file", str(companion_key), "--vehicle-timeout", "20"]  # fmt: skip
        assert main(argv) == EXIT_OK, capsys.readouterr()


def test_a_signing_companion_names_a_vehicle_that_does_not_sign(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mission = tmp_path / "short.toml"
    mission.write_text(SHORT)
    with start_companion_sitl(lockstep=True, params={"SIM_SEED": 1}) as sitl:
        argv = ["fly", "--mission", str(mission), "--connect", sitl.companion_url, "--lockstep",
                "--signing-key", KEY.hex(), "--vehicle-timeout", "20"]  # fmt: skip
        assert main(argv) == EXIT_LINK
    assert "does not sign its messages" in capsys.readouterr().err


SCRIPT = """
def main(drone):
    drone.wait_until_ready()
    drone.set_param("MIS_TAKEOFF_ALT", 1.5)
    print("param set")
"""


def test_the_script_api_signs_and_an_unsigned_script_cannot_set_params(
    key_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    script = tmp_path / "mission.py"
    script.write_text(SCRIPT)
    extra = ["--signing-key-file", str(key_file)]
    with start_companion_sitl(lockstep=False, params={"SIM_SEED": 1}, extra_args=extra) as sitl:
        assert run_script(script, sitl.companion_url, signing=SigningState(KEY)) == EXIT_OK
        assert "param set" in capsys.readouterr().out
        assert run_script(script, sitl.companion_url) == EXIT_ABORTED  # PARAM_SET dropped: no echo
        assert "setting MIS_TAKEOFF_ALT" in capsys.readouterr().err


def test_sign_setup_changes_a_key_only_with_the_current_one_and_a_zero_key_clears_it(
    key_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    old, new, zero = tmp_path / "old.key", tmp_path / "new.key", tmp_path / "zero.key"
    old.write_bytes(KEY)
    new.write_text(bytes(range(100, 132)).hex())
    zero.write_bytes(bytes(32))
    extra = ["--signing-key-file", str(key_file)]
    with start_companion_sitl(lockstep=False, params={"SIM_SEED": 1}, extra_args=extra) as sitl:
        url = sitl.companion_url
        assert main(["sign-setup", "--connect", url, "--key-file", str(new)]) == EXIT_ABORTED  # not signed
        assert "did not take the signing key" in capsys.readouterr().err
        assert read_key_file(key_file)[0] == KEY
        assert main(["sign-setup", "--connect", url, "--key-file", str(new), "--current-key-file", str(old)]) == 0
        assert "verified" in capsys.readouterr().out and read_key_file(key_file)[0] == bytes(range(100, 132))
        assert main(["sign-setup", "--connect", url, "--key-file", str(zero), "--current-key-file", str(new)]) == 0
        assert "signing disabled" in capsys.readouterr().out and read_key_file(key_file)[0] == bytes(32)
