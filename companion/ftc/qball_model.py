"""Qball-X4 model of seed 004 §2 with per-rotor effectiveness α_i (eq. 65), and its airframe loader.

* Rigid body: the close-to-hover model (4) of the chapter (position in the inertial frame, Euler angles
  and their rates, drag k_x..k_ψ), without the gyroscopic J_T Ω term (the model carries thrusts, not
  rotor speeds; J_T of a 10-inch propeller is ~1e-5 kg m², negligible next to J).
* Geometry "+" (§2.3, eq. 8): rotor 1 back, 2 front (CW), 3 left, 4 right (CCW);
  u_z = ΣT_i, u_θ = L(T1 − T2), u_φ = L(T3 − T4), u_ψ = K_ψ(T1 + T2 − T3 − T4).
* Motors (eq. 7): T_i = K ω/(s + ω) (α_i u_i), the fault acting on the PWM input as in eq. 65.

State vector (16): ``[x, y, z, θ, φ, ψ, ẋ, ẏ, ż, θ̇, φ̇, ψ̇, T1, T2, T3, T4]`` (z up, metres, radians,
newtons). Inputs: PWM ``u`` (4), dimensionless, thrust K u at steady state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg

from mavlink_bridge import resources

GRAVITY_M_S2 = 9.81
"""g as the chapter's Qball-X4 literature uses it."""

N_STATE = 16
IDX_POS = slice(0, 3)
IDX_ANG = slice(3, 6)
IDX_VEL = slice(6, 9)
IDX_RATE = slice(9, 12)
IDX_THRUST = slice(12, 16)


class QballModelError(ValueError):
    """A Qball airframe file is missing, malformed, or holds an unknown / unphysical value."""


@dataclass(frozen=True, slots=True)
class QballParams:
    """Physical parameters of the Qball-X4 (see configs/airframes/qball_x4.toml for the sources)."""

    mass_kg: float
    inertia_kg_m2: tuple[float, float, float]
    arm_length_m: float
    motor_gain_n: float
    motor_bandwidth_rad_s: float
    max_thrust_n: float
    yaw_torque_per_thrust_m: float
    linear_drag_n_s_m: tuple[float, float, float]
    rotational_drag_n_m_s_rad: tuple[float, float, float]
    control_rate_hz: float = 200.0
    gravity_m_s2: float = GRAVITY_M_S2

    @property
    def max_pwm(self) -> float:
        """u_max: the PWM giving T_max at steady state (T = K u, eq. 9)."""
        return self.max_thrust_n / self.motor_gain_n

    @property
    def hover_thrust_per_rotor_n(self) -> float:
        """The thrust m g / 4 each rotor carries in hover (eq. 81's first term times K)."""
        return self.mass_kg * self.gravity_m_s2 / 4.0

    def mixer(self) -> np.ndarray:
        """4x4 matrix M of eq. 8: [u_z, u_θ, u_φ, u_ψ] = M T."""
        L, kp = self.arm_length_m, self.yaw_torque_per_thrust_m
        return np.array([[1.0, 1.0, 1.0, 1.0], [L, -L, 0.0, 0.0], [0.0, 0.0, L, -L], [kp, kp, -kp, -kp]])

    def allocation(self) -> np.ndarray:
        """M⁻¹: rotor thrusts from [u_z, u_θ, u_φ, u_ψ] (closed form of the eq. 8 inverse)."""
        L, kp = self.arm_length_m, self.yaw_torque_per_thrust_m
        return np.array(
            [
                [0.25, 0.5 / L, 0.0, 0.25 / kp],
                [0.25, -0.5 / L, 0.0, 0.25 / kp],
                [0.25, 0.0, 0.5 / L, -0.25 / kp],
                [0.25, 0.0, -0.5 / L, -0.25 / kp],
            ]
        )


_TOP = {"name", "description", "geometry", "mass_kg", "inertia_kg_m2", "arm_length_m", "control_rate_hz"}
_MOTOR = {"gain_n", "bandwidth_rad_s", "max_thrust_n", "yaw_torque_per_thrust_m"}
_DRAG = {"linear_n_s_m", "rotational_n_m_s_rad"}
_PLANT_ONLY = {"propeller", "ground_effect", "battery", "inner_loop"}
"""Tables only the SITL plant reads (plant_sitl.physics.airframe): checked to be tables, otherwise ignored here."""


def qball_airframe_path() -> Path:
    """configs/airframes/qball_x4.toml, from the shared configs locator (:mod:`mavlink_bridge.resources`)."""
    candidate = resources.config_folder("airframes") / "qball_x4.toml"
    if not candidate.is_file():
        raise QballModelError(f"no qball_x4.toml in {candidate.parent}")
    return candidate


def _positive(table: dict[str, Any], key: str, where: str) -> float:
    if key not in table:
        raise QballModelError(f"{where}: key {key!r} is missing")
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
        raise QballModelError(f"{where}: key {key!r} must be a positive number, got {v!r}")
    return float(v)


def _vec3(table: dict[str, Any], key: str, where: str, *, allow_zero: bool) -> tuple[float, float, float]:
    v = table.get(key)
    if not isinstance(v, list) or len(v) != 3:
        raise QballModelError(f"{where}: key {key!r} must be a list of 3 numbers, got {v!r}")
    out = []
    for e in v:
        ok = not isinstance(e, bool) and isinstance(e, int | float) and math.isfinite(e)
        if not ok or e < 0 or (e == 0 and not allow_zero):
            raise QballModelError(f"{where}: key {key!r} holds an invalid entry {e!r}")
        out.append(float(e))
    return out[0], out[1], out[2]


def _table(data: dict[str, Any], name: str, allowed: set[str], where: str) -> dict[str, Any]:
    t = data.get(name)
    if not isinstance(t, dict):
        raise QballModelError(f"{where}: missing table [{name}]")
    for key in t:
        if key not in allowed:
            raise QballModelError(f"{where}: unknown key {name}.{key!r}")
    return t


def parse_qball_airframe(data: dict[str, Any], where: str = "<qball airframe>") -> QballParams:
    """Build :class:`QballParams` from a parsed qball_x4-style TOML table; errors name the key."""
    for key in data:
        if key not in _TOP | {"motor_first_order", "drag"} | _PLANT_ONLY:
            raise QballModelError(f"{where}: unknown key {key!r}")
        if key in _PLANT_ONLY and not isinstance(data[key], dict):
            raise QballModelError(f"{where}: key {key!r} must be a table")
    if data.get("geometry") != "+":
        raise QballModelError(f"{where}: key 'geometry' must be \"+\" (seed 004 §2.3), got {data.get('geometry')!r}")
    motor = _table(data, "motor_first_order", _MOTOR, where)
    drag = _table(data, "drag", _DRAG, where)
    return QballParams(
        mass_kg=_positive(data, "mass_kg", where),
        inertia_kg_m2=_vec3(data, "inertia_kg_m2", where, allow_zero=False),
        arm_length_m=_positive(data, "arm_length_m", where),
        motor_gain_n=_positive(motor, "gain_n", where),
        motor_bandwidth_rad_s=_positive(motor, "bandwidth_rad_s", where),
        max_thrust_n=_positive(motor, "max_thrust_n", where),
        yaw_torque_per_thrust_m=_positive(motor, "yaw_torque_per_thrust_m", where),
        linear_drag_n_s_m=_vec3(drag, "linear_n_s_m", where, allow_zero=True),
        rotational_drag_n_m_s_rad=_vec3(drag, "rotational_n_m_s_rad", where, allow_zero=True),
        control_rate_hz=_positive(data, "control_rate_hz", where),
    )


def load_qball_airframe(path: str | Path | None = None) -> QballParams:
    """Load configs/airframes/qball_x4.toml (or ``path``) into :class:`QballParams`."""
    p = qball_airframe_path() if path is None else Path(path)
    return parse_qball_airframe(resources.read_toml(p, QballModelError, "airframe"), str(p))


def check_alpha(alpha: np.ndarray | tuple[float, ...] | list[float]) -> np.ndarray:
    """α as a float array of 4 entries in [0, 1]; anything else is a named error."""
    a = np.asarray(alpha, dtype=float)
    if a.shape != (4,) or not np.all(np.isfinite(a)) or np.any(a < 0.0) or np.any(a > 1.0):
        raise QballModelError(f"alpha must be 4 effectiveness factors in [0, 1], got {alpha!r}")
    return a


class QballModel:
    """The §2 model, eq. 4 + 7 + 8, with the α fault of eq. 65 on the PWM inputs."""

    def __init__(self, params: QballParams) -> None:
        self.p = params
        self._M = params.mixer()
        self._J = np.asarray(params.inertia_kg_m2)
        self._kv = np.asarray(params.linear_drag_n_s_m)
        self._kw = np.asarray(params.rotational_drag_n_m_s_rad)

    def hover_state(self, position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
        """At rest at ``position_m`` with every motor at its hover thrust."""
        x = np.zeros(N_STATE)
        x[IDX_POS] = position_m
        x[IDX_THRUST] = self.p.hover_thrust_per_rotor_n
        return x

    def body_accelerations(self, x: np.ndarray, thrust_n: np.ndarray) -> np.ndarray:
        """[ẍ, ÿ, z̈, θ̈, φ̈, ψ̈] of eq. 4 for the rotor thrusts ``thrust_n`` (the same map the MHE uses)."""
        th, ph, ps = x[3], x[4], x[5]
        dth, dph, dps = x[9], x[10], x[11]
        uz, uth, uph, ups = self._M @ thrust_n
        m, (jx, jy, jz) = self.p.mass_kg, self._J
        cph, sph, cth, sth = math.cos(ph), math.sin(ph), math.cos(th), math.sin(th)
        cps, sps = math.cos(ps), math.sin(ps)
        acc = np.empty(6)
        acc[0] = (uz * (cph * sth * cps + sph * sps) - self._kv[0] * x[6]) / m
        acc[1] = (uz * (cph * sth * sps - sph * cps) - self._kv[1] * x[7]) / m
        acc[2] = (uz * cph * cth - self._kv[2] * x[8]) / m - self.p.gravity_m_s2
        acc[3] = (uth + (jy - jz) * dph * dps - self._kw[0] * dth) / jx
        acc[4] = (uph + (jz - jx) * dth * dps - self._kw[1] * dph) / jy
        acc[5] = (ups + (jx - jy) * dth * dph - self._kw[2] * dps) / jz
        return acc

    def derivative(self, x: np.ndarray, pwm: np.ndarray, alpha: np.ndarray) -> np.ndarray:
        """ẋ for state ``x``, PWM inputs ``pwm`` and effectiveness ``alpha`` (eq. 65: T driven by α u)."""
        dx = np.empty(N_STATE)
        dx[0:6] = x[6:12]
        dx[6:12] = self.body_accelerations(x, x[IDX_THRUST])
        dx[IDX_THRUST] = self.p.motor_bandwidth_rad_s * (self.p.motor_gain_n * alpha * pwm - x[IDX_THRUST])
        return dx

    def step(self, x: np.ndarray, pwm: np.ndarray, alpha: np.ndarray, dt_s: float, substeps: int = 4) -> np.ndarray:
        """Advance ``dt_s`` with RK4 (``substeps`` per call), PWM held, clipped to [0, u_max]."""
        u = np.clip(np.asarray(pwm, dtype=float), 0.0, self.p.max_pwm)
        a = np.asarray(alpha, dtype=float)
        h = dt_s / substeps
        for _ in range(substeps):
            k1 = self.derivative(x, u, a)
            k2 = self.derivative(x + 0.5 * h * k1, u, a)
            k3 = self.derivative(x + 0.5 * h * k2, u, a)
            k4 = self.derivative(x + h * k3, u, a)
            x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return x

    def linearised(self, alpha: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Discrete (A, B) about hover at ψ = 0 for the α-aware model, by central differences + ZOH (Euler).

        The hover trim carries α: rotor i needs PWM (m g / 4) / (α_i K); B's columns are scaled by α_i.
        """
        a = check_alpha(alpha)
        x0 = self.hover_state()
        u0 = self.p.hover_thrust_per_rotor_n / (self.p.motor_gain_n * np.maximum(a, 1e-6))
        eps = 1e-6
        Ac = np.zeros((N_STATE, N_STATE))
        Bc = np.zeros((N_STATE, 4))
        for i in range(N_STATE):
            d = np.zeros(N_STATE)
            d[i] = eps
            Ac[:, i] = (self.derivative(x0 + d, u0, a) - self.derivative(x0 - d, u0, a)) / (2 * eps)
        for j in range(4):
            d = np.zeros(4)
            d[j] = eps
            Bc[:, j] = (self.derivative(x0, u0 + d, a) - self.derivative(x0, u0 - d, a)) / (2 * eps)
        # exact ZOH through the matrix exponential of the augmented system
        n = N_STATE
        aug = np.zeros((n + 4, n + 4))
        aug[:n, :n] = Ac * dt_s
        aug[:n, n:] = Bc * dt_s
        e = scipy.linalg.expm(aug)
        return e[:n, :n], e[:n, n:]


__all__ = [
    "GRAVITY_M_S2",
    "N_STATE",
    "QballModel",
    "QballModelError",
    "QballParams",
    "check_alpha",
    "load_qball_airframe",
    "parse_qball_airframe",
    "qball_airframe_path",
]
