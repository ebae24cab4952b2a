"""The LBMPC nominal model of seed 002 §III-A: 10 states, commanded pitch, roll and thrust as inputs.

State (seed 002 §III-A, NED): x = [x_N, ẋ_N, θ, θ̇, x_E, ẋ_E, φ, φ̇, x_D, ẋ_D]; input
u = [θ_s, φ_s, T_s] = commanded pitch, commanded roll (rad) and normalized thrust — exactly what the
companion sends in SET_ATTITUDE_TARGET; output y = C x = [x_N, θ, x_E, φ, x_D] (seed 002 eq. 2).

Per lateral axis the inner loop's closed-loop attitude response is G(s) = n0 / (s² + d1 s + d0)
from commanded to actual angle (state [angle, angle rate]), and the small-angle translational
coupling in NED/FRD is

* pitch:  ẍ_N = −g θ   (nose up tilts the thrust backwards),
* roll:   ẍ_E = +g φ   (right side down tilts it to the right),
* thrust: ẍ_D = K_T T_hover − K_T T  (K_T T_hover = g for a thrust linear in the command; the
  affine term k is this gravity the hover thrust balances, as ``companion identify`` fits it).

The seed writes the horizontal axes with the opposite pitch sign ("the compass directions should not
be interpreted literally"); here they are NED. The continuous model is discretised exactly (zero-order
hold, ``scipy.linalg.expm``) at ``dt_s`` (0.025 s, 40 Hz). The lateral axes are modelled in the
heading frame of the reference yaw (ψ held fixed, as in the seed).

Parameters come from ``configs/models/<name>.toml`` (the file ``companion identify`` writes)::

    [model]
    airframe = "asctec_pelican"
    source = "identified"          # or "paper"
    dt_s = 0.025
    [model.roll]                   # G(s) = n0 / (s^2 + d1 s + d0), commanded roll -> roll
    n0 = ...
    d1 = ...
    d0 = ...
    [model.pitch]
    n0 = ...
    d1 = ...
    d0 = ...
    [model.thrust]
    k_t_m_s2 = ...                 # vertical acceleration per unit normalized thrust
    hover_thrust_normalized = ...

:func:`paper_lateral_matrices` returns the seed's printed [A_l | B_l] at Δt = 0.025 s and
:func:`paper_form_lateral` rebuilds it from (n0, d1, d0) in the seed's own realisation (observer
canonical attitude states, angle-held translational coupling): n0 = 40, d1 = 8, d0 = 80 reproduce it.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg

from companion.controllers.model import StateSpaceSize
from companion.physics import GRAVITY_M_S2
from mavlink_bridge.resources import config_folder

STATE_NAMES = ("x_n", "v_n", "pitch", "pitch_rate", "x_e", "v_e", "roll", "roll_rate", "x_d", "v_d")
INPUT_NAMES = ("pitch_cmd_rad", "roll_cmd_rad", "thrust_normalized")
OUTPUT_NAMES = ("x_n", "pitch", "x_e", "roll", "x_d")
OUTPUT_STATES = (0, 2, 4, 6, 8)
"""The states C picks (seed 002: y = [x_N θ x_E φ x_D]ᵀ + ε)."""

AXES = ("n", "e", "d")
AXIS_STATES: tuple[tuple[int, ...], ...] = ((0, 1, 2, 3), (4, 5, 6, 7), (8, 9))
"""State indices of each decoupled axis (N: pitch, E: roll, D: thrust)."""
AXIS_INPUT = (0, 1, 2)
SOURCES = ("identified", "paper")
DEFAULT_DT_S = 0.025


class LbmpcModelError(ValueError):
    """A model file or model parameter is invalid; the message names the file and the key."""


@dataclass(frozen=True, slots=True)
class AttitudeResponse:
    """G(s) = n0 / (s² + d1 s + d0): commanded angle → angle (seed 002 §III-A)."""

    n0: float
    d1: float
    d0: float

    def __post_init__(self) -> None:
        for key in ("n0", "d1", "d0"):
            value = getattr(self, key)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
                raise LbmpcModelError(f"{key} must be a positive number (a stable inner loop), got {value!r}")

    @property
    def dc_gain(self) -> float:
        """n0 / d0."""
        return self.n0 / self.d0


PAPER_ATTITUDE = AttitudeResponse(n0=40.0, d1=8.0, d0=80.0)
"""The seed's identified G(s): the continuous system whose ZOH at 0.025 s is its printed A_r, B_r."""


@dataclass(frozen=True, slots=True)
class LbmpcModelParams:
    """The numbers of a model file."""

    airframe: str
    source: str
    dt_s: float
    roll: AttitudeResponse
    pitch: AttitudeResponse
    k_t_m_s2: float
    hover_thrust_normalized: float

    def __post_init__(self) -> None:
        if self.source not in SOURCES:
            raise LbmpcModelError(f"model.source must be one of {SOURCES}, got {self.source!r}")
        if not (math.isfinite(self.dt_s) and self.dt_s > 0.0):
            raise LbmpcModelError(f"model.dt_s must be > 0, got {self.dt_s!r}")
        if not (math.isfinite(self.k_t_m_s2) and self.k_t_m_s2 > 0.0):
            raise LbmpcModelError(f"model.thrust.k_t_m_s2 must be > 0, got {self.k_t_m_s2!r}")
        if not 0.0 < self.hover_thrust_normalized < 1.0:
            raise LbmpcModelError(
                f"model.thrust.hover_thrust_normalized must be in (0, 1), got {self.hover_thrust_normalized!r}"
            )

    @property
    def gravity_offset_m_s2(self) -> float:
        """K_T · T_hover: the vertical affine term (= g when the thrust is linear in the command)."""
        return self.k_t_m_s2 * self.hover_thrust_normalized


def models_dir() -> Path:
    """The ``configs/models`` folder (:func:`mavlink_bridge.resources.config_folder`)."""
    return config_folder("models")


def _table(data: Mapping[str, Any], key: str, where: str, source: str) -> Mapping[str, Any]:
    value = data.get(key)
    if not isinstance(value, Mapping):
        raise LbmpcModelError(f"{source}: missing table [{where}{key}]")
    return value


def _number(table: Mapping[str, Any], key: str, where: str, source: str) -> float:
    value = table.get(key)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise LbmpcModelError(f"{source}: {where}.{key} must be a number, got {value!r}")
    return float(value)


def parse_model_params(data: Mapping[str, Any], source: str = "<model>") -> LbmpcModelParams:
    """Model parameters from a parsed model file; errors name ``source`` and the key."""
    m = _table(data, "model", "", source)
    try:
        axes = {}
        for axis in ("roll", "pitch"):
            t = _table(m, axis, "model.", source)
            axes[axis] = AttitudeResponse(*(_number(t, k, f"model.{axis}", source) for k in ("n0", "d1", "d0")))
        thrust = _table(m, "thrust", "model.", source)
        airframe, src = m.get("airframe"), m.get("source")
        if not isinstance(airframe, str) or not isinstance(src, str):
            raise LbmpcModelError("model.airframe and model.source must be strings")
        return LbmpcModelParams(
            airframe=airframe,
            source=src,
            dt_s=_number(m, "dt_s", "model", source),
            roll=axes["roll"],
            pitch=axes["pitch"],
            k_t_m_s2=_number(thrust, "k_t_m_s2", "model.thrust", source),
            hover_thrust_normalized=_number(thrust, "hover_thrust_normalized", "model.thrust", source),
        )
    except LbmpcModelError as exc:
        if str(exc).startswith(source):
            raise
        raise LbmpcModelError(f"{source}: {exc}") from exc


def load_model_params(name_or_path: str | Path) -> LbmpcModelParams:
    """Read ``configs/models/<name>.toml`` (or a path ending in .toml)."""
    path = Path(name_or_path)
    if path.suffix != ".toml":
        path = models_dir() / f"{name_or_path}.toml"
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError as exc:
        known = sorted(p.stem for p in path.parent.glob("*.toml")) if path.parent.is_dir() else []
        raise LbmpcModelError(f"no model file {path} (known: {', '.join(known) or 'none'})") from exc
    except tomllib.TOMLDecodeError as exc:
        raise LbmpcModelError(f"{path}: not valid TOML: {exc}") from exc
    return parse_model_params(data, str(path))


@dataclass(frozen=True, eq=False)
class LbmpcModel(StateSpaceSize):
    """x⁺ = A x + B u + k, y = C x (seed 002 eqs. 1–3 with h ≡ 0), sampled at ``dt_s``."""

    A: np.ndarray
    B: np.ndarray
    k: np.ndarray
    C: np.ndarray
    dt_s: float
    params: LbmpcModelParams

    @property
    def ny(self) -> int:
        """5."""
        return int(self.C.shape[0])

    @property
    def hover_input(self) -> np.ndarray:
        """The input of a level hover, [0, 0, T_hover]."""
        return np.array([0.0, 0.0, self.params.hover_thrust_normalized])

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """F_N(x, u) = A x + B u + k (seed 002 eq. 3)."""
        x_next: np.ndarray = self.A @ x + self.B @ u + self.k
        return x_next

    def equilibrium(self, position_ned_m: np.ndarray | tuple[float, float, float]) -> np.ndarray:
        """The hover state at a position (heading frame): velocities, angles and rates zero."""
        x = np.zeros(self.nx)
        x[[0, 4, 8]] = position_ned_m
        return x


def continuous_matrices(params: LbmpcModelParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A_c, B_c, k_c) of ẋ = A_c x + B_c u + k_c (see the module docstring)."""
    a = np.zeros((10, 10))
    b = np.zeros((10, 3))
    kc = np.zeros(10)
    g = GRAVITY_M_S2
    for base, resp, sign, col in ((0, params.pitch, -1.0, 0), (4, params.roll, 1.0, 1)):
        a[base, base + 1] = 1.0
        a[base + 1, base + 2] = sign * g
        a[base + 2, base + 3] = 1.0
        a[base + 3, base + 2] = -resp.d0
        a[base + 3, base + 3] = -resp.d1
        b[base + 3, col] = resp.n0
    a[8, 9] = 1.0
    b[9, 2] = -params.k_t_m_s2
    kc[9] = params.gravity_offset_m_s2
    return a, b, kc


def zoh(ac: np.ndarray, bc: np.ndarray, kc: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of ẋ = A_c x + B_c u + k_c (one expm of the augmented system)."""
    n, m = bc.shape
    big = np.zeros((n + m + 1, n + m + 1))
    big[:n, :n] = ac
    big[:n, n : n + m] = bc
    big[:n, n + m] = kc
    e = scipy.linalg.expm(big * dt_s)
    return e[:n, :n].copy(), e[:n, n : n + m].copy(), e[:n, n + m].copy()


def output_matrix() -> np.ndarray:
    """C (5, 10): y = [x_N, θ, x_E, φ, x_D]."""
    c = np.zeros((5, 10))
    c[np.arange(5), OUTPUT_STATES] = 1.0
    return c


def build_model(params: LbmpcModelParams, dt_s: float | None = None) -> LbmpcModel:
    """The discrete nominal model at ``dt_s`` (default: the file's ``dt_s``)."""
    dt = params.dt_s if dt_s is None else float(dt_s)
    if not (math.isfinite(dt) and dt > 0.0):
        raise LbmpcModelError(f"dt_s must be > 0, got {dt_s!r}")
    a, b, k = zoh(*continuous_matrices(params), dt)
    for arr in (a, b, k):  # exact zeros off the axis blocks (the QP relies on the decoupling)
        arr[np.abs(arr) < 1e-300] = 0.0
    return LbmpcModel(A=a, B=b, k=k, C=output_matrix(), dt_s=dt, params=params)


def paper_lateral_matrices() -> np.ndarray:
    """Seed 002's printed [A_l | B_l] (4, 5) at Δt = 0.025 s (its realisation and sign convention)."""
    return np.array(
        [
            [1.0, 0.025, 0.0031, 0.0, 0.0],
            [0.0, 1.0, 0.2453, 0.0, 0.0],
            [0.0, 0.0, 0.7969, 0.0225, 0.01],
            [0.0, 0.0, -1.7976, 0.9767, 0.9921],
        ]
    )


def paper_form_lateral(response: AttitudeResponse, dt_s: float = DEFAULT_DT_S) -> np.ndarray:
    """[A_l | B_l] in the seed's realisation: A_t, B_t C_r = g [Δt²/2, Δt] on the angle, ZOH attitude.

    The attitude states are G's observer canonical form (ẋ₁ = −d1 x₁ + x₂, ẋ₂ = −d0 x₁ + n0 u,
    angle = x₁), the translational coupling holds the angle over the step, and the sign is the
    seed's (+g θ).
    """
    g, dt = GRAVITY_M_S2, float(dt_s)
    ar_c = np.array([[-response.d1, 1.0], [-response.d0, 0.0]])
    br_c = np.array([[0.0], [response.n0]])
    ar, br, _ = zoh(ar_c, br_c, np.zeros(2), dt)
    out = np.zeros((4, 5))
    out[:2, :2] = [[1.0, dt], [0.0, 1.0]]
    out[:2, 2] = [g * dt * dt / 2.0, g * dt]
    out[2:, 2:4] = ar
    out[2:, 4] = br[:, 0]
    return out


def paper_vertical_matrices(k_t_m_s2: float, dt_s: float = DEFAULT_DT_S) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Seed 002's vertical (A_t, B_z, k_z): B_z = −K_T [Δt²/2, Δt]ᵀ, k_z = g [Δt²/2, Δt]ᵀ."""
    dt = float(dt_s)
    col = np.array([dt * dt / 2.0, dt])
    return np.array([[1.0, dt], [0.0, 1.0]]), -k_t_m_s2 * col, GRAVITY_M_S2 * col


__all__ = [
    "AXES",
    "AXIS_INPUT",
    "AXIS_STATES",
    "DEFAULT_DT_S",
    "INPUT_NAMES",
    "OUTPUT_NAMES",
    "OUTPUT_STATES",
    "PAPER_ATTITUDE",
    "SOURCES",
    "STATE_NAMES",
    "AttitudeResponse",
    "LbmpcModel",
    "LbmpcModelError",
    "LbmpcModelParams",
    "build_model",
    "continuous_matrices",
    "load_model_params",
    "models_dir",
    "output_matrix",
    "paper_form_lateral",
    "paper_lateral_matrices",
    "paper_vertical_matrices",
    "parse_model_params",
    "zoh",
]
