"""Seed 002 §VI-D's catch rate on held-out throws: one ball-catching flight per test seed, then a Wilson interval.

The scenario's gains were tuned on the throws of its ``seed`` (the tuning set); the catch rate is measured on
``test_seeds`` other seeds from ``test_first_seed`` on, ``test_throws`` throws each (a seed draws the throws and
all noise; the scenario file refuses a test range that contains the tuning seed). Each test seed is one lockstep
flight (:func:`~companion.experiments.lbmpc_002.ball_catch.run_ball_catching`), ``jobs`` at a time
(:func:`companion.experiments.runner.run_flights`; the zenoh-importing module is imported in the worker only).

Reported (:func:`summarise`, :func:`markdown`): the catch rate with its Wilson 95 % interval over all test throws
(:func:`companion.experiments.statistics.wilson_interval`) — the paper's metric, "a catch" being the whole ball
through the cup opening — beside ours under other names: the rate under the older rule (the ball's centre in the
opening), the per-seed catch rate as mean ± 95 % CI, the miss distances, the share of misses within two ball
diameters of the usable opening (the paper: "the vast majority of misses were also very close, within one or two
ball diameters of the edge of the cup"), and the spread of the throws as the plant drew them.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from companion.experiments.lbmpc_002.ball_scenario import load_scenario
from companion.experiments.lbmpc_002.ball_scoring import BALL_RADIUS_M, CUP_RADIUS_M, SPREAD_KEYS
from companion.experiments.lbmpc_002.bench_lbmpc_seeds import ci_dict, fmt_ci
from companion.experiments.runner import run_flights
from companion.experiments.statistics import mean_ci, wilson_interval

PAPER_CATCH_RATE = 0.90
"""Seed 002 §VI-D: "a very high rate of successful catches—over 90%"."""


def _fly(path: str, seed: int, throws: int, folder: str | None, report: Callable[[float], None]) -> dict[str, Any]:
    from companion.experiments.lbmpc_002.ball_catch import run_ball_catching  # brings zenoh: in the worker only

    if folder is not None:
        return run_ball_catching(path, throws=throws, seed=seed, report_dir=Path(folder))
    with tempfile.TemporaryDirectory(prefix="bench-ball-") as tmp:
        result = run_ball_catching(path, throws=throws, seed=seed, report_dir=Path(tmp))
        result.pop("files", None)
        return result


def run_catch_campaign(
    path: str | Path,
    *,
    seeds: int | None = None,
    throws: int | None = None,
    jobs: int | None = None,
    scheduler: str | None = None,
    report_dir: Path | None = None,
    progress: bool | None = None,
) -> dict[str, Any]:
    """Fly every test seed (``seeds`` / ``throws`` override the scenario's) and summarise.

    The first seed's figure and vehicle log go to ``report_dir/seed_<n>``.
    """
    scenario = load_scenario(path)
    n_seeds = scenario.test_seeds if seeds is None else seeds
    n_throws = scenario.test_throws if throws is None else throws
    if n_seeds < 1 or n_throws < 1:
        raise ValueError(f"ball catching needs >= 1 seed and >= 1 throw, got {n_seeds} and {n_throws}")
    test = [scenario.test_first_seed + i for i in range(n_seeds)]
    if scenario.seed in test:
        raise ValueError(f"test seeds {test[0]}..{test[-1]} include the tuning seed {scenario.seed}")
    tasks = [
        (str(path), s, n_throws, str(report_dir / f"seed_{s}") if report_dir is not None and i == 0 else None)
        for i, s in enumerate(test)
    ]
    names = [f"ball_catching/{s}" for s in test]
    results = run_flights(_fly, tasks, names, jobs=jobs, scheduler=scheduler, progress=progress)
    return summarise(scenario.seed, results)


def summarise(tuning_seed: int, results: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The campaign's table from the per-seed results of ``run_ball_catching`` (JSON-able)."""
    throws = [p for r in results for p in r.get("per_throw", [])]
    n = len(throws)
    caught = sum(1 for p in throws if p["caught"])
    centre = sum(1 for p in throws if p.get("caught_centre", p["caught"]))
    usable = CUP_RADIUS_M - BALL_RADIUS_M
    misses = [p["miss_distance_m"] for p in throws if not p["caught"]]
    close = sum(1 for m in misses if m is not None and math.isfinite(m) and m - usable <= 4.0 * BALL_RADIUS_M)
    finite = np.array([p["miss_distance_m"] for p in throws if p["miss_distance_m"] is not None
                       and math.isfinite(p["miss_distance_m"])], dtype=float)  # fmt: skip
    spread: dict[str, Any] = {}
    for key in SPREAD_KEYS:
        values = [v for r in results for v in r.get("throw_spread", {}).get(key, [])]
        spread[key] = [min(values), max(values)] if values else None
    first = results[0] if results else {}
    rate = wilson_interval(caught, n)
    rate_centre = wilson_interval(centre, n)
    return {
        "kind": "ball_catching",
        "scenario": first.get("scenario"),
        "controller": first.get("controller_label"),
        "tuning_seed": tuning_seed,
        "test_seeds": [r.get("seed") for r in results],
        "throws": n,
        "catches": caught,
        "catch_rate": rate.rate,
        "catch_rate_low": rate.low,
        "catch_rate_high": rate.high,
        "catches_centre": centre,
        "catch_rate_centre_low": rate_centre.low,
        "catch_rate_centre_high": rate_centre.high,
        "per_seed_catch_rate": ci_dict(mean_ci([r["catches"] / r["throws"] for r in results if r.get("throws")])),
        "misses": len(misses),
        "misses_within_two_ball_diameters": close,
        "median_miss_m": float(np.median(finite)) if finite.size else None,
        "p90_miss_m": float(np.percentile(finite, 90)) if finite.size else None,
        "max_miss_m": float(finite.max()) if finite.size else None,
        "throw_spread": spread,
        "ball": first.get("ball_settings"),
        "observer_drag_coefficient": first.get("observer_drag_coefficient"),
        "feed": first.get("feed_settings"),
        "samples_dropped": sum(int(r.get("feed", {}).get("dropped", 0)) for r in results),
        "samples_received": sum(int(r.get("feed", {}).get("received", 0)) for r in results),
        "fallbacks": sum(int(r.get("flight", {}).get("fallbacks") or 0) for r in results),
        "errors": [
            f"seed {r.get('seed')}: {r['flight'].get('error')}" for r in results if r.get("flight", {}).get("error")
        ],
        "paper_catch_rate": PAPER_CATCH_RATE,
    }


def _range(v: Any, spec: str) -> str:
    return "-" if not v else f"{v[0]:{spec}} – {v[1]:{spec}}"


def markdown(t: Mapping[str, Any]) -> str:
    """The ball-catching table (paper beside ours) from :func:`summarise`'s table only."""
    n = t["throws"]
    pct = f"{100 * t['catch_rate']:.1f} % [{100 * t['catch_rate_low']:.1f}, {100 * t['catch_rate_high']:.1f}]"
    centre = (f"{100 * t['catches_centre'] / n:.1f} % [{100 * t['catch_rate_centre_low']:.1f}, "
              f"{100 * t['catch_rate_centre_high']:.1f}]") if n else "-"  # fmt: skip
    seeds = t["test_seeds"]
    ball, feed, s = t.get("ball") or {}, t.get("feed") or {}, t["throw_spread"]
    per_seed = t["per_seed_catch_rate"]
    per_seed_text = fmt_ci({k: (None if v is None else 100 * v) if k in ("mean", "half_width") else v
                            for k, v in per_seed.items()}, ".1f")  # fmt: skip
    miss = t.get("median_miss_m")
    lines = [
        f"### {t['scenario']}: seed 002 §VI-D ball catching ({t['controller']})",
        "",
        f"Test throws: seeds {seeds[0]}–{seeds[-1]} ({len(seeds)} flights, {n} throws); gains tuned on seed "
        f"{t['tuning_seed']} [chosen], which is not among them. Plant ball: C_D {ball.get('drag_coefficient')} "
        f"[chosen], Magnus C_L ~ U(0, {ball.get('max_lift_coefficient')}) per throw with topspin [chosen]; observer "
        f"C_D {t.get('observer_drag_coefficient')} and no Magnus [paper: the observer neglects Magnus]; mocap "
        f"120 Hz [paper], noise {ball.get('noise_m')} m [chosen], latency {feed.get('latency_s')} s and dropout "
        f"{feed.get('dropout')} per sample [chosen] ({t['samples_dropped']} of {t['samples_received']} lost). "
        f"A catch: the whole ball (radius {BALL_RADIUS_M} m) through the 0.065 m opening [paper].",
        "",
        "| metric | paper | ours |",
        "|---|---|---|",
        f"| catch rate, Wilson 95 % CI | > {100 * t['paper_catch_rate']:.0f} % | {pct} ({t['catches']}/{n}) |",
        f"| catch rate, ball centre in the opening (ours, the rule before issue 13) | - | {centre} |",
        f"| catch rate per seed, mean ± 95 % CI (ours) [%] | - | {per_seed_text} |",
        f'| misses within 2 ball diameters of the usable opening | "vast majority" | '
        f"{t['misses_within_two_ball_diameters']}/{t['misses']} |",
        "| miss distance median / 90 % / max (ours) [cm] | - | "
        + ("-" if miss is None else f"{100 * miss:.1f} / {100 * t['p90_miss_m']:.1f} / {100 * t['max_miss_m']:.1f}")
        + " |",
        f"| failed QPs (fallbacks) | - | {t['fallbacks']} |",
        "",
        "Throw spread as drawn by the plant (min – max over the test throws): aimed crossing "
        f"{_range(s.get('aim_offset_m'), '.2f')} m from the hover point, thrower "
        f"{_range(s.get('launch_distance_m'), '.2f')} m away, release height "
        f"{_range(s.get('launch_altitude_m'), '.2f')} m, launch speed "
        f"{_range(s.get('launch_speed_m_s'), '.2f')} m/s, flight {_range(s.get('flight_time_s'), '.2f')} s, "
        f"C_L {_range(s.get('lift_coefficient'), '.3f')}.",
    ]
    lines += [f"- flight error: {e}" for e in t.get("errors", [])]
    return "\n".join(lines) + "\n"


__all__ = ["PAPER_CATCH_RATE", "markdown", "run_catch_campaign", "summarise"]
