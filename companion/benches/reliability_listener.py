"""The bench's observer: a separate process that watches the vehicle's telemetry on its links.

It binds where the vehicle sends (the API and/or GCS remote port) and sends a HEARTBEAT first,
so PX4-style first-sender peer selection (``mavlink_main.cpp``) keeps the vehicle talking to it
and not to the attacking sockets. Per wall-clock second it records ATTITUDE count and the range
of ``time_boot_ms`` (the vehicle's simulated clock: real-time factor = its advance per wall
second), every HEARTBEAT mode/arming transition (MAVLink HEARTBEAT ``base_mode`` bit 7 =
MAV_MODE_FLAG_SAFETY_ARMED, PX4 ``custom_mode``), and STATUSTEXT counts per category (the text
with numbers replaced by ``#``, control bytes stripped). Being its own process keeps its
timestamps free of the attackers' GIL.

Clocks: ``time.monotonic()`` is CLOCK_MONOTONIC, shared by every process on the machine, so the
orchestrator's phase marks and these bins line up.
"""

from __future__ import annotations

import multiprocessing as mp
import re
import time
from dataclasses import dataclass
from typing import Any

from mavlink_bridge.link import PeerPolicy, UdpLink, wait_any
from mavlink_bridge.mavlink import mavlink2

_ARMED = 128
_STATUSTEXT_LEN = 50
_MAX_CHUNKS = 16
_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*(?:e[-+]?\d+)?|nan|inf)", re.IGNORECASE)
_CONTROL = re.compile(r"[\x00-\x1f\x7f]")


def statustext_category(text: str) -> str:
    """What a STATUSTEXT is about: numbers -> '#', control bytes dropped, first 48 characters."""
    return _NUMBER.sub("#", _CONTROL.sub("", text)).strip()[:48]


@dataclass(frozen=True)
class ListenPort:
    """One link to watch: a name, the local port to bind, the vehicle's port to greet."""

    name: str
    bind_port: int
    vehicle_port: int


def _new_stats() -> dict[str, Any]:
    return {"attitude": {}, "heartbeats": 0, "transitions": [], "state": None, "statustext": {}, "samples": {},
            "messages": 0}  # fmt: skip


def _on_message(stats: dict[str, Any], msg: Any, now: float) -> None:
    stats["messages"] += 1
    kind = msg.get_type()
    second = int(now)
    if kind == "ATTITUDE":
        b = stats["attitude"].setdefault(second, [0, int(msg.time_boot_ms), int(msg.time_boot_ms)])
        b[0] += 1
        b[1] = min(b[1], int(msg.time_boot_ms))
        b[2] = max(b[2], int(msg.time_boot_ms))
    elif kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
        stats["heartbeats"] += 1
        state = [bool(int(msg.base_mode) & _ARMED), int(msg.custom_mode)]
        if stats["state"] is not None and state != stats["state"]:
            stats["transitions"].append({"t": now, "from": stats["state"], "to": state})
        stats["state"] = state
    elif kind == "STATUSTEXT":
        raw = _reassemble(stats, msg)
        if raw is None:
            return
        category = statustext_category(raw)
        per_second = stats["statustext"].setdefault(category, {})
        per_second[second] = per_second.get(second, 0) + 1
        stats["samples"].setdefault(category, _CONTROL.sub("?", raw)[:80])


def _reassemble(stats: dict[str, Any], msg: Any) -> str | None:
    """A whole STATUSTEXT, or None while chunks are missing.

    MAVLink 2 long texts come in chunks with one non-zero ``id`` and ``chunk_seq`` 0, 1, ...; a
    chunk shorter than 50 bytes (NUL-terminated) ends the text.
    """
    raw = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode("utf-8", "replace")
    text_id = int(getattr(msg, "id", 0) or 0)
    if text_id == 0:
        return raw
    parts = stats.setdefault("_chunks", {})
    if int(getattr(msg, "chunk_seq", 0) or 0) == 0:
        parts[text_id] = []
    chunks = parts.setdefault(text_id, [])
    chunks.append(raw)
    if len(raw) < _STATUSTEXT_LEN or len(chunks) >= _MAX_CHUNKS:
        del parts[text_id]
        return "".join(chunks)
    return None


def _listen(ports: list[ListenPort], key_hex: str | None, stop: Any, ready: Any, results: Any) -> None:
    links: list[UdpLink] = []
    for p in ports:
        link = UdpLink(system_id=255, component_id=190, bind=("127.0.0.1", p.bind_port),
                       remote=("127.0.0.1", p.vehicle_port), peer_policy=PeerPolicy.FIXED)  # fmt: skip
        if key_hex:
            link.enable_signing(bytes.fromhex(key_hex), link_id=len(links) + 10,
                                allow_unsigned=lambda _msg_id: True)  # fmt: skip
        links.append(link)
    stats = {p.name: _new_stats() for p in ports}
    heartbeat = mavlink2.MAVLink_heartbeat_message(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
    next_heartbeat = 0.0
    try:
        while not stop.is_set():
            now = time.monotonic()
            if now >= next_heartbeat:
                for link in links:
                    link.send(heartbeat)
                next_heartbeat = now + 1.0
            wait_any(links, 0.05)
            for p, link in zip(ports, links, strict=True):
                msgs = link.recv_all()
                now = time.monotonic()
                for msg in msgs:
                    _on_message(stats[p.name], msg, now)
            if not ready.is_set() and all(s["heartbeats"] > 0 for s in stats.values()):
                ready.set()
    finally:
        for link in links:
            link.close()
        for st in stats.values():
            st.pop("_chunks", None)
        results.put(stats)


class Listener:
    """Start/stop the observer process; :meth:`stop` returns its per-link statistics."""

    def __init__(self, ports: list[ListenPort], *, signing_key: bytes | None = None) -> None:
        ctx = mp.get_context("spawn")
        self._stop = ctx.Event()
        self._ready = ctx.Event()
        self._results: Any = ctx.Queue()
        self.ports = ports
        self._proc = ctx.Process(target=_listen, args=(ports, signing_key.hex() if signing_key else None, self._stop,
                                                      self._ready, self._results), daemon=True)  # fmt: skip
        self._proc.start()

    def wait_ready(self, timeout_s: float) -> bool:
        """True once a vehicle HEARTBEAT arrived on every link (bounded wait)."""
        return bool(self._ready.wait(timeout_s))

    def alive(self) -> bool:
        """The observer process is running."""
        return self._proc.is_alive()

    def stop(self, timeout_s: float = 10.0) -> dict[str, Any]:
        """Stop it and collect what it saw ({} if it died)."""
        self._stop.set()
        try:
            stats: dict[str, Any] = self._results.get(timeout=timeout_s)
        except Exception:  # queue.Empty, or a dead listener
            stats = {}
        self._proc.join(timeout_s)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(timeout_s)
        return stats


def window(stats: dict[str, Any], t0: float, t1: float) -> dict[str, Any]:
    """ATTITUDE rate and real-time factor per whole wall second in [t0, t1], transitions and texts in it."""
    seconds = list(range(int(t0) + 1, int(t1)))  # whole seconds only
    att = {int(k): v for k, v in stats.get("attitude", {}).items()}
    rates = [att[s][0] if s in att else 0 for s in seconds]
    last_tb: int | None = None
    for s in sorted(k for k in att if k <= int(t0)):
        last_tb = att[s][2]
    rtf = []
    for s in seconds:
        if s in att:
            if last_tb is not None:
                rtf.append((att[s][2] - last_tb) / 1000.0)
            last_tb = att[s][2]
        else:
            rtf.append(0.0)
    texts: dict[str, int] = {}
    per_second_max: dict[str, int] = {}
    for category, bins in stats.get("statustext", {}).items():
        inside = [n for s, n in bins.items() if t0 <= int(s) <= t1]
        if inside:
            texts[category] = sum(inside)
            per_second_max[category] = max(inside)
    transitions = [t for t in stats.get("transitions", []) if t0 <= t["t"] <= t1]
    return {
        "seconds": len(seconds),
        "attitude_hz_min": min(rates) if rates else None,
        "attitude_hz_mean": sum(rates) / len(rates) if rates else None,
        "rtf_min": min(rtf) if rtf else None,
        "rtf_mean": sum(rtf) / len(rtf) if rtf else None,
        "transitions": transitions,
        "statustext_total": sum(texts.values()),
        "statustext_max_per_s_per_category": max(per_second_max.values()) if per_second_max else 0,
        "statustext_categories": per_second_max,
    }


__all__ = ["ListenPort", "Listener", "statustext_category", "window"]
