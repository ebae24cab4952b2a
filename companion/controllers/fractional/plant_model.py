"""The six second-order-integrator loops G_p = k e^{−θ_t s}/s² (seed 001, eq. 14–16, 32) and their step.

The model-based closed-loop unit step is the loop the GA tunes (eq. 30–31).

=====  ==========  =======  ==========================================================================
loop   k           θ_t [s]  source
=====  ==========  =======  ==========================================================================
x, y   9.98        0.05     [paper] eq. 32 (k = g; Table 6 prints g = 9.98, a typo for 9.81)
z      14.39       0.05     [paper] eq. 32 (k = 1/m, m = 0.0695 kg)
roll   14577       0.01     [paper] eq. 32 (= 1/I_x, I_x = 6.86e-5)
pitch  10870       0.01     [paper] eq. 32 (= 1/I_y, I_y = 9.20e-5)
yaw    12320       0.01     [paper] eq. 32; [reading] 1/I_z is 7353 (Table 6, I_z 1.36e-4) or 7321
                            (configs/airframes/parrot_minidrone.toml, I_z 1.366e-4): 12320 means
                            I_z = 8.12e-5. The paper tuned on 12320, so ``paper_loops`` keeps it;
                            ``airframe_loops`` takes 1/I_z (and g = 9.80665) from the airframe.
=====  ==========  =======  ==========================================================================

[reading] eq. 8 has ẍ = −g θ, eq. 14 ẍ = +(f_t/m) θ: the loops here use the positive gain and leave the
sign to the attitude mapping. The simulated closed loop: the plant is integrated exactly under a
zero-order hold at dt, the delay θ_t is round(θ_t/dt) whole samples on the input, and the controller runs
one sample at rest before the unit step at t = 0 (so a derivative on the error sees the step's kick).
"""

from __future__ import annotations

import math
import tomllib
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from companion.controllers.fractional.operator import DEFAULT_SAMPLE_TIME_S

DIVERGED_LIMIT = 1e3
SETTLING_BAND = 0.02
AIRFRAME = Path(__file__).resolve().parents[3] / "configs" / "airframes" / "parrot_minidrone.toml"


@dataclass(frozen=True)
class SoiPlant:
    """k e^{−θ_t s}/s² (eq. 16) of one loop; ``input_limit`` clamps |u| (None: the linear model)."""

    name: str
    gain: float
    delay_s: float
    input_limit: float | None = None

    def __post_init__(self) -> None:
        if self.input_limit is not None and not (math.isfinite(self.input_limit) and self.input_limit > 0.0):
            raise ValueError(f"plant {self.name}: input_limit must be finite and > 0, got {self.input_limit!r}")
        if not (math.isfinite(self.gain) and self.gain > 0.0):
            raise ValueError(f"plant {self.name}: gain must be finite and > 0, got {self.gain!r}")
        if not (math.isfinite(self.delay_s) and self.delay_s >= 0.0):
            raise ValueError(f"plant {self.name}: delay must be finite and >= 0 s, got {self.delay_s!r}")


POSITION_DELAY_S = 0.05  # [paper] §III-E
ATTITUDE_DELAY_S = 0.01  # [paper] §III-E


def paper_loops() -> dict[str, SoiPlant]:
    """The transfer functions of eq. 32 as printed."""
    return {
        "x": SoiPlant("x", 9.98, POSITION_DELAY_S),
        "y": SoiPlant("y", 9.98, POSITION_DELAY_S),
        "z": SoiPlant("z", 14.39, POSITION_DELAY_S),
        "roll": SoiPlant("roll", 14577.0, ATTITUDE_DELAY_S),
        "pitch": SoiPlant("pitch", 10870.0, ATTITUDE_DELAY_S),
        "yaw": SoiPlant("yaw", 12320.0, ATTITUDE_DELAY_S),
    }


def airframe_loops(path: Path = AIRFRAME, gravity_m_s2: float = 9.80665) -> dict[str, SoiPlant]:
    """The same loops from the airframe file: k = g, 1/m, 1/I_x, 1/I_y, 1/I_z."""
    with path.open("rb") as f:
        table = tomllib.load(f)
    try:
        mass = float(table["mass_kg"])
        ix, iy, iz = (float(v) for v in table["inertia_kg_m2"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: needs mass_kg and a 3-element inertia_kg_m2 ({exc})") from exc
    return {
        "x": SoiPlant("x", gravity_m_s2, POSITION_DELAY_S),
        "y": SoiPlant("y", gravity_m_s2, POSITION_DELAY_S),
        "z": SoiPlant("z", 1.0 / mass, POSITION_DELAY_S),
        "roll": SoiPlant("roll", 1.0 / ix, ATTITUDE_DELAY_S),
        "pitch": SoiPlant("pitch", 1.0 / iy, ATTITUDE_DELAY_S),
        "yaw": SoiPlant("yaw", 1.0 / iz, ATTITUDE_DELAY_S),
    }


MAX_TILT_RAD = math.radians(35.0)  # [reading] configs/controllers/pid.toml's max_tilt_deg


def input_limits(path: Path = AIRFRAME, gravity_m_s2: float = 9.80665) -> dict[str, float]:
    """[reading] |u| each loop can get around hover from the airframe's rotors (eq. 11).

    Each rotor's Ω² can move by ΔΩ² = min(Ω_h², Ω_max² − Ω_h²) from hover: thrust ±4 k_f ΔΩ², roll/pitch
    torque ±2 k_f l ΔΩ² (four terms of k_f l/2), yaw ±4 k_m ΔΩ²; x, y are limited to the tilt ±35°.
    """
    with path.open("rb") as f:
        table = tomllib.load(f)
    try:
        mass = float(table["mass_kg"])
        arm = float(table["arm_length_m"])
        rotor = table["rotor"]
        k_f = float(rotor["thrust_coefficient_n_s2"])
        k_m = float(rotor["torque_coefficient_n_m_s2"])
        w_max = float(rotor["max_rotor_speed_rad_s"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: needs mass_kg, arm_length_m and the [rotor] coefficients ({exc})") from exc
    hover_sq = mass * gravity_m_s2 / (4.0 * k_f)
    swing_sq = min(hover_sq, w_max**2 - hover_sq)
    if swing_sq <= 0.0:
        raise ValueError(f"{path}: the rotors cannot hover (max rotor speed {w_max} rad/s)")
    torque = 2.0 * k_f * arm * swing_sq
    return {
        "x": MAX_TILT_RAD,
        "y": MAX_TILT_RAD,
        "z": 4.0 * k_f * swing_sq,
        "roll": torque,
        "pitch": torque,
        "yaw": 4.0 * k_m * swing_sq,
    }


def with_input_limits(plants: dict[str, SoiPlant], limits: dict[str, float]) -> dict[str, SoiPlant]:
    """The same loops with |u| clamped to ``limits`` (a saturating actuator; no anti-windup)."""
    return {k: SoiPlant(p.name, p.gain, p.delay_s, limits[k]) for k, p in plants.items()}


class LoopController(Protocol):
    """What the closed-loop simulation needs of a controller."""

    def reset(self) -> None:
        """Forget the controller's state."""

    def step(self, error: float, measurement: float, dt: float | None = None) -> float:
        """One control sample."""
        ...


@dataclass(frozen=True)
class StepResult:
    """A unit-step response on the model and its measures."""

    t_s: np.ndarray
    y: np.ndarray
    u: np.ndarray
    diverged: bool

    @property
    def error(self) -> np.ndarray:
        """The error r − y for the unit step."""
        return 1.0 - self.y

    def itae(self) -> float:
        """∫ t |e| dt (s² for a unit step); eq. 31's Σ k |e_k| is this divided by dt²."""
        return math.inf if self.diverged else float(np.sum(self.t_s * np.abs(self.error)) * self.dt)

    def itae_samples(self) -> float:
        """Eq. 31 as printed: Σ_k k |r(k) − y(k)|."""
        return math.inf if self.diverged else float(np.sum(np.arange(self.y.size) * np.abs(self.error)))

    def ise(self) -> float:
        """∫ e² dt."""
        return math.inf if self.diverged else float(np.sum(self.error**2) * self.dt)

    def overshoot_percent(self) -> float:
        """(max y − 1) · 100, 0 when the response never exceeds the setpoint."""
        return math.inf if self.diverged else max(0.0, float(np.max(self.y)) - 1.0) * 100.0

    def settling_time_s(self, band: float = SETTLING_BAND) -> float:
        """Last time |e| leaves the ±band around the setpoint (inf if it has not settled by the end)."""
        if self.diverged:
            return math.inf
        outside = np.nonzero(np.abs(self.error) > band)[0]
        if outside.size == 0:
            return 0.0
        last = int(outside[-1])
        return math.inf if last == self.y.size - 1 else float(self.t_s[last + 1])

    @property
    def dt(self) -> float:
        """The sample time."""
        return float(self.t_s[1] - self.t_s[0])


def simulate_step(
    controller: LoopController, plant: SoiPlant, duration_s: float, dt: float = DEFAULT_SAMPLE_TIME_S
) -> StepResult:
    """Unit step r = 1 from t = 0 on k e^{−θ_t s}/s² under ``controller`` (one sample at rest first)."""
    n = int(round(duration_s / dt)) + 1
    delay = int(round(plant.delay_s / dt))
    controller.reset()
    controller.step(0.0, 0.0, dt)
    pending: deque[float] = deque([0.0] * delay)
    k = plant.gain
    pos = vel = 0.0
    ys = np.empty(n)
    us = np.empty(n)
    half_dt2 = 0.5 * dt * dt
    step = controller.step
    diverged = False
    limit = math.inf if plant.input_limit is None else plant.input_limit
    for i in range(n):
        ys[i] = pos
        u = min(limit, max(-limit, step(1.0 - pos, pos, dt)))
        us[i] = u
        pending.append(u)
        a = k * pending.popleft()
        pos += vel * dt + a * half_dt2
        vel += a * dt
        if not abs(pos) < DIVERGED_LIMIT:
            diverged = True
            ys[i + 1 :] = np.nan
            us[i + 1 :] = np.nan
            break
    return StepResult(np.arange(n) * dt, ys, us, diverged)
