"""Stability boundaries of PI^λ-D on k/(s²(1 + θ_t s)) (seed 001, eq. 19–29), and an independent root check.

With the inner D loop (η = 0) and the lag model of eq. 19, the characteristic equation is (eq. 25)
P(s) = θ_t s³ + s² + k T_df s + k (K_p + K_i s^−λ); multiplied by s^λ it has no pole at s = 0.

* RRB (s = 0): s^λ P(s) → k K_i, so the real-root boundary is the line K_i = 0.
* IRB (s = j∞): the leading coefficient θ_t is never zero here, so there is no infinite-root boundary
  (:func:`has_infinite_root_boundary` is true only for θ_t = 0).
* CRB (s = jω): with (jω)^λ = ε + jσ, ε = ω^λ cos(λπ/2), σ = ω^λ sin(λπ/2), the real and imaginary parts
  of P(jω) = 0 give, solved for the gains (our derivation of eq. 28–29)::

      K_i(ω) = (k T_df ω − θ_t ω³)(ε² + σ²) / (k σ)
      K_p(ω) = ω²/k − (k T_df ω − θ_t ω³) ε / (k σ)

  [reading] eq. 29 as printed has ε² − σ² for ε² + σ² and the ω powers of the T_df and θ_t terms
  swapped (it is not dimensionally consistent); eq. 34 for the position loops, K_p = ω²/g +
  (ω³ε/σ)(θ/g) − (ωε/σ)T_df, agrees with the form above. K_i(ω) returns to zero at
  ω_c = √(k T_df / θ_t), where K_p = T_df / θ_t: the CRB for ω ∈ (0, ω_c] and the RRB segment
  K_p ∈ [0, T_df/θ_t] enclose the stable region.
* T_df bound (eq. 21–23): the inner loop's poles s(θ_t s² + s + k T_df) = 0 keep |Im| ≤ √3 |Re| iff
  T_df ≤ 1/(θ_t k). [reading] eq. 33 prints T_dfx = 1.6989, but 1/(θ_t k) = 2.004 for k = 9.98 (1.6989
  would need k = 11.77); T_dfz = 1.39 matches; the attitude values 0.0017 / 0.0023 / 0.0034 are a quarter
  to a half of 1/(θ_t k) = 0.0069 / 0.0092 / 0.0081.

The independent check (:func:`closed_loop_poles`) builds the same loop in state space with 1/s^λ
replaced by the Oustaloup filter of :mod:`.operator` and returns its eigenvalues; a point is stable when
they all have a negative real part. [reading] The region is the lag model's (eq. 19): on the exact delay
e^{−θ_t s} with the 5 ms zero-order hold (the loop the GA tunes, :mod:`.plant_model`) stability is lost at
about half the CRB's K_p intercept (measured with K_i ≈ 0 and Table 2's λ, T_df: x 12.6 vs 24.5,
z 9.5 vs 16.6, roll 0.072 vs 0.10, yaw 0.17 vs 0.30); the GA's simulated step flags those points diverged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.controllers.fractional.operator import DEFAULT_BAND_RAD_S, DEFAULT_ORDER_N, OustaloupOperator
from companion.controllers.fractional.plant_model import SoiPlant


class StabilityInputError(ValueError):
    """A boundary was asked for with λ, T_df or a plant outside what eq. 25–29 cover."""


def _check(plant: SoiPlant, lam: float, t_df: float) -> None:
    if not (math.isfinite(lam) and 0.0 < lam < 2.0):
        raise StabilityInputError(f"lam must satisfy 0 < lam < 2, got {lam!r}")
    if not (math.isfinite(t_df) and t_df > 0.0):
        raise StabilityInputError(f"t_df must be finite and > 0, got {t_df!r}")
    if plant.delay_s <= 0.0:
        raise StabilityInputError(f"plant {plant.name}: the CRB region is bounded only for theta_t > 0")


def t_df_upper_bound(plant: SoiPlant) -> float:
    """Eq. 23 as derived: T_df ≤ 1/(θ_t k) keeps the inner-loop poles at damping ≥ 0.5."""
    if plant.delay_s <= 0.0:
        return math.inf
    return 1.0 / (plant.delay_s * plant.gain)


def has_infinite_root_boundary(plant: SoiPlant) -> bool:
    """IRB exists only when the leading coefficient θ_t of eq. 25 vanishes."""
    return plant.delay_s == 0.0


def real_root_boundary_ki() -> float:
    """RRB: s = 0 is a root of s^λ P(s) exactly when K_i = 0."""
    return 0.0


def crossing_frequency(plant: SoiPlant, t_df: float) -> float:
    """ω_c = √(k T_df/θ_t), where the CRB returns to K_i = 0 at K_p = T_df/θ_t."""
    return math.sqrt(plant.gain * t_df / plant.delay_s)


@dataclass(frozen=True)
class Crb:
    """The complex-root boundary for one (λ, T_df): K_p(ω), K_i(ω) for ω ∈ (0, ω_c]."""

    lam: float
    t_df: float
    omega_rad_s: np.ndarray
    kp: np.ndarray
    ki: np.ndarray

    def polygon(self) -> np.ndarray:
        """Closed boundary of the stable region: CRB from (0, 0) to (T_df/θ_t, 0), then back along K_i = 0."""
        start = np.array([[0.0, 0.0]])
        return np.vstack([start, np.column_stack([self.kp, self.ki]), start])

    def contains(self, kp: float, ki: float) -> bool:
        """Whether (K_p, K_i) lies strictly inside the CRB/RRB region (even-odd ray casting)."""
        if not ki > 0.0:
            return False
        poly = self.polygon()
        x0, y0 = poly[:-1, 0], poly[:-1, 1]
        x1, y1 = poly[1:, 0], poly[1:, 1]
        crosses = (y0 > ki) != (y1 > ki)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_at = x0 + (ki - y0) * (x1 - x0) / (y1 - y0)
        return bool(np.count_nonzero(crosses & (kp < x_at)) % 2 == 1)


def crb(plant: SoiPlant, lam: float, t_df: float, points: int = 2000) -> Crb:
    """The CRB of eq. 29 (as derived above) sampled at ``points`` frequencies in (0, ω_c]."""
    _check(plant, lam, t_df)
    k, theta = plant.gain, plant.delay_s
    omega = crossing_frequency(plant, t_df) * np.linspace(1.0 / points, 1.0, points)
    eps = omega**lam * math.cos(lam * math.pi / 2.0)
    sig = omega**lam * math.sin(lam * math.pi / 2.0)
    core = k * t_df * omega - theta * omega**3
    ki = core * (eps**2 + sig**2) / (k * sig)
    kp = omega**2 / k - core * eps / (k * sig)
    ki[-1] = 0.0  # ω_c exactly, free of rounding
    return Crb(lam, t_df, omega, kp, ki)


def region_extent(plant: SoiPlant, lams: np.ndarray, t_df: float) -> tuple[float, float]:
    """Largest K_p and K_i on the CRB over the λ values (the optimisation box of Step 2)."""
    curves = [crb(plant, float(lam), t_df) for lam in lams]
    return max(float(c.kp.max()) for c in curves), max(float(c.ki.max()) for c in curves)


def closed_loop_poles(
    plant: SoiPlant,
    kp: float,
    ki: float,
    lam: float,
    t_df: float,
    band_rad_s: tuple[float, float] = DEFAULT_BAND_RAD_S,
    n: int = DEFAULT_ORDER_N,
) -> np.ndarray:
    """Eigenvalues of eq. 24's loop with 1/s^λ realised by Oustaloup's filter (η = 0, r = 0)."""
    _check(plant, lam, t_df)
    a_o, b_o, c_o, d_o = OustaloupOperator(-lam, band_rad_s=band_rad_s, n=n).state_space()
    m = b_o.size
    k, theta = plant.gain, plant.delay_s
    a = np.zeros((3 + m, 3 + m))
    a[0, 1] = 1.0
    a[1, 2] = 1.0
    # θ y''' = −y'' + k u, u = K_p e + K_i (C_o x_o + D_o e) − T_df y', e = −y.
    a[2, 0] = -k * (kp + ki * d_o) / theta
    a[2, 1] = -k * t_df / theta
    a[2, 2] = -1.0 / theta
    a[2, 3:] = k * ki * c_o / theta
    a[3:, 0] = -b_o
    a[3:, 3:] = a_o
    return np.linalg.eigvals(a)


def is_stable_by_roots(plant: SoiPlant, kp: float, ki: float, lam: float, t_df: float) -> bool:
    """All closed-loop eigenvalues of :func:`closed_loop_poles` in the open left half-plane."""
    return bool(np.max(closed_loop_poles(plant, kp, ki, lam, t_df).real) < 0.0)
