"""A lossy, duplicating, reordering UDP proxy between a companion and the vehicle, and a flight through it.

The proxy is a separate process with two loopback sockets: the vehicle-facing one is bound on the
port the vehicle sends its API traffic to, and forwards to the companion's ``udpin`` port; the
companion-facing one forwards the companion's datagrams to the vehicle's API port. Each
datagram, independently per direction, is dropped with probability ``loss``, held back and sent
after the next datagram of its direction (or after 50 ms) with probability ``reorder``, and sent
twice with probability ``dup``, from a seeded RNG. This is the netem-style impairment used to
check that a MAVLink stack tolerates an unreliable radio: MAVLink itself has no retransmission
except the command protocol's (COMMAND_LONG resend with ``confirmation`` + 1).

:func:`proxy_flight` flies a short mission with the project's own companion
(:func:`companion.commands_fly.fly_mission`, real time: lockstep grants would be lost too) and
reports whether it completed and its tracking error.
"""

from __future__ import annotations

import multiprocessing as mp
import random
import select
import socket
import time
from typing import Any

from companion.commands_fly import fly_mission
from companion.reports.report import flight_metrics
from companion.runtime.mission_config import parse_mission
from companion.runtime.sitl_process import free_udp_port

_HOLD_S = 0.05


def _proxy(bind_port: int, vehicle_port: int, companion_port: int, probabilities: tuple[float, float, float],
           seed: int, stop: Any, ready: Any, results: Any) -> None:  # fmt: skip
    loss, dup, reorder = probabilities
    rng = random.Random(seed)
    vside = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vside.bind(("127.0.0.1", bind_port))
    cside = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    cside.bind(("127.0.0.1", 0))
    routes = {vside.fileno(): (vside, cside, ("127.0.0.1", companion_port), "to_companion"),
              cside.fileno(): (cside, vside, ("127.0.0.1", vehicle_port), "to_vehicle")}  # fmt: skip
    counts = {d: {"in": 0, "dropped": 0, "duplicated": 0, "reordered": 0, "out": 0}
              for d in ("to_companion", "to_vehicle")}  # fmt: skip
    held: dict[str, tuple[float, bytes, socket.socket, tuple[str, int]]] = {}
    ready.set()

    def out(sock: socket.socket, data: bytes, addr: tuple[str, int], direction: str) -> None:
        try:
            sock.sendto(data, addr)
            counts[direction]["out"] += 1
        except OSError:
            pass  # nobody listening yet: like a radio with no receiver

    try:
        while not stop.is_set():
            ready, _, _ = select.select(list(routes), [], [], 0.01)
            now = time.monotonic()
            for fd in ready:
                src, dst, addr, direction = routes[fd]
                try:
                    data = src.recvfrom(65535)[0]
                except OSError:
                    continue
                c = counts[direction]
                c["in"] += 1
                if rng.random() < loss:
                    c["dropped"] += 1
                    continue
                if direction not in held and rng.random() < reorder:
                    c["reordered"] += 1
                    held[direction] = (now, data, dst, addr)
                    continue
                out(dst, data, addr, direction)
                if rng.random() < dup:
                    c["duplicated"] += 1
                    out(dst, data, addr, direction)
                if direction in held:
                    _, old, sock, old_addr = held.pop(direction)
                    out(sock, old, old_addr, direction)
            for direction, (t, data, sock, addr) in list(held.items()):
                if now - t > _HOLD_S:
                    del held[direction]
                    out(sock, data, addr, direction)
    finally:
        vside.close()
        cside.close()
        results.put(counts)


class LossyProxy:
    """Run the proxy process; :meth:`stop` returns its per-direction counts."""

    def __init__(self, bind_port: int, vehicle_port: int, companion_port: int, *, loss: float, dup: float,
                 reorder: float, seed: int) -> None:  # fmt: skip
        for name, p in (("loss", loss), ("dup", dup), ("reorder", reorder)):
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"proxy {name} probability must be in [0, 1], got {p}")
        ctx = mp.get_context("spawn")
        self._stop = ctx.Event()
        self._ready = ctx.Event()
        self._results: Any = ctx.Queue()
        self._proc = ctx.Process(target=_proxy, args=(bind_port, vehicle_port, companion_port, (loss, dup, reorder),
                                                      seed, self._stop, self._ready, self._results),
                                 daemon=True)  # fmt: skip
        self._proc.start()

    def wait_ready(self, timeout_s: float) -> bool:
        """True once the proxy has bound its sockets (bounded wait).

        A spawned process imports the bench's modules first: on a loaded 2-core machine that took
        longer than the companion's 15 s HEARTBEAT wait, and the flight failed before the proxy
        forwarded anything ("heard no heartbeat at all"), which measured the bench, not the link.
        """
        return bool(self._ready.wait(timeout_s))

    def stop(self, timeout_s: float = 10.0) -> dict[str, Any]:
        """Stop the proxy; its counts per direction ({} if it died)."""
        self._stop.set()
        try:
            counts: dict[str, Any] = self._results.get(timeout=timeout_s)
        except Exception:  # queue.Empty: the proxy died; reported as no counts
            counts = {}
        self._proc.join(timeout_s)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(timeout_s)
        return counts


def short_mission(duration_s: float) -> Any:
    """PX4 takeoff to 1.5 m, a figure-eight with the MPC for duration_s, land."""
    return parse_mission(
        {
            "mission": {"name": "reliability_proxy", "takeoff": "px4", "takeoff_altitude_m": 1.5, "hold_s": 0.5,
                        "land": True},
            "segment": [{"controller": "mpc", "duration_s": duration_s, "trajectory": {"name": "figure_eight"}}],
        },
        "<reliability bench>",
    )  # fmt: skip


def proxy_flight(
    vehicle_api_port: int, vehicle_sends_to_port: int, *, loss: float, dup: float, reorder: float, seed: int,
    duration_s: float,
) -> dict[str, Any]:
    """Fly the short mission through a proxy bound on ``vehicle_sends_to_port``; result, error, counts."""
    companion_port = free_udp_port()
    proxy = LossyProxy(vehicle_sends_to_port, vehicle_api_port, companion_port, loss=loss, dup=dup, reorder=reorder,
                       seed=seed)  # fmt: skip
    out: dict[str, Any] = {"loss": loss, "dup": dup, "reorder": reorder, "proxy_ready": proxy.wait_ready(60.0)}
    t0 = time.monotonic()
    try:
        flight, stats = fly_mission(f"udpin://127.0.0.1:{companion_port}", short_mission(duration_s), lockstep=False,
                                    progress=False, busy_poll=False)  # fmt: skip
        m = flight_metrics(flight, stats)
        out.update({"completed": m["result"] == "ok", "result": m["result"], "error": m["error"],
                    "rmse_m": m["rmse_m"], "max_error_m": m["max_error_m"], "deadline_misses": m["deadline_misses"],
                    "fallbacks": m.get("fallbacks")})  # fmt: skip
    except Exception as exc:  # a flight that cannot even start is a figure of this bench, not a crash of it
        out.update({"completed": False, "result": "exception", "error": f"{type(exc).__name__}: {exc}"})
    finally:
        out["proxy"] = proxy.stop()
    out["t0"], out["t1"] = t0, time.monotonic()
    return out


__all__ = ["LossyProxy", "proxy_flight", "short_mission"]
