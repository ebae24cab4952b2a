"""Robust invariant tubes for the tube MPC (seed 003 §3.2): mRPI outer approximation, tightening.

For the error dynamics e⁺ = A_K e + w, w ∈ W (a box, symmetric about 0), A_K = A + B K stable,
Raković, Kerrigan, Kouramas & Mayne ("Invariant approximations of the minimal robust positively
invariant set", IEEE TAC 50(3), 2005, Algorithm 1) give the RPI set

    F(α, s) = (1 − α)⁻¹ ⊕_{i<s} A_K^i W,   A_K^s W ⊆ α W,

with s the smallest integer whose α_o(s) (the smallest such α) is ≤ ε / (ε + M(s)); then
F∞ ⊆ F(α, s) ⊆ F∞ ⊕ B∞(ε) with ε = α/(1 − α) · M(s), M(s) = max_j h_{F_s}(±e_j). Nothing is
ever built as a polytope: the support function is h_F(c) = (1 − α)⁻¹ Σ_{i<s} h_W((A_K^i)ᵀ c), and
the constraint tightening of seed 003 (x̄ ∈ X ⊖ S, ū ∈ U ⊖ K S) is b − h_F(row) per box row
(performance_anchors.md §4). In 2-D (one translational axis, state [p, v]) the set is a zonotope
with 2s generators, whose exact H-representation is cheap (one facet pair per generator
direction), so the tube membership test x − x̄ ∈ S is exact.

:func:`axis_tube` caches by (A, B, K, W, ε): a controller sets up once per configuration.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from companion.controllers.base import ControllerConfigError
from companion.controllers.model import PredictionModel, dlqr


class TubeSetError(ControllerConfigError):
    """The tube cannot be built: unstable A_K, or a disturbance too large for the constraints."""


def box_support(half_widths: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """h_W(c) = Σ_k |c_k| w_k for the box |w_k| ≤ w_k, one value per row of ``directions``."""
    result: np.ndarray = np.abs(np.atleast_2d(directions)) @ half_widths
    return result


def alpha_for(closed_loop: np.ndarray, half_widths: np.ndarray, s: int) -> float:
    """Smallest α with A_K^s W ⊆ α W for a box W (its facets ±e_j): max_j h_W(A_K^sᵀ e_j) / w_j."""
    power = np.linalg.matrix_power(closed_loop, s)
    return float(np.max(box_support(half_widths, power) / half_widths))


@dataclass(frozen=True, eq=False)
class RpiSet:
    """F(α, s) as a zonotope: generators (n, n·s) = (1 − α)⁻¹ [A_K^i diag(w)], i < s.

    Attributes:
        closed_loop: A_K (n, n).
        half_widths: Box W half-widths (n,).
        alpha: α with A_K^s W ⊆ α W.
        s: Number of Minkowski terms.
        epsilon: Achieved outer-approximation error α/(1 − α)·M(s) (∞-norm, state units).
        generators: Zonotope generators, columns.
    """

    closed_loop: np.ndarray
    half_widths: np.ndarray
    alpha: float
    s: int
    epsilon: float
    generators: np.ndarray

    def support(self, direction: np.ndarray) -> float:
        """h_S(c) = Σ_i |cᵀ g_i| (= (1 − α)⁻¹ Σ_{i<s} h_W((A_K^i)ᵀ c))."""
        return float(np.abs(np.asarray(direction, dtype=float) @ self.generators).sum())

    def support_many(self, directions: np.ndarray) -> np.ndarray:
        """h_S for each row of ``directions`` (m, n)."""
        result: np.ndarray = np.abs(np.atleast_2d(directions) @ self.generators).sum(axis=1)
        return result

    def bounding_half_widths(self) -> np.ndarray:
        """Half-widths of the smallest box containing S (S is symmetric)."""
        return self.support_many(np.eye(self.closed_loop.shape[0]))


def rpi_set(closed_loop: np.ndarray, half_widths: np.ndarray, s: int, alpha: float | None = None) -> RpiSet:
    """F(α, s) for a given s (α from :func:`alpha_for` unless given); raises if α ≥ 1."""
    A = np.asarray(closed_loop, dtype=float)
    w = np.asarray(half_widths, dtype=float)
    a = alpha_for(A, w, s) if alpha is None else float(alpha)
    if not 0.0 <= a < 1.0:
        raise TubeSetError(f"A_K^{s} W is not inside α W for any α < 1 (α = {a:.4g}): increase s")
    blocks, power = [], np.eye(A.shape[0])
    for _ in range(s):
        blocks.append(power * w)  # A_K^i diag(w): the image of the box's generators
        power = A @ power
    generators = np.hstack(blocks) / (1.0 - a)
    m_s = float(np.max(np.abs(np.hstack(blocks)).sum(axis=1)))  # M(s) = max_j h_{F_s}(e_j)
    return RpiSet(A, w, a, s, a / (1.0 - a) * m_s, generators)


def mrpi_outer(closed_loop: np.ndarray, half_widths: np.ndarray, epsilon: float, max_s: int = 5000) -> RpiSet:
    """Raković 2005 Algorithm 1: smallest s with α_o(s) ≤ ε / (ε + M(s)), then F(α_o(s), s).

    Raises:
        TubeSetError: A_K is not strictly stable, W is not full-dimensional, or no s ≤ max_s.
    """
    A = np.asarray(closed_loop, dtype=float)
    w = np.asarray(half_widths, dtype=float)
    if not (math.isfinite(epsilon) and epsilon > 0.0):
        raise TubeSetError(f"epsilon must be > 0, got {epsilon!r}")
    if w.shape != (A.shape[0],) or not np.all(np.isfinite(w)) or np.any(w <= 0.0):
        raise TubeSetError(f"the disturbance box W needs positive finite half-widths, got {w.tolist()}")
    rho = float(np.max(np.abs(np.linalg.eigvals(A))))
    if rho >= 1.0:
        raise TubeSetError(f"A + B K is not stable (spectral radius {rho:.4f}): no bounded invariant tube")
    power = np.eye(A.shape[0])
    reach = np.zeros(A.shape[0])  # h_{F_s}(e_j) = Σ_{i<s} Σ_k |(A_K^i)_jk| w_k
    for s in range(1, max_s + 1):
        reach += np.abs(power) @ w
        power = A @ power
        alpha = float(np.max((np.abs(power) @ w) / w))
        if alpha <= epsilon / (epsilon + float(reach.max())):
            return rpi_set(A, w, s, alpha)
    raise TubeSetError(f"no s <= {max_s} reaches epsilon={epsilon} (spectral radius {rho:.6f} too close to 1)")


@dataclass(frozen=True, eq=False)
class Zonotope2D:
    """Exact H- and V-representation of a 2-D zonotope (the tube of one axis).

    Every edge of a planar zonotope is parallel to a generator, so the normals ⊥ each generator
    with offsets h(n) = Σ_k |nᵀ g_k| describe it exactly: S = {e : |N e| ≤ b}. The per-tick
    test :meth:`contains` finds the one edge the ray through the point crosses (vertices are
    sorted by polar angle; 0 is interior) by bisection: O(log n) instead of n facets.
    """

    normals: np.ndarray
    offsets: np.ndarray
    vertices: np.ndarray
    _edges: tuple[list[float], list[float], list[float], list[float]] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        v = self.vertices
        a, b = np.roll(v, 1, axis=0), v  # edge i runs from vertex i − 1 to vertex i (CCW)
        nx, ny = b[:, 1] - a[:, 1], a[:, 0] - b[:, 0]  # outward normal (right of the travel direction)
        h = nx * a[:, 0] + ny * a[:, 1]
        angles = np.arctan2(v[:, 1], v[:, 0])
        edges = ([*angles.tolist()], [*nx.tolist(), nx[0]], [*ny.tolist(), ny[0]], [*h.tolist(), h[0]])
        object.__setattr__(self, "_edges", edges)

    def contains(self, point: tuple[float, float] | np.ndarray, scale: float = 1.0, rtol: float = 1e-9) -> bool:
        """True if ``point`` (2,) lies in scale · S (relative tolerance on the crossed edge)."""
        px, py = float(point[0]), float(point[1])
        angles, nx, ny, h = self._edges
        i = bisect.bisect_right(angles, math.atan2(py, px))
        return nx[i] * px + ny[i] * py <= h[i] * scale * (1.0 + rtol) + 1e-15

    def contains_h(self, point: np.ndarray, rtol: float = 1e-9) -> bool:
        """The same test on the H-representation (all facets; for cross-checks)."""
        return bool(np.all(np.abs(self.normals @ point) <= self.offsets * (1.0 + rtol) + 1e-15))


def zonotope_2d(generators: np.ndarray) -> Zonotope2D:
    """H-rep (normals ⊥ generators) and vertices (by polar angle, CCW) of Σ λ_i g_i, |λ_i| ≤ 1."""
    g = np.asarray(generators, dtype=float).T
    g = g[np.linalg.norm(g, axis=1) > 0.0]
    g = np.where((g[:, 1:2] < 0.0) | ((g[:, 1:2] == 0.0) & (g[:, 0:1] < 0.0)), -g, g)  # upper half-plane
    g = g[np.argsort(np.arctan2(g[:, 1], g[:, 0]), kind="stable")]
    normals = np.column_stack([-g[:, 1], g[:, 0]]) / np.linalg.norm(g, axis=1)[:, None]
    offsets = np.abs(normals @ g.T).sum(axis=1)
    # walk the boundary counter-clockwise: from −Σ g_i add 2 g_i in angle order, then −2 g_i
    steps = np.vstack([2.0 * g, -2.0 * g])
    vertices = -g.sum(axis=0) + np.vstack([np.zeros(2), np.cumsum(steps, axis=0)[:-1]])
    vertices = vertices[np.argsort(np.arctan2(vertices[:, 1], vertices[:, 0]), kind="stable")]
    return Zonotope2D(normals, offsets, vertices)


@dataclass(frozen=True, eq=False)
class AxisTube:
    """The tube of one translational axis: state [p, v], input u = acceleration, u = ū + K e.

    Attributes:
        axis: Axis name ("n", "e", "d").
        gain: Ancillary K (2,), u = ū + K (x − x̄) (so A_K = A + B K).
        rpi: S = F(α, s).
        polygon: Exact 2-D description of S (membership test, vertices).
        state_margin: h_S(e_p), h_S(e_v) — how much each state box row is tightened.
        input_margin: h_S(Kᵀ) — how much the input bound is tightened (U ⊖ K S).
    """

    axis: str
    gain: np.ndarray
    rpi: RpiSet
    polygon: Zonotope2D
    state_margin: np.ndarray
    input_margin: float
    setup_time_s: float

    def contains(self, error: np.ndarray) -> bool:
        """Whether e = x − x̄ (2,) lies in S."""
        return self.polygon.contains(np.asarray(error, dtype=float))


_CACHE: dict[tuple[bytes, ...], AxisTube] = {}


def axis_tube(
    axis: str, A: np.ndarray, B: np.ndarray, gain: np.ndarray, half_widths: np.ndarray, epsilon: float
) -> AxisTube:
    """The tube for x⁺ = A x + B u + w, w ∈ box(half_widths), ancillary u = ū + K e.

    Cached by (A, B, K, W, ε): identical axes and repeated controller builds reuse the sets.
    """
    A, B, K, w = (np.asarray(a, dtype=float) for a in (A, B, gain, half_widths))
    K = K.reshape(-1)
    key = (A.tobytes(), B.tobytes(), K.tobytes(), w.tobytes(), np.float64(epsilon).tobytes())
    cached = _CACHE.get(key)
    if cached is not None:
        return dataclasses.replace(cached, axis=axis)
    t0 = time.perf_counter()
    try:
        rpi = mrpi_outer(A + np.outer(B.reshape(-1), K), w, epsilon)
    except TubeSetError as exc:
        raise TubeSetError(f"axis {axis!r}: {exc}") from exc
    polygon = zonotope_2d(rpi.generators)
    margins = rpi.bounding_half_widths()
    tube = AxisTube(axis, K, rpi, polygon, margins, rpi.support(K), time.perf_counter() - t0)
    _CACHE[key] = tube
    return tube


@dataclass(frozen=True, eq=False)
class TranslationalTube:
    """S = S_n × S_e × S_d for the decoupled [p (3), v (3)] NED model, with its gains and margins.

    Attributes:
        axes: One :class:`AxisTube` per NED axis.
        gain: Ancillary K (3, 6): u = ū + K (x − x̄).
        velocity_margin: h_S(±e_v) per axis (3,).
        position_margin: h_S(±e_p) per axis (3,).
        input_margin: h_S(K_jᵀ) per axis (3,).
    """

    axes: tuple[AxisTube, ...]
    gain: np.ndarray
    velocity_margin: np.ndarray
    position_margin: np.ndarray
    input_margin: np.ndarray
    _boxes: list[tuple[float, float, float, float]] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # per axis: a box inside S_j and the box around it, for a quick accept / reject (the
        # controller tests e ∈ S every tick, and e is nearly always deep inside)
        object.__setattr__(self, "_boxes", [_quick_boxes(t) for t in self.axes])

    def contains(self, error: np.ndarray | list[float], scale: float = 1.0) -> bool:
        """Whether e = x − x̄ (6,) [p, v] lies in scale · S (exact per axis)."""
        e = error.tolist() if isinstance(error, np.ndarray) else error
        for j, (inner_p, inner_v, outer_p, outer_v) in enumerate(self._boxes):
            ep, ev = abs(e[j]), abs(e[j + 3])
            if ep <= inner_p * scale and ev <= inner_v * scale:
                continue
            if ep > outer_p * scale or ev > outer_v * scale:
                return False
            if not self.axes[j].polygon.contains((e[j], e[j + 3]), scale):
                return False
        return True


def _quick_boxes(tube: AxisTube) -> tuple[float, float, float, float]:
    """Half-widths of a box inside S (inner p, v) and of the box around it (outer p, v).

    The inner box α·(h_p, h_v), α = min_i b_i / (|n_i1| h_p + |n_i2| h_v) over the exact facets
    |n_iᵀ e| ≤ b_i, lies in S (shrunk by 1e-9 against rounding); the bounding box (grown by 1e-8,
    more than the exact test's tolerance) contains S.
    """
    hp, hv = (float(h) for h in tube.rpi.bounding_half_widths())
    normals, offsets = tube.polygon.normals, tube.polygon.offsets
    alpha = float(np.min(offsets / (np.abs(normals[:, 0]) * hp + np.abs(normals[:, 1]) * hv)))
    inner = min(alpha, 1.0) * (1.0 - 1e-9)
    return inner * hp, inner * hv, hp * (1.0 + 1e-8), hv * (1.0 + 1e-8)


def translational_tube(
    model: PredictionModel,
    accel_bound_m_s2: np.ndarray,
    gain_weights: tuple[np.ndarray, np.ndarray, np.ndarray],
    epsilon: float,
    axes: tuple[str, ...] = ("n", "e", "d"),
) -> TranslationalTube:
    """Tubes of the 6-state model: W_j = box(|E_j| a_j), K_j = −dlqr(A_j, B_j, diag(q_p, q_v), r).

    W_j is the bounding box of the zero-order-hold image of |a| ≤ a_j (a segment, which has no
    interior: Raković's α-test needs one).

    Args:
        model: A :func:`~companion.controllers.model.translational_model` without attitude lag.
        accel_bound_m_s2: Disturbance acceleration bound per axis (3,).
        gain_weights: (q_position (3,), q_velocity (3,), r (3,)) of the ancillary LQR.
        epsilon: Outer-approximation error of each S_j.
        axes: Axis names used in errors.
    """
    if model.nx != 6 or model.attitude_lag:
        raise TubeSetError("the tube needs the decoupled [p, v] model (attitude_lag = false)")
    q_p, q_v, r = (np.asarray(g, dtype=float) for g in gain_weights)
    tubes, gain = [], np.zeros((3, 6))
    for j, name in enumerate(axes):
        idx = [j, j + 3]
        A, B, E = model.A[np.ix_(idx, idx)], model.B[idx, j], model.E[idx, j]
        k_lqr, _ = dlqr(A, B[:, None], np.diag([q_p[j], q_v[j]]), np.eye(1) * r[j])
        tube = axis_tube(name, A, B, -k_lqr[0], np.abs(E) * float(accel_bound_m_s2[j]), epsilon)
        tubes.append(tube)
        gain[j, idx] = tube.gain
    margins = np.array([t.state_margin for t in tubes])
    return TranslationalTube(
        tuple(tubes),
        gain,
        margins[:, 1].copy(),
        margins[:, 0].copy(),
        np.array([t.input_margin for t in tubes]),
    )


def tighten(axis: str, constraint: str, lower: float, upper: float, margin: float, unit: str) -> tuple[float, float]:
    """[lower + margin, upper − margin] (a box row b − h_S(row)); it must still contain 0.

    0 is the hover equilibrium (zero velocity, zero net acceleration, the reference position
    offset): a tightened box without it cannot be held. Infinite bounds stay infinite.

    Raises:
        TubeSetError: Naming the axis, the constraint and the numbers.
    """
    lo, hi = lower + margin, upper - margin
    if not lo < 0.0 < hi:
        raise TubeSetError(
            f"axis {axis!r}: {constraint} bound [{lower:.4g}, {upper:.4g}] {unit} tightened by the tube's "
            f"{margin:.4g} {unit} leaves [{lo:.4g}, {hi:.4g}], which does not contain 0: the disturbance "
            "bound is too large for the constraints (lower tube.disturbance_accel_m_s2 / "
            "model_mismatch_accel_m_s2, stiffen the tube gain, or widen the limits)"
        )
    return lo, hi


def benchmark_sets(dt_s: float = 0.02, accel_bound_m_s2: float = 1.0, repeats: int = 20) -> dict[str, float]:
    """Offline cost of one axis tube ([p, v] double integrator at dt_s): median times in ms."""
    A = np.array([[1.0, dt_s], [0.0, 1.0]])
    B = np.array([0.5 * dt_s * dt_s, dt_s])
    K = -np.array([6.77, 4.26])
    w = np.abs(B) * accel_bound_m_s2
    times: dict[str, list[float]] = {"search_ms": [], "polygon_ms": [], "tighten_ms": []}
    for _ in range(repeats):
        t0 = time.perf_counter()
        rpi = mrpi_outer(A + np.outer(B, K), w, 1e-3)
        t1 = time.perf_counter()
        zonotope_2d(rpi.generators)
        t2 = time.perf_counter()
        rpi.support_many(np.vstack([np.eye(2), K]))
        t3 = time.perf_counter()
        for name, dt in zip(times, (t1 - t0, t2 - t1, t3 - t2), strict=True):
            times[name].append(1e3 * dt)
    out = {name: float(np.median(v)) for name, v in times.items()}
    out.update(s=float(rpi.s), alpha=rpi.alpha, epsilon=rpi.epsilon)
    return out


__all__ = [
    "AxisTube",
    "RpiSet",
    "TranslationalTube",
    "TubeSetError",
    "Zonotope2D",
    "alpha_for",
    "axis_tube",
    "benchmark_sets",
    "box_support",
    "mrpi_outer",
    "rpi_set",
    "tighten",
    "translational_tube",
    "zonotope_2d",
]
