"""Fixed categories for what a link drops, so counters stay bounded whatever arrives.

pymavlink's error texts carry the message id and both CRCs ("invalid MAVLink CRC in msgID 77
0x1a2b should be 0x3c4d"), so a dict keyed by them grows by one entry per distinct bad frame
(issue 12: +122 B each). Every counter here is keyed by a member of a closed :class:`enum.Enum`
instead; the raw text is kept only in a short ring (``LinkStats.recent_bad``) for debugging.
The categories follow the MAVLink 2 frame layout and its checks (mavlink.io "Serialization":
magic, length, incompat flags, CRC with CRC_EXTRA, signature) in the order a parser applies them.
"""

from __future__ import annotations

from enum import StrEnum


class RxReason(StrEnum):
    """Why received bytes were dropped (one frame or one datagram each)."""

    BAD_PREFIX = "Bad prefix"  # bytes that do not start with the v1/v2 magic (0xFE/0xFD)
    TRUNCATED = "truncated frame"  # a datagram ended inside a frame (UDP holds whole frames)
    BAD_HEADER = "bad header"  # header cannot be unpacked, or unknown incompat flags
    BAD_LENGTH = "bad length"  # payload length does not match the frame
    BAD_CRC = "bad CRC"  # CRC (with CRC_EXTRA) mismatch: corruption or another dialect
    BAD_SIGNATURE = "Invalid signature"  # unsigned where signing is required, wrong key, replay
    BAD_PAYLOAD = "bad payload"  # the payload does not unpack into the message's fields
    UNKNOWN_ID = "unknown message id"  # id outside the dialect: its CRC cannot be checked
    PARSER_ERROR = "parser exception"  # the parser raised (never expected; counted, not raised)
    OTHER = "other"  # a pymavlink text this table does not know yet


class TxReason(StrEnum):
    """Why a send failed."""

    OS_ERROR = "tx os error"  # the transport refused (ENOBUFS, EMSGSIZE, unreachable, closed)
    ENCODE_ERROR = "tx encode error"  # a field out of range for its wire type


# Leading text of pymavlink's BAD_DATA reasons (pymavlink/generator/mavgen_python.py, decode()).
_PREFIXES: tuple[tuple[str, RxReason], ...] = (
    ("Bad prefix", RxReason.BAD_PREFIX),
    ("invalid MAVLink prefix", RxReason.BAD_PREFIX),
    ("invalid MAVLink CRC", RxReason.BAD_CRC),
    ("Unable to unpack MAVLink CRC", RxReason.BAD_CRC),
    ("Invalid signature", RxReason.BAD_SIGNATURE),
    ("invalid MAVLink message length", RxReason.BAD_LENGTH),
    ("invalid incompat_flags", RxReason.BAD_HEADER),
    ("Unable to unpack MAVLink header", RxReason.BAD_HEADER),
    ("Bad message of type", RxReason.BAD_PAYLOAD),
    ("Unable to unpack MAVLink payload", RxReason.BAD_PAYLOAD),
    ("Unable to instantiate MAVLink message", RxReason.BAD_PAYLOAD),
)


def classify_bad_data(reason: str) -> RxReason:
    """The category of one pymavlink BAD_DATA reason text."""
    for prefix, category in _PREFIXES:
        if reason.startswith(prefix):
            return category
    return RxReason.OTHER


def tx_reason(exc: BaseException) -> TxReason:
    """The category of an exception raised while packing or sending."""
    return TxReason.OS_ERROR if isinstance(exc, OSError) else TxReason.ENCODE_ERROR


__all__ = ["RxReason", "TxReason", "classify_bad_data", "tx_reason"]
