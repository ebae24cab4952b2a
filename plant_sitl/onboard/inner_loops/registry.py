"""The onboard inner loops SIM_INNER_LOOP selects from, one line each.

Adding a loop is one module (C in ``onboard/csrc`` with its kernel law, or a Python
:class:`~plant_sitl.physics.kernel_types.ExternalInnerLoop` like :mod:`.pid_attitude`), one parameter group in
it (:mod:`plant_sitl.parameters.group`) and one line in :data:`INNER_LOOPS`. The parameter table takes each
loop's group and the SIM_INNER_LOOP enumeration from here (:mod:`plant_sitl.parameters.param_defaults`).

| value | loop | language | rate | input | output |
| --- | --- | --- | --- | --- | --- |
| 0 | PX4 attitude P + rate PID | C | kernel inner rate (1 kHz) | attitude or body rates + thrust | torques + thrust |
| 1 | CFO-MCC (seed 003 section 3.3) | C | kernel inner rate | attitude + thrust | torques + thrust |
| 2 | PID attitude (seed 000 Table 3) | Python | PID_RATE_HZ (500 Hz) | attitude + thrust | torques + thrust |
| 3 | TCMPC attitude (seed 000, Hildreth) | Python + C QP | Ts = 0.02 s (50 Hz) | attitude + thrust | torques + thrust |
| 4 | PI^λ-D attitude (seed 001 Table 2) | Python | PILD_RATE_HZ (200 Hz) | attitude + thrust | torques + thrust |
| 5-7 | GS-PID, integral SMC, backstepping (seed 004) | Python | FTC_*_RATE (200 Hz) | attitude + thrust | torques |
| 8 | EMPC or AEMPC (seed 000 baselines, BMPC_MODE) | Python | Ts 0.05 / 0.02 s | attitude + thrust | torques + thrust |

The input is what the vehicle flies: SET_ATTITUDE_TARGET in offboard attitude mode, or the onboard position
controller's attitude + thrust in the position modes.
"""

from __future__ import annotations

from plant_sitl.onboard.inner_loops import (
    cfo_mcc,
    explicit_mpc,
    ftc_attitude,
    pid_attitude,
    pild_attitude,
    px4_cascade,
    tcmpc_attitude,
)
from plant_sitl.onboard.inner_loops.plugin import InnerLoopPlugin
from plant_sitl.parameters.param_spec import ParamSpec, ParamType

INNER_LOOPS: tuple[InnerLoopPlugin, ...] = (
    px4_cascade.PLUGIN,
    cfo_mcc.PLUGIN,
    pid_attitude.PLUGIN,
    tcmpc_attitude.PLUGIN,
    pild_attitude.PLUGIN,
    *ftc_attitude.PLUGINS,  # 5, 6, 7: seed 004 GS-PID, integral SMC, backstepping attitude
    explicit_mpc.PLUGIN,
)


def plugin(value: int) -> InnerLoopPlugin:
    """The loop with SIM_INNER_LOOP ``value`` (ValueError naming the choices if none)."""
    for p in INNER_LOOPS:
        if p.value == value:
            return p
    choices = ", ".join(f"{p.value} ({p.label})" for p in INNER_LOOPS)
    raise ValueError(f"SIM_INNER_LOOP {value!r} is none of: {choices}")


def plugin_of_param(name: str) -> InnerLoopPlugin | None:
    """The loop whose parameter group has parameter ``name``, if any."""
    return next((p for p in INNER_LOOPS if name in p.group.px4_names()), None)


def sim_inner_loop_spec() -> ParamSpec:
    """SIM_INNER_LOOP: an enumeration of the registered loops, default 0 (PX4)."""
    values = tuple((p.value, p.label) for p in INNER_LOOPS)
    lo, hi = min(v for v, _ in values), max(v for v, _ in values)
    return ParamSpec("SIM_INNER_LOOP", ParamType.INT32, 0, lo, hi, "", "Inner-loop controller of the vehicle", values)


__all__ = ["INNER_LOOPS", "plugin", "plugin_of_param", "sim_inner_loop_spec"]
