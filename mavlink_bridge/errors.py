"""Exceptions raised by the MAVLink layer at set-up time.

Tree::

    BridgeError
    ├── UrlError          malformed connection URL (names the URL and what is wrong)
    ├── LinkError         a link could not be opened or died (device missing, port in use)
    │   └── LinkLost      the peer went silent for longer than its liveness timeout
    ├── CommandError      a command was refused (CommandRejected) or never ACKed (CommandTimeout)
    │   ├── CommandRejected
    │   └── CommandTimeout
    └── ParameterError    a parameter is unknown, of the wrong type, or was not echoed

In-flight code never lets these escape a control tick; they are for set-up and scripts.
"""

from __future__ import annotations


class BridgeError(Exception):
    """Base class of every error raised by mavlink_bridge."""


class UrlError(BridgeError, ValueError):
    """A connection URL is malformed or names an unsupported scheme."""


class LinkError(BridgeError, OSError):
    """A link could not be opened, or failed."""


class LinkLost(LinkError):
    """The peer has been silent for longer than its liveness timeout."""


class CommandError(BridgeError):
    """A MAVLink command did not succeed."""


class CommandRejected(CommandError):
    """The vehicle answered a command with a MAV_RESULT other than ACCEPTED."""

    def __init__(self, command: int, result: int, text: str = "") -> None:
        self.command = command
        self.result = result
        super().__init__(f"command {command} rejected with MAV_RESULT {result}{': ' + text if text else ''}")


class CommandTimeout(CommandError):
    """A MAVLink command got no COMMAND_ACK after all retransmissions."""


class ParameterError(BridgeError):
    """A parameter could not be read or set."""


__all__ = [
    "BridgeError",
    "CommandError",
    "CommandRejected",
    "CommandTimeout",
    "LinkError",
    "LinkLost",
    "ParameterError",
    "UrlError",
]
