"""``configs/models/<airframe>.toml``: the LBMPC model of seed 002 §III, written and read back.

The file holds exactly the numbers the LBMPC nominal model is built from — per lateral axis
``G(s) = n0 / (s^2 + d1 s + d0)`` (commanded -> achieved angle) and the vertical thrust gain ``K_T``
with the hover thrust (``a_down = g - K_T T``; seed 002 §III.A) — plus comments on where they came
from (fit quality, validation error, date, URL, airframe)::

    [model]
    airframe = "asctec_pelican"
    source = "identified"          # or "paper"
    dt_s = 0.025
    [model.roll]
    n0 = ...
    d1 = ...
    d0 = ...
    [model.pitch]
    ...
    [model.thrust]
    k_t_m_s2 = ...
    hover_thrust_normalized = ...
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from companion.controllers.lbmpc.lbmpc_model import LbmpcModelError, parse_model_params
from companion.identification.identify_fit import SecondOrderModel

SOURCES = ("identified", "paper")
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


class ModelFileError(ValueError):
    """A model file (or the values to write into one) is invalid; the message names the file and key."""


@dataclass(frozen=True, slots=True)
class ModelFile:
    """The identified (or paper) model: two G(s) and the thrust map."""

    airframe: str
    source: str
    dt_s: float
    roll: SecondOrderModel
    pitch: SecondOrderModel
    k_t_m_s2: float
    hover_thrust_normalized: float

    def __post_init__(self) -> None:
        if not _NAME.match(self.airframe):
            raise ModelFileError(f"airframe name {self.airframe!r} must be letters, digits, '_', '-', '.'")
        if self.source not in SOURCES:
            raise ModelFileError(f"source must be one of {SOURCES}, got {self.source!r}")
        values = {
            "dt_s": self.dt_s,
            "k_t_m_s2": self.k_t_m_s2,
            "roll.n0": self.roll.n0,
            "roll.d1": self.roll.d1,
            "roll.d0": self.roll.d0,
            "pitch.n0": self.pitch.n0,
            "pitch.d1": self.pitch.d1,
            "pitch.d0": self.pitch.d0,
        }
        for key, value in values.items():
            if not (math.isfinite(value) and value > 0):
                raise ModelFileError(f"model.{key} must be a positive number, got {value!r}")
        if not 0.0 < self.hover_thrust_normalized < 1.0:
            value = self.hover_thrust_normalized
            raise ModelFileError(f"model.thrust.hover_thrust_normalized must be in (0, 1), got {value!r}")


def default_model_path(configs: Path, airframe: str) -> Path:
    """``configs/models/<airframe>.toml``."""
    return configs / "models" / f"{airframe}.toml"


def _num(value: float) -> str:
    return repr(float(f"{value:.6g}"))


def render_model_toml(model: ModelFile, comments: Sequence[str] = ()) -> str:
    """The file's text: a header naming it, the comment lines, then the tables."""
    lines = [f"# configs/models/{model.airframe}.toml"]
    lines += [f"# {c}" if c else "#" for c in comments]
    lines += [
        "[model]",
        f'airframe = "{model.airframe}"',
        f'source = "{model.source}"',
        f"dt_s = {_num(model.dt_s)}",
    ]
    for axis, g in (("roll", model.roll), ("pitch", model.pitch)):
        lines += [
            f"[model.{axis}]                  # G(s) = n0 / (s^2 + d1 s + d0), commanded {axis} -> {axis}",
            f"n0 = {_num(g.n0)}",
            f"d1 = {_num(g.d1)}",
            f"d0 = {_num(g.d0)}",
        ]
    lines += [
        "[model.thrust]",
        f"k_t_m_s2 = {_num(model.k_t_m_s2)}                 # vertical acceleration per unit normalized thrust",
        f"hover_thrust_normalized = {_num(model.hover_thrust_normalized)}",
    ]
    return "\n".join(lines) + "\n"


def write_model_toml(path: Path, model: ModelFile, comments: Sequence[str] = ()) -> Path:
    """Write the model file (creating ``configs/models/``), replacing any file already there; returns path."""
    text = render_model_toml(model, comments)
    load_model_text(text, str(path))  # never write a file the loader would refuse
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)
    return path


def load_model_text(text: str, source: str = "<model>") -> ModelFile:
    """Parse a model file's text; errors name ``source`` and the key.

    The file is read by the LBMPC's own reader (:func:`companion.controllers.lbmpc.lbmpc_model.parse_model_params`,
    the one parser of ``configs/models/``), so what this module writes is what the controller flies.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ModelFileError(f"{source}: not valid TOML: {exc}") from exc
    try:
        p = parse_model_params(data, source)
    except LbmpcModelError as exc:
        raise ModelFileError(str(exc)) from exc
    try:
        return ModelFile(
            airframe=p.airframe,
            source=p.source,
            dt_s=p.dt_s,
            roll=SecondOrderModel(p.roll.n0, p.roll.d1, p.roll.d0),
            pitch=SecondOrderModel(p.pitch.n0, p.pitch.d1, p.pitch.d0),
            k_t_m_s2=p.k_t_m_s2,
            hover_thrust_normalized=p.hover_thrust_normalized,
        )
    except ModelFileError as exc:
        raise ModelFileError(f"{source}: {exc}") from exc


def load_model_toml(path: Path) -> ModelFile:
    """Read ``configs/models/<airframe>.toml``."""
    try:
        text = Path(path).read_text()
    except FileNotFoundError as exc:
        raise ModelFileError(f"{path}: model file not found") from exc
    return load_model_text(text, str(path))


__all__ = [
    "SOURCES",
    "ModelFile",
    "ModelFileError",
    "default_model_path",
    "load_model_text",
    "load_model_toml",
    "render_model_toml",
    "write_model_toml",
]
