"""The seed 001 benchmark's pieces run (their numbers are printed, never asserted as timings)."""

from __future__ import annotations

from pathlib import Path

from companion.benches.pild import operator_lines, step_time_us, write_stability_pngs
from companion.controllers.fractional.pild import PAPER_TABLE2, PiLambdaD


def test_benchmark_pieces_print_and_write(tmp_path: Path) -> None:
    lines = operator_lines()
    print("\n" + "\n".join(lines))
    assert len(lines) == 9 and "phase error" in lines[1]
    p50, p99 = step_time_us(PiLambdaD(PAPER_TABLE2["x"]).step, calls=200)
    print(f"PI^l-D step p50 {p50:.2f} us p99 {p99:.2f} us (200 calls)")
    assert 0.0 < p50 <= p99
    paths = write_stability_pngs(tmp_path)
    assert sorted(p.name for p in paths)[:2] == ["pild_region_pitch.png", "pild_region_roll.png"]
    assert all(p.stat().st_size > 10_000 for p in paths)
