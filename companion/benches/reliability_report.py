"""Tables of the reliability bench: the printed summary, ``results.md`` and the verdict figures.

Every number comes from the phase results (:mod:`companion.benches.reliability_phases`); nothing
here measures. ``None`` prints as ``n/a`` (a figure that could not be taken, e.g. no ATTITUDE at all).
"""

from __future__ import annotations

from typing import Any


def _f(x: Any, fmt: str = "{:.1f}", unit: str = "") -> str:
    if x is None:
        return "n/a"
    return fmt.format(x) + unit


def _kb(x: Any) -> str:
    return "n/a" if x is None else f"{x / 1024:+.2f} MB"


def _link(w: dict[str, Any] | None) -> str:
    if not w:
        return "n/a"
    return (f"ATTITUDE {_f(w['attitude_hz_min'], '{:.0f}')}/{_f(w['attitude_hz_mean'])} Hz (min/mean), "
            f"RTF {_f(w['rtf_min'], '{:.2f}')}/{_f(w['rtf_mean'], '{:.2f}')}")  # fmt: skip


def _texts(windows: dict[str, Any]) -> str:
    api: dict[str, Any] = windows.get("api") or next(iter(windows.values()), {})
    return f"{api.get('statustext_total', 0):,}"


def _max_rate(windows: dict[str, Any]) -> int:
    return max([w["statustext_max_per_s_per_category"] for w in windows.values()] or [0])


def _per_minute(samples: list[list[float]]) -> str:
    """RSS (kB) at the first sample of each minute of the soak."""
    seen: dict[int, float] = {}
    for t, kb in samples:
        seen.setdefault(int(t // 60), kb)
    return ", ".join(f"{m} min {kb:,.0f} kB" for m, kb in sorted(seen.items())) or "n/a"


def _phases(results: dict[str, Any]) -> list[dict[str, Any]]:
    keys = ("fuzz", "fuzz_signed", "floods", "proxy_flight", "flood_flight", "flood_flight_api", "soak")
    out = [results[k] for k in keys if results.get(k)]
    return out


def totals(results: dict[str, Any]) -> dict[str, Any]:
    """Crashes, exceptions, unauthorised transitions and the worst STATUSTEXT rate over all phases."""
    phases = _phases(results)
    unauthorised = []
    for key in ("fuzz", "fuzz_signed", "floods", "soak"):
        if results.get(key):
            unauthorised += [dict(t, phase=key) for t in results[key].get("transitions", [])]
    texts = 0
    for key in ("fuzz", "fuzz_signed", "soak"):
        p = results.get(key) or {}
        for w in list((p.get("during") or p.get("windows") or {}).values()):
            texts = max(texts, w.get("statustext_max_per_s_per_category", 0))
    for f in (results.get("floods") or {}).get("floods", {}).values():
        for w in [*f["during"].values(), *f["after"].values()]:
            texts = max(texts, w.get("statustext_max_per_s_per_category", 0))
    return {
        "vehicles": len(phases),
        "crashes": sum(1 for p in phases if p["health"]["crashed"]),
        "tracebacks": sum(p["health"]["tracebacks"] for p in phases),
        "handler_errors": sum(p["health"]["handler_errors"] for p in phases),
        "unauthorised_transitions": unauthorised,
        "statustext_max_per_s_per_category": texts,
        "load_averages": [p["health"].get("load_average_1min", float("nan")) for p in phases],
        "listeners_ready": all(p["health"].get("listener_ready", False) for p in phases),
    }


def summary_rows(results: dict[str, Any]) -> list[tuple[str, str]]:
    """(figure, value) rows of the summary table."""
    rows: list[tuple[str, str]] = []
    for key, label in (("fuzz", "fuzz"), ("fuzz_signed", "fuzz, vehicle with a signing key")):
        p = results.get(key)
        if not p:
            continue
        cats = ", ".join(f"{c} {n:,}" for c, n in sorted(p["categories"].items()))
        rows += [
            (f"{label}: inputs", f"{p['inputs_sent']:,} over API+GCS ports at {p['achieved_rate_per_s']:,.0f}/s, "
                                 f"{p['distinct_msg_ids']} message ids"),
            (f"{label}: per category", cats),
            (f"{label}: API link during", _link(p["during"].get("api"))),
            (f"{label}: GCS link during", _link(p["during"].get("gcs"))),
            (f"{label}: vehicle RSS", f"{_kb(p['rss']['rss_growth_kb'])} "
                                      f"({_f(p['rss']['rss_end_kb'], '{:,}')} kB at the end)"),
            (f"{label}: STATUSTEXT", f"{_texts(p['during'])} on the API link, max {_max_rate(p['during'])}"
                                     "/s in one category"),
        ]  # fmt: skip
    fl = results.get("floods")
    if fl:
        base = fl["baseline"]
        rows.append(("flood baseline", f"API {_link(base.get('api'))}; GCS {_link(base.get('gcs'))}"))
        for name, f in fl["floods"].items():
            other = "gcs" if name == "api" else "api"
            a = f["achieved"]
            rows += [
                (f"flood {name.upper()} port: rate", f"target {f['target_rate_per_s']:,.0f}/s, achieved "
                                                      f"{a['rate_per_s']:,.0f}/s ({a['procs']} sender processes), "
                                                      f"vehicle CPU {_f(f['vehicle_cpu'], '{:.0%}')}"),
                (f"flood {name.upper()}: flooded link", _link(f["during"].get(name))),
                (f"flood {name.upper()}: other link", _link(f["during"].get(other))),
                (f"flood {name.upper()}: after", f"{name.upper()} {_link(f['after'].get(name))}"),
                (f"flood {name.upper()}: kernel drops", str(f["kernel_drops_after"])),
                (f"flood {name.upper()}: vehicle RSS", f"{_kb(f['rss']['rss_growth_kb'])} "
                                                       f"(max {_f(f['rss']['rss_max_kb'], '{:,}')} kB)"),
                (f"flood {name.upper()}: STATUSTEXT", f"max {_max_rate(f['during'])}/s in one category during, "
                                                       f"{_max_rate(f['after'])}/s after"),
            ]  # fmt: skip
    for key, label in (("proxy_flight", "proxy flight"), ("flood_flight", "flight over API, GCS port flooded"),
                       ("flood_flight_api", "flight over GCS, API port flooded")):
        p = results.get(key)
        if not p:
            continue
        fr = p["flight"]
        flood_rate = (p.get("flood") or p.get("gcs_flood") or {}).get("rate_per_s")
        how = (f"loss {fr['loss']:.0%}, dup {fr['dup']:.0%}, reorder {fr['reorder']:.0%}" if key == "proxy_flight"
               else f"flood {_f(flood_rate, '{:,.0f}')}/s")  # fmt: skip
        rows.append((label, f"{how}: {'completed' if fr['completed'] else 'NOT completed'} ({fr['result']}), "
                            f"RMSE {_f(fr.get('rmse_m'), '{:.3f}', ' m')}, "
                            f"max {_f(fr.get('max_error_m'), '{:.3f}', ' m')}"
                            + (f", error: {fr['error']}" if fr.get("error") else "")))  # fmt: skip
        if key == "proxy_flight":
            rows.append(("proxy counts", str(fr.get("proxy"))))
        watched = p.get("watched", "gcs")
        rows.append((f"{label}: {watched.upper()} link", _link(p["gcs"].get(watched))))
    sk = results.get("soak")
    if sk:
        rows += [
            ("soak", f"{sk['minutes']:g} min, {sk['fuzz_inputs']:,} fuzz inputs + {sk['flood']['sent']:,} flood "
                     f"datagrams ({sk['flood']['rate_per_s']:,.0f}/s)"),
            ("soak: vehicle RSS", f"{_f(sk['rss']['rss_start_kb'], '{:,}')} -> "
                                  f"{_f(sk['rss']['rss_end_kb'], '{:,}')} kB "
                                  f"({_kb(sk['rss']['rss_growth_kb'])})"),
            ("soak: RSS each minute", _per_minute(sk["rss_samples"])),
            ("soak: API link", _link(sk["windows"].get("api"))),
            ("soak: GCS link", _link(sk["windows"].get("gcs"))),
        ]  # fmt: skip
    t = totals(results)
    rows += [
        ("vehicle crashes", f"{t['crashes']} of {t['vehicles']} vehicle processes"),
        ("machine load average (1 min) at each phase end", ", ".join(f"{x:.1f}" for x in t["load_averages"])),
        ("exceptions (tracebacks in vehicle stderr)", f"{t['tracebacks']} ({t['handler_errors']} handler errors)"),
        ("mode/arming changes without a valid command", str(len(t["unauthorised_transitions"]))),
        ("STATUSTEXT max per second per category", str(t["statustext_max_per_s_per_category"])),
    ]
    return rows


def format_table(rows: list[tuple[str, str]]) -> str:
    """Two aligned columns, as companion.benches.bench prints its tables."""
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"  {k.ljust(width)}  {v}" for k, v in rows)


def markdown(results: dict[str, Any], command: str) -> str:
    """``results.md``: the summary table and the STATUSTEXT categories seen."""
    lines = ["# Reliability bench", "", f"Command: `{command}`", "", "| figure | value |", "|---|---|"]
    lines += [f"| {k} | {v.replace('|', '/')} |" for k, v in summary_rows(results)]
    t = totals(results)
    if t["unauthorised_transitions"]:
        lines += ["", "## Mode/arming changes without a valid command", ""]
        lines += [f"- {x['phase']}: armed/custom_mode {x['from']} -> {x['to']}" for x in t["unauthorised_transitions"]]
    return "\n".join(lines) + "\n"


__all__ = ["format_table", "markdown", "summary_rows", "totals"]
