"""Typed, range-checked parameters of the SITL vehicle, stored the way PX4 stores them.

PX4 (``src/lib/parameters``) keeps each parameter as a 4-byte INT32 or FLOAT32 value. A parameter has a
name of at most 16 characters and sits in an array sorted by name. Its MAVLink ``param_index`` is its
position in that order. ``_HASH_CHECK`` is a CRC32 over every name and its 4 value bytes, taken in index
order (``param_hash_check``). This module copies that model:

* REAL32 values are stored rounded to float32, so :meth:`ParameterTable.get` returns exactly what a GCS
  reads over MAVLink. Ranges are compared in float32 as well.
* INT32 ranges must not contain values whose bytes form a *signaling* NaN as a float32. CPython < 3.14
  quiets those NaNs when converting to float, so they cannot cross the bytewise-encoded PARAM_VALUE
  field intact (see :mod:`plant_sitl.server.param_protocol`).

The PX4 parameters the SITL honours, with their defaults and ranges, are listed in
:mod:`plant_sitl.parameters.param_defaults`; its :func:`~plant_sitl.parameters.param_defaults.default_table`
builds a table of them.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import replace

from plant_sitl.parameters.param_spec import (
    SNAN_INT32_RANGES,
    ParamError,
    ParamSpec,
    ParamType,
    ParamValue,
    to_float32,
    value_bytes,
)

ChangeCallback = Callable[[str, ParamValue], None]
_U32 = 0xFFFFFFFF


def _crc32_part(data: bytes, crc: int) -> int:
    # PX4's crc32part: the reflected 0xEDB88320 CRC with no pre/post inversion; zlib inverts both ends.
    return (zlib.crc32(data, crc ^ _U32) ^ _U32) & _U32


class ParameterTable:
    """All parameters of a vehicle, in PX4 index order (sorted by name).

    Args:
        specs: Parameter definitions; names must be unique.

    Raises:
        ParamError: A duplicate name.
    """

    def __init__(self, specs: Iterable[ParamSpec]) -> None:
        self._specs: list[ParamSpec] = sorted(specs, key=lambda s: s.name)
        self._index: dict[str, int] = {}
        for i, spec in enumerate(self._specs):
            if spec.name in self._index:
                raise ParamError(f"duplicate parameter {spec.name}", name=spec.name)
            self._index[spec.name] = i
        self._values: list[ParamValue] = [s.default for s in self._specs]
        self._callbacks: dict[str, list[ChangeCallback]] = {}

    def __len__(self) -> int:
        return len(self._specs)

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and name in self._index

    def names(self) -> tuple[str, ...]:
        """All names in index order."""
        return tuple(s.name for s in self._specs)

    def items(self) -> tuple[tuple[str, ParamValue], ...]:
        """(name, value) pairs in index order, e.g. for a run log."""
        return tuple((s.name, v) for s, v in zip(self._specs, self._values, strict=True))

    def index_of(self, name: str) -> int:
        """MAVLink index of a parameter (ParamError if unknown)."""
        try:
            return self._index[name]
        except (KeyError, TypeError):
            raise ParamError(f"unknown parameter {name!r}", name=str(name)) from None

    def spec(self, key: int | str) -> ParamSpec:
        """Definition by index or by name (ParamError if there is none)."""
        if isinstance(key, str):
            return self._specs[self.index_of(key)]
        if isinstance(key, bool) or not isinstance(key, int) or not 0 <= key < len(self._specs):
            raise ParamError(f"no parameter at index {key!r} (table has {len(self._specs)})")
        return self._specs[key]

    def get(self, name: str) -> ParamValue:
        """Current value (int for INT32, float32-exact float for REAL32)."""
        return self._values[self.index_of(name)]

    def value_at(self, index: int) -> ParamValue:
        """Current value by index."""
        self.spec(index)
        return self._values[index]

    def is_default(self, name: str) -> bool:
        """True while the value equals the (possibly airframe-set) default."""
        i = self.index_of(name)
        spec = self._specs[i]
        return value_bytes(spec.type, self._values[i]) == value_bytes(spec.type, spec.default)

    def set(self, name: str, value: object) -> ParamValue:
        """Validate and store a value, then call the change callbacks if it changed.

        A callback may veto by raising: the old value is restored, the callbacks that already ran are called
        again with it, and a ParamError carrying the callback's message is raised.

        Returns:
            The stored value.

        Raises:
            ParamError: Unknown name, bad value, or a vetoing callback.
        """
        i = self.index_of(name)
        spec = self._specs[i]
        new = spec.check(value)
        old = self._values[i]
        if value_bytes(spec.type, new) == value_bytes(spec.type, old):
            return new
        self._values[i] = new
        done: list[ChangeCallback] = []
        for callback in self._callbacks.get(spec.name, ()):
            try:
                callback(spec.name, new)
            except Exception as exc:  # a callback is vehicle code: turn any failure into a clean refusal
                self._values[i] = old
                for undo in done:
                    try:
                        undo(spec.name, old)
                    except Exception:  # best effort while restoring the old value
                        pass
                reason = f"{spec.name} = {value!r} refused by the vehicle: {exc}"
                raise ParamError(reason, name=spec.name, value=value) from exc
            done.append(callback)
        return new

    def set_default(self, name: str, value: object) -> ParamValue:
        """Change a default (airframe values). A parameter still at its old default moves to the new one."""
        i = self.index_of(name)
        spec = self._specs[i]
        new_default = spec.check(value)
        was_default = self.is_default(name)
        self._specs[i] = replace(spec, default=new_default)
        if was_default:
            self.set(name, new_default)
        return new_default

    def reset(self, name: str) -> ParamValue:
        """Set a parameter back to its default."""
        return self.set(name, self.spec(name).default)

    def on_change(self, name: str, callback: ChangeCallback) -> None:
        """Call ``callback(name, new_value)`` after every change of a parameter (ParamError if unknown)."""
        self._callbacks.setdefault(self.spec(name).name, []).append(callback)

    def hash_check(self) -> int:
        """PX4's ``_HASH_CHECK``: CRC32 (crc32part) over each name and its 4 value bytes, in index order.

        A result whose bytes would be a float32 signaling NaN gets the quiet bit set so that it survives the
        float field of PARAM_VALUE (see the module docstring).
        """
        crc = 0
        for spec, value in zip(self._specs, self._values, strict=True):
            crc = _crc32_part(spec.name.encode("ascii"), crc)
            crc = _crc32_part(value_bytes(spec.type, value), crc)
        if (crc & 0x7F800000) == 0x7F800000 and crc & 0x007FFFFF and not crc & 0x00400000:
            crc |= 0x00400000
        return crc

    def apply_overrides(self, overrides: Mapping[str, object], source: str) -> None:
        """Apply {name: value} from a TOML file or the command line, all or nothing.

        Strings are parsed (INT32: an integer or an enumeration label, any case; REAL32: a float).

        Raises:
            ParamError: Naming the source and every bad key and value.
        """
        errors: list[str] = []
        staged: list[tuple[str, ParamValue]] = []
        for key, raw in overrides.items():
            if key not in self:
                errors.append(f"{source}: unknown parameter {key!r}")
                continue
            spec = self.spec(key)
            try:
                staged.append((key, spec.check(_parse_text(spec, raw))))
            except ParamError as exc:
                errors.append(f"{source}: {exc}")
        if errors:
            raise ParamError("; ".join(errors), name=str(next(iter(overrides), "")))
        for key, value in staged:
            try:
                self.set(key, value)
            except ParamError as exc:
                raise ParamError(f"{source}: {exc}", name=key, value=value) from exc


def _parse_text(spec: ParamSpec, raw: object) -> object:
    if not isinstance(raw, str):
        return raw
    text = raw.strip()
    try:
        if spec.type is ParamType.REAL32:
            return float(text)
        for value, label in spec.values:
            if label.lower() == text.lower():
                return value
        return int(text, 0)
    except ValueError:
        reason = f"{spec.name} = {raw!r} cannot be parsed as {spec.type.name}"
        raise ParamError(reason, name=spec.name, value=raw) from None


__all__ = [
    "SNAN_INT32_RANGES",
    "ChangeCallback",
    "ParamError",
    "ParamSpec",
    "ParamType",
    "ParamValue",
    "ParameterTable",
    "to_float32",
    "value_bytes",
]
