"""Seed 004's onboard loops in real time: plant-sitl with SIM_INNER_LOOP 5, 6, 7 on the Qball-X4, hovering in Hold.

For each loop, :func:`companion.benches.bench_idle.run` starts one real-time vehicle (speed factor 1, GCS client),
takes off and measures the vehicle's CPU share of one core from ``/proc`` and its timing report (physics rate,
lateness of the 4 ms chunks; the Python loop runs inside them at FTC_*_RATE = 200 Hz). The issue's bound is
≤ 25 % of one core at the configured rate; printed beside the load average, never asserted (a shared machine
moves it).
"""

from __future__ import annotations

from typing import Any

from companion.benches import bench_idle

LOOPS = {5: "GS-PID", 6: "integral SMC", 7: "backstepping"}
CPU_BOUND_PERCENT = 25.0


def run(seconds: float = 5.0) -> dict[int, dict[str, Any]]:
    """One real-time hover per loop."""
    return {v: bench_idle.run(seconds, 1.0, airframe="qball_x4", params={"SIM_INNER_LOOP": v}) for v in LOOPS}


def format_report(results: dict[int, dict[str, Any]]) -> list[tuple[str, str]]:
    """Rows: CPU share in Hold, physics rate, chunk lateness p99."""
    rows = []
    for v, r in results.items():
        hold, t = r["hold"], (r.get("timing") or {}).get("realtime", {})
        ok = "within" if hold["cpu_percent"] <= CPU_BOUND_PERCENT else "ABOVE"
        rows.append((f"SIM_INNER_LOOP {v} ({LOOPS[v]}), Qball-X4 hovering",
                     f"{hold['cpu_percent']:.1f} % of one core ({ok} {CPU_BOUND_PERCENT:.0f} %), physics "
                     f"{t.get('physics_rate_hz', float('nan')):.1f} Hz, chunk lateness p99 "
                     f"{1e3 * (t.get('lateness_p99_s') or 0.0):.3f} ms, {hold['altitude_m']:.2f} m up "
                     f"(load avg {hold['load_avg_1m']:.2f})"))  # fmt: skip
    return rows


__all__ = ["CPU_BOUND_PERCENT", "LOOPS", "format_report", "run"]
