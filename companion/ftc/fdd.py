"""Fault detection and diagnosis (FDD) of per-rotor loss of effectiveness α_i on the Qball-X4 (seed 004 §3, Fig. 3).

Runs on the companion, in-process, from telemetry: the measured attitude, velocity and Euler rates and the motor
commands the vehicle reports (ACTUATOR_OUTPUT_STATUS / SERVO_OUTPUT_RAW give the u_i the rotors were sent).
Why there: the controllers that need the estimate (GS-PID's scheduler, §3.1; FT-MPC / re-planning of part 2)
have their scheduling or planning part on the companion, the companion already receives every signal the filter
needs, and the onboard loop stays a small fixed-rate law. Nothing new goes over MAVLink.

**Model** (the §2 model (4) + (7) + (8), with the attitude angles and rates taken from the measurement as known
inputs, so the filter is linear time-varying, not extended): state s = [ẋ, ẏ, ż, θ̇, φ̇, ψ̇, T1..T4],
thrust T_{k+1} = a T_k + (1 − a) K (α ⊙ u_k) (eq. 7 held over the period, a = e^{−ω dt}); velocities and rates
integrate the eq. 4 accelerations with the thrust's exact mean over the period; γ = α − 1 enters through
E_k = ∂s_{k+1}/∂α · diag(u_k). Measured: [ẋ, ẏ, ż, θ̇, φ̇, ψ̇]. Estimator: :mod:`companion.ftc.tskf`.

**Decisions** (what the detector/isolator/identifier answers, all in seconds of flight time):

* detection: some α̂_i below ``1 − detect_loss`` for ``confirm_s`` in a row;
* isolation: the rotors whose α̂_i are below that line at detection (all four: a total thrust loss);
* identification: α̂ settled after detection: the means of α̂ over the last two windows of ``settle_s`` differ by
  less than ``settle_band`` for every rotor; the identified α is the mean of the last window;
* report: the controllers are told (detection time + ``report_delay_s``, the chapter's 0.5 s FDD time of §4.6)
  and from then on receive the latest α̂ (``alpha_reported``); before that, α = 1.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from companion.ftc.qball_model import QballParams
from companion.ftc.tskf import TskfState, TwoStageKalmanFilter


class FddError(ValueError):
    """An FDD setting or input is out of range (the message names it)."""


@dataclass(frozen=True, slots=True)
class FddConfig:
    """FDD tuning ([chosen] for the Qball-X4 at telemetry rates 50-200 Hz; see configs/scenarios/ftc_paper.toml)."""

    detect_loss: float = 0.06
    """Loss 1 − α̂_i that counts as a fault (below the 10 % the acceptance asks to detect, above the noise)."""
    confirm_s: float = 0.1
    """How long the loss must persist before a detection."""
    settle_s: float = 0.2
    settle_band: float = 0.01
    report_delay_s: float = 0.5
    """The chapter's FDD time (§4.6: "0.5 s is the time assumed to be taken by the FDD module")."""
    gamma_walk_per_sqrt_s: float = 0.1
    """Random-walk intensity of γ (Q^γ = σ² dt): how fast α̂ may move."""
    thrust_walk_n_per_sqrt_s: float = 0.05
    velocity_walk_per_sqrt_s: float = 0.02
    rate_walk_per_sqrt_s: float = 0.05
    velocity_noise_m_s: float = 0.01
    rate_noise_rad_s: float = 0.01

    def __post_init__(self) -> None:
        for name in self.__slots__:  # type: ignore[attr-defined]
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise FddError(f"FDD setting {name} must be a finite number >= 0, got {v!r}")
        if not 0.0 < self.detect_loss < 1.0:
            raise FddError(f"FDD detect_loss must be in (0, 1), got {self.detect_loss}")


@dataclass
class FddReport:
    """What the FDD found so far (times in s; None: not yet)."""

    detected_s: float | None = None
    isolated: tuple[int, ...] = ()
    identified_s: float | None = None
    reported_s: float | None = None
    alpha_hat: np.ndarray = field(default_factory=lambda: np.ones(4))
    alpha_at_identification: np.ndarray | None = None


class QballFdd:
    """TSKF on the Qball-X4 model plus the detection / isolation / identification / report logic."""

    def __init__(self, params: QballParams, dt_s: float, config: FddConfig | None = None) -> None:
        if not (math.isfinite(dt_s) and 0.0 < dt_s <= 0.1):
            raise FddError(f"FDD period must be in (0, 0.1] s, got {dt_s!r}")
        self.p, self.dt, self.cfg = params, dt_s, config or FddConfig()
        cfg = self.cfg
        self._a_motor = math.exp(-params.motor_bandwidth_rad_s * dt_s)
        tau = 1.0 / params.motor_bandwidth_rad_s
        self._c_old = tau * (1.0 - self._a_motor)  # ∫ of the old thrust's share over the period
        self._c_new = dt_s - self._c_old  # ∫ of the commanded thrust's share
        c = np.hstack([np.eye(6), np.zeros((6, 4))])
        q_x = np.diag(
            [cfg.velocity_walk_per_sqrt_s**2 * dt_s] * 3
            + [cfg.rate_walk_per_sqrt_s**2 * dt_s] * 3
            + [cfg.thrust_walk_n_per_sqrt_s**2 * dt_s] * 4
        )
        q_g = np.eye(4) * cfg.gamma_walk_per_sqrt_s**2 * dt_s
        r = np.diag([cfg.velocity_noise_m_s**2] * 3 + [cfg.rate_noise_rad_s**2] * 3)
        self.filter = TwoStageKalmanFilter(c, q_x, q_g, r)
        self._mixer = params.mixer()
        self.state: TskfState | None = None
        self.report = FddReport()
        self._below_since: float | None = None
        self._history: deque[tuple[float, np.ndarray]] = deque()

    def _start(self, y: np.ndarray) -> None:
        x0 = np.concatenate([y[6:12], np.full(4, self.p.hover_thrust_per_rotor_n)])
        p0 = np.diag([1e-4] * 6 + [1.0] * 4)
        self.state = self.filter.initial(x0, p0, np.zeros(4), np.eye(4) * 1e-4)

    def _matrices(self, y: np.ndarray, pwm: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A_k, the known-input term B_k u_k (incl. gravity and gyroscopic terms), E_k at the measured attitude."""
        p, dt = self.p, self.dt
        th, ph, ps = y[3], y[4], y[5]
        cph, sph, cth, sth, cps, sps = (
            math.cos(ph),
            math.sin(ph),
            math.cos(th),
            math.sin(th),
            math.cos(ps),
            math.sin(ps),
        )
        lift_dir = np.array([cph * sth * cps + sph * sps, cph * sth * sps - sph * cps, cph * cth]) / p.mass_kg
        jx, jy, jz = p.inertia_kg_m2
        g_acc = np.zeros((6, 4))  # accelerations per newton of each rotor's thrust
        g_acc[0:3, :] = np.outer(lift_dir, np.ones(4))
        g_acc[3:6, :] = self._mixer[1:4, :] / np.array([[jx], [jy], [jz]])
        damp = np.concatenate(
            [
                np.asarray(p.linear_drag_n_s_m) / p.mass_kg,
                np.asarray(p.rotational_drag_n_m_s_rad) / np.array([jx, jy, jz]),
            ]
        )
        a = np.zeros((10, 10))
        a[0:6, 0:6] = np.diag(1.0 - dt * damp)
        a[0:6, 6:10] = g_acc * self._c_old
        a[6:10, 6:10] = np.eye(4) * self._a_motor
        thrust_cmd = p.motor_gain_n * pwm  # healthy steady-state thrusts K u
        dth, dph, dps = y[9], y[10], y[11]
        gyro = np.array([(jy - jz) * dph * dps / jx, (jz - jx) * dth * dps / jy, (jx - jy) * dth * dph / jz])
        bu = np.zeros(10)
        bu[0:6] = g_acc @ thrust_cmd * self._c_new
        bu[2] -= p.gravity_m_s2 * dt
        bu[3:6] += gyro * dt
        bu[6:10] = (1.0 - self._a_motor) * thrust_cmd
        e = np.zeros((10, 4))
        e[0:6, :] = g_acc * (self._c_new * thrust_cmd)
        e[6:10, :] = np.diag((1.0 - self._a_motor) * thrust_cmd)
        return a, bu, e

    def update(self, t_s: float, y_prev: np.ndarray, pwm_prev: np.ndarray, y: np.ndarray) -> FddReport:
        """Advance over the last period: ``y_prev`` measured (12) when ``pwm_prev`` (4) was applied, ``y`` now.

        Non-finite inputs skip the step (the estimate holds) instead of poisoning the filter.
        """
        y_prev, y, u = np.asarray(y_prev, float), np.asarray(y, float), np.asarray(pwm_prev, float)
        if y_prev.shape != (12,) or y.shape != (12,) or u.shape != (4,):
            raise FddError(f"FDD needs 12 measurements and 4 PWM, got {y_prev.shape}, {y.shape}, {u.shape}")
        if not (np.all(np.isfinite(y_prev)) and np.all(np.isfinite(y)) and np.all(np.isfinite(u))):
            return self.report
        if self.state is None:
            self._start(y_prev)
        assert self.state is not None
        a, bu, e = self._matrices(y_prev, np.clip(u, 0.0, self.p.max_pwm))
        self.state, _ = self.filter.step(self.state, a, bu, e, y[6:12])
        alpha = np.clip(1.0 + self.state.gamma, 0.0, 1.2)
        self._decide(t_s, alpha)
        return self.report

    def _decide(self, t: float, alpha: np.ndarray) -> None:
        cfg, rep = self.cfg, self.report
        rep.alpha_hat = alpha.copy()
        line = 1.0 - cfg.detect_loss
        if rep.detected_s is None:
            if np.any(alpha < line):
                self._below_since = t if self._below_since is None else self._below_since
                if t - self._below_since >= cfg.confirm_s - 1e-9:
                    rep.detected_s = t
                    rep.isolated = tuple(int(i) for i in np.flatnonzero(alpha < line))
            else:
                self._below_since = None
            return
        if rep.reported_s is None and t >= rep.detected_s + cfg.report_delay_s - 1e-9:
            rep.reported_s = t
        if rep.identified_s is None:
            self._history.append((t, alpha.copy()))
            while self._history and self._history[0][0] < t - 2.0 * cfg.settle_s - 1e-9:
                self._history.popleft()
            if t - self._history[0][0] < 2.0 * cfg.settle_s - self.dt:
                return
            times = np.array([h[0] for h in self._history])
            stack = np.array([h[1] for h in self._history])
            recent = stack[times > t - cfg.settle_s]
            older = stack[times <= t - cfg.settle_s]
            if np.all(np.abs(recent.mean(0) - older.mean(0)) < cfg.settle_band):
                rep.identified_s = t
                rep.alpha_at_identification = recent.mean(0)

    def alpha_reported(self) -> np.ndarray:
        """What the controllers are told: α̂ once reported, 1 before."""
        return self.report.alpha_hat.copy() if self.report.reported_s is not None else np.ones(4)


__all__ = ["FddConfig", "FddError", "FddReport", "QballFdd"]
