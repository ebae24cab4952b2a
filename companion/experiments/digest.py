"""A campaign's results digest: one hash of every number a flight produced except its timings.

A lockstep flight depends only on its task (scenario, controller, ``SIM_SEED``), so the same seeds give the same
numbers whether the flights ran in this process, in local worker processes or on a Dask cluster; only the wall
clock differs (wall time, solver and step times). :func:`results_digest` hashes the results with those left out,
so two campaigns can be compared by one printed line, and :func:`timings_removed` gives the compared values for a
test to diff.

Left out: the fields and keys named in :data:`TIMING_KEYS` and every key ending in ``_us`` (the benches' timing
percentiles). Floats are hashed by their bit pattern (NaN == NaN, -0.0 != 0.0), arrays by dtype, shape and bytes.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import struct
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

TIMING_KEYS = frozenset({"wall_time_s", "solve_time_s", "step_time_s", "lbmpc_time_s", "wall_time_s_total"})


def is_timing(key: str) -> bool:
    """True for a field or key that holds a wall-clock measurement."""
    return key in TIMING_KEYS or key.endswith("_us")


def timings_removed(value: Any) -> Any:
    """``value`` as plain dicts, lists and arrays, without its timing fields (dataclasses become dicts)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        value = {f.name: getattr(value, f.name) for f in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        return {str(k): timings_removed(v) for k, v in value.items() if not is_timing(str(k))}
    if isinstance(value, np.ndarray):
        return value
    if isinstance(value, Sequence) and not isinstance(value, str | bytes):
        return [timings_removed(v) for v in value]
    return value


def _feed(h: Any, value: Any) -> None:
    if isinstance(value, Mapping):
        h.update(b"{")
        for k in sorted(value):
            _feed(h, str(k))
            _feed(h, value[k])
        h.update(b"}")
    elif isinstance(value, np.ndarray):
        arr = np.ascontiguousarray(value)
        h.update(f"a{arr.dtype.str}{arr.shape}".encode())
        h.update(arr.tobytes())
    elif isinstance(value, list | tuple):
        h.update(f"l{len(value)}[".encode())
        for v in value:
            _feed(h, v)
        h.update(b"]")
    elif isinstance(value, bool) or value is None:
        h.update(f"c{value!r}".encode())
    elif isinstance(value, int | np.integer):
        h.update(f"i{int(value)}".encode())
    elif isinstance(value, float | np.floating):
        x = float(value)
        h.update(b"fnan" if math.isnan(x) else b"f" + struct.pack("<d", x))
    else:
        h.update(f"s{value!s}".encode())


def results_digest(results: Any) -> str:
    """16 hex digits of SHA-256 over ``results`` without timings (see the module docstring)."""
    h = hashlib.sha256()
    _feed(h, timings_removed(results))
    return h.hexdigest()[:16]


__all__ = ["TIMING_KEYS", "is_timing", "results_digest", "timings_removed"]
