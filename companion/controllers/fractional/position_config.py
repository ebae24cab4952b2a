"""Write GA-tuned gains (:class:`~companion.controllers.fractional.config.PildConfig`) as ``pild`` controller configs.

``companion tune pild`` writes the six-loop tuning file (``config.write_pild_config``) and, with this module, the
position loops x, y, z of each law as a config of the companion's ``pild`` controller
(:mod:`companion.controllers.fractional.position`, the layout of ``configs/controllers/pild.toml``): keys the file
leaves out (limits, mass, operator band) come from the shipped ``pild.toml`` when it is loaded. One file per law
(``law = "pild" | "pd" | "pid"``), each holding every law's gains, so any of them flies the tuned set.
"""

from __future__ import annotations

from pathlib import Path

from companion.controllers.fractional.config import PildConfig

POSITION_AXES = ("x", "y", "z")


def position_tables(config: PildConfig) -> list[str]:
    """TOML lines of [pild.*], [pd.*], [pid.*] for x, y, z (PD: K_i 0; the integer laws' λ is unused, 1)."""
    lines: list[str] = []
    for axis in POSITION_AXES:
        g = config.pild[axis]
        lines += ["", f"[pild.{axis}]", f"kp = {g.kp!r}", f"ki = {g.ki!r}", f"lam = {g.lam!r}", f"kd = {g.t_df!r}"]
        lines.append(f"eta = {g.eta!r}")
    for kind in ("pd", "pid"):
        table = config.baselines.get(kind, {})
        for axis in POSITION_AXES:
            if axis in table:
                p = table[axis]
                lines += ["", f"[{kind}.{axis}]", f"kp = {p.kp!r}", f"ki = {p.ki!r}", "lam = 1.0", f"kd = {p.kd!r}"]
                lines.append(f"eta = {p.eta!r}")
    return lines


def write_position_configs(stem: Path, config: PildConfig, header: str = "") -> list[Path]:
    """``<stem>_pild.toml``, ``<stem>_pd.toml``, ``<stem>_pid.toml`` (a law only if it was tuned)."""
    laws = ["pild"] + [k for k in ("pd", "pid") if k in config.baselines]
    tables = position_tables(config)
    paths = []
    for law in laws:
        path = stem.with_name(f"{stem.name}_{law}.toml")
        lines = [f"# {line}".rstrip() for line in header.splitlines()]
        lines += ['controller = "pild"', f'law = "{law}"', *tables]
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("\n".join(lines) + "\n", encoding="utf-8")
        paths.append(path)
    return paths


__all__ = ["position_tables", "write_position_configs"]
