"""MAVLink 2 signing on the vehicle: one signing state for all links, and SETUP_SIGNING as PX4 does it.

PX4 (docs.px4.io/main/en/mavlink/message_signing; ecosystem_reliability.md §C.4): with no key on
the SD card (``/mavlink/.secret``, 32-byte key + 8-byte timestamp, mode 0600) signing is off and
a SETUP_SIGNING (msg 256) provisions one; with a key, signing is enforced on **every** link
(USB too), only a correctly *signed* SETUP_SIGNING may change the key or clear it (all-zero key =
signing off), and SETUP_SIGNING is refused while armed. An unsigned allowlist passes (PX4:
HEARTBEAT, RADIO_STATUS, ADSB_VEHICLE, COLLISION; here HEARTBEAT and RADIO_STATUS).

Here the key file is ``plant-sitl --signing-key-file PATH`` (it may not exist yet: then the
vehicle starts unsigned and waits to be provisioned), or an in-memory ``--signing-key HEX``.
Without either, SETUP_SIGNING is refused: a test vehicle does not pick up a key from a fuzzer.
All links share one :class:`~mavlink_bridge.signing.SigningState`, so a signed frame seen on one
link is a replay on the other, and the timestamp is saved in the key file (every 10 s, on a key
change and on close) so it moves forward across restarts.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from mavlink_bridge.codec import targets_us
from mavlink_bridge.link import Link
from mavlink_bridge.mavlink import mavlink2
from mavlink_bridge.signing import KEY_BYTES, UNSIGNED_ALLOWLIST, SigningKeyError, SigningState
from mavlink_bridge.types import Address

log = logging.getLogger(__name__)
M = mavlink2

UNSIGNED_OK = UNSIGNED_ALLOWLIST
_MAX_TIMESTAMP = (1 << 48) - 1  # the signature trailer holds 48 bits


def signing_state(key: bytes | None, key_file: Path | None) -> SigningState | None:
    """The vehicle's signing state from its configuration (None: signing not configured)."""
    if key is not None and key_file is not None:
        raise SigningKeyError("give a signing key or a signing key file, not both")
    if key_file is not None:
        return SigningState.from_key_file(key_file, missing_ok=True)
    if key is not None:
        return SigningState(key)
    return None


class SigningSetup:
    """Signing on every link of the vehicle, and its SETUP_SIGNING handler.

    Args:
        state: Shared signing state (None: signing not configured, SETUP_SIGNING refused).
        links: The vehicle's links; link i signs with link id i (PX4: the MAVLink instance).
        own: The vehicle's address (SETUP_SIGNING must target it).
        announce: STATUSTEXT on every link, ``announce(severity, text)``.
        armed: Whether the vehicle is armed now.
        clock: Vehicle time in seconds (STATUSTEXT rate limit, 1/s per kind of refusal).
    """

    def __init__(
        self,
        state: SigningState | None,
        links: Sequence[Link],
        own: Address,
        announce: Callable[[int, str], None],
        armed: Callable[[], bool],
        clock: Callable[[], float],
    ) -> None:
        self.state = state
        self.own = own
        self._announce = announce
        self._armed = armed
        self._clock = clock
        self._last_text: dict[str, float] = {}
        self.changes = 0
        self.refusals: dict[str, int] = {}
        if state is not None:
            for link_id, link in enumerate(links):
                link.attach_signing(state, link_id=link_id, allow_unsigned=lambda msg_id: msg_id in UNSIGNED_OK)

    def handle(self, msg: Any) -> None:
        """Act on one SETUP_SIGNING (the link already dropped it if it was not correctly signed)."""
        if not targets_us(msg, self.own):
            return
        state = self.state
        if state is None:
            self._refuse("not configured", "signing is not configured (plant-sitl --signing-key-file)")
            return
        if state.enabled and not msg.get_signed():
            self._refuse("unsigned", "a key is set: only a signed SETUP_SIGNING may change it")
            return
        if self._armed():
            self._refuse("armed", "vehicle is armed")
            return
        key = bytes(int(b) & 0xFF for b in msg.secret_key)
        timestamp = int(msg.initial_timestamp)
        if len(key) != KEY_BYTES or not 0 <= timestamp <= _MAX_TIMESTAMP:
            self._refuse("bad fields", "key must be 32 bytes and the timestamp 48 bits")
            return
        was_enabled = state.enabled
        saved = state.set_key(key, timestamp)
        self.changes += 1
        if not state.enabled:
            text = "Signing disabled"
        elif was_enabled:
            text = "Signing key changed"
        else:
            text = "Signing key set: signing enforced on all links"
        if state.key_file is not None and not saved:
            text += f" (not saved to {state.key_file.name})"
        log.warning("%s (SETUP_SIGNING from %d/%d)", text, msg.get_srcSystem(), msg.get_srcComponent())
        self._announce(M.MAV_SEVERITY_NOTICE, text)

    def _refuse(self, kind: str, why: str) -> None:
        self.refusals[kind] = self.refusals.get(kind, 0) + 1
        now = self._clock()
        if now - self._last_text.get(kind, -math.inf) >= 1.0:
            self._last_text[kind] = now
            self._announce(M.MAV_SEVERITY_WARNING, f"SETUP_SIGNING refused: {why}")

    def close(self) -> None:
        """Save the local timestamp (so it moves forward across a restart)."""
        if self.state is not None:
            self.state.save()


__all__ = ["UNSIGNED_OK", "SigningSetup", "signing_state"]
