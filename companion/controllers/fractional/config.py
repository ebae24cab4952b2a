"""``configs/controllers/fractional/pild.toml``: the PI^λ-D gains per loop (Table 2) and the PD / PID baselines.

Layout::

    controller = "pild"
    sample_time_s = 0.005
    [operator]                      # 1/s^λ: Oustaloup fit band [rad/s] and N (see operator.py)
    band_rad_s = [1e-5, 1e3]
    oustaloup_n = 8
    [pild.x]  kp, ki, lam, t_df, eta
    [pd.x]    kp, kd, eta           # optional baselines, derivative on the error; ki = 0
    [pid.x]   kp, ki, kd, eta
    [pd_y.x]  kp, kd, eta           # optional, derivative on the measurement
    [pid_y.x] kp, ki, kd, eta

Unknown keys and missing loops are named errors; :func:`write_pild_config` writes the same layout (the
GA tuning's output, eq. 30–31).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from companion.controllers.fractional.operator import DEFAULT_BAND_RAD_S, DEFAULT_ORDER_N, DEFAULT_SAMPLE_TIME_S
from companion.controllers.fractional.pild import LOOPS, PAPER_TABLE2, PidGains, PildGains, PildInputError

BASELINE_KINDS = ("pd", "pid", "pd_y", "pid_y")
# Not in configs/controllers/ itself until "pild" is registered in companion.controllers.CONTROLLERS:
# tests/test_controller_configs.py builds every *.toml there as an outer-loop controller.
DEFAULT_PATH = Path(__file__).resolve().parents[3] / "configs" / "controllers" / "fractional" / "pild.toml"


class PildConfigError(ValueError):
    """The pild controller file is malformed (the message names the file, table and key)."""


@dataclass(frozen=True)
class PildConfig:
    """Everything in ``pild.toml``."""

    pild: Mapping[str, PildGains] = field(default_factory=lambda: dict(PAPER_TABLE2))
    baselines: Mapping[str, Mapping[str, PidGains]] = field(default_factory=dict)  # kind -> loop -> gains
    sample_time_s: float = DEFAULT_SAMPLE_TIME_S
    band_rad_s: tuple[float, float] = DEFAULT_BAND_RAD_S
    oustaloup_n: int = DEFAULT_ORDER_N


def _gains(where: str, table: Any, keys: tuple[str, ...], optional: tuple[str, ...]) -> dict[str, float]:
    if not isinstance(table, dict):
        raise PildConfigError(f"{where} must be a table")
    unknown = sorted(set(table) - set(keys) - set(optional))
    if unknown:
        raise PildConfigError(f"{where}: unknown keys {unknown} (expected {list(keys + optional)})")
    missing = [k for k in keys if k not in table]
    if missing:
        raise PildConfigError(f"{where}: missing keys {missing}")
    out: dict[str, float] = {}
    for key, value in table.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise PildConfigError(f"{where}.{key} must be a finite number, got {value!r}")
        out[key] = float(value)
    return out


def _loops(path: Path, doc: Mapping[str, Any], kind: str, required: bool) -> dict[str, Any]:
    tables = doc.get(kind, {})
    if not isinstance(tables, dict):
        raise PildConfigError(f"{path}: [{kind}] must be a table of loops")
    unknown = sorted(set(tables) - set(LOOPS))
    if unknown:
        raise PildConfigError(f"{path}: [{kind}] unknown loops {unknown} (expected {list(LOOPS)})")
    if required and set(tables) != set(LOOPS):
        raise PildConfigError(
            f"{path}: [{kind}] needs every loop {list(LOOPS)}, missing {sorted(set(LOOPS) - set(tables))}"
        )
    out: dict[str, Any] = {}
    for loop, table in tables.items():
        where = f"{path}: [{kind}.{loop}]"
        try:
            derivative_on = "measurement" if kind.endswith("_y") else "error"
            if kind == "pild":
                out[loop] = PildGains(**_gains(where, table, ("kp", "ki", "lam", "t_df"), ("eta",)))
            elif kind.startswith("pd"):
                values = _gains(where, table, ("kp", "kd"), ("eta",))
                out[loop] = PidGains(ki=0.0, derivative_on=derivative_on, **values)
            else:
                values = _gains(where, table, ("kp", "ki", "kd"), ("eta",))
                out[loop] = PidGains(derivative_on=derivative_on, **values)
        except PildInputError as exc:
            raise PildConfigError(f"{where}: {exc}") from exc
    return out


def load_pild_config(path: Path = DEFAULT_PATH) -> PildConfig:
    """Read and check a pild controller file."""
    try:
        with Path(path).open("rb") as f:
            doc = tomllib.load(f)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise PildConfigError(f"{path}: cannot read ({exc})") from exc
    unknown = sorted(set(doc) - {"controller", "sample_time_s", "operator", "pild", *BASELINE_KINDS})
    if unknown:
        raise PildConfigError(f"{path}: unknown top-level keys {unknown}")
    if doc.get("controller", "pild") != "pild":
        raise PildConfigError(f"{path}: controller must be 'pild', got {doc.get('controller')!r}")
    dt = doc.get("sample_time_s", DEFAULT_SAMPLE_TIME_S)
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not (math.isfinite(dt) and dt > 0):
        raise PildConfigError(f"{path}: sample_time_s must be a finite number > 0, got {dt!r}")
    op = doc.get("operator", {})
    band = op.get("band_rad_s", list(DEFAULT_BAND_RAD_S)) if isinstance(op, dict) else None
    n = op.get("oustaloup_n", DEFAULT_ORDER_N) if isinstance(op, dict) else None
    if not (isinstance(band, list) and len(band) == 2 and all(isinstance(b, (int, float)) for b in band)):
        raise PildConfigError(f"{path}: [operator] band_rad_s must be [w_b, w_h] in rad/s, got {band!r}")
    if not (0 < band[0] < band[1] and math.isfinite(band[1])):
        raise PildConfigError(f"{path}: [operator] band_rad_s must satisfy 0 < w_b < w_h, got {band!r}")
    if not (isinstance(n, int) and not isinstance(n, bool) and 1 <= n <= 20):
        raise PildConfigError(f"{path}: [operator] oustaloup_n must be an integer in 1..20, got {n!r}")
    return PildConfig(
        pild=_loops(Path(path), doc, "pild", True),
        baselines={kind: _loops(Path(path), doc, kind, False) for kind in BASELINE_KINDS if kind in doc},
        sample_time_s=float(dt),
        band_rad_s=(float(band[0]), float(band[1])),
        oustaloup_n=n,
    )


def write_pild_config(path: Path, config: PildConfig, header: str = "") -> Path:
    """Write ``config`` in the layout :func:`load_pild_config` reads (``header`` lines become comments)."""
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    lines += [
        'controller = "pild"',
        f"sample_time_s = {config.sample_time_s!r}",
        "",
        "[operator]",
        f"band_rad_s = [{config.band_rad_s[0]!r}, {config.band_rad_s[1]!r}]",
        f"oustaloup_n = {config.oustaloup_n}",
    ]
    for loop, g in config.pild.items():
        lines += ["", f"[pild.{loop}]", f"kp = {g.kp!r}", f"ki = {g.ki!r}", f"lam = {g.lam!r}", f"t_df = {g.t_df!r}"]
        lines.append(f"eta = {g.eta!r}")
    for kind, table in config.baselines.items():
        if kind not in BASELINE_KINDS:
            raise PildConfigError(f"baseline kind must be one of {BASELINE_KINDS}, got {kind!r}")
        for loop, p in table.items():
            ki = [] if kind.startswith("pd") else [f"ki = {p.ki!r}"]
            lines += ["", f"[{kind}.{loop}]", f"kp = {p.kp!r}", *ki, f"kd = {p.kd!r}", f"eta = {p.eta!r}"]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
