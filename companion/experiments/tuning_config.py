"""Rule 2 of :mod:`companion.experiments`: which gains are free, on which seeds they are tuned, and the tuned record.

A scenario declares its tuning in a ``[scenario.tuning]`` table (a scenario with ``base`` inherits it, so the step
and wind scenarios of a table fly the table's tuned gains)::

    [scenario.tuning]
    training_seeds = [9001, 9002]      # SIM_SEED of the tuning flights: disjoint from every table's seeds
    budget = 24                        # evaluations per controller (one evaluation = one flight per training seed)
    design_size = 16                   # of which: candidate 0 (the hand gains) + a Latin-hypercube design
    refine_rounds = 2                  # the rest in equal local-refinement rounds around the best so far
    seed = 3                           # the procedure's random seed
    objective = "rmse_m"               # the table's per-flight metric that is minimised (mean over the seeds)
    penalised = ["input_violations_before_wind"]   # a flight where one of these is > 0 adds violation_penalty
    violation_penalty = 1.0            # added to the objective (its unit) per penalised flight
    failure_penalty = 10.0             # the objective of a flight that failed or of a controller that will not build
    record = "tube_mpc_paper"          # configs/tuning/<record>.json: the tuner writes it, the bench reads it
    untuned = { px4 = "PX4 defaults [paper]" }   # what an untuned row says about its gains

    [scenario.tuning.controller.mpc]   # one table per tuned label; a label without one keeps its gains
    q_position_xy = { key = "weights.position", axes = [0, 1], box = [0.5, 200.0] }
    k_position = { key = "tube.gain_position", mode = "scale", box = [0.25, 4.0] }

A gain sets the config value at ``key`` (dotted, in the controller's config after the scenario's overrides): every
listed ``axes`` element of a vector (``mode = "set"``, the default: those elements must be equal in the hand config,
so candidate 0 is exactly the hand gains), or every element multiplied by the factor (``mode = "scale"``: the hand
gains are factor 1). The box is searched as log10 (:mod:`companion.experiments.tuning`) and must hold the hand value.

The record (:func:`read_record`) is JSON: the tuner writes it (every candidate, strict JSON as ``results.json``;
Python reads TOML but writes none without another dependency), and :func:`tuned_overrides` puts its tuned gains over
the scenario's per-controller overrides. A record whose gains, boxes, budget or training seeds are not the
scenario's is stale and refused, and so is one whose tuned rows flew other limits (``[limits]`` after the overrides,
:func:`row_limits`: rule 1's tilt-independent limits, the jerk limit among them): gains tuned under one input-rate or
acceleration limit are not the tuned gains under another, so a changed limit means `companion tune` again.
:func:`check_held_out` refuses a table whose seeds meet the training seeds.
"""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from companion.controller_configs import configs_dir, controller_config
from companion.experiments.validate import ScenarioError, as_int, as_number, as_string, check_keys

_TUNING_KEYS = {
    "training_seeds", "budget", "design_size", "refine_rounds", "seed", "objective", "penalised",
    "violation_penalty", "failure_penalty", "record", "controller", "untuned",
}  # fmt: skip
_GAIN_KEYS = {"key", "axes", "mode", "box"}
MODES = ("set", "scale")


@dataclass(frozen=True, slots=True)
class GainSpec:
    """One free gain: where it goes in the controller config, how, and its search box (lo, hi)."""

    name: str
    key: str
    axes: tuple[int, ...]
    mode: str
    box: tuple[float, float]


@dataclass(frozen=True, slots=True)
class TuningSpec:
    """A validated ``[scenario.tuning]`` table."""

    training_seeds: tuple[int, ...]
    budget: int
    design_size: int
    refine_rounds: int
    seed: int
    objective: str
    penalised: tuple[str, ...]
    violation_penalty: float
    failure_penalty: float
    record: str
    gains: Mapping[str, tuple[GainSpec, ...]]
    """Per controller label, its free gains (a label not here keeps its config's gains)."""
    untuned: Mapping[str, str] = field(default_factory=dict)
    """Per untuned label, where its gains come from."""

    @property
    def refine_size(self) -> int:
        """Candidates per refinement round."""
        return (self.budget - self.design_size) // self.refine_rounds if self.refine_rounds else 0

    def record_path(self) -> Path:
        """``configs/tuning/<record>.json`` (or the record itself when it is a path ending in ``.json``)."""
        p = Path(self.record)
        return p if p.suffix == ".json" else configs_dir() / "tuning" / f"{self.record}.json"


def parse_tuning(source: str, table: Any, labels: Sequence[str]) -> TuningSpec:
    """Validate ``[scenario.tuning]``; every mistake is a :class:`ScenarioError` naming the file and the key."""
    w = "scenario.tuning"
    check_keys(source, w, table, _TUNING_KEYS)
    for needed in ("training_seeds", "budget", "record", "controller"):
        if needed not in table:
            raise ScenarioError(f"{source}: {w}.{needed} is missing")
    seeds = table["training_seeds"]
    if not isinstance(seeds, list) or not seeds or len(set(map(str, seeds))) != len(seeds):
        raise ScenarioError(f"{source}: {w}.training_seeds must be a non-empty list of distinct seeds, got {seeds!r}")
    training = tuple(as_int(source, f"{w}.training_seeds", s, minimum=0) for s in seeds)
    budget = as_int(source, f"{w}.budget", table["budget"], minimum=2)
    design = as_int(source, f"{w}.design_size", table.get("design_size", budget), minimum=1)
    rounds = as_int(source, f"{w}.refine_rounds", table.get("refine_rounds", 0), minimum=0)
    rest = budget - design
    if design > budget or (rounds == 0 and rest) or (rounds and (rest < rounds or rest % rounds)):
        raise ScenarioError(
            f"{source}: {w}: budget {budget} - design_size {design} must split into refine_rounds {rounds} equal "
            f"rounds of >= 1 candidate"
        )
    penalised = table.get("penalised", [])
    if not isinstance(penalised, list) or not all(isinstance(x, str) and x for x in penalised):
        raise ScenarioError(f"{source}: {w}.penalised must be a list of metric names, got {penalised!r}")
    controllers = table["controller"]
    check_keys(source, f"{w}.controller", controllers, set(labels))
    gains = {label: _gains(source, f"{w}.controller.{label}", spec) for label, spec in controllers.items()}
    untuned = table.get("untuned", {})
    check_keys(source, f"{w}.untuned", untuned, set(labels) - set(gains))
    notes = {k: as_string(source, f"{w}.untuned.{k}", v) for k, v in untuned.items()}
    return TuningSpec(
        training_seeds=training,
        budget=budget,
        design_size=design,
        refine_rounds=rounds,
        seed=as_int(source, f"{w}.seed", table.get("seed", 1), minimum=0),
        objective=as_string(source, f"{w}.objective", table.get("objective", "rmse_m")),
        penalised=tuple(penalised),
        violation_penalty=as_number(source, f"{w}.violation_penalty", table.get("violation_penalty", 1.0)),
        failure_penalty=as_number(source, f"{w}.failure_penalty", table.get("failure_penalty", 10.0), positive=True),
        record=as_string(source, f"{w}.record", table["record"]),
        gains=gains,
        untuned=notes,
    )


def _gains(source: str, where: str, table: Any) -> tuple[GainSpec, ...]:
    if not isinstance(table, Mapping) or not table:
        raise ScenarioError(f"{source}: {where} must be a table of gain = {{ key, axes, mode, box }}")
    out = []
    for name, spec in table.items():
        at = f"{where}.{name}"
        check_keys(source, at, spec, _GAIN_KEYS)
        key = as_string(source, f"{at}.key", spec.get("key"))
        mode = spec.get("mode", "set")
        if mode not in MODES:
            raise ScenarioError(f"{source}: {at}.mode must be one of {MODES}, got {mode!r}")
        axes = spec.get("axes", [])
        if not isinstance(axes, list) or any(isinstance(a, bool) or not isinstance(a, int) or a < 0 for a in axes):
            raise ScenarioError(f"{source}: {at}.axes must be a list of element indices >= 0, got {axes!r}")
        box = spec.get("box")
        if not isinstance(box, list) or len(box) != 2:
            raise ScenarioError(f"{source}: {at}.box must be [low, high], got {box!r}")
        lo, hi = (as_number(source, f"{at}.box", b, positive=True) for b in box)
        if not lo < hi:
            raise ScenarioError(f"{source}: {at}.box must have 0 < low < high, got {box!r}")
        out.append(GainSpec(name, key, tuple(axes), mode, (lo, hi)))
    return tuple(out)


def _get(table: Mapping[str, Any], key: str) -> Any:
    node: Any = table
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            raise KeyError(key)
        node = node[part]
    return node


def _set(table: dict[str, Any], key: str, value: Any) -> None:
    *head, last = key.split(".")
    node = table
    for part in head:
        node = node.setdefault(part, {})
    node[last] = value


def hand_values(config_path: Path, overrides: Mapping[str, Any], specs: Sequence[GainSpec], where: str) -> list[float]:
    """The hand gains (candidate 0) of ``specs`` in the config with the scenario's overrides; ``where`` names errors.

    ``set``: the config value (equal on every listed axis); ``scale``: 1. A value outside its box, a missing key or
    unequal tied axes is a :class:`ScenarioError`.
    """
    config = controller_config(str(config_path), overrides)
    out = []
    for spec in specs:
        try:
            value = _get(config, spec.key)
        except KeyError:
            raise ScenarioError(f"{where}.{spec.name}: no key {spec.key!r} in {config_path.name}") from None
        if spec.mode == "scale":
            hand = 1.0
        elif isinstance(value, list):
            try:
                tied = {float(value[a]) for a in spec.axes} if spec.axes else {float(v) for v in value}
            except IndexError:
                raise ScenarioError(f"{where}.{spec.name}: axes {list(spec.axes)} out of {spec.key} {value}") from None
            if len(tied) != 1:
                raise ScenarioError(f"{where}.{spec.name}: {spec.key} axes {list(spec.axes)} differ ({value}); tie "
                                    f"only equal elements or use mode = \"scale\"")  # fmt: skip
            hand = tied.pop()
        else:
            hand = float(value)
        if not spec.box[0] <= hand <= spec.box[1]:
            raise ScenarioError(f"{where}.{spec.name}: the hand value {hand:g} is outside the box {list(spec.box)}")
        out.append(hand)
    return out


def gain_overrides(
    config_path: Path, overrides: Mapping[str, Any], specs: Sequence[GainSpec], values: Sequence[float]
) -> dict[str, Any]:
    """The scenario's ``overrides`` with ``values`` of ``specs`` put in (the config file itself is not changed)."""
    config = controller_config(str(config_path), overrides)
    out = copy.deepcopy(dict(overrides))
    for spec, value in zip(specs, values, strict=True):
        current = copy.deepcopy(_get(out, spec.key) if _has(out, spec.key) else _get(config, spec.key))
        if isinstance(current, list):
            axes = spec.axes or tuple(range(len(current)))
            for a in axes:
                current[a] = float(current[a]) * value if spec.mode == "scale" else float(value)
        else:
            current = float(current) * value if spec.mode == "scale" else float(value)
        _set(out, spec.key, current)
    return out


def _has(table: Mapping[str, Any], key: str) -> bool:
    try:
        _get(table, key)
    except KeyError:
        return False
    return True


def spec_json(spec: GainSpec) -> dict[str, Any]:
    """A gain's declaration as the record stores it (to detect a stale record)."""
    return {"key": spec.key, "axes": list(spec.axes), "mode": spec.mode, "box": list(spec.box)}


def row_limits(config_path: str | Path, overrides: Mapping[str, Any]) -> dict[str, float | None]:
    """A row's ``[limits]`` (its config after ``overrides``) as the record stores them: sorted, inf as None."""
    limits = controller_config(str(config_path), overrides).get("limits", {})
    return {k: (float(v) if math.isfinite(float(v)) else None) for k, v in sorted(limits.items())}


def read_record(
    tuning: TuningSpec, source: str, limits: Mapping[str, Mapping[str, float | None]] | None = None
) -> dict[str, Any] | None:
    """The tuning record of ``tuning`` (None when there is none yet); a stale or malformed one is a ScenarioError.

    ``limits`` (label -> :func:`row_limits` of the scenario's row) are checked against the limits each tuned row
    was tuned under (a record without them is stale too).
    """
    path = tuning.record_path()
    if not path.is_file():
        return None
    try:
        record = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ScenarioError(f"{path}: not a readable tuning record: {exc}") from exc
    stale = f"{path}: stale tuning record for {source} (re-run `companion tune`): "
    if not isinstance(record, Mapping) or not isinstance(record.get("controllers"), Mapping):
        raise ScenarioError(stale + "no controllers table")
    if list(record.get("training_seeds", [])) != list(tuning.training_seeds):
        raise ScenarioError(stale + f"training seeds {record.get('training_seeds')} != {list(tuning.training_seeds)}")
    if record.get("budget") != tuning.budget:
        raise ScenarioError(stale + f"budget {record.get('budget')} != {tuning.budget}")
    for label, specs in tuning.gains.items():
        row = record["controllers"].get(label)
        gains = row.get("gains") if isinstance(row, Mapping) else None
        if not isinstance(gains, Mapping) or list(gains) != [s.name for s in specs]:
            raise ScenarioError(stale + f"controller {label!r} has not the gains {[s.name for s in specs]}")
        for s in specs:
            entry = gains[s.name]
            if {k: entry.get(k) for k in ("key", "axes", "mode", "box")} != spec_json(s):
                raise ScenarioError(stale + f"{label}.{s.name} is declared differently in the scenario")
            if not isinstance(entry.get("tuned"), int | float):
                raise ScenarioError(stale + f"{label}.{s.name} has no tuned value")
        if limits is not None and label in limits and row.get("limits") != dict(limits[label]):
            raise ScenarioError(stale + f"{label} was tuned under the limits {row.get('limits')}, the scenario flies "
                                f"{dict(limits[label])}")  # fmt: skip
    return dict(record)


def tuned_values(record: Mapping[str, Any], label: str, specs: Sequence[GainSpec]) -> list[float]:
    """The record's tuned gains of one controller, in ``specs`` order."""
    gains = record["controllers"][label]["gains"]
    return [float(gains[s.name]["tuned"]) for s in specs]


def gains_note(tuning: TuningSpec | None, record: Mapping[str, Any] | None, label: str) -> str:
    """What a table row says about where its gains came from."""
    if tuning is None or label not in tuning.gains:
        return tuning.untuned.get(label, "not tuned") if tuning is not None else "not tuned"
    seeds = ", ".join(str(s) for s in tuning.training_seeds)
    if record is None:
        return f"hand-set: no tuning record {tuning.record_path().name} yet (companion tune)"
    return f"tuned (budget {tuning.budget} on training seeds {seeds}; {tuning.record_path().name})"


def tuning_summary(tuning: TuningSpec | None, source: str) -> dict[str, Any] | None:
    """What a results file says about the tuning its gains came from (None: the scenario tunes nothing)."""
    if tuning is None:
        return None
    record = read_record(tuning, source)
    out: dict[str, Any] = {"record": str(tuning.record_path().relative_to(configs_dir().parent))
                           if tuning.record_path().is_relative_to(configs_dir().parent) else str(tuning.record_path()),
                           "training_seeds": list(tuning.training_seeds), "budget": tuning.budget}  # fmt: skip
    if record is None:
        return {**out, "tuned": False}
    keep = ("procedure", "objective", "command", "wall_time_s", "cpu_time_s", "flights", "results_digest")
    out.update({k: record.get(k) for k in keep}, tuned=True)
    out["controllers"] = {
        label: {
            "gains": {k: {"hand": g["hand"], "tuned": g["tuned"]} for k, g in row["gains"].items()},
            "hand_objective": row.get("hand_objective"),
            "best_objective": row.get("best_objective"),
            "best_candidate": row.get("best_candidate"),
        }
        for label, row in record["controllers"].items()
    }
    return out


def check_held_out(source: str, tuning: TuningSpec | None, seeds: Sequence[int]) -> None:
    """Rule 2: a table's seeds must not be the training seeds its gains were tuned on."""
    if tuning is None:
        return
    shared = sorted(set(seeds) & set(tuning.training_seeds))
    if shared:
        raise ScenarioError(
            f"{source}: the table's seeds {list(seeds)} meet the tuning's training seeds "
            f"{list(tuning.training_seeds)} (scenario.tuning.training_seeds) at {shared}: fly held-out seeds"
        )


__all__ = [
    "MODES",
    "GainSpec",
    "TuningSpec",
    "check_held_out",
    "gain_overrides",
    "gains_note",
    "hand_values",
    "parse_tuning",
    "read_record",
    "row_limits",
    "spec_json",
    "tuned_values",
    "tuning_summary",
]
