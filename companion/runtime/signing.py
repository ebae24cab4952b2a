"""MAVLink 2 signing for the companion: key options, and ``companion sign-setup``.

``companion fly|run --signing-key HEX | --signing-key-file PATH`` signs everything the companion
sends and drops vehicle messages without a valid signature (HEARTBEAT and RADIO_STATUS excepted,
PX4's unsigned allowlist), which is what a PX4 with a key on its SD card requires (ecosystem
reliability §C.4). A key file is PX4's ``.secret`` layout (32-byte key + 8-byte timestamp), a
32-byte raw key, or 64 hex digits; the local timestamp starts at max(wall clock, the file's).

``companion sign-setup --connect URL (--key-file F | --generate F) [--current-key-file G]``
provisions the key with SETUP_SIGNING (msg 256: target, key, initial timestamp; mavlink.io
message_signing; an all-zero key clears it) and then verifies it took effect: a *signed* PARAM_REQUEST_READ must be
answered by a PARAM_VALUE correctly signed with the new key. A vehicle that already has a key
only takes a SETUP_SIGNING signed with it (``--current-key-file``), and none while armed. The key
travels in clear text: provision over a link you trust (USB, a cable), as PX4 and MAVProxy advise.

Exit codes: 0 provisioned and verified; 1 refused or not verified (the vehicle's STATUSTEXT is
quoted); 2 bad key input (wrong length, not hex, missing file, existing --generate target);
3 no vehicle on the URL.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from mavlink_bridge.errors import BridgeError, LinkError
from mavlink_bridge.mavlink import mavlink2
from mavlink_bridge.signing import (
    UNSIGNED_ALLOWLIST,
    LinkSigning,
    SigningKeyError,
    SigningState,
    generate_key,
    parse_key_hex,
    read_key_file,
    wall_clock_timestamp,
    write_key_file,
)
from mavlink_bridge.vehicle_link import VehicleLink

EXIT_OK, EXIT_FAILED, EXIT_CONFIG, EXIT_LINK = 0, 1, 2, 3
_ATTEMPTS = 3


def add_signing_arguments(parser: argparse.ArgumentParser) -> None:
    """``--signing-key HEX`` / ``--signing-key-file PATH`` (one of them)."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--signing-key", default=None, metavar="HEX", help="MAVLink 2 signing key, 64 hex digits")
    group.add_argument(
        "--signing-key-file", type=Path, default=None, metavar="PATH",
        help="MAVLink 2 signing key file (PX4 .secret: key + timestamp; or 32 raw bytes; or 64 hex digits)",
    )  # fmt: skip


def signing_from_args(args: argparse.Namespace) -> SigningState | None:
    """The signing state the options ask for (None: unsigned); SigningKeyError on bad input."""
    if getattr(args, "signing_key", None) is not None:
        return SigningState(_nonzero(parse_key_hex(args.signing_key, "--signing-key"), "--signing-key"))
    if getattr(args, "signing_key_file", None) is not None:
        key, timestamp = read_key_file(args.signing_key_file)
        return SigningState(_nonzero(key, f"signing key file {args.signing_key_file}"), initial_timestamp=timestamp)
    return None


def _nonzero(key: bytes, what: str) -> bytes:
    if not any(key):
        raise SigningKeyError(f"{what} is all zero, which means signing off: give the vehicle's key")
    return key


def signed_frames_received(vehicle: VehicleLink) -> int:
    """Frames on this link whose signature verified (0 if the link does not sign)."""
    signing = getattr(getattr(vehicle.link, "codec", None), "signing", None)
    return int(signing.goodsig_count) if isinstance(signing, LinkSigning) else 0


def require_signed_vehicle(vehicle: VehicleLink) -> None:
    """After wait_for_vehicle on a signing link: raise LinkError if the vehicle does not sign.

    Its unsigned HEARTBEAT passes the allowlist, but all its telemetry would be dropped.
    """
    if getattr(vehicle.link, "signing", None) is not None and signed_frames_received(vehicle) == 0:
        raise LinkError(
            f"the vehicle on {vehicle.url} does not sign its messages with this key (unsigned or another key): "
            "provision it with `companion sign-setup`, or fly without --signing-key"
        )


# companion sign-setup ----------------------------------------------------------------------------
def add_sign_setup_parser(sub: Any) -> None:
    """Register ``companion sign-setup``."""
    p = sub.add_parser("sign-setup", help="provision a MAVLink 2 signing key on the vehicle (SETUP_SIGNING)")
    p.add_argument("--connect", default="udpin://0.0.0.0:14540", help="MAVSDK-style URL")
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--key-file", type=Path, default=None, help="the key to provision (as --signing-key-file)")
    source.add_argument("--generate", type=Path, default=None, metavar="FILE",
                        help="generate a random key, write it to FILE (mode 0600) and provision it")
    p.add_argument("--current-key-file", type=Path, default=None,
                   help="the vehicle's present key: a vehicle with a key only takes a signed SETUP_SIGNING")
    p.add_argument("--vehicle-timeout", type=float, default=15.0, help="seconds to wait for the vehicle")


def _new_key(args: argparse.Namespace) -> bytes:
    if args.key_file is not None:
        return read_key_file(args.key_file)[0]
    target: Path = args.generate
    if target.exists():
        raise SigningKeyError(f"--generate {target}: the file exists; use --key-file to provision it")
    if not target.parent.is_dir():
        raise SigningKeyError(f"--generate {target}: directory {target.parent} does not exist")
    key = generate_key()
    try:
        write_key_file(target, key, wall_clock_timestamp())
    except OSError as exc:
        raise SigningKeyError(f"--generate {target}: cannot write it: {exc.strerror or exc}") from None
    print(f"companion: generated a signing key in {target} (mode 0600)")
    return key


def sign_setup_command(args: argparse.Namespace) -> int:
    """The subcommand; see the module docstring for the exit codes."""
    try:
        current = read_key_file(args.current_key_file) if args.current_key_file is not None else None
        key = _new_key(args)
    except SigningKeyError as exc:
        print(f"companion: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    current_state = SigningState(current[0], initial_timestamp=current[1]) if current else None
    try:
        # No TIMESYNC answers: a lockstep vehicle would take them as grants from us.
        with VehicleLink.connect(args.connect, signing=current_state, timesync=False) as vehicle:
            vehicle.wait_for_vehicle(args.vehicle_timeout)
            print(provision(vehicle, key))
    except LinkError as exc:
        print(f"companion: {exc}", file=sys.stderr)
        return EXIT_LINK
    except BridgeError as exc:
        print(f"companion: {exc}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def provision(vehicle: VehicleLink, key: bytes, *, answer_timeout_s: float = 2.0) -> str:
    """Send SETUP_SIGNING with `key`, switch the link to it and verify; returns what was verified.

    Raises BridgeError (with the vehicle's STATUSTEXT, if it sent one) when the vehicle did not
    take the key after a few attempts.
    """
    previous: SigningState | None = getattr(vehicle.link, "signing", None)
    new_state = SigningState(key)
    target = vehicle.vehicle
    texts_before = len(vehicle.telemetry.status_texts)
    for _attempt in range(_ATTEMPTS):
        _attach(vehicle, previous)
        vehicle.link.send(
            mavlink2.MAVLink_setup_signing_message(
                target.system_id, target.component_id, list(key), new_state.timestamp
            )
        )
        vehicle.link.flush()
        # A refusal comes back under the old state (unsigned, or the old key): listen there first.
        vehicle.wait_until(lambda: _setup_texts(vehicle, texts_before) != [], answer_timeout_s / 4)
        refused = [t for t in _setup_texts(vehicle, texts_before) if "refused" in t]
        if refused:
            raise BridgeError(f"the vehicle on {vehicle.url} refused the signing key: {refused[-1]!r}")
        _attach(vehicle, new_state)
        try:
            value = vehicle.run_get_param("MAV_SYS_ID", timeout_s=answer_timeout_s)
        except BridgeError:
            continue
        if not new_state.enabled:
            return (
                f"companion: signing disabled on vehicle {target.system_id} via {vehicle.url} (all-zero key); "
                f"verified: an unsigned PARAM_REQUEST_READ was answered (MAV_SYS_ID = {int(value)})"
            )
        return (
            f"companion: signing key provisioned on vehicle {target.system_id} via {vehicle.url}; verified: "
            f"a signed PARAM_REQUEST_READ was answered with a PARAM_VALUE signed with the new key (MAV_SYS_ID = "
            f"{int(value)})"
        )
    _attach(vehicle, previous)
    raise BridgeError(
        f"the vehicle on {vehicle.url} did not take the signing key: no answer signed with it after {_ATTEMPTS} "
        "SETUP_SIGNING (if the vehicle already has a key, give it with --current-key-file)"
    )


def _setup_texts(vehicle: VehicleLink, since: int) -> list[str]:
    """The vehicle's STATUSTEXTs about signing since the `since`-th one."""
    texts = list(vehicle.telemetry.status_texts)[since:]
    return [t.text for t in texts if "SETUP_SIGNING" in t.text or "Signing" in t.text]


def _attach(vehicle: VehicleLink, state: SigningState | None) -> None:
    if state is None:
        state = SigningState(None)  # unsigned: nothing signed, nothing checked
    vehicle.link.attach_signing(state, allow_unsigned=lambda msg_id: msg_id in UNSIGNED_ALLOWLIST)


__all__ = [
    "add_sign_setup_parser",
    "add_signing_arguments",
    "provision",
    "require_signed_vehicle",
    "sign_setup_command",
    "signed_frames_received",
    "signing_from_args",
]
