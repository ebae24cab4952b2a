"""Validation helpers shared by every scenario parser of the experiments layer.

:mod:`~companion.experiments.scenario_config` (the common ``[scenario]`` format) and each paper's own tables (for
example ``[lbmpc]`` in :mod:`~companion.experiments.lbmpc_002.bench_lbmpc_scenario`) check their values with these,
so that every mistake raises :class:`ScenarioError` with one wording: the file, the dotted key, what was expected
and what was found.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from companion.runtime.mission_config import MissionError


class ScenarioError(MissionError):
    """A scenario file is invalid; the message names the file and the key."""


def check_keys(source: str, where: str, table: Any, allowed: set[str]) -> None:
    """``table`` is a table whose keys are all in ``allowed`` (the first unknown one is named)."""
    if not isinstance(table, Mapping):
        raise ScenarioError(f"{source}: {where} must be a table")
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise ScenarioError(f"{source}: unknown key {where}.{unknown[0]} (allowed: {', '.join(sorted(allowed))})")


def as_string(source: str, key: str, value: Any, *, empty: bool = False) -> str:
    """A (non-empty unless ``empty``) string."""
    if not isinstance(value, str) or (not value and not empty):
        raise ScenarioError(f"{source}: {key} must be a{'' if empty else ' non-empty'} string, got {value!r}")
    return value


def as_number(source: str, key: str, value: Any, *, positive: bool = False) -> float:
    """A finite number (not a bool), > 0 if ``positive``, as a float."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ScenarioError(f"{source}: {key} must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise ScenarioError(f"{source}: {key} must be > 0, got {value!r}")
    return float(value)


def as_int(source: str, key: str, value: Any, *, minimum: int) -> int:
    """An integer (not a bool) >= ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ScenarioError(f"{source}: {key} must be an integer >= {minimum}, got {value!r}")
    return value


__all__ = ["ScenarioError", "as_int", "as_number", "as_string", "check_keys"]
