"""Quadrotor airframe description loaded from ``configs/airframes/<name>.toml``.

An :class:`Airframe` is everything the physics kernel (``physics/csrc``) and the onboard inner loop need:
mass and inertia, an X or + quad rotor layout with PX4 numbering, rotor thrust/torque coefficients
(``T_i = k_f w_i^2``, ``Q_i = k_m w_i^2``; seed 000 eq 3, seed 001 eq 11), rotor inertia for the
gyroscopic torque (seed 000 eq 1, seed 004 eq 1), first-order motor lag on rotor speed (seed 004 eq 7),
linear and rotational drag (seed 003 K1..K6, seed 004 k_x..k_r), Cheeseman-Bennett ground effect
(seed 002), a battery, and the default PX4 inner-loop gains tuned for the airframe.

Rotor layout, ``geometry`` in the file (default ``"x"``): PX4 quad X (airframe 10040): rotor 0 front-right,
1 rear-left, 2 front-left, 3 rear-right, each at ``arm_length_m`` from the centre on the diagonals; or PX4 quad +
(``"+"``, seeds 000 and 004): rotor 0 right, 1 left, 2 front, 3 rear, each at ``arm_length_m`` on the body axes.
Rotors 0 and 1 spin CCW seen from above (PX4 ``CA_ROTORi_KM`` > 0: positive yaw reaction moment about FRD z),
2 and 3 CW. The onboard mixer follows the geometry (:mod:`plant_sitl.onboard.allocation`).

Thrust model: a motor command ``u_i`` in [0, 1] sets the rotor-speed setpoint
``w_sp = w_max * sqrt(u_i)``, so static thrust ``k_f w_max^2 u_i`` is linear in ``u_i``. That is PX4's
``THR_MDL_FAC = 0`` (the SITL default): the mixer assumes thrust linear in the motor output, and here it is.
Hence :attr:`Airframe.hover_thrust_normalized` ``= m g / (4 k_f w_max^2)`` is what the vehicle reports as
``MPC_THR_HOVER``.

Motor model, :attr:`Airframe.motor_model`: ``"rotor_speed"`` (a ``[rotor]`` table: the first-order lag
``motor_time_constant_s`` acts on the rotor speed, PX4 SIH-like) or ``"thrust"`` (a ``[motor_first_order]`` +
``[propeller]`` pair: seed 004 eq 7, ``T_i = K w_b / (s + w_b) u_i``, the lag acts on the thrust itself).
The ``[motor_first_order]`` table is shared with ``companion/ftc/qball_model.py`` (configs/airframes/qball_x4.toml):
``gain_n`` K [N per unit PWM], ``bandwidth_rad_s`` w_b, ``max_thrust_n`` T_max, ``yaw_torque_per_thrust_m``
K_psi (tau_i = K_psi T_i, seed 004 section 2.3). The plant's normalized command is ``u = u_pwm / u_pwm,max`` with
``u_pwm,max = T_max / K``, so the static thrust is ``T_max u`` and the kernel's ``k_f = T_max / w_max^2``,
``k_m = K_psi k_f``, ``tau = 1 / w_b``; ``[propeller]`` gives the rotor speed scale w_max (telemetry, battery,
gyroscopic torque), the rotor inertia and radius (ground effect). ``control_rate_hz`` (optional) is the rate of the
kernel's onboard inner loop; without it the loop runs every physics step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from mavlink_bridge.resources import ConfigDirError, config_folder, read_toml
from plant_sitl.onboard.allocation import GEOMETRIES
from plant_sitl.onboard.inner_loops.px4_cascade import InnerLoopGains

Vec3 = tuple[float, float, float]

GRAVITY_M_S2 = 9.80665
ROTOR_SPIN: tuple[float, float, float, float] = (1.0, 1.0, -1.0, -1.0)
"""+1 = CCW seen from above (positive yaw reaction, PX4 KM > 0), -1 = CW; PX4 numbering."""
_ROTOR_DIAGONAL_SIGNS: tuple[tuple[float, float], ...] = ((1.0, 1.0), (-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0))
"""(forward, right) signs of the X rotors 0 FR, 1 RL, 2 FL, 3 RR."""
_ROTOR_AXIS_SIGNS: tuple[tuple[float, float], ...] = ((0.0, 1.0), (0.0, -1.0), (1.0, 0.0), (-1.0, 0.0))
"""(forward, right) of the + rotors 0 right, 1 left, 2 front, 3 rear."""


class AirframeError(ValueError):
    """An airframe file is missing, malformed, or holds an unknown key / wrong type / unphysical value."""


@dataclass(frozen=True, slots=True)
class RotorParams:
    """One rotor + motor (all four are identical)."""

    thrust_coefficient_n_s2: float
    torque_coefficient_n_m_s2: float
    rotor_inertia_kg_m2: float
    max_rotor_speed_rad_s: float
    motor_time_constant_s: float
    rotor_radius_m: float


@dataclass(frozen=True, slots=True)
class MotorFirstOrderParams:
    """Seed 004 eq 7 motor ``T = K w_b / (s + w_b) u`` and eq 8's ``tau_i = K_psi T_i`` (the file's table)."""

    gain_n: float
    bandwidth_rad_s: float
    max_thrust_n: float
    yaw_torque_per_thrust_m: float

    @property
    def max_pwm(self) -> float:
        """The PWM input that gives T_max at steady state (plant command u = 1)."""
        return self.max_thrust_n / self.gain_n


@dataclass(frozen=True, slots=True)
class PropellerParams:
    """What the plant needs beside eq 7 for a first-order-thrust airframe (not in the seed's model)."""

    max_rotor_speed_rad_s: float
    rotor_inertia_kg_m2: float
    rotor_radius_m: float


@dataclass(frozen=True, slots=True)
class DragParams:
    """Linear drag on the air-relative velocity and on the body rates, body axes (FRD)."""

    linear_n_s_m: Vec3
    rotational_n_m_s_rad: Vec3


@dataclass(frozen=True, slots=True)
class GroundEffectParams:
    """Cheeseman-Bennett ground effect ``T_IGE / T_OGE = 1 / (1 - k (R / 4h)^2)``, clamped to ``max_gain``.

    ``h = rotor_plane_height_m - z_ned`` (the vehicle rests at ``z_ned = 0``); tilt is ignored.
    """

    rotor_plane_height_m: float
    coefficient: float
    max_gain: float


@dataclass(frozen=True, slots=True)
class BatteryParams:
    """LiPo pack; current is estimated from rotor aerodynamic power (see environment.Battery)."""

    cells: int
    capacity_mah: float
    full_cell_voltage_v: float
    empty_cell_voltage_v: float
    internal_resistance_ohm: float
    propulsion_efficiency: float
    avionics_current_a: float


@dataclass(frozen=True, slots=True)
class Airframe:
    """A quadrotor airframe (see the module docstring for conventions)."""

    name: str
    description: str
    mass_kg: float
    inertia_kg_m2: Vec3
    arm_length_m: float
    rotor: RotorParams
    drag: DragParams
    ground_effect: GroundEffectParams
    battery: BatteryParams
    inner_loop: InnerLoopGains
    gravity_m_s2: float = GRAVITY_M_S2
    geometry: str = "x"
    """Rotor geometry, "x" or "+" (see the module docstring)."""
    motor_model: str = "rotor_speed"
    """``"rotor_speed"`` or ``"thrust"``: what the first-order motor lag acts on (see the module docstring)."""
    motor_first_order: MotorFirstOrderParams | None = None
    """The seed 004 eq 7 motor the rotor was derived from (``motor_model == "thrust"``), else None."""
    control_rate_hz: float | None = None
    """Onboard inner-loop rate; None: every physics step."""

    @property
    def max_rotor_thrust_n(self) -> float:
        """Static thrust of one rotor at ``u = 1`` out of ground effect."""
        return self.rotor.thrust_coefficient_n_s2 * self.rotor.max_rotor_speed_rad_s**2

    @property
    def max_rotor_torque_n_m(self) -> float:
        """Drag torque of one rotor at ``u = 1``."""
        return self.rotor.torque_coefficient_n_m_s2 * self.rotor.max_rotor_speed_rad_s**2

    @property
    def max_collective_thrust_n(self) -> float:
        """Thrust of all four rotors at ``u = 1`` out of ground effect (thrust_normalized = 1)."""
        return 4.0 * self.max_rotor_thrust_n

    @property
    def hover_thrust_normalized(self) -> float:
        """``m g / (4 k_f w_max^2)``: the collective command that hovers out of ground effect (MPC_THR_HOVER)."""
        return self.mass_kg * self.gravity_m_s2 / self.max_collective_thrust_n

    @property
    def hover_rotor_speed_rad_s(self) -> float:
        """Rotor speed at hover out of ground effect."""
        return self.rotor.max_rotor_speed_rad_s * math.sqrt(self.hover_thrust_normalized)

    @property
    def thrust_to_weight(self) -> float:
        """Maximum collective thrust over weight."""
        return 1.0 / self.hover_thrust_normalized

    @property
    def rotor_positions_frd_m(self) -> tuple[tuple[float, float], ...]:
        """(x forward, y right) of rotors 0..3 in PX4 numbering."""
        if self.geometry == "+":
            return tuple((sx * self.arm_length_m, sy * self.arm_length_m) for sx, sy in _ROTOR_AXIS_SIGNS)
        d = self.arm_length_m / math.sqrt(2.0)
        return tuple((sx * d, sy * d) for sx, sy in _ROTOR_DIAGONAL_SIGNS)

    @property
    def max_roll_torque_n_m(self) -> float:
        """Roll torque with the left rotors at full and the right rotors off (X: two each side, +: one)."""
        if self.geometry == "+":
            return self.max_rotor_thrust_n * self.arm_length_m
        return 2.0 * self.max_rotor_thrust_n * self.arm_length_m / math.sqrt(2.0)

    @property
    def max_yaw_torque_n_m(self) -> float:
        """Yaw torque with one spin pair at full and the other off."""
        return 2.0 * self.max_rotor_torque_n_m

    def ground_effect_gain(self, rotor_plane_height_above_ground_m: float) -> float:
        """Cheeseman-Bennett thrust ratio ``T_IGE / T_OGE`` at rotor-plane height ``h`` above the ground."""
        ge = self.ground_effect
        if ge.coefficient <= 0.0 or self.rotor.rotor_radius_m <= 0.0:
            return 1.0
        h = rotor_plane_height_above_ground_m
        if h <= 0.0:
            return ge.max_gain
        den = 1.0 - ge.coefficient * (self.rotor.rotor_radius_m / (4.0 * h)) ** 2
        return ge.max_gain if den <= 1.0 / ge.max_gain else 1.0 / den


_UNIT_PER_MAX_ROLL = {"x": math.sqrt(2.0), "+": 2.0}
"""One unit of mixer roll torque over the airframe's maximum roll torque (see mixer_torque_per_unit)."""


def mixer_torque_per_unit(airframe: Airframe) -> Vec3:
    """Body torque [N m] per unit of the kernel mixer's normalized roll, pitch and yaw torque (linear range).

    The X mix gives each rotor +-sqrt(1/2) per unit roll/pitch at +-(L/sqrt 2), the + mix +-1 to the two rotors
    at +-L on the axis, and both +-1 per unit yaw: one unit is ``2 L T_max`` about x and y (X:
    ``sqrt(2) * max_roll_torque_n_m``, +: ``2 * max_roll_torque_n_m``) and ``4 Q_max = 2 * max_yaw_torque_n_m``
    about z.
    """
    roll = _UNIT_PER_MAX_ROLL[airframe.geometry] * airframe.max_roll_torque_n_m
    return (roll, roll, 2.0 * airframe.max_yaw_torque_n_m)


def inner_loop_divider_for(airframe: Airframe, dt_s: float) -> int:
    """Physics steps per inner-loop update: the airframe's ``control_rate_hz`` (1 without one).

    Raises:
        ValueError: the rate is not a whole fraction of the physics rate ``1 / dt_s``.
    """
    if airframe.control_rate_hz is None:
        return 1
    ratio = 1.0 / (airframe.control_rate_hz * dt_s)
    if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9:
        raise ValueError(
            f"airframe {airframe.name!r}: control_rate_hz {airframe.control_rate_hz} is not the physics rate "
            f"{1.0 / dt_s:g} Hz divided by a whole number"
        )
    return round(ratio)


def airframes_dir() -> Path:
    """``configs/airframes``, found by :func:`mavlink_bridge.resources.config_folder` (checkout, wheel or override).

    Raises:
        AirframeError: no configs folder was found (the message names every place tried).
    """
    try:
        return config_folder("airframes")
    except ConfigDirError as exc:
        raise AirframeError(str(exc)) from exc


def available_airframes() -> tuple[str, ...]:
    """Names of the airframe files shipped in ``configs/airframes``."""
    return tuple(sorted(p.stem for p in airframes_dir().glob("*.toml")))


def load_airframe(path_or_name: str | Path = "px4_sih_quad") -> Airframe:
    """Load an airframe from a TOML path, or from a bare name in ``configs/airframes``.

    Raises:
        AirframeError: the file is missing or unreadable, or a key is unknown, missing, mistyped or
            unphysical; the message names the file and the key.
    """
    text = str(path_or_name)
    is_name = isinstance(path_or_name, str) and "/" not in text and not text.endswith(".toml")
    path = airframes_dir() / f"{text}.toml" if is_name else Path(path_or_name)
    return _parse(read_toml(path, AirframeError, "airframe"), str(path))


_SECTIONS: dict[str, type] = {
    "rotor": RotorParams,
    "drag": DragParams,
    "ground_effect": GroundEffectParams,
    "battery": BatteryParams,
}
_TOP_LEVEL = ("name", "description", "mass_kg", "inertia_kg_m2", "arm_length_m")
_NON_NEGATIVE = {
    "rotor_inertia_kg_m2",
    "linear_n_s_m",
    "rotational_n_m_s_rad",
    "coefficient",
    "internal_resistance_ohm",
    "avionics_current_a",
    "rotor_plane_height_m",
}


MOTOR_MODELS = ("rotor_speed", "thrust")
_FIRST_ORDER = {"motor_first_order": MotorFirstOrderParams, "propeller": PropellerParams}


def _parse(data: dict[str, Any], source: str) -> Airframe:
    allowed = set(_TOP_LEVEL) | set(_SECTIONS) | set(_FIRST_ORDER) | {"inner_loop", "geometry", "control_rate_hz"}
    for key in data:
        if key not in allowed:
            raise AirframeError(f"{source}: unknown key {key!r}")
    top = {k: _value(data, k, _type_of(Airframe, k), source, "") for k in _TOP_LEVEL}
    first_order = None
    if "motor_first_order" in data:
        if "rotor" in data:
            raise AirframeError(f"{source}: give a [rotor] or a [motor_first_order] table, not both")
        first_order = _section(MotorFirstOrderParams, data["motor_first_order"], source, "motor_first_order")
        data = {**data, "rotor": _rotor_of(first_order, _section(PropellerParams, data.get("propeller"), source,
                                                                 "propeller"))}
    elif "propeller" in data:
        raise AirframeError(f"{source}: a [propeller] table needs a [motor_first_order] table")
    sections = {name: _section(cls, data.get(name), source, name) for name, cls in _SECTIONS.items()}
    rate = _value(data, "control_rate_hz", "float", source, "") if "control_rate_hz" in data else None
    inner = data.get("inner_loop", {})
    if not isinstance(inner, dict):
        raise AirframeError(f"{source}: key 'inner_loop' must be a table")
    try:
        gains = InnerLoopGains.from_dict(inner, f"{source} [inner_loop]")
    except ValueError as exc:
        raise AirframeError(str(exc)) from exc
    geometry = data.get("geometry", "x")
    if geometry not in GEOMETRIES:
        choices = ", ".join(repr(g) for g in GEOMETRIES)
        raise AirframeError(f"{source}: key 'geometry' must be one of {choices}, got {geometry!r}")
    airframe = Airframe(inner_loop=gains, geometry=geometry, **top, **sections, control_rate_hz=rate,
                        motor_model="thrust" if first_order else "rotor_speed", motor_first_order=first_order)
    _check_physical(airframe, source)
    return airframe


def _rotor_of(motor: MotorFirstOrderParams, prop: PropellerParams) -> dict[str, float]:
    """The [rotor] table equivalent to eq 7's motor: static thrust T_max u = k_f w^2, tau_i = K_psi T_i, tau = 1/w_b."""
    w2 = prop.max_rotor_speed_rad_s**2
    return {
        "thrust_coefficient_n_s2": motor.max_thrust_n / w2,
        "torque_coefficient_n_m_s2": motor.yaw_torque_per_thrust_m * motor.max_thrust_n / w2,
        "rotor_inertia_kg_m2": prop.rotor_inertia_kg_m2,
        "max_rotor_speed_rad_s": prop.max_rotor_speed_rad_s,
        "motor_time_constant_s": 1.0 / motor.bandwidth_rad_s,
        "rotor_radius_m": prop.rotor_radius_m,
    }


def _type_of(cls: type, name: str) -> str:
    return next(str(f.type) for f in fields(cls) if f.name == name)


def _section(cls: type, table: Any, source: str, name: str) -> Any:
    if not isinstance(table, dict):
        raise AirframeError(f"{source}: missing table [{name}]")
    names = {f.name for f in fields(cls)}
    for key in table:
        if key not in names:
            raise AirframeError(f"{source}: unknown key {name}.{key!r}")
    return cls(**{f.name: _value(table, f.name, str(f.type), source, name + ".") for f in fields(cls)})


def _value(table: dict[str, Any], key: str, kind: str, source: str, prefix: str) -> Any:
    where = f"{source}: key {prefix}{key!r}"
    if key not in table:
        raise AirframeError(f"{where} is missing")
    v = table[key]
    if kind == "str":
        if not isinstance(v, str):
            raise AirframeError(f"{where} must be a string, got {v!r}")
        return v
    if kind == "int":
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise AirframeError(f"{where} must be a positive integer, got {v!r}")
        return v
    if kind == "Vec3":
        if not isinstance(v, list) or len(v) != 3 or not all(_is_number(x) for x in v):
            raise AirframeError(f"{where} must be a list of 3 numbers, got {v!r}")
        vec = (float(v[0]), float(v[1]), float(v[2]))
        if min(vec) < 0.0 or (key not in _NON_NEGATIVE and min(vec) <= 0.0):
            raise AirframeError(f"{where} must be {'non-negative' if key in _NON_NEGATIVE else 'positive'}")
        return vec
    if not _is_number(v):
        raise AirframeError(f"{where} must be a number, got {v!r}")
    x = float(v)
    if x < 0.0 or (key not in _NON_NEGATIVE and x <= 0.0):
        raise AirframeError(f"{where} must be {'non-negative' if key in _NON_NEGATIVE else 'positive'}, got {x}")
    return x


def _is_number(v: Any) -> bool:
    return not isinstance(v, bool) and isinstance(v, int | float) and math.isfinite(v)


def _check_physical(a: Airframe, source: str) -> None:
    if a.ground_effect.max_gain < 1.0:
        raise AirframeError(f"{source}: key ground_effect.'max_gain' must be >= 1")
    if not 0.0 < a.battery.propulsion_efficiency <= 1.0:
        raise AirframeError(f"{source}: key battery.'propulsion_efficiency' must be in (0, 1]")
    if a.battery.empty_cell_voltage_v >= a.battery.full_cell_voltage_v:
        raise AirframeError(f"{source}: key battery.'empty_cell_voltage_v' must be below full_cell_voltage_v")
    if a.hover_thrust_normalized >= 1.0:
        raise AirframeError(
            f"{source}: key rotor.'max_rotor_speed_rad_s' too low: cannot hover "
            f"(hover thrust {a.hover_thrust_normalized:.2f} of max)"
        )
