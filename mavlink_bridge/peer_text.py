"""Text that came from a MAVLink peer, made safe to log or print.

STATUSTEXT ``text`` (char[50]) and PARAM_VALUE ``param_id`` (char[16]) are whatever bytes the sender put
there. Copied raw into a log or onto the terminal, an ESC sequence can clear the screen, move the cursor,
recolour or hide lines, or forge a log line with CR/LF (CWE-117 log injection; issue 12 hole 7). The
MAVLink spec makes both fields NUL-padded and not necessarily NUL-terminated, so trailing NULs are padding.
"""

from __future__ import annotations

MAX_PEER_TEXT = 400  # characters kept: 8 STATUSTEXT chunks of 50


def printable(text: object, *, max_len: int = MAX_PEER_TEXT) -> str:
    r"""``text`` with NUL padding removed and every non-printable character shown as an escape.

    Control characters (C0, DEL, C1: ESC, CR, LF, BEL, ...), format characters (e.g. the bidi override
    U+202E) and line/paragraph separators become ``\xNN`` / ``\uNNNN``; ordinary text, including
    non-ASCII letters, is unchanged. The result is at most ``max_len`` characters plus "...".
    """
    raw = text.decode("utf-8", "replace") if isinstance(text, (bytes, bytearray)) else str(text)
    raw = raw.rstrip("\x00")
    out: list[str] = []
    for ch in raw[:max_len]:
        if ch.isprintable():
            out.append(ch)
        elif ord(ch) <= 0xFF:
            out.append(f"\\x{ord(ch):02x}")
        else:
            out.append(f"\\u{ord(ch):04x}" if ord(ch) <= 0xFFFF else f"\\U{ord(ch):08x}")
    return "".join(out) + ("..." if len(raw) > max_len else "")


__all__ = ["MAX_PEER_TEXT", "printable"]
