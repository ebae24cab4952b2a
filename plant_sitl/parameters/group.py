"""One mechanism for PX4-named parameter groups: a frozen dataclass whose fields declare their parameter.

PX4 modules read their parameters by name (``DEFINE_PARAMETERS((ParamFloat<px4::params::MPC_XY_P>) ...)``) and
declare them once in the module's ``*_params.c`` / ``module.yaml`` with default, range, unit and description.
A group here does both in one place: each field is made by :func:`real` or :func:`choice`, which hold the
field's :class:`~plant_sitl.parameters.param_spec.ParamSpec` (what the parameter table serves over MAVLink) and
the scale from the parameter's unit to the field's SI unit (``MPC_TILTMAX_AIR`` deg -> ``tilt_max_air_rad``).
:class:`ParamGroup` then gives every group the same readers and writers::

    @dataclass(frozen=True, slots=True)
    class Gains(ParamGroup):
        xy_p: float = real("MPC_XY_P", 0.95, 0, 2, "", "Horizontal position gain (m/s per m)")

    Gains.specs()                  # the ParamSpecs, for the default table
    Gains.from_params(table.get)   # read by name; a name the table lacks keeps the default
    Gains.from_dict({"MPC_XY_P": 1.0}, "file.toml")  # PX4-named values; unknown names are an error
    g.with_param("MPC_XY_P", 1.2)  # PARAM_SET in flight
    g.as_px4_dict()                # back to PX4 names and units

The field default is the declared decimal times the scale (not rounded to float32, so a group built in
Python flies the written numbers); the table stores it rounded to float32 as PX4 does. Two groups may
declare the same parameter (MPC_THR_MIN is read by the position controller and the land detector) with
identical specs: :func:`collect_specs` keeps one and refuses two that differ.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Self

from plant_sitl.parameters.param_spec import ParamError, ParamSpec, ParamType


@dataclass(frozen=True, slots=True)
class Px4Field:
    """What a group field declares: its parameter, the PX4 default as written, and the unit scale."""

    spec: ParamSpec
    px4_default: float
    scale: float = 1.0
    """SI field value = parameter value * scale."""
    as_bool: bool = False
    """An INT32 0/1 parameter read as a bool field (value >= 0.5)."""

    def to_field(self, value: float) -> float | bool:
        """Parameter value (its unit) -> field value."""
        return value >= 0.5 if self.as_bool else value * self.scale

    def to_param(self, value: float | bool) -> float:
        """Field value -> parameter value (its unit)."""
        return (1.0 if value else 0.0) if self.as_bool else float(value) / self.scale


def real(name: str, default: float, lo: float, hi: float, unit: str, description: str, scale: float = 1.0) -> Any:
    """A REAL32 parameter field; the field holds ``default * scale`` until a table or PARAM_SET says otherwise."""
    spec = ParamSpec(name, ParamType.REAL32, default, lo, hi, unit, description)
    meta = Px4Field(spec, float(default), scale)
    return dataclasses.field(default=default * scale, metadata={"px4": meta})


def integer(name: str, default: int, lo: int, hi: int, unit: str, description: str) -> Any:
    """An INT32 parameter field with a range (PX4 declares e.g. RTL_CONE_ANG as an integer); held as a float."""
    spec = ParamSpec(name, ParamType.INT32, default, lo, hi, unit, description)
    meta = Px4Field(spec, float(default), 1.0)
    return dataclasses.field(default=float(default), metadata={"px4": meta})


def choice(name: str, default: int, values: Mapping[int, str], description: str, as_bool: bool = False) -> Any:
    """An INT32 enumeration parameter field (``as_bool``: a 0/1 switch held as a bool)."""
    spec = ParamSpec(name, ParamType.INT32, default, min(values), max(values), "", description, tuple(values.items()))
    meta = Px4Field(spec, float(default), 1.0, as_bool)
    return dataclasses.field(default=bool(default) if as_bool else default, metadata={"px4": meta})


def shared(group: type, name: str) -> Any:
    """A field declaring the same parameter as ``group`` does (one declaration for a parameter two modules read)."""
    meta = group.px4_field(name)  # type: ignore[attr-defined]
    default = meta.to_field(meta.px4_default)
    return dataclasses.field(default=default, metadata={"px4": meta})


class ParamGroup:
    """Readers and writers shared by every parameter group (mix into a frozen dataclass of :func:`real` fields)."""

    __slots__ = ()
    group_name: ClassVar[str] = "parameter"
    """What error messages call the group ("inner-loop", "CFO-MCC" ...)."""

    @classmethod
    def px4_fields(cls) -> tuple[tuple[str, Px4Field], ...]:
        """(field name, declaration) of every parameter field, in declaration order."""
        return tuple((f.name, f.metadata["px4"]) for f in dataclasses.fields(cls) if "px4" in f.metadata)  # type: ignore[arg-type]

    @classmethod
    def px4_field(cls, name: str) -> Px4Field:
        """The declaration of parameter ``name`` (KeyError if the group has none)."""
        return cls._by_param()[name][1]

    @classmethod
    def _by_param(cls) -> dict[str, tuple[str, Px4Field]]:
        return {meta.spec.name: (name, meta) for name, meta in cls.px4_fields()}

    @classmethod
    def px4_names(cls) -> tuple[str, ...]:
        """All parameter names of the group, in PX4 spelling."""
        return tuple(meta.spec.name for _, meta in cls.px4_fields())

    @classmethod
    def specs(cls) -> tuple[ParamSpec, ...]:
        """The group's parameter definitions (for the default table)."""
        return tuple(meta.spec for _, meta in cls.px4_fields())

    @classmethod
    def px4_defaults(cls) -> dict[str, float]:
        """PX4 name -> default as declared, in the parameter's own unit."""
        return {meta.spec.name: meta.px4_default for _, meta in cls.px4_fields()}

    @classmethod
    def from_params(cls, get: Callable[[str], float]) -> Self:
        """Read every field from a parameter table by name.

        A name the table does not know (``get`` raises ``LookupError`` or ``ValueError``) keeps its declared
        default; a known value the group refuses raises ``ValueError`` naming the parameter.
        """
        values: dict[str, Any] = {}
        for name, meta in cls.px4_fields():
            try:
                raw = float(get(meta.spec.name))
            except (LookupError, ValueError):
                raw = meta.px4_default
            values[name] = meta.to_field(raw)
        return cls(**values)

    @classmethod
    def from_dict(cls, values: Mapping[str, Any], source: str) -> Self:
        """Build from PX4-named values (a TOML table); missing names keep the default.

        Raises:
            ValueError: an unknown name, a non-numeric or refused value; the message names ``source`` and the key.
        """
        by_param = cls._by_param()
        kwargs: dict[str, Any] = {}
        for key, value in values.items():
            if key not in by_param:
                raise ValueError(f"{source}: unknown {cls.group_name} parameter {key!r}")
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"{source}: {cls.group_name} parameter {key!r} must be a number, got {value!r}")
            name, meta = by_param[key]
            kwargs[name] = meta.to_field(float(value))
        try:
            return cls(**kwargs)
        except ValueError as exc:
            raise ValueError(f"{source}: {exc}") from exc

    def as_px4_dict(self) -> dict[str, float]:
        """PX4-named values in the parameters' units, e.g. for PARAM_VALUE or the table's defaults."""
        return {meta.spec.name: meta.to_param(getattr(self, name)) for name, meta in self.px4_fields()}

    def with_param(self, name: str, value: float) -> Self:
        """A copy with parameter ``name`` set to ``value`` in its own unit (PARAM_SET).

        Raises:
            KeyError: ``name`` is not a parameter of this group.
            ValueError: the group refuses the value.
        """
        by_param = self._by_param()
        if name.upper() not in by_param:
            raise KeyError(name)
        field_name, meta = by_param[name.upper()]
        return dataclasses.replace(self, **{field_name: meta.to_field(float(value))})  # type: ignore[type-var]


def check_finite(group: object) -> None:
    """Coerce every numeric field of a frozen group to float; ValueError naming the parameter if not finite."""
    for f in dataclasses.fields(group):  # type: ignore[arg-type]
        value = getattr(group, f.name)
        if isinstance(value, bool) and "px4" in f.metadata and f.metadata["px4"].as_bool:
            continue
        label = f.metadata["px4"].spec.name if "px4" in f.metadata else f.name
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise ValueError(f"{label} ({f.name}) must be a finite number, got {value!r}")
        object.__setattr__(group, f.name, float(value))


def check_ranges(group: ParamGroup) -> None:
    """ValueError naming the parameter if a field lies outside its declared [min, max] (in the field's unit)."""
    for name, meta in group.px4_fields():
        value = getattr(group, name)
        lo, hi = meta.to_field(meta.spec.min), meta.to_field(meta.spec.max)
        if not lo <= value <= hi:
            raise ValueError(f"{meta.spec.name} = {value} is out of [{meta.spec.min:g}, {meta.spec.max:g}]")


def param_label(group: object, field_name: str) -> str:
    """``"MPC_XY_P (pos_p_xy)"``: the parameter name of a field, for error messages."""
    f = next(f for f in dataclasses.fields(group) if f.name == field_name)  # type: ignore[arg-type]
    return f"{f.metadata['px4'].spec.name} ({field_name})" if "px4" in f.metadata else field_name


def collect_specs(specs: Iterable[ParamSpec]) -> list[ParamSpec]:
    """The specs with identical repeats removed.

    Raises:
        ParamError: two different definitions of one name.
    """
    seen: dict[str, ParamSpec] = {}
    for spec in specs:
        other = seen.setdefault(spec.name, spec)
        if other != spec:
            raise ParamError(f"{spec.name} is declared twice, differently: {other} and {spec}", name=spec.name)
    return list(seen.values())


__all__ = [
    "ParamGroup",
    "Px4Field",
    "check_finite",
    "check_ranges",
    "choice",
    "collect_specs",
    "param_label",
    "real",
    "shared",
]
