"""Step tests on the in-process plant kernel → the LBMPC model file ``configs/models/<airframe>.toml``.

The companion must not import plant_sitl, so the first ``configs/models/asctec_pelican.toml`` is fitted
here (tests may import both): seed 002 §III-A's procedure on ``plant_sitl.physics.kernel.Quadrotor``, from a trimmed
hover far above the ground (no ground effect):

* attitude: a 5° commanded pitch (roll) step held 1.5 s, the angle sampled at 1 kHz, and
  G(s) = n0 / (s² + d1 s + d0) fitted to the step response by least squares (exact response of the
  second-order system from rest);
* thrust: two level thrust commands around hover; after the 20 ms motor lag has settled the vertical
  specific force is regressed on thrust and vertical velocity (−f_z = K_T T + c v_D, drag a nuisance
  term): K_T, and T_hover = g / K_T (gravity of the plant).

``companion identify --connect URL`` regenerates the file over MAVLink. Run
``.venv/bin/python tests/lbmpc_plant_fit.py [airframe]`` to print the fitted values.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.optimize

from plant_sitl.physics.airframe import Airframe, load_airframe
from plant_sitl.physics.kernel import InnerLoopCommand, Quadrotor

STEP_RAD = math.radians(5.0)
STEP_S = 1.5


@dataclass(frozen=True)
class PlantFit:
    """Fitted numbers and their residuals."""

    pitch: tuple[float, float, float]
    roll: tuple[float, float, float]
    k_t_m_s2: float
    hover_thrust_normalized: float
    attitude_rms_rad: float


def _euler(q: tuple[float, ...]) -> tuple[float, float]:
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    return roll, pitch


def _quat(roll: float, pitch: float) -> tuple[float, float, float, float]:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    return (cr * cp, sr * cp, cr * sp, -sr * sp)


def _hover(a: Airframe) -> Quadrotor:
    quad = Quadrotor(a)
    quad.reset((0.0, 0.0, -100.0), 0.0, rotor_speeds_rad_s=a.hover_rotor_speed_rad_s)
    return quad


def step_response(a: Airframe, axis: str) -> tuple[np.ndarray, np.ndarray]:
    """(t, angle) after a STEP_RAD commanded step from hover (axis "pitch" or "roll")."""
    quad = _hover(a)
    roll, pitch = (STEP_RAD, 0.0) if axis == "roll" else (0.0, STEP_RAD)
    cmd = InnerLoopCommand(attitude_wxyz=_quat(roll, pitch), thrust_normalized=a.hover_thrust_normalized, armed=True)
    n = int(round(STEP_S / quad.dt_s))
    t, y = np.zeros(n + 1), np.zeros(n + 1)
    for i in range(1, n + 1):
        quad.advance(1, cmd)
        s = quad.snapshot()
        r, p = _euler(s.attitude_wxyz)
        t[i], y[i] = s.time_s, (r if axis == "roll" else p)
    return t, y


def second_order_step(params: np.ndarray, t: np.ndarray, amplitude: float) -> np.ndarray:
    """Angle of G(s) = n0 / (s² + d1 s + d0) from rest after a step of ``amplitude`` (exact)."""
    n0, d1, d0 = params
    dt = float(t[1] - t[0])
    big = np.zeros((3, 3))
    big[:2, :2] = [[0.0, 1.0], [-d0, -d1]]
    big[1, 2] = n0 * amplitude
    phi = scipy.linalg.expm(big * dt)
    x = np.array([0.0, 0.0, 1.0])
    out = np.zeros_like(t)
    for i in range(1, len(t)):
        x = phi @ x
        out[i] = x[0]
    return out


def fit_attitude(a: Airframe, axis: str) -> tuple[tuple[float, float, float], float]:
    """(n0, d1, d0) and the RMS residual (rad) of the step fit."""
    t, y = step_response(a, axis)
    res = scipy.optimize.least_squares(
        lambda p: second_order_step(p, t, STEP_RAD) - y, x0=[150.0, 25.0, 150.0], bounds=(1e-3, 1e4), x_scale="jac"
    )
    rms = float(np.sqrt(np.mean(res.fun**2)))
    n0, d1, d0 = (float(v) for v in res.x)
    return (n0, d1, d0), rms


def fit_thrust(a: Airframe) -> tuple[float, float]:
    """(K_T, T_hover): least squares of the vertical specific force on thrust and vertical velocity.

    After the motor lag has settled (> 5 time constants) −f_z = K_T T + c v_D: the drag c v_D is a
    nuisance term (seed 002's model has none) fitted so that it does not bias K_T.
    """
    rows, rhs = [], []
    settle = int(round(5.0 * a.rotor.motor_time_constant_s / 0.001)) + 1
    for thrust in (a.hover_thrust_normalized - 0.05, a.hover_thrust_normalized + 0.05):
        quad = _hover(a)
        cmd = InnerLoopCommand(thrust_normalized=thrust, armed=True)
        quad.advance(settle, cmd)
        for _ in range(200):
            quad.advance(1, cmd)
            s = quad.snapshot()
            rows.append((thrust, s.velocity_ned_m_s[2]))
            rhs.append(-s.specific_force_frd_m_s2[2])
    (k_t, _drag), *_ = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)
    return float(k_t), a.gravity_m_s2 / float(k_t)


def fit_plant(airframe: str = "asctec_pelican") -> PlantFit:
    """All of the model file's numbers for an airframe."""
    a = load_airframe(airframe)
    pitch, rms_p = fit_attitude(a, "pitch")
    roll, rms_r = fit_attitude(a, "roll")
    k_t, hover = fit_thrust(a)
    return PlantFit(pitch, roll, k_t, hover, max(rms_p, rms_r))


def main() -> None:
    """Print the fitted values."""
    fit = fit_plant(sys.argv[1] if len(sys.argv) > 1 else "asctec_pelican")
    for name, (n0, d1, d0) in (("pitch", fit.pitch), ("roll", fit.roll)):
        print(f"[model.{name}] n0 = {n0:.6g}  d1 = {d1:.6g}  d0 = {d0:.6g}  (dc gain {n0 / d0:.4f})")
    print(f"[model.thrust] k_t_m_s2 = {fit.k_t_m_s2:.6g}  hover_thrust_normalized = {fit.hover_thrust_normalized:.6g}")
    print(f"step-fit RMS residual {math.degrees(fit.attitude_rms_rad):.4f} deg")


if __name__ == "__main__":
    main()
