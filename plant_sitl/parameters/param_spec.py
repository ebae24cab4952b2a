"""One PX4 parameter's definition: its name, 4-byte type, default, range and enumeration labels.

PX4 (``src/lib/parameters``) keeps each parameter as a 4-byte INT32 or FLOAT32 value with a name of at most 16
characters. REAL32 values are stored rounded to float32 (:func:`to_float32`), so what the table returns is exactly
what a GCS reads over MAVLink; ranges are compared in float32 as well. INT32 ranges must not contain values whose
bytes form a *signaling* NaN as a float32 (CPython < 3.14 quiets those NaNs when converting to float, so they
cannot cross the bytewise-encoded PARAM_VALUE field intact, see :mod:`plant_sitl.server.param_protocol`).
:mod:`plant_sitl.parameters.params` holds the table of them.
"""

from __future__ import annotations

import math
import re
import struct
from dataclasses import dataclass
from enum import IntEnum
from numbers import Integral, Real

from mavlink_bridge.mavlink import mavlink2

ParamValue = int | float

_NAME_RE = re.compile(r"[A-Z][A-Z0-9_]{0,15}")
_INT32_MIN, _INT32_MAX = -(2**31), 2**31 - 1
# Signed int32 values whose bytes are a float32 signaling NaN (exponent all ones, quiet bit clear).
SNAN_INT32_RANGES: tuple[tuple[int, int], ...] = ((-8388607, -4194305), (2139095041, 2143289343))


class ParamType(IntEnum):
    """The two MAV_PARAM_TYPE values PX4 uses."""

    INT32 = mavlink2.MAV_PARAM_TYPE_INT32
    REAL32 = mavlink2.MAV_PARAM_TYPE_REAL32


class ParamError(ValueError):
    """A parameter is unknown, or a value is of the wrong type or out of range.

    Attributes:
        name: The parameter concerned ("" if none).
        value: The value that was refused (None if none).
    """

    def __init__(self, message: str, *, name: str = "", value: object = None) -> None:
        super().__init__(message)
        self.name = name
        self.value = value


def to_float32(value: float) -> float:
    """Round a float to the nearest float32; raises OverflowError beyond the float32 range."""
    return float(struct.unpack("<f", struct.pack("<f", value))[0])


def value_bytes(param_type: ParamType, value: ParamValue) -> bytes:
    """The 4 little-endian bytes PX4 stores for a value (what ``_HASH_CHECK`` and PARAM_VALUE carry)."""
    return struct.pack("<i", int(value)) if param_type is ParamType.INT32 else struct.pack("<f", float(value))


@dataclass(frozen=True, slots=True)
class ParamSpec:
    """Definition of one parameter.

    Args:
        name: Upper-case PX4-style name, 1..16 characters of ``A-Z0-9_``.
        type: INT32 or REAL32.
        default: Value at boot (before airframe defaults and overrides).
        min: Smallest accepted value.
        max: Largest accepted value.
        unit: Unit text as in PX4's parameter metadata ("m/s", "norm", "").
        description: One line saying what the parameter does.
        values: For enumerations: the accepted (value, label) pairs. Any other value is refused.
    """

    name: str
    type: ParamType
    default: ParamValue
    min: ParamValue
    max: ParamValue
    unit: str = ""
    description: str = ""
    values: tuple[tuple[int, str], ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or _NAME_RE.fullmatch(self.name) is None:
            raise ParamError(f"parameter name {self.name!r} must be 1..16 of A-Z, 0-9, _", name=str(self.name))
        try:
            object.__setattr__(self, "type", ParamType(self.type))
        except ValueError:
            raise ParamError(f"{self.name}: unsupported parameter type {self.type!r}", name=self.name) from None
        for field in ("min", "max"):
            object.__setattr__(self, field, self._coerce(getattr(self, field), field))
        if self.min > self.max:
            raise ParamError(f"{self.name}: min {self.min} > max {self.max}", name=self.name)
        if self.type is ParamType.INT32:
            for lo, hi in SNAN_INT32_RANGES:
                if self.min <= hi and lo <= self.max:
                    raise ParamError(
                        f"{self.name}: INT32 range [{self.min}, {self.max}] overlaps [{lo}, {hi}], values whose "
                        "bytes are a float32 signaling NaN and cannot be sent bytewise",
                        name=self.name,
                    )
            labels = tuple((int(v), str(label)) for v, label in self.values)
            if len({v for v, _ in labels}) != len(labels):
                raise ParamError(f"{self.name}: duplicate enumeration values", name=self.name)
            for v, _ in labels:
                if not self.min <= v <= self.max:
                    raise ParamError(f"{self.name}: enum value {v} outside [{self.min}, {self.max}]", name=self.name)
            object.__setattr__(self, "values", labels)
        elif self.values:
            raise ParamError(f"{self.name}: only INT32 parameters can be enumerations", name=self.name)
        object.__setattr__(self, "default", self.check(self.default))

    def _coerce(self, value: object, what: str) -> ParamValue:
        if self.type is ParamType.INT32:
            # bool is accepted as 0/1 so that TOML ``SIM_NOISE_EN = true`` works.
            if not isinstance(value, Integral) or not _INT32_MIN <= int(value) <= _INT32_MAX:
                raise ParamError(f"{self.name}: {what} {value!r} is not an int32", name=self.name, value=value)
            return int(value)
        if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(float(value)):
            raise ParamError(f"{self.name}: {what} {value!r} is not a finite number", name=self.name, value=value)
        try:
            return to_float32(float(value))
        except OverflowError:
            raise ParamError(f"{self.name}: {what} {value!r} exceeds the float32 range", name=self.name) from None

    @property
    def allowed_values(self) -> tuple[int, ...]:
        """Values of an enumeration (empty if any value in [min, max] is accepted)."""
        return tuple(v for v, _ in self.values)

    def label(self, value: int) -> str | None:
        """Label of an enumeration value, or None."""
        return next((label for v, label in self.values if v == value), None)

    def check(self, value: object) -> ParamValue:
        """Validate a value and return it as stored (int, or float rounded to float32).

        Raises:
            ParamError: Wrong type, not finite, out of [min, max], or not an allowed enumeration value.
        """
        kind = "an integer (INT32)" if self.type is ParamType.INT32 else "a finite number (REAL32)"
        try:
            stored = self._coerce(value, "value")
        except ParamError:
            raise ParamError(f"{self.name} = {value!r} refused: expected {kind}", name=self.name, value=value) from None
        if self.values and stored not in self.allowed_values:
            allowed = ", ".join(f"{v} ({label})" for v, label in self.values)
            raise ParamError(f"{self.name} = {value!r} is not one of: {allowed}", name=self.name, value=value)
        if not self.min <= stored <= self.max:
            raise ParamError(
                f"{self.name} = {value!r} is out of range [{self.min:g}, {self.max:g}]", name=self.name, value=value
            )
        return stored


__all__ = ["SNAN_INT32_RANGES", "ParamError", "ParamSpec", "ParamType", "ParamValue", "to_float32", "value_bytes"]
