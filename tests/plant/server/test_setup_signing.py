"""SETUP_SIGNING on the SitlVehicle as PX4 handles it (plant_sitl/server/signing_setup.py), in simulated time.

No key (key file configured but absent): a SETUP_SIGNING provisions one, saved in the key file
(mode 0600) and enforced on both links. With a key: an unsigned SETUP_SIGNING is dropped, a
correctly signed one changes the key, an all-zero key disables signing; refused while armed;
a STATUSTEXT on every change or refusal. Without a configured key file, SETUP_SIGNING is refused.
"""

from __future__ import annotations

import stat
from pathlib import Path
from typing import Any

from conftest import SimRig

from mavlink_bridge.mavlink import mavlink2 as M
from mavlink_bridge.signing import SigningState, read_key_file

KEY = bytes(range(1, 33))
KEY2 = bytes(range(200, 232))
ZERO = bytes(32)
ARM = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)


def setup_signing(key: bytes) -> Any:
    return M.MAVLink_setup_signing_message(1, 1, list(key), 0)


def sign_client(rig: SimRig, key: bytes | None) -> None:
    """The API client signs with `key` (None: unsigned, checks nothing)."""
    rig.api_link.attach_signing(SigningState(key), allow_unsigned=lambda i: i in (0, 109))


def send(rig: SimRig, msg: Any, duration_s: float = 0.2, *, then_key: bytes | bool | None = False) -> float:
    """Send msg, switch the client to `then_key` if given (as a provisioning client does), run."""
    start = rig.now
    rig.api_link.send(msg)
    if then_key is not False:
        sign_client(rig, then_key)  # type: ignore[arg-type]
    rig.run(duration_s)
    return start


def test_setup_signing_provisions_a_key_and_signing_is_enforced(make_rig: Any, tmp_path: Path) -> None:
    key_file = tmp_path / "secret"
    rig: SimRig = make_rig(signing_key_file=key_file)
    rig.run(0.2)
    assert not rig.vehicle.signing.state.enabled and not key_file.exists()
    start = send(rig, setup_signing(KEY))
    assert rig.vehicle.signing.state.key == KEY
    assert "Signing key set: signing enforced on all links" in rig.statustexts(start)
    assert read_key_file(key_file)[0] == KEY and stat.S_IMODE(key_file.stat().st_mode) == 0o600
    send(rig, ARM, 0.3)  # the unsigned client is now dropped
    assert not rig.vehicle.commander.armed
    sign_client(rig, KEY)
    send(rig, ARM, 0.3)
    assert rig.vehicle.commander.armed
    # The other link signs too, with the same key.
    rig.drain_gcs()
    assert rig.gcs_log and all(m.get_msgbuf()[2] & 0x01 for _, m in rig.gcs_log[-5:])


def test_only_a_signed_setup_signing_changes_or_clears_the_key(make_rig: Any, tmp_path: Path) -> None:
    key_file = tmp_path / "secret"
    rig: SimRig = make_rig(signing_key_file=key_file)
    send(rig, setup_signing(KEY))
    send(rig, setup_signing(KEY2))  # unsigned: dropped at the link
    assert rig.vehicle.signing.state.key == KEY
    sign_client(rig, KEY2)  # signed with a key the vehicle does not have: dropped too
    send(rig, setup_signing(KEY2))
    assert rig.vehicle.signing.state.key == KEY
    sign_client(rig, KEY)
    start = send(rig, setup_signing(KEY2), then_key=KEY2)
    assert rig.vehicle.signing.state.key == KEY2 and read_key_file(key_file)[0] == KEY2
    assert "Signing key changed" in rig.statustexts(start)
    start = send(rig, setup_signing(ZERO), then_key=None)
    assert not rig.vehicle.signing.state.enabled
    assert read_key_file(key_file)[0] == ZERO  # the timestamp is still kept
    assert "Signing disabled" in rig.statustexts(start)
    send(rig, ARM, 0.3)  # unsigned works again
    assert rig.vehicle.commander.armed


def test_setup_signing_is_refused_while_armed(make_rig: Any, tmp_path: Path) -> None:
    rig: SimRig = make_rig(signing_key_file=tmp_path / "secret")
    send(rig, setup_signing(KEY))
    sign_client(rig, KEY)
    send(rig, ARM, 0.3)
    assert rig.vehicle.commander.armed
    start = send(rig, setup_signing(ZERO))
    assert rig.vehicle.signing.state.key == KEY
    assert "SETUP_SIGNING refused: vehicle is armed" in rig.statustexts(start)
    for _ in range(20):  # a burst of refusals: one STATUSTEXT per second
        rig.api_link.send(setup_signing(ZERO))
    rig.run(0.5)
    assert sum("refused" in t for t in rig.statustexts(start)) == 1
    assert rig.vehicle.signing.refusals["armed"] == 21


def test_without_a_key_file_setup_signing_is_refused(rig: SimRig) -> None:
    start = send(rig, setup_signing(KEY))
    assert rig.vehicle.signing.state is None
    assert any("SETUP_SIGNING refused: signing is not configured" in t for t in rig.statustexts(start))
    send(rig, ARM, 0.3)
    assert rig.vehicle.commander.armed  # still unsigned


def test_a_setup_signing_for_another_system_is_ignored(make_rig: Any, tmp_path: Path) -> None:
    rig: SimRig = make_rig(signing_key_file=tmp_path / "secret")
    send(rig, M.MAVLink_setup_signing_message(7, 1, list(KEY), 0))
    assert not rig.vehicle.signing.state.enabled


def test_the_key_survives_a_restart(make_rig: Any, tmp_path: Path) -> None:
    key_file = tmp_path / "secret"
    first: SimRig = make_rig(signing_key_file=key_file)
    send(first, setup_signing(KEY))
    first.close()
    saved = read_key_file(key_file)[1]
    second: SimRig = make_rig(signing_key_file=key_file)
    state = second.vehicle.signing.state
    assert state.key == KEY and state.restart_floor == saved and state.timestamp >= saved
