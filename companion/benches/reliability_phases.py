"""The reliability bench's phases, each against its own fresh ``plant-sitl`` (issue 12).

* :func:`fuzz_phase` — N fuzz inputs split over the API and GCS ports, paced; optionally against a
  vehicle holding a signing key (then unsigned and badly signed frames must all be refused).
* :func:`flood_phase` — a baseline, then a flood of each port in turn with a recovery window.
* :func:`flight_phase` — a companion flight through the lossy proxy, optionally with the GCS
  port flooded meanwhile.
* :func:`soak_phase` — fuzz + flood at a moderate rate for N minutes, RSS sampled.

A fresh vehicle per phase keeps a fuzzed parameter or mission from one phase out of the next.
Every phase returns plain data (JSON-able); figures are computed by the listener's
:func:`~companion.benches.reliability_listener.window` over the phase's wall-clock interval.
No valid command is ever sent to a vehicle in the fuzz, flood and soak phases, so every mode or
arming transition seen there is unauthorised.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

from companion.benches.reliability_listener import Listener, ListenPort, window
from companion.benches.reliability_proxy import proxy_flight
from companion.benches.reliability_traffic import SENDER_NICENESS, Workers, flood_worker, fuzz_worker, run_workers
from companion.benches.reliability_vehicle import WatchedVehicle, watched_vehicle

SIGNING_KEY = bytes.fromhex("5a" * 16 + "a5" * 16)
READY_TIMEOUT_S = 20.0


@dataclass(frozen=True)
class BenchConfig:
    """Every knob of the bench (CLI defaults in companion.benches.reliability)."""

    seed: int = 12
    fuzz_inputs: int = 1_000_000
    fuzz_rate_per_s: float = 20_000.0
    signed_share: float = 0.1
    flood_rate_per_s: float = 50_000.0
    flood_seconds: float = 10.0
    flood_procs: int = 2
    flood_kind: str = "mixed"
    sender_niceness: int = SENDER_NICENESS
    observe_s: float = 3.0
    proxy_loss: float = 0.05
    proxy_dup: float = 0.05
    proxy_reorder: float = 0.05
    flight_s: float = 12.0
    flight_under_flood: bool = True
    soak_minutes: float = 0.0
    soak_fuzz_rate_per_s: float = 2_000.0
    soak_flood_rate_per_s: float = 5_000.0


def _ports(v: WatchedVehicle, which: tuple[str, ...] = ("api", "gcs")) -> list[ListenPort]:
    s = v.sitl
    assert s.gcs_port is not None and s.gcs_remote_port is not None
    table = {"api": ListenPort("api", v.api_remote_port, s.api_port), "gcs": ListenPort("gcs", s.gcs_remote_port,
                                                                                         s.gcs_port)}  # fmt: skip
    return [table[w] for w in which]


def _observe(seconds: float) -> None:
    """Watch the vehicle for a while (a measurement window, not a synchronisation)."""
    time.sleep(seconds)


def _windows(stats: dict[str, Any], t0: float, t1: float) -> dict[str, Any]:
    return {name: window(s, t0, t1) for name, s in stats.items()}


def _transitions(stats: dict[str, Any]) -> list[dict[str, Any]]:
    return [t for link in stats.values() for t in link.get("transitions", [])]


def _finish(v: WatchedVehicle, listener: Listener, ready: bool) -> tuple[dict[str, Any], dict[str, Any]]:
    stats = listener.stop()
    health = v.health()
    health["listener_ready"] = ready
    return stats, health


def fuzz_phase(cfg: BenchConfig, *, signed: bool, inputs: int) -> dict[str, Any]:
    """Fuzz both ports with ``inputs`` inputs; the keyed variant holds SIGNING_KEY."""
    key = SIGNING_KEY if signed else None
    with watched_vehicle(signing_key=key) as v:
        listener = Listener(_ports(v), signing_key=key)
        ready = listener.wait_ready(READY_TIMEOUT_S)
        s = v.sitl
        assert s.gcs_port is not None
        half = inputs // 2
        rate = cfg.fuzz_rate_per_s / 2
        key_hex = key.hex() if key else None
        seed = cfg.seed * 1000 + (500 if signed else 0)
        t_start = t0 = v.sample_now()
        nice = cfg.sender_niceness
        senders = run_workers(fuzz_worker, [(seed, s.api_port, half, rate, key_hex, nice),
                                            (seed + 1, s.gcs_port, inputs - half, rate, key_hex, nice)],
                              timeout_s=60.0 + 3.0 * inputs / max(1.0, cfg.fuzz_rate_per_s))  # fmt: skip
        if senders:
            t0, t_end = min(r["t0"] for r in senders), max(r["t1"] for r in senders)
        else:
            t_end = time.monotonic()
        _observe(cfg.observe_s)
        t1 = v.sample_now()
        rss = v.rss_between(t_start, t1)
        cpu = v.cpu_between(t0, t_end)
        stats, health = _finish(v, listener, ready)
    categories: dict[str, int] = {}
    for r in senders:
        for c, n in r["categories"].items():
            categories[c] = categories.get(c, 0) + n
    sent = sum(r["sent"] for r in senders)
    return {
        "signed_vehicle": signed, "inputs_sent": sent, "send_errors": sum(r["send_errors"] for r in senders),
        "senders_reported": len(senders), "categories": categories,
        "distinct_msg_ids": len({i for r in senders for i in r["msg_ids"]}),
        "achieved_rate_per_s": sent / max(1e-9, t_end - t0), "wall_s": t_end - t0,
        "during": _windows(stats, t0, t_end), "after": _windows(stats, t_end, t1), "rss": rss, "vehicle_cpu": cpu,
        "health": health, "transitions": _transitions(stats),
    }  # fmt: skip


def _flood(cfg: BenchConfig, port: int, seed: int, duration_s: float) -> Workers:
    procs = max(1, cfg.flood_procs)
    rate = cfg.flood_rate_per_s / procs
    args = [(seed + i, port, rate, duration_s, cfg.flood_kind, cfg.sender_niceness) for i in range(procs)]
    return Workers(flood_worker, args)


def _achieved(results: list[dict[str, Any]]) -> dict[str, Any]:
    if not results:
        return {"sent": 0, "rate_per_s": 0.0, "procs": 0}
    t0 = min(r["t0"] for r in results)
    t1 = max(r["t1"] for r in results)
    sent = sum(r["sent"] for r in results)
    return {"sent": sent, "rate_per_s": sent / max(1e-9, t1 - t0), "procs": len(results), "t0": t0, "t1": t1,
            "send_errors": sum(r["send_errors"] for r in results)}  # fmt: skip


def flood_phase(cfg: BenchConfig) -> dict[str, Any]:
    """Baseline, flood the API port, recover, flood the GCS port, recover."""
    with watched_vehicle() as v:
        listener = Listener(_ports(v), signing_key=None)
        ready = listener.wait_ready(READY_TIMEOUT_S)
        s = v.sitl
        assert s.gcs_port is not None
        tb0 = time.monotonic()
        _observe(cfg.observe_s)
        tb1 = time.monotonic()
        baseline_cpu = v.cpu_between(tb0, tb1)
        floods = {}
        for i, (name, port) in enumerate((("api", s.api_port), ("gcs", s.gcs_port))):
            t_start = v.sample_now()
            sent = _achieved(_flood(cfg, port, cfg.seed * 100 + 10 * i, cfg.flood_seconds).collect(
                cfg.flood_seconds + 60.0))
            t_end = v.sample_now()
            _observe(cfg.observe_s)
            floods[name] = {"target_rate_per_s": cfg.flood_rate_per_s, "achieved": sent,
                            "t0": sent.get("t0", t_end), "t1": sent.get("t1", t_end), "t_recovered": time.monotonic(),
                            "rss": v.rss_between(t_start, t_end),
                            "vehicle_cpu": v.cpu_between(sent.get("t0", t_end), sent.get("t1", t_end)),
                            "kernel_drops_after": v.kernel_drops()}  # fmt: skip
        stats, health = _finish(v, listener, ready)
    for f in floods.values():
        f["during"] = _windows(stats, f["t0"], f["t1"])
        f["after"] = _windows(stats, f["t1"], f["t_recovered"])
    return {"baseline": _windows(stats, tb0, tb1), "baseline_vehicle_cpu": baseline_cpu, "floods": floods,
            "health": health, "transitions": _transitions(stats)}  # fmt: skip


def flight_phase(cfg: BenchConfig, *, flood_gcs: bool = False, flood_api: bool = False) -> dict[str, Any]:
    """A companion flight through the proxy, the other link watched (and flooded if asked).

    Normally the companion flies over the API link and the GCS link is watched (``flood_gcs``: and
    flooded). With ``flood_api`` the roles swap: the companion flies over the GCS link (PX4's GCS
    port streams ATTITUDE and LOCAL_POSITION_NED at 50 Hz too) while the API port is flooded, so
    "a flood on either port leaves a flight over the other link" is measured both ways.
    """
    if flood_gcs and flood_api:
        raise ValueError("flood one port per flight: the companion flies over the other")
    with watched_vehicle() as v:
        s = v.sitl
        assert s.gcs_port is not None and s.gcs_remote_port is not None
        watched = "api" if flood_api else "gcs"
        listener = Listener(_ports(v, (watched,)), signing_key=None)
        ready = listener.wait_ready(READY_TIMEOUT_S)
        t_start = v.sample_now()
        flooded_port = s.api_port if flood_api else s.gcs_port
        flood = _flood(cfg, flooded_port, cfg.seed * 100 + 50, 600.0) if flood_gcs or flood_api else None
        impaired = flood is None
        loss, dup, reorder = (cfg.proxy_loss, cfg.proxy_dup, cfg.proxy_reorder) if impaired else (0.0, 0.0, 0.0)
        fly_port, fly_remote = (s.gcs_port, s.gcs_remote_port) if flood_api else (s.api_port, v.api_remote_port)
        flight = proxy_flight(fly_port, fly_remote, loss=loss, dup=dup, reorder=reorder, seed=cfg.seed,
                              duration_s=cfg.flight_s)  # fmt: skip
        if flood is not None:
            flood.stop()
        achieved = _achieved(flood.collect(30.0)) if flood is not None else None
        rss = v.rss_between(t_start, v.sample_now())
        stats, health = _finish(v, listener, ready)
    return {"flight": flight, "flown_over": "gcs" if flood_api else "api",
            "flooded_port": "api" if flood_api else ("gcs" if flood_gcs else None),
            "gcs_flood": achieved, "flood": achieved, "watched": watched,
            "gcs": _windows(stats, flight["t0"], flight["t1"]), "rss": rss, "health": health,
            "transitions": _transitions(stats)}  # fmt: skip


def soak_phase(cfg: BenchConfig) -> dict[str, Any]:
    """Mixed fuzz + flood traffic on both ports for cfg.soak_minutes; RSS every 5 s."""
    duration = cfg.soak_minutes * 60.0
    with watched_vehicle(sample_period_s=5.0) as v:
        listener = Listener(_ports(v), signing_key=None)
        ready = listener.wait_ready(READY_TIMEOUT_S)
        s = v.sitl
        assert s.gcs_port is not None
        t0 = v.sample_now()
        per_port = int(cfg.soak_fuzz_rate_per_s * duration / 2)
        rate, nice = cfg.soak_fuzz_rate_per_s / 2, cfg.sender_niceness
        fuzz = Workers(fuzz_worker, [(cfg.seed * 7, s.api_port, per_port, rate, None, nice),
                                     (cfg.seed * 7 + 1, s.gcs_port, per_port, rate, None, nice)])
        procs = max(1, cfg.flood_procs // 2)
        flood = Workers(flood_worker, [(cfg.seed * 9 + i, port, cfg.soak_flood_rate_per_s / 2 / procs, duration,
                                        cfg.flood_kind, cfg.sender_niceness)
                                       for port in (s.api_port, s.gcs_port) for i in range(procs)])  # fmt: skip
        flooded = _achieved(flood.collect(duration + 60.0))
        fuzz.stop()
        fuzzed = fuzz.collect(60.0)
        t1 = v.sample_now()
        samples = [(round(t - t0, 1), kb) for t, kb in v.rss_kb if t0 <= t <= t1]
        rss = v.rss_between(t0, t1)
        stats, health = _finish(v, listener, ready)
    return {"minutes": cfg.soak_minutes, "fuzz_inputs": sum(r["sent"] for r in fuzzed), "flood": flooded,
            "rss": rss, "rss_samples": samples, "windows": _windows(stats, t0, t1), "health": health,
            "transitions": _transitions(stats)}  # fmt: skip


__all__ = ["SIGNING_KEY", "BenchConfig", "flight_phase", "flood_phase", "fuzz_phase", "soak_phase"]
