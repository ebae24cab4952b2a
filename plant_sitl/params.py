"""Typed, range-checked parameters of the SITL vehicle, stored the way PX4 stores them.

PX4 (``src/lib/parameters``) keeps each parameter as a 4-byte INT32 or FLOAT32 value. A parameter has a
name of at most 16 characters and sits in an array sorted by name. Its MAVLink ``param_index`` is its
position in that order. ``_HASH_CHECK`` is a CRC32 over every name and its 4 value bytes, taken in index
order (``param_hash_check``). This module copies that model:

* REAL32 values are stored rounded to float32, so :meth:`ParameterTable.get` returns exactly what a GCS
  reads over MAVLink. Ranges are compared in float32 as well.
* INT32 ranges must not contain values whose bytes form a *signaling* NaN as a float32. CPython < 3.14
  quiets those NaNs when converting to float, so they cannot cross the bytewise-encoded PARAM_VALUE
  field intact (see :mod:`plant_sitl.param_protocol`).

:func:`default_px4_parameters` lists every PX4 parameter this SITL honours (PX4 ``main`` defaults, with
``rc.mc_defaults`` overrides) and the simulator's own ``SIM_*`` parameters (wind, disturbance, faults).
"""

from __future__ import annotations

import math
import re
import struct
import zlib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, replace
from enum import IntEnum
from numbers import Integral, Real

from mavlink_bridge.mavlink import mavlink2

ParamValue = int | float
ChangeCallback = Callable[[str, ParamValue], None]

_NAME_RE = re.compile(r"[A-Z][A-Z0-9_]{0,15}")
_INT32_MIN, _INT32_MAX = -(2**31), 2**31 - 1
_U32 = 0xFFFFFFFF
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


def _crc32_part(data: bytes, crc: int) -> int:
    # PX4's crc32part: the reflected 0xEDB88320 CRC with no pre/post inversion; zlib inverts both ends.
    return (zlib.crc32(data, crc ^ _U32) ^ _U32) & _U32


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

    @classmethod
    def px4_default(cls) -> ParameterTable:
        """A table of :func:`default_px4_parameters`."""
        return cls(default_px4_parameters())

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


def _f(name: str, default: float, lo: float, hi: float, unit: str, description: str) -> ParamSpec:
    return ParamSpec(name, ParamType.REAL32, default, lo, hi, unit, description)


def _i(name: str, default: int, lo: int, hi: int, unit: str, description: str) -> ParamSpec:
    return ParamSpec(name, ParamType.INT32, default, lo, hi, unit, description)


def _e(name: str, default: int, values: Mapping[int, str], description: str) -> ParamSpec:
    return ParamSpec(name, ParamType.INT32, default, min(values), max(values), "", description, tuple(values.items()))


_OFF_ON = {0: "Disabled", 1: "Enabled"}


def default_px4_parameters() -> list[ParamSpec]:
    """Every parameter the SITL honours, with PX4 defaults and ranges.

    Where PX4 declares no bound, a generous bound is chosen here. ``rc.mc_defaults`` values are used for
    NAV_ACC_RAD (2 m), RTL_RETURN_ALT (30 m) and RTL_DESCEND_ALT (10 m); an indoor airframe may lower them
    with :meth:`ParameterTable.set_default`. MPC_THR_HOVER keeps PX4's 0.5 and the vehicle replaces it
    with the airframe's true hover thrust.
    """
    return [
        # Commander, failsafe and system (commander_params.yaml, navigator, mavlink).
        _f("COM_OF_LOSS_T", 1.0, 0, 60, "s", "Offboard signal loss timeout before COM_OBL_RC_ACT"),
        _e(
            "COM_OBL_RC_ACT",
            0,
            {
                0: "Position",
                1: "Altitude",
                2: "Stabilized",
                3: "Return",
                4: "Land",
                5: "Hold",
                6: "Terminate",
                7: "Disarm",
            },
            "Offboard loss action (0-2 fall back to NAV_RCL_ACT when manual control is also lost)",
        ),
        _e(
            "NAV_RCL_ACT",
            2,
            {1: "Hold", 2: "Return", 3: "Land", 5: "Terminate", 6: "Disarm", 7: "Hold (no failsafe)"},
            "Manual control loss action (no RC in SITL: always lost)",
        ),
        _e(
            "NAV_DLL_ACT",
            0,
            {0: "Disabled", 1: "Hold", 2: "Return", 3: "Land", 5: "Terminate", 6: "Disarm"},
            "GCS connection loss action",
        ),
        _i("COM_DL_LOSS_T", 10, 5, 300, "s", "GCS heartbeat loss timeout before NAV_DLL_ACT"),
        _f("COM_DISARM_LAND", 2.0, -1, 60, "s", "Auto-disarm delay after landing (<= 0 disables)"),
        _f("COM_DISARM_PRFLT", 10.0, -1, 60, "s", "Auto-disarm if no takeoff this long after arming (<= 0 disables)"),
        _f("COM_FAIL_ACT_T", 5.0, 0, 25, "s", "Hold this long after a failsafe triggers, then act (0: at once)"),
        _e(
            "COM_RC_IN_MODE",
            1,
            {
                0: "RC only",
                1: "MAVLink only",
                2: "RC or MAVLink with fallback",
                3: "RC or MAVLink keep first",
                4: "Disable manual control",
            },
            "Manual control source (SITL sets 1; this SITL has no RC)",
        ),
        _e(
            "COM_ARM_WO_GPS",
            1,
            {0: "Deny arming", 1: "Allow arming (with warning)", 2: "Allow arming (no warning)"},
            "Arming without GNSS",
        ),
        _e("SYS_FAILURE_EN", 0, _OFF_ON, "Allow failure injection with MAV_CMD_INJECT_FAILURE"),
        _i("SYS_AUTOSTART", 10040, 0, 9999999, "", "Airframe id (10040 = sihsim_quadx)"),
        _i("MAV_SYS_ID", 1, 1, 250, "", "MAVLink system id of the vehicle"),
        # Mission, takeoff and return (navigator).
        _f("MIS_TAKEOFF_ALT", 2.5, 0, 1000, "m", "Takeoff altitude above home when the command gives none"),
        _f("NAV_ACC_RAD", 2.0, 0.05, 200, "m", "Mission waypoint acceptance radius (rc.mc_defaults 2 m)"),
        _f("RTL_RETURN_ALT", 30.0, 0, 1000, "m", "Return altitude above home (rc.mc_defaults 30 m)"),
        _f("RTL_DESCEND_ALT", 10.0, 0, 1000, "m", "Return loiter altitude above home before landing"),
        _f("RTL_LAND_DELAY", 0.0, -1, 300, "s", "Loiter time at RTL_DESCEND_ALT before landing (-1: never land)"),
        # Multicopter position control (mc_pos_control).
        _f("MPC_THR_HOVER", 0.5, 0.1, 0.8, "norm", "Hover thrust (the vehicle sets the airframe's true value)"),
        _f("MPC_THR_MIN", 0.12, 0.05, 0.5, "norm", "Minimum collective thrust in climb-rate modes"),
        _f("MPC_THR_MAX", 1.0, 0, 1, "norm", "Maximum collective thrust in climb-rate modes"),
        _f("MPC_TILTMAX_AIR", 45.0, 20, 89, "deg", "Maximum tilt in velocity/acceleration controlled modes"),
        _f("MPC_XY_P", 0.95, 0, 2, "", "Horizontal position gain (m/s per m)"),
        _f("MPC_Z_P", 1.0, 0.1, 1.5, "", "Vertical position gain (m/s per m)"),
        _f("MPC_XY_VEL_P_ACC", 1.8, 1.2, 5, "", "Horizontal velocity P gain (m/s^2 per m/s)"),
        _f("MPC_XY_VEL_I_ACC", 0.4, 0, 60, "", "Horizontal velocity I gain (m/s^2 per m)"),
        _f("MPC_XY_VEL_D_ACC", 0.2, 0.1, 2, "", "Horizontal velocity D gain (m/s^2 per m/s^2)"),
        _f("MPC_Z_VEL_P_ACC", 4.0, 2, 15, "", "Vertical velocity P gain (m/s^2 per m/s)"),
        _f("MPC_Z_VEL_I_ACC", 2.0, 0.2, 3, "", "Vertical velocity I gain (m/s^2 per m)"),
        _f("MPC_Z_VEL_D_ACC", 0.0, 0, 2, "", "Vertical velocity D gain (m/s^2 per m/s^2)"),
        _f("MPC_XY_VEL_MAX", 12.0, 0, 20, "m/s", "Maximum horizontal velocity, all modes"),
        _f("MPC_Z_VEL_MAX_UP", 3.0, 0.5, 8, "m/s", "Maximum ascent velocity (offboard and manual)"),
        _f("MPC_Z_VEL_MAX_DN", 1.5, 0.5, 4, "m/s", "Maximum descent velocity (offboard and manual)"),
        _f("MPC_XY_CRUISE", 5.0, 3, 20, "m/s", "Horizontal speed in autonomous modes"),
        _f("MPC_Z_V_AUTO_UP", 3.0, 0.5, 8, "m/s", "Ascent speed in autonomous modes"),
        _f("MPC_Z_V_AUTO_DN", 1.5, 0.5, 4, "m/s", "Descent speed in autonomous modes"),
        _f("MPC_LAND_SPEED", 0.7, 0.6, 5, "m/s", "Descent speed below MPC_LAND_ALT2"),
        _f("MPC_LAND_ALT1", 10.0, 0, 122, "m", "Below this height descent slows towards MPC_LAND_SPEED"),
        _f("MPC_LAND_ALT2", 5.0, 0, 122, "m", "Below this height descent is MPC_LAND_SPEED"),
        _f("MPC_ACC_HOR", 3.0, 2, 15, "m/s^2", "Horizontal acceleration in autonomous modes"),
        _f("MPC_TKO_SPEED", 1.5, 1, 5, "m/s", "Takeoff climb rate"),
        _f("MPC_YAWRAUTO_MAX", 60.0, 5, 360, "deg/s", "Maximum yaw rate in autonomous modes"),
        # Multicopter attitude and rate control (mc_att_control, mc_rate_control), control allocation.
        _f("MC_ROLL_P", 4.0, 0, 12, "", "Roll attitude gain (rad/s per rad)"),
        _f("MC_PITCH_P", 4.0, 0, 12, "", "Pitch attitude gain (rad/s per rad)"),
        _f("MC_YAW_P", 2.8, 0, 5, "", "Yaw attitude gain (rad/s per rad)"),
        _f("MC_YAW_WEIGHT", 0.4, 0, 1, "", "Yaw priority relative to roll/pitch in the attitude error"),
        _f("MC_ROLLRATE_MAX", 220.0, 0, 1800, "deg/s", "Roll rate limit of the attitude loop"),
        _f("MC_PITCHRATE_MAX", 220.0, 0, 1800, "deg/s", "Pitch rate limit of the attitude loop"),
        _f("MC_YAWRATE_MAX", 200.0, 0, 1800, "deg/s", "Yaw rate limit of the attitude loop"),
        _f("MC_ROLLRATE_P", 0.15, 0.01, 0.5, "", "Roll rate P gain"),
        _f("MC_ROLLRATE_I", 0.2, 0, 10, "", "Roll rate I gain"),
        _f("MC_ROLLRATE_D", 0.003, 0, 0.01, "", "Roll rate D gain"),
        _f("MC_ROLLRATE_FF", 0.0, 0, 10, "", "Roll rate feed-forward"),
        _f("MC_ROLLRATE_K", 1.0, 0.01, 5, "", "Roll rate controller gain (scales P, I, D)"),
        _f("MC_RR_INT_LIM", 0.3, 0, 10, "", "Roll rate integrator limit (normalized torque)"),
        _f("MC_PITCHRATE_P", 0.15, 0.01, 0.6, "", "Pitch rate P gain"),
        _f("MC_PITCHRATE_I", 0.2, 0, 10, "", "Pitch rate I gain"),
        _f("MC_PITCHRATE_D", 0.003, 0, 1, "", "Pitch rate D gain"),
        _f("MC_PITCHRATE_FF", 0.0, 0, 10, "", "Pitch rate feed-forward"),
        _f("MC_PITCHRATE_K", 1.0, 0.01, 5, "", "Pitch rate controller gain (scales P, I, D)"),
        _f("MC_PR_INT_LIM", 0.3, 0, 10, "", "Pitch rate integrator limit (normalized torque)"),
        _f("MC_YAWRATE_P", 0.2, 0, 0.6, "", "Yaw rate P gain"),
        _f("MC_YAWRATE_I", 0.1, 0, 10, "", "Yaw rate I gain"),
        _f("MC_YAWRATE_D", 0.0, 0, 1, "", "Yaw rate D gain"),
        _f("MC_YAWRATE_FF", 0.0, 0, 10, "", "Yaw rate feed-forward"),
        _f("MC_YAWRATE_K", 1.0, 0.01, 5, "", "Yaw rate controller gain (scales P, I, D)"),
        _f("MC_YR_INT_LIM", 0.3, 0, 10, "", "Yaw rate integrator limit (normalized torque)"),
        _f("MC_YAW_TQ_CUTOFF", 2.0, 0, 10, "Hz", "Low-pass cutoff on the yaw torque setpoint (0 disables)"),
        _f("IMU_GYRO_CUTOFF", 40.0, 0, 1000, "Hz", "Gyro low-pass cutoff for the rate loop (0 disables)"),
        _f("IMU_DGYRO_CUTOFF", 20.0, 0, 1000, "Hz", "Cutoff of the gyro derivative used by the rate D term"),
        _f("THR_MDL_FAC", 0.0, 0, 1, "", "Thrust model factor f: rel_thrust = f*s^2 + (1-f)*s"),
        # Simulator: wind, gusts, turbulence.
        _f("SIM_WIND_N", 0.0, -30, 30, "m/s", "Steady wind velocity, north component (air moves north)"),
        _f("SIM_WIND_E", 0.0, -30, 30, "m/s", "Steady wind velocity, east component"),
        _f("SIM_WIND_D", 0.0, -10, 10, "m/s", "Steady wind velocity, down component"),
        _f("SIM_GUST_T0", 0.0, 0, 36000, "s", "Start time of the 1-cos gust"),
        _f("SIM_GUST_DUR", 0.0, 0, 600, "s", "Duration of the 1-cos gust (0: no gust)"),
        _f("SIM_GUST_N", 0.0, -30, 30, "m/s", "Gust peak, north: v = peak/2 * (1 - cos(2 pi (t - T0) / DUR))"),
        _f("SIM_GUST_E", 0.0, -30, 30, "m/s", "Gust peak, east"),
        _f("SIM_GUST_D", 0.0, -10, 10, "m/s", "Gust peak, down"),
        _f("SIM_TURB_INT", 0.0, 0, 10, "m/s", "Dryden turbulence intensity sigma (0: off)"),
        _f("SIM_TURB_LEN", 0.0, 0, 1000, "m", "Dryden length scale (0: MIL-F-8785C low-altitude scale from height)"),
        # Simulator: bounded disturbance of seed 003, sigma = a sin(omega t) + N(0, s^2), clipped to the bounds.
        _f("SIM_DIST_F_BND", 0.0, 0, 100, "N", "Bound epsilon_D on the force disturbance norm (0: none)"),
        _f("SIM_DIST_T_BND", 0.0, 0, 10, "N m", "Bound epsilon_d on the torque disturbance norm (0: none)"),
        _f("SIM_DIST_AMP", 0.0, 0, 100, "", "Amplitude a of the periodic term (N for force, N m for torque)"),
        _f("SIM_DIST_OMG", 0.0, 0, 1000, "rad/s", "Angular frequency omega of the periodic disturbance term"),
        _f("SIM_DIST_SIG", 0.0, 0, 100, "", "Standard deviation s of the Gaussian disturbance term"),
        # Simulator: faults.
        _f("SIM_MOT0_EFF", 1.0, 0, 1, "norm", "Effectiveness of motor 0 (1 healthy, 0 failed)"),
        _f("SIM_MOT1_EFF", 1.0, 0, 1, "norm", "Effectiveness of motor 1 (1 healthy, 0 failed)"),
        _f("SIM_MOT2_EFF", 1.0, 0, 1, "norm", "Effectiveness of motor 2 (1 healthy, 0 failed)"),
        _f("SIM_MOT3_EFF", 1.0, 0, 1, "norm", "Effectiveness of motor 3 (1 healthy, 0 failed)"),
        _i("SIM_MOT_FAIL_IDX", -1, -1, 3, "", "Motor that fails at SIM_MOT_FAIL_T (-1: none)"),
        _f("SIM_MOT_FAIL_T", -1.0, -1, 36000, "s", "Time of the scheduled motor failure (-1: none)"),
        _f("SIM_MOT_FAIL_EFF", 0.0, 0, 1, "norm", "Effectiveness left to the motor after the scheduled failure"),
        # Simulator: model options.
        _f("SIM_GE_COEF", -1.0, -1, 10, "", "Ground effect coefficient (-1: airframe default, 0: off)"),
        _f("SIM_MASS_SCALE", 1.0, 0.5, 2.0, "", "True mass / airframe mass (model uncertainty; 1: nominal)"),
        _e("SIM_NOISE_EN", 1, _OFF_ON, "Sensor noise (SIH-like Gaussian IMU noise)"),
        _i("SIM_SEED", 1234, 0, 2_000_000_000, "", "Seed of every random process in the simulation"),
        # Later issues add 1 = CFO-MCC, 2 = attitude MPC, 3 = SMC, 4 = backstepping; until then they are refused.
        _e("SIM_INNER_LOOP", 0, {0: "PX4-like cascaded attitude P + rate PID"}, "Inner-loop controller of the vehicle"),
    ]


__all__ = [
    "SNAN_INT32_RANGES",
    "ChangeCallback",
    "ParamError",
    "ParamSpec",
    "ParamType",
    "ParamValue",
    "ParameterTable",
    "default_px4_parameters",
    "to_float32",
    "value_bytes",
]
