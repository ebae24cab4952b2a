"""Checked reading of the TOML tables that configure the simulated environment (``[environment]`` of a scenario).

Set-up time only: an unknown key, a wrong type or an out-of-range number raises ValueError naming the source
(file and table) and the key.
"""

from __future__ import annotations

import math
from typing import Any

from mavlink_bridge.types import Vec3

ZERO3: Vec3 = (0.0, 0.0, 0.0)


def checked_table(d: Any, allowed: set[str], source: str) -> dict[str, Any]:
    """``d`` if it is a table with only ``allowed`` keys, else ValueError naming ``source`` and the key."""
    if not isinstance(d, dict):
        raise ValueError(f"{source}: expected a table, got {d!r}")
    for key in d:
        if key not in allowed:
            raise ValueError(f"{source}: unknown key {key!r}")
    return d


def number_at(d: dict[str, Any], key: str, default: float, source: str, minimum: float = -math.inf) -> float:
    """``d[key]`` (or ``default``) as a float >= ``minimum``; a bool, NaN or non-number raises ValueError."""
    v = d.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int | float) or math.isnan(v) or v < minimum:
        raise ValueError(f"{source}: key {key!r} must be a number >= {minimum}, got {v!r}")
    return float(v)


def vec3_at(d: dict[str, Any], key: str, source: str) -> Vec3:
    """``d[key]`` (or zeros) as 3 floats; anything but a list or tuple of 3 numbers raises ValueError."""
    v = d.get(key, list(ZERO3))
    if (
        not isinstance(v, list | tuple)
        or len(v) != 3
        or any(isinstance(x, bool) or not isinstance(x, int | float) for x in v)
    ):
        raise ValueError(f"{source}: key {key!r} must be 3 numbers, got {v!r}")
    return (float(v[0]), float(v[1]), float(v[2]))


__all__ = ["ZERO3", "checked_table", "number_at", "vec3_at"]
