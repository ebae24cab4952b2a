"""A README block between two marker lines, replaced by its generator (rule 6 of :mod:`companion.experiments`).

:mod:`companion.benches.reliability_readme` and :mod:`companion.experiments.tcmpc_000.tcmpc_readme` write their
result tables with :func:`replace_block`.
"""

from __future__ import annotations


def replace_block(readme: str, block: str, begin: str, end_marker: str, what: str) -> str:
    """The README text with the block from ``begin`` to ``end_marker`` replaced; missing markers name ``what``."""
    start, end = readme.find(begin), readme.find(end_marker)
    if start < 0 or end < start:
        raise ValueError(f"README has no {what} table markers ({begin!r} ... {end_marker!r})")
    return readme[:start] + block + readme[end + len(end_marker) :]


__all__ = ["replace_block"]
