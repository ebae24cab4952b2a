"""Tables of tuned gains and their model step responses beside the paper's Table 2 and Table 3 (seed 001)."""

from __future__ import annotations

import math
from collections.abc import Mapping

from companion.controllers.fractional.config import PildConfig
from companion.controllers.fractional.pild import PAPER_TABLE2, IntegerPid, PidGains, PiLambdaD, PildGains
from companion.controllers.fractional.plant_model import SoiPlant, StepResult, simulate_step

# Table 3 [paper]: % overshoot and settling time [s] for x, y, z, ψ.
TABLE3: dict[str, dict[str, tuple[float, float]]] = {
    "pild": {"x": (4.72, 2.0), "y": (4.72, 2.0), "z": (5.40, 1.2), "yaw": (5.22, 0.5)},
    "pd": {"x": (34.96, 8.0), "y": (34.96, 8.0), "z": (18.24, 2.0), "yaw": (19.25, 0.8)},
    "pid": {"x": (50.82, 12.0), "y": (50.82, 12.0), "z": (19.93, 2.0), "yaw": (21.48, 0.8)},
}
REPORT_HORIZON_S = {"x": 20.0, "y": 20.0, "z": 20.0, "roll": 4.0, "pitch": 4.0, "yaw": 4.0}
NAMES = {"pild": "PI^l-D", "pd": "PD", "pid": "PID", "pd_y": "PD-y", "pid_y": "PID-y"}


def step_of(kind: str, gains: PildGains | PidGains, plant: SoiPlant, horizon_s: float) -> StepResult:
    """Unit step of one controller on one loop model."""
    if isinstance(gains, PildGains):
        return simulate_step(PiLambdaD(gains), plant, horizon_s)
    return simulate_step(IntegerPid(gains), plant, horizon_s)


def _fmt(value: float, spec: str) -> str:
    return "inf" if not math.isfinite(value) else format(value, spec)


def gains_lines(config: PildConfig) -> list[str]:
    """Tuned PI^λ-D gains beside Table 2, then the PD / PID gains (the paper publishes none)."""
    lines = ["PI^l-D gains: tuned here | Table 2 [paper]", "  loop      Kp        Ki        lam      T_df"]
    for loop, g in config.pild.items():
        p = PAPER_TABLE2[loop]
        lines.append(
            f"  {loop:5s} {g.kp:9.4g} {g.ki:9.4g} {g.lam:8.3f} {g.t_df:9.4g} | "
            f"{p.kp:.4g} {p.ki:.4g} {p.lam:.3f} {p.t_df:.4g}"
        )
    for kind, table in config.baselines.items():
        for loop, h in table.items():
            lines.append(f"  {NAMES[kind]:5s} {loop:5s} Kp {h.kp:.4g}  Ki {h.ki:.4g}  Kd {h.kd:.4g}")
    return lines


def step_lines(config: PildConfig, plants: Mapping[str, SoiPlant]) -> list[str]:
    """Overshoot, 2 % settling time, ITAE and ISE of each loop's step on the model, beside Table 3."""
    lines = [
        "Unit step on the model (exact delay, 5 ms; ITAE/ISE over 20 s x,y,z / 4 s attitude): ours | Table 3 [paper]"
    ]
    lines.append("  ctrl    loop   overshoot %  settling s   ITAE s^2    ISE s  | paper OS %  paper ts s")
    rows: list[tuple[str, str, PildGains | PidGains]] = [("table2", k, g) for k, g in PAPER_TABLE2.items()]
    rows += [("pild", loop, g) for loop, g in config.pild.items()]
    for kind, table in config.baselines.items():
        rows += [(kind, loop, h) for loop, h in table.items()]
    for kind, loop, gains in rows:
        r = step_of(kind, gains, plants[loop], REPORT_HORIZON_S[loop])
        paper = TABLE3.get("pild" if kind == "table2" else kind.removesuffix("_y"), {}).get(loop)
        ref = f"{paper[0]:9.2f}  {paper[1]:9.2f}" if paper else "        -          -"
        name = "Tab.2" if kind == "table2" else NAMES[kind]
        lines.append(
            f"  {name:6s}  {loop:5s} {_fmt(r.overshoot_percent(), '10.2f')}  {_fmt(r.settling_time_s(), '10.3f')} "
            f"{_fmt(r.itae(), '10.4g')} {_fmt(r.ise(), '8.4g')}  | {ref}"
        )
    return lines


def report_lines(config: PildConfig, plants: Mapping[str, SoiPlant]) -> list[str]:
    """Gains and step tables."""
    return gains_lines(config) + step_lines(config, plants)
