"""Altitude MRAC of seed 004 §3.2 (Chamseddine et al. 2011a): MIT rule, conventional and modified MRAC; LQR baseline.

All act on the altitude channel of the simplified model (6), z̈ = u_z / m − g, and give the lift u_z (divided by
cφ cθ); x, y and attitude are the nominal PID of :mod:`companion.ftc.gs_pid` (fixed gains). They run on the
companion with the position loop (50 Hz): the altitude channel is slow next to that rate and has no onboard part.

* **MIT rule** (eq. 10-23): u = −k̂1 ż − k̂2 z − k̂3 ∫(z − r) about the hover feed-forward m g; the reference
  model y_m''' + a_m1 ÿ_m + a_m2 ẏ_m + a_m3 y_m = a_m3 r (eq. 11, poles (s + p_m)³ [chosen p_m = 2 rad/s]);
  k̂(0) from the matching (14) with the nominal b = 1/m; the gradient law (23) with the sensitivity filters
  F = 1/(p³ + a_m1 p² + a_m2 p + a_m3); the integral starts where u = m g (bumpless [chosen]).
  [reading] Differentiating the closed loop (13) gives the regressors ÿ, ẏ and y − r for k̂1, k̂2, k̂3
  (eq. 20/22/23 print ẏ for both k̂1 and k̂2; ÿ is F[ẏ]'s derivative, a filter state).
* **Conventional MRAC** (eq. 24-31): x = [z, ż], u = K̂1 x + K̂2 r + f̂, reference model (26) with
  A_m = [[0, 1], [−ω_m², −2ζω_m]], B_m = [0, 1/m], N = m ω_m²; laws (30) with P from (31) and the robust term
  Ψ a σ-modification toward the nominal gains [chosen: Ψ_i = −σ (K̂_i − K̂_i(0)), σ = 0.05]; γ = 10 (f̂: 25 γ)
  [chosen: at γ = 20 the C-MRAC oscillates fault-free, the transient M-MRAC is meant to damp, §3.2.3].
  A thrust loss α is Λ = α in (25) and f = m g / α, which f̂ learns.
* **Modified MRAC** (eq. 32): the same with the reference model pulled toward the plant, + λ (x − x_m).
* **LQR** baseline: fixed u = m g − K [∫(z − r), z − r, ż] from the continuous LQR of (6) with integral action,
  Q = diag(1, 4, 1), R = 0.1 [chosen for fairness: closed-loop poles −1.84 ± 0.99j and −0.52, the reference
  model's −1.8 ± 0.87j plus the integrator, so both start from the same fault-free response].
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

from companion.ftc.ftc_flight import AttitudeSetpoint
from companion.ftc.gs_pid import GsPid
from companion.ftc.qball_model import QballParams
from companion.ftc.references import Sample

MRAC_VARIANTS = ("mit", "cmrac", "mmrac", "lqr")


class AltitudeMrac:
    """One of :data:`MRAC_VARIANTS` on the altitude channel, nominal PID elsewhere."""

    def __init__(
        self,
        params: QballParams,
        variant: str,
        *,
        gamma: float = 10.0,
        gamma_mit: float = 3.0,
        lam: float = 4.0,
        omega_m: float = 2.0,
        zeta_m: float = 0.9,
        pole_mit: float = 2.0,
        sigma: float = 0.05,
    ) -> None:
        if variant not in MRAC_VARIANTS:
            raise ValueError(f"MRAC variant must be one of {MRAC_VARIANTS}, got {variant!r}")
        self.p, self.variant = params, variant
        self.xy = GsPid(params, scheduled=False)
        m, g = params.mass_kg, params.gravity_m_s2
        self.gamma, self.gamma_mit, self.lam, self.sigma = gamma, gamma_mit, lam, sigma
        # C-MRAC / M-MRAC (eq. 24-32)
        self.am = np.array([[0.0, 1.0], [-(omega_m**2), -2.0 * zeta_m * omega_m]])
        self.bm = np.array([0.0, 1.0 / m])
        self.n_gain = m * omega_m**2
        self.pm = scipy.linalg.solve_continuous_lyapunov(self.am.T, -np.eye(2))
        self.k1_0 = m * np.array([-(omega_m**2), -2.0 * zeta_m * omega_m])
        self.k2_0, self.f_0 = self.n_gain, m * g
        self.k1, self.k2, self.f = self.k1_0.copy(), self.k2_0, self.f_0
        self.xm: np.ndarray | None = None
        # MIT rule (eq. 10-23)
        self.a_m = np.array([3.0 * pole_mit, 3.0 * pole_mit**2, pole_mit**3])
        self.k_mit0 = m * self.a_m  # k1 = a_m1 / b, k2 = a_m2 / b, k3 = a_m3 / b (eq. 14, b = 1/m)
        self.k_mit = self.k_mit0.copy()
        self.ym: np.ndarray | None = None  # y_m, ẏ_m, ÿ_m (starts at the first measured altitude)
        self.filt_v = np.zeros(3)  # F[ż] and its two derivatives
        self.filt_e = np.zeros(3)  # F[z − r]
        self.int_e = 0.0
        # LQR on [∫(z − r), z − r, ż] (model (6))
        a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
        b = np.array([[0.0], [0.0], [1.0 / m]])
        q, r = np.diag([1.0, 4.0, 1.0]), np.array([[0.1]])
        s = scipy.linalg.solve_continuous_are(a, b, q, r)
        self.k_lqr = (np.linalg.solve(r, b.T @ s)).ravel()

    def _filter(self, state: np.ndarray, u: float, dt: float) -> np.ndarray:
        a1, a2, a3 = self.a_m
        d = np.array([state[1], state[2], -a1 * state[2] - a2 * state[1] - a3 * state[0] + u])
        return np.asarray(state + dt * d)

    def _lift_raw(self, z: float, vz: float, r: float, dt: float) -> float:
        m, g = self.p.mass_kg, self.p.gravity_m_s2
        if self.variant == "lqr":
            self.int_e = float(np.clip(self.int_e + (z - r) * dt, -2.0, 2.0))
            return m * g - float(self.k_lqr @ np.array([self.int_e, z - r, vz]))
        if self.variant == "mit":
            if self.ym is None:
                self.ym = np.array([z, vz, 0.0])
                self.int_e = -self.k_mit[1] * z / self.k_mit[2]  # bumpless start: u = m g at the first altitude
            e = z - self.ym[0]
            u = m * g - self.k_mit[0] * vz - self.k_mit[1] * z - self.k_mit[2] * self.int_e
            # gradient law (23): regressors F[ÿ] (= d/dt F[ẏ]), F[ẏ], F[y − r]
            self.k_mit = self.k_mit + dt * self.gamma_mit * e * np.array(
                [self.filt_v[1], self.filt_v[0], self.filt_e[0]]
            )
            self.int_e = float(np.clip(self.int_e + (z - r) * dt, -10.0, 10.0))
            self.filt_v = self._filter(self.filt_v, vz, dt)
            self.filt_e = self._filter(self.filt_e, z - r, dt)
            a1, a2, a3 = self.a_m
            y, dy, ddy = self.ym
            self.ym = self.ym + dt * np.array([dy, ddy, -a1 * ddy - a2 * dy - a3 * y + a3 * r])
            return u
        x = np.array([z, vz])
        if self.xm is None:
            self.xm = x.copy()
        e = x - self.xm
        u = float(self.k1 @ x + self.k2 * r + self.f)
        be = float(self.bm @ self.pm @ e)
        self.k1 = self.k1 + dt * (-self.gamma * be * x - self.sigma * (self.k1 - self.k1_0))
        self.k2 = self.k2 + dt * (-self.gamma * be * r - self.sigma * (self.k2 - self.k2_0))
        self.f = self.f + dt * (-self.gamma * 25.0 * be - self.sigma * (self.f - self.f_0))
        dxm = self.am @ self.xm + self.bm * self.n_gain * r
        if self.variant == "mmrac":
            dxm = dxm + self.lam * (x - self.xm)
        self.xm = self.xm + dt * dxm
        return u

    def outer(self, t: float, y: np.ndarray, ref: Sample, alpha_hat: np.ndarray, dt: float) -> AttitudeSetpoint:
        """Position part (companion): attitude setpoint + lift."""
        sp = self.xy.outer(t, y, ref, alpha_hat, dt)
        tilt = max(math.cos(y[3]) * math.cos(y[4]), 0.5)
        lift = max(self._lift_raw(float(y[2]), float(y[8]), float(ref[0][2]), dt), 0.0) / tilt
        return AttitudeSetpoint(lift, sp.angles_rad)

    def inner(self, t: float, y: np.ndarray, sp: AttitudeSetpoint, alpha_hat: np.ndarray, dt: float) -> np.ndarray:
        """Attitude part (onboard): [u_z, u_θ, u_φ, u_ψ]."""
        return self.xy.inner(t, y, sp, alpha_hat, dt)


__all__ = ["MRAC_VARIANTS", "AltitudeMrac"]
