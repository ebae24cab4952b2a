"""configs/scenarios/ftc_paper.toml: seed 004's four experiments, their controllers, faults and claims.

Format (every mistake is a :class:`~companion.experiments.validate.ScenarioError` naming the file and key):
``[bench]`` (seeds, first_seed, source, disturbance_n: the flights' [chosen] per-seed force disturbance),
``[fdd]`` (:class:`companion.ftc.fdd.FddConfig` keys), ``[fdd_trials]`` and one ``[[scenario]]`` per
experiment: name, section, title, reference (kind hover / square / circle and its sizes), duration_s,
fault_time_s, controllers (column order), faults (label + α of the four rotors + plant: how the plant's timed fault
makes it, thrust = SIM_THR_EFF, loe = SIM_MOT{i}_EFF, propeller = SIM_PROP{i}_DMG),
``[scenario.controller.<label>]`` (kind: gs_pid, pid, mit, cmrac, mmrac, lqr, ismc, backstepping; report_delay_s
for gs_pid; k1, k2 for backstepping; vehicle_params: plant-sitl parameters of its flights, e.g. the onboard attitude
part SIM_INNER_LOOP) and ``[[scenario.claim]]`` (text, metric, fault index, and either
better + worse controllers — a paired comparison — or better + below / above — a bound).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from companion.experiments.ftc_004.ftc_lockstep import timed_fault_params
from companion.experiments.validate import ScenarioError, as_int, as_number, as_string, check_keys
from companion.ftc.fdd import FddConfig, FddError
from companion.ftc.ftc_flight import FtcController
from companion.ftc.gs_pid import GsPid
from companion.ftc.mrac import MRAC_VARIANTS, AltitudeMrac
from companion.ftc.qball_model import QballParams
from companion.ftc.references import Circle, Hover, Square
from companion.ftc.smc_bsc import Backstepping, IntegralSmc
from mavlink_bridge import resources

KINDS = ("gs_pid", "pid", "ismc", "backstepping", *MRAC_VARIANTS)
METRICS = (
    "rms_before_m", "peak_before_m", "rms_after_m", "peak_after_m", "altitude_loss_m", "recovery_time_s",
    "saturation_s", "z_over_xy_rms_after",
)  # fmt: skip


@dataclass(frozen=True, slots=True)
class ControllerSpec:
    """One column: which law, with what."""

    label: str
    kind: str
    report_delay_s: float = 0.5
    k1: float = 1.0
    k2: float = 3.0
    vehicle_params: tuple[tuple[str, float], ...] = ()

    def build(self, params: QballParams) -> FtcController:
        """A fresh controller (each flight gets its own state)."""
        if self.kind == "gs_pid":
            return GsPid(params)
        if self.kind == "pid":
            return GsPid(params, scheduled=False)
        if self.kind == "ismc":
            return IntegralSmc(params)
        if self.kind == "backstepping":
            return Backstepping(params, self.k1, self.k2)
        return AltitudeMrac(params, self.kind)


@dataclass(frozen=True, slots=True)
class Fault:
    """A fault of a scenario."""

    label: str
    alpha: tuple[float, float, float, float]
    plant: str = "thrust"


@dataclass(frozen=True, slots=True)
class Claim:
    """A qualitative claim of the chapter as a measurable statement."""

    text: str
    metric: str
    fault: int
    better: str
    worse: str | None = None
    below: float | None = None
    above: float | None = None


@dataclass(frozen=True, slots=True)
class FtcScenario:
    """One §4 experiment."""

    name: str
    section: str
    title: str
    reference: dict[str, Any]
    duration_s: float
    fault_time_s: float
    controllers: tuple[ControllerSpec, ...]
    faults: tuple[Fault, ...]
    claims: tuple[Claim, ...]

    def make_reference(self) -> Hover | Square | Circle:
        """The reference trajectory object."""
        args = {k: v for k, v in self.reference.items() if k != "kind"}
        kind = self.reference["kind"]
        return Hover(**args) if kind == "hover" else Square(**args) if kind == "square" else Circle(**args)


@dataclass(frozen=True, slots=True)
class FtcBench:
    """The whole file."""

    source_file: str
    seeds: int
    first_seed: int
    source: str
    fdd: FddConfig
    trials: dict[str, float]
    scenarios: tuple[FtcScenario, ...]
    disturbance_n: float = 0.0


_REF_KEYS = {"hover": {"altitude_m"}, "square": {"side_m", "leg_s", "altitude_m", "start_s"},
             "circle": {"radius_m", "period_s", "altitude_m"}}  # fmt: skip


def _controller(src: str, label: str, t: Any) -> ControllerSpec:
    where = f"scenario.controller.{label}"
    check_keys(src, where, t, {"kind", "report_delay_s", "k1", "k2", "vehicle_params"})
    kind = as_string(src, f"{where}.kind", t.get("kind"))
    if kind not in KINDS:
        raise ScenarioError(f"{src}: {where}.kind must be one of {', '.join(KINDS)}, got {kind!r}")
    extra = {k: as_number(src, f"{where}.{k}", t[k], positive=k != "report_delay_s") for k in t
             if k not in ("kind", "vehicle_params")}  # fmt: skip
    if extra.get("report_delay_s", 0.0) < 0:
        raise ScenarioError(f"{src}: {where}.report_delay_s must be >= 0")
    vp = t.get("vehicle_params", {})
    if not isinstance(vp, dict):
        raise ScenarioError(f"{src}: {where}.vehicle_params must be a table of PARAM = number")
    params = tuple((str(k), as_number(src, f"{where}.vehicle_params.{k}", v)) for k, v in vp.items())
    return ControllerSpec(label, kind, **extra, vehicle_params=params)


def _claim(src: str, i: int, t: Any, labels: set[str], n_faults: int) -> Claim:
    where = f"scenario.claim[{i}]"
    check_keys(src, where, t, {"text", "metric", "fault", "better", "worse", "below", "above"})
    metric = as_string(src, f"{where}.metric", t.get("metric"))
    if metric not in METRICS:
        raise ScenarioError(f"{src}: {where}.metric must be one of {', '.join(METRICS)}, got {metric!r}")
    fault = as_int(src, f"{where}.fault", t.get("fault", 0), minimum=0)
    if fault >= n_faults:
        raise ScenarioError(f"{src}: {where}.fault {fault} but the scenario has {n_faults} fault(s)")
    names = [as_string(src, f"{where}.{k}", t[k]) for k in ("better", "worse") if k in t]
    for name in names:
        if name not in labels:
            raise ScenarioError(f"{src}: {where} names controller {name!r}, not one of {sorted(labels)}")
    bounds = {k: as_number(src, f"{where}.{k}", t[k]) for k in ("below", "above") if k in t}
    if ("worse" in t) + len(bounds) != 1 or "better" not in t:
        raise ScenarioError(f"{src}: {where} needs better and exactly one of worse, below, above")
    return Claim(as_string(src, f"{where}.text", t.get("text")), metric, fault, t["better"], t.get("worse"), **bounds)


def _scenario(src: str, t: Any) -> FtcScenario:
    keys = {"name", "section", "title", "reference", "duration_s", "fault_time_s", "controllers", "faults",
            "controller", "claim"}  # fmt: skip
    check_keys(src, "scenario", t, keys)
    name = as_string(src, "scenario.name", t.get("name"))
    ref = t.get("reference")
    kind = ref.get("kind") if isinstance(ref, dict) else None
    if kind not in _REF_KEYS:
        raise ScenarioError(f"{src}: scenario {name}: reference.kind must be one of {', '.join(_REF_KEYS)}")
    check_keys(src, f"scenario {name}.reference", ref, _REF_KEYS[kind] | {"kind"})
    for k, v in ref.items():
        if k != "kind":
            as_number(src, f"scenario {name}.reference.{k}", v, positive=True)
    labels = t.get("controllers")
    if not isinstance(labels, list) or not labels:
        raise ScenarioError(f"{src}: scenario {name}: controllers must be a non-empty list")
    tables = t.get("controller", {})
    missing = [lab for lab in labels if lab not in tables]
    if missing:
        raise ScenarioError(f"{src}: scenario {name}: no [scenario.controller.{missing[0]}] table")
    faults = []
    for j, f in enumerate(t.get("faults") or []):
        check_keys(src, f"scenario {name}.faults[{j}]", f, {"label", "alpha", "plant"})
        alpha = f.get("alpha")
        if not isinstance(alpha, list) or len(alpha) != 4:
            raise ScenarioError(f"{src}: scenario {name}.faults[{j}].alpha must be 4 numbers in [0, 1]")
        a = [as_number(src, f"scenario {name}.faults[{j}].alpha", v) for v in alpha]
        if any(not 0.0 <= v <= 1.0 for v in a):
            raise ScenarioError(f"{src}: scenario {name}.faults[{j}].alpha must be 4 numbers in [0, 1], got {a}")
        plant = as_string(src, f"scenario {name}.faults[{j}].plant", f.get("plant", "thrust"))
        try:
            timed_fault_params((a[0], a[1], a[2], a[3]), plant, 1.0)
        except ValueError as exc:
            raise ScenarioError(f"{src}: scenario {name}.faults[{j}]: {exc}") from exc
        faults.append(
            Fault(as_string(src, f"scenario {name}.faults[{j}].label", f.get("label")), (a[0], a[1], a[2], a[3]), plant)
        )
    if not faults:
        raise ScenarioError(f"{src}: scenario {name}: faults must list at least one fault")
    claims = tuple(_claim(src, i, c, set(labels), len(faults)) for i, c in enumerate(t.get("claim") or []))
    duration = as_number(src, f"scenario {name}.duration_s", t.get("duration_s"), positive=True)
    fault_t = as_number(src, f"scenario {name}.fault_time_s", t.get("fault_time_s"), positive=True)
    if fault_t >= duration:
        raise ScenarioError(f"{src}: scenario {name}: fault_time_s must be before duration_s")
    return FtcScenario(
        name, as_string(src, "scenario.section", t.get("section")), as_string(src, "scenario.title", t.get("title")),
        dict(ref), duration, fault_t, tuple(_controller(src, lab, tables[lab]) for lab in labels), tuple(faults),
        claims,
    )  # fmt: skip


def load_ftc_bench(path: str | Path | None = None) -> FtcBench:
    """Parse configs/scenarios/ftc_paper.toml (or ``path``)."""
    p = Path(path) if path is not None else resources.config_folder("scenarios") / "ftc_paper.toml"
    data = resources.read_toml(p, ScenarioError, "scenario")
    src = str(p)
    check_keys(src, "top level", data, {"bench", "fdd", "fdd_trials", "scenario"})
    bench = data.get("bench", {})
    check_keys(src, "bench", bench, {"seeds", "first_seed", "source", "disturbance_n"})
    try:
        fdd = FddConfig(**{k: float(v) for k, v in data.get("fdd", {}).items()})
    except (TypeError, FddError) as exc:
        raise ScenarioError(f"{src}: [fdd]: {exc}") from exc
    trials = data.get("fdd_trials", {})
    check_keys(src, "fdd_trials", trials, {"draws", "fault_free", "detection_time_s", "identification_tolerance"})
    scenarios = tuple(_scenario(src, s) for s in data.get("scenario") or [])
    if not scenarios:
        raise ScenarioError(f"{src}: no [[scenario]]")
    return FtcBench(
        src, as_int(src, "bench.seeds", bench.get("seeds", 10), minimum=1),
        as_int(src, "bench.first_seed", bench.get("first_seed", 1), minimum=0),
        as_string(src, "bench.source", bench.get("source", "seed 004")), fdd,
        {k: as_number(src, f"fdd_trials.{k}", v, positive=True) for k, v in trials.items()}, scenarios,
        as_number(src, "bench.disturbance_n", bench.get("disturbance_n", 0.0)),
    )  # fmt: skip


def with_delay(fdd: FddConfig, spec: ControllerSpec) -> FddConfig:
    """The FDD configuration a controller's flights use (GS-PID: its own report delay)."""
    return dataclasses.replace(fdd, report_delay_s=spec.report_delay_s)


__all__ = [
    "KINDS",
    "METRICS",
    "Claim",
    "ControllerSpec",
    "Fault",
    "FtcBench",
    "FtcScenario",
    "load_ftc_bench",
    "with_delay",
]
