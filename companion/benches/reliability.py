"""``companion bench reliability``: fuzz, floods, a lossy proxy flight and a soak against plant-sitl.

The issue-12 attack run as a repeatable bench (ecosystem_reliability.md §C.5 for the fuzzing
practice, §C.7 for what the vehicle must survive). Each phase starts its own ``plant-sitl``
process on loopback ports (real time) and watches it from a separate observer process
(:mod:`companion.benches.reliability_listener`):

1. **fuzz** — ``--fuzz-inputs`` inputs (default 1 M) of every message id of the dialect over the
   API and GCS ports, paced at ``--fuzz-rate``; ``--signed-share`` of them against a second
   vehicle that holds a signing key (every unsigned or badly signed frame must be refused there).
2. **floods** — ``--flood-rate`` datagrams/s (default 50 k) on the API port, then on the GCS port,
   from ``--flood-procs`` sender processes per port; the achieved rate is measured and printed.
3. **proxy flight** — the companion's own ``fly_mission`` through a proxy with ``--loss``,
   ``--dup`` and ``--reorder``; then a flight over the API link while the GCS port is flooded, and
   one over the GCS link while the API port is flooded.
4. **soak** — ``--soak-minutes`` of mixed fuzz + flood traffic, RSS sampled.

Throughout: vehicle crashes, tracebacks in its stderr, HEARTBEAT mode/arming transitions (no
valid command is sent in phases 1, 2 and 4, so each is unauthorised), RSS (VmRSS), STATUSTEXT per
second per category, ATTITUDE rate min/mean per second and the physics real-time factor (ATTITUDE
``time_boot_ms`` advance per wall second). Prints the table and writes ``results.json`` and
``results.md`` into ``--out`` (default runs/bench_reliability). Exit code 1 if a vehicle crashed,
raised, or changed mode/arming unasked; the rate figures are reported, never judged here.

A 2-core machine shares its CPU between the vehicle, the observer and the senders: the figures
include that contention, which is why the achieved flood rate is printed next to the target.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

from companion.benches.reliability_phases import BenchConfig, flight_phase, flood_phase, fuzz_phase, soak_phase
from companion.benches.reliability_report import format_table, markdown, summary_rows, totals
from companion.benches.reliability_traffic import FLOOD_KINDS

PHASES = ("fuzz", "floods", "proxy", "soak")
QUICK = {"fuzz_inputs": 100_000, "flood_seconds": 3.0, "flight_s": 6.0, "observe_s": 2.0, "flight_under_flood": False}


def _probability(text: str) -> float:
    try:
        p = float(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected a probability, got {text!r}") from exc
    if not 0.0 <= p <= 1.0:
        raise argparse.ArgumentTypeError(f"probability must be in [0, 1], got {text}")
    return p


def _positive(kind: type) -> Any:
    def parse(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from exc
        if not value > 0:
            raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
        return value

    return parse


def build_parser() -> argparse.ArgumentParser:
    """The bench's argument parser (defaults from BenchConfig)."""
    d = BenchConfig()
    p = argparse.ArgumentParser(prog="companion bench reliability", description=__doc__.split("\n\n")[0])
    p.add_argument("--fuzz-inputs", type=_positive(int), default=None, help=f"fuzz inputs (default {d.fuzz_inputs:,})")
    p.add_argument("--fuzz-rate", type=_positive(float), default=d.fuzz_rate_per_s, help="fuzz inputs per second")
    p.add_argument("--signed-share", type=_probability, default=d.signed_share,
                   help="share of the fuzz inputs sent to a vehicle holding a signing key")
    p.add_argument("--flood-rate", type=_positive(float), default=d.flood_rate_per_s, help="flood datagrams/s per port")
    p.add_argument("--flood-seconds", type=_positive(float), default=None, help="length of each flood (default 10)")
    p.add_argument("--flood-procs", type=_positive(int), default=d.flood_procs, help="sender processes per port")
    p.add_argument("--flood-kind", choices=FLOOD_KINDS, default=d.flood_kind, help="flood datagram mix")
    p.add_argument("--sender-nice", type=int, default=d.sender_niceness,
                   help="nice value of the sender processes (0: same priority as the vehicle)")
    p.add_argument("--loss", type=_probability, default=d.proxy_loss, help="proxy: drop probability")
    p.add_argument("--dup", type=_probability, default=d.proxy_dup, help="proxy: duplicate probability")
    p.add_argument("--reorder", type=_probability, default=d.proxy_reorder, help="proxy: reorder probability")
    p.add_argument("--flight-seconds", type=_positive(float), default=None, help="proxy flight segment (default 12)")
    p.add_argument("--no-flood-flight", action="store_true", help="skip the flight with the GCS port flooded")
    p.add_argument("--observe-seconds", type=_positive(float), default=None,
                   help=f"watch window before/after each fuzz run and flood (default {d.observe_s:g})")
    p.add_argument("--soak-minutes", type=float, default=0.0, help="soak length (0: no soak)")
    p.add_argument("--only", default=",".join(PHASES), help=f"comma list of phases ({', '.join(PHASES)})")
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--quick", action="store_true", help="short run: 100 k fuzz inputs, 3 s floods, a 6 s flight")
    p.add_argument("--out", type=Path, default=Path("runs/bench_reliability"), help="run folder")
    return p


def config_from_args(args: argparse.Namespace) -> BenchConfig:
    """The BenchConfig for parsed arguments (quick defaults under explicit options)."""
    cfg = BenchConfig(seed=args.seed, fuzz_rate_per_s=args.fuzz_rate, signed_share=args.signed_share,
                      flood_rate_per_s=args.flood_rate, flood_procs=args.flood_procs, flood_kind=args.flood_kind,
                      sender_niceness=max(0, args.sender_nice),
                      proxy_loss=args.loss, proxy_dup=args.dup, proxy_reorder=args.reorder,
                      soak_minutes=max(0.0, args.soak_minutes))  # fmt: skip
    if args.quick:
        cfg = replace(cfg, **QUICK)  # type: ignore[arg-type]
    explicit = {"fuzz_inputs": args.fuzz_inputs, "flood_seconds": args.flood_seconds, "flight_s": args.flight_seconds,
                "observe_s": args.observe_seconds}
    cfg = replace(cfg, **{k: v for k, v in explicit.items() if v is not None})
    if args.no_flood_flight:
        cfg = replace(cfg, flight_under_flood=False)
    return cfg


def run(cfg: BenchConfig, phases: Sequence[str], *, progress: bool = True) -> dict[str, Any]:
    """Run the selected phases; the results dict (also what results.json holds)."""
    unknown = sorted(set(phases) - set(PHASES))
    if unknown:
        raise ValueError(f"unknown phases {unknown}; known: {', '.join(PHASES)}")
    results: dict[str, Any] = {"config": asdict(cfg), "phases": list(phases)}

    timing: dict[str, float] = {}
    results["phase_wall_s"] = timing
    current: list[tuple[str, float]] = [("", time.monotonic())]

    def step(name: str) -> None:
        now = time.monotonic()
        last, since = current[0]
        if last:
            timing[last] = now - since
        current[0] = (name.split(":")[0], now)
        if progress and name:
            print(f"[bench reliability] {name} ...", file=sys.stderr, flush=True)

    started = time.monotonic()
    if "fuzz" in phases:
        signed = int(round(cfg.fuzz_inputs * cfg.signed_share))
        step(f"fuzz: {cfg.fuzz_inputs - signed:,} inputs")
        results["fuzz"] = fuzz_phase(cfg, signed=False, inputs=cfg.fuzz_inputs - signed)
        if signed > 0:
            step(f"fuzz against a keyed vehicle: {signed:,} inputs")
            results["fuzz_signed"] = fuzz_phase(cfg, signed=True, inputs=signed)
    if "floods" in phases:
        step(f"floods: {cfg.flood_rate_per_s:,.0f}/s for {cfg.flood_seconds:g} s on each port")
        results["floods"] = flood_phase(cfg)
    if "proxy" in phases:
        step(f"proxy flight: loss {cfg.proxy_loss}, dup {cfg.proxy_dup}, reorder {cfg.proxy_reorder}")
        results["proxy_flight"] = flight_phase(cfg, flood_gcs=False)
        if cfg.flight_under_flood:
            step("flight over the API link with the GCS port flooded")
            results["flood_flight"] = flight_phase(cfg, flood_gcs=True)
            step("flight over the GCS link with the API port flooded")
            results["flood_flight_api"] = flight_phase(cfg, flood_api=True)
    if "soak" in phases and cfg.soak_minutes > 0:
        step(f"soak: {cfg.soak_minutes:g} min")
        results["soak"] = soak_phase(cfg)
    step("")
    results["wall_s"] = time.monotonic() - started
    results["totals"] = totals(results)
    return results


def write_run(results: dict[str, Any], out: Path, command: str) -> None:
    """results.json and results.md in the run folder."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(dict(results, command=command), indent=1, default=str) + "\n")
    (out / "results.md").write_text(markdown(results, command))


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``companion bench reliability``; exit 1 on a crash, exception or unasked change."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    phases = [p.strip() for p in args.only.split(",") if p.strip()]
    try:
        cfg = config_from_args(args)
        results = run(cfg, phases)
    except ValueError as exc:
        print(f"companion bench reliability: {exc}", file=sys.stderr)
        return 2
    command = "companion bench reliability " + shlex.join(argv)
    write_run(results, args.out, command)
    print("\n== reliability (plant-sitl over loopback UDP, real time)")
    print(format_table(summary_rows(results)))
    print(f"  wall time  {results['wall_s']:.0f} s; results in {args.out}/results.json, results.md")
    t = results["totals"]
    bad = t["crashes"] or t["tracebacks"] or t["unauthorised_transitions"] or not t["listeners_ready"]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
