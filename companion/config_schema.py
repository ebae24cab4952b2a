"""Config tables -> frozen dataclasses: the shipped TOML is the one source of every default.

Controller and estimator config dataclasses declare fields, types and checks but no default values; every
value comes from a table of ``configs/`` (``configs/controllers/<name>.toml``, ``configs/estimators/<name>.toml``),
found by :func:`mavlink_bridge.resources.config_folder`, so a wheel install and a ``--config-dir`` override read the
same files. :func:`dataclass_from_config` builds a dataclass from a table and names any unknown or missing key and
any value of the wrong type (``mpc.limits.max_jerk_m_s3 must be a number, got 'x'``); :func:`shipped_config`
is the shipped table with some fields overridden (what code and tests use instead of ``Config(field=...)``);
:func:`merge_tables` puts a partial table (a mission's overrides) over a complete one.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

from mavlink_bridge.resources import config_folder, read_toml

T = TypeVar("T")


class ConfigError(ValueError):
    """A config table has an unknown or missing key, or a bad value (the message names it)."""


def merge_tables(base: Mapping[str, Any], extra: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``extra`` laid over it; sub-tables merge key by key, anything else replaces."""
    out = dict(base)
    for key, value in extra.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge_tables(out[key], value)
        else:
            out[key] = value
    return out


def load_toml(path: Any, error: type[ConfigError] = ConfigError) -> dict[str, Any]:
    """One TOML file as a dict; a missing or malformed file raises ``error`` naming it."""
    return read_toml(path, error)


def shipped_table(kind: str, name: str, error: type[ConfigError] = ConfigError) -> dict[str, Any]:
    """``configs/<kind>/<name>.toml`` as a dict (read each call: an edited file or a new --config-dir counts)."""
    folder = config_folder(kind)
    path = folder / f"{name}.toml"
    if not path.is_file():
        known = sorted(p.stem for p in folder.glob("*.toml"))
        raise error(f"no {kind} config {path} (known: {', '.join(known) or 'none'})")
    return load_toml(path, error)


def shipped_config(
    cls: type[T],
    kind: str,
    name: str,
    *path: str,
    error: type[ConfigError] = ConfigError,
    **overrides: Any,
) -> T:
    """``cls`` from the shipped table ``configs/<kind>/<name>.toml`` (its sub-table ``path``), fields overridden.

    An override is a value, a (partial) table for a nested dataclass, or an instance of that dataclass.
    """
    table: Any = shipped_table(kind, name, error)
    table.pop(kind.removesuffix("s"), None)  # the registry key (``controller = "mpc"``), not a field
    for key in path:
        table = table[key]
    where = ".".join((name, *path))
    return dataclass_from_config(cls, merge_tables(table, overrides), where, error)


def _coerce(where: str, key: str, annotation: Any, value: Any, error: type[ConfigError]) -> Any:
    """Convert TOML values to the field's type (lists → tuples, ints → floats, tables → dataclasses)."""
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        options = [a for a in typing.get_args(annotation) if a is not type(None)]
        if len(options) == 1:
            return _coerce(where, key, options[0], value, error)
        return value
    if dataclasses.is_dataclass(annotation) and isinstance(annotation, type):
        if isinstance(value, annotation):
            return value
        if not isinstance(value, Mapping):
            raise error(f"{where}.{key} must be a table, got {value!r}")
        return dataclass_from_config(annotation, value, f"{where}.{key}", error)
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise error(f"{where}.{key} must be a number, got {value!r}")
        return float(value)
    for kind, label in ((int, "an integer"), (bool, "true or false"), (str, "a string")):
        if annotation is kind:
            wrong_bool = kind is int and isinstance(value, bool)
            if wrong_bool or not isinstance(value, kind):
                raise error(f"{where}.{key} must be {label}, got {value!r}")
            return value
    if origin is tuple:
        args = typing.get_args(annotation)
        if isinstance(value, (int, float)) and not isinstance(value, bool) and args and args[-1] is not Ellipsis:
            value = [value] * len(args)  # a scalar weight applies to every axis
        if not isinstance(value, (list, tuple)):
            raise error(f"{where}.{key} must be a list, got {value!r}")
        if args and args[-1] is not Ellipsis and len(value) != len(args):
            raise error(f"{where}.{key} needs {len(args)} entries, got {len(value)}")
        return tuple(_coerce(where, key, float, v, error) for v in value)
    if origin in (dict, Mapping) or annotation in (dict, Mapping):
        if not isinstance(value, Mapping):
            raise error(f"{where}.{key} must be a table, got {value!r}")
        return types.MappingProxyType(dict(value))
    return value


def dataclass_from_config(
    cls: type[T], config: Mapping[str, Any], where: str, error: type[ConfigError] = ConfigError
) -> T:
    """Build the frozen dataclass ``cls`` from a config table; unknown and missing keys name themselves."""
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
    kwargs: dict[str, Any] = {}
    for key, value in config.items():
        if key not in fields:
            raise error(f"{where}: unknown key {key!r}; expected one of {sorted(fields)}")
        kwargs[key] = _coerce(where, key, hints[key], value, error)
    missing = [
        name
        for name, f in fields.items()
        if name not in kwargs and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    ]
    if missing:
        raise error(f"{where}: missing key(s) {', '.join(f'{where}.{m}' for m in missing)}")
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, error):
            raise
        raise error(f"{where}: {exc}") from exc


__all__ = ["ConfigError", "dataclass_from_config", "load_toml", "merge_tables", "shipped_config", "shipped_table"]
