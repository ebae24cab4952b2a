"""Seed 000's metrics on one flight: eq 15's RMS, pulse over/undershoot, efforts, rates, violations (eq 12-13).

* **RMS** (eq 15, ``sqrt(sum e^2 / N)``) [paper]: per attitude channel on ``e = setpoint - angle`` (roll and yaw
  wrapped) and, in the simulation, on the position error norm ``|p_ref - p|`` ("e(i) is the position tracking
  error for Fig 3 and 5; in the other figures the attitude tracking error"), over the scenario's window; with a
  wind window also over the wind alone. ``attitude_rms_deg`` is the three channels' RMS together.
* **Pulse** [reading: "less overshoots and undershoots"]: overshoot = the largest excess over the pulse's
  amplitude while it is high, undershoot = the largest swing past zero (opposite sign) in the pulse's length after
  it falls, both in % of the amplitude.
* **Efforts** U1..U4 and **rates** Delta U on the 20 ms grid of the TCMPC's sample (Ts,attitude = 0.02 s [paper
  Table 4]) [reading: eq 12's Delta U bounds are per sample; every controller is judged on the same grid, whatever
  its own rate]: max |U|, max |Delta U| and the RMS of Delta U.
* **Violations** [paper eq 12-13]: the 20 ms samples with U outside ``0 <= U1 <= 12 N, |U2|, |U3| <= 5 N,
  |U4| <= 0.5 N m``, with Delta U outside ``0.5, 0.5, 0.5 N, 0.1 N m``, and with an angle past pi/4 or a rate past
  ``0.75, 0.75, 1 rad/s`` (outputs; the TCMPC holds these as QP constraints only). A 1e-6 tolerance absorbs the
  float32 of the bounds: the onboard loops take them from REAL32 parameters as PX4 does (TCMPC_DU4_MAX = 0.1 is
  0.10000000149 on the vehicle).
"""

from __future__ import annotations

import math

import numpy as np

from companion.experiments.tcmpc_000.tcmpc_flight import RunData
from companion.experiments.tcmpc_000.tcmpc_scenario import Pulse, TcmpcScenario

GRID_S = 0.02
LOG_STEP_S = 0.004
U_LOW = np.array([0.0, -5.0, -5.0, -0.5])
U_HIGH = np.array([12.0, 5.0, 5.0, 0.5])
DU_MAX = np.array([0.5, 0.5, 0.5, 0.1])
ANGLE_MAX_RAD = math.pi / 4.0
RATE_MAX_RAD_S = np.array([0.75, 0.75, 1.0])
TOL = 1e-6
CHANNELS = ("roll", "pitch", "yaw")


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.asarray((a + np.pi) % (2.0 * np.pi) - np.pi)


def _rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(e)))) if e.size else math.nan


def pulse_metrics(t: np.ndarray, angle_rad: np.ndarray, pulse: Pulse) -> tuple[float, float]:
    """(overshoot %, undershoot %) of one channel's response to ``pulse``."""
    a = math.radians(pulse.amplitude_deg)
    high = (t >= pulse.start_s) & (t < pulse.start_s + pulse.duration_s)
    after = (t >= pulse.start_s + pulse.duration_s) & (t < pulse.start_s + 2.0 * pulse.duration_s)
    if not high.any() or not after.any():
        return math.nan, math.nan
    over = max(0.0, float(np.max(angle_rad[high] * np.sign(a))) - abs(a)) / abs(a)
    under = max(0.0, -float(np.min(angle_rad[after] * np.sign(a)))) / abs(a)
    return 100.0 * over, 100.0 * under


def run_metrics(ts: TcmpcScenario, run: RunData) -> dict[str, float]:
    """Every metric of one flight (NaN for a failed one)."""
    if run.result != "ok" or run.time_s.size < 10:
        return {"failed": 1.0}
    t = run.time_s
    err = _wrap(run.euler_setpoint_rad - run.euler_rad)
    err[:, 1] = run.euler_setpoint_rad[:, 1] - run.euler_rad[:, 1]
    out: dict[str, float] = {"failed": 0.0}
    lo, hi = ts.rms_window_s
    win = (t >= lo) & (t <= hi)
    for i, ch in enumerate(CHANNELS):
        out[f"rms_{ch}_deg"] = math.degrees(_rms(err[win, i]))
    out["attitude_rms_deg"] = math.degrees(_rms(err[win].reshape(-1)) * math.sqrt(3.0))
    if ts.experiment == "simulation":
        out["position_rms_m"] = _rms(np.linalg.norm(run.reference_ned_m[win] - run.position_ned_m[win], axis=1))
    if ts.wind_window_s is not None:
        w0, w1 = ts.wind_window_s
        wind = (t >= w0) & (t <= w1)
        out["attitude_rms_wind_deg"] = math.degrees(_rms(err[wind].reshape(-1)) * math.sqrt(3.0))
    if ts.pulse is not None:
        over, under = pulse_metrics(t, run.euler_rad[:, ts.pulse.channel], ts.pulse)
        out["overshoot_percent"], out["undershoot_percent"] = over, under
    step = max(1, round(GRID_S / LOG_STEP_S))
    u = run.effort[::step]
    du = np.diff(u, axis=0)
    for i in range(4):
        out[f"max_abs_u{i + 1}"] = float(np.max(np.abs(u[:, i])))
        out[f"max_abs_du{i + 1}"] = float(np.max(np.abs(du[:, i]))) if du.size else math.nan
        out[f"rms_du{i + 1}"] = _rms(du[:, i])
    out["u_violations"] = float(np.sum((u < U_LOW - TOL) | (u > U_HIGH + TOL)))
    out["du_violations"] = float(np.sum(np.abs(du) > DU_MAX + TOL))
    e = run.euler_rad[::step]
    out["angle_violations"] = float(np.sum(np.abs(e[:, :2]) > ANGLE_MAX_RAD + TOL))
    if run.body_rates_frd_rad_s.shape[0] == run.time_s.shape[0]:
        rates = run.body_rates_frd_rad_s[::step]
        out["rate_violations"] = float(np.sum(np.abs(rates) > RATE_MAX_RAD_S + TOL))
    return out


__all__ = ["DU_MAX", "GRID_S", "U_HIGH", "U_LOW", "pulse_metrics", "run_metrics"]
