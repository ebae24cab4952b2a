"""A thrown ball for seed 002's ball-catching experiment (§VI-D), seen by a 120 Hz motion-capture feed.

Ball: 6 g, 33 mm diameter (seed 002: "similar to a ping-pong ball"). Forces (§III-B, [19], [20]),
buoyancy and added mass neglected as in the paper::

    dv/dt = g e_D − k_D |v| v + k_L |v| (ω̂ × v),   k_D = ρ C_D A / (2 m),  k_L = ρ C_L A / (2 m)

with ρ = 1.204 kg/m³ (20 °C), A = π d²/4, C_D = ``SIM_BALL_CD`` (0.5, a smooth sphere at
Re ≈ 10⁴) and the Magnus lift coefficient C_L drawn per throw from U(0, ``SIM_BALL_CL``)
(default 0: no spin). The spin axis is topspin (ω̂ = û × e_D for the horizontal throw direction
û, so the Magnus force points down, "usually topspin given the underhanded throw") rolled about
û by N(0, 20°). Integration: RK4 on a fixed grid of ``SUBSTEPS`` steps per mocap sample, in
simulated time, so a throw depends only on (seed, index, release time).

Throws (:class:`ThrowDistribution`, all uniform and independent): the point where the ball
crosses the aim plane (down = ``SIM_BALL_AIM_D``, −0.6 m: the cup on a vehicle hovering at 0.5 m)
is uniform over a disc of radius ``SIM_BALL_REACH`` (0.5 m) around (``SIM_BALL_AIM_N``,
``SIM_BALL_AIM_E``); the thrower stands 2.5–3.5 m away horizontally at a uniform azimuth and
releases at 1.0–1.6 m above the ground; the flight to the aim plane takes 1.1–1.5 s. The launch
velocity that meets these (with drag and Magnus) is found by shooting. Throw ``n`` of seed ``s``
draws from ``numpy.random.default_rng([s, n])`` and its noise from ``default_rng([s, n, 1])``.

Vehicle hook: setting ``SIM_BALL_THROW`` to n ≥ 0 releases throw n at the next sample instant
(k / ``SIM_BALL_RATE``; the first sample is the release point). Each
sample while the ball flies goes out over :mod:`mavlink_bridge.zenoh_bridge` with Gaussian noise of
σ = ``SIM_BALL_NOISE`` per axis (1 mm, Vicon-like) on ``mocap/ball/position_ned``, the truth on
``sim_truth/ball/position_ned``, and the truth into the flight log (``/ball/truth``). Publishing
stops when the ball reaches the ground. Nothing here may stop the vehicle: a failed zenoh session
is logged and the vehicle flies on; any fault disables the ball.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from mavlink_bridge.flight_log import FlightLog
from mavlink_bridge.types import Vec3
from mavlink_bridge.zenoh_bridge import (
    MocapPublisher,
    MocapSample,
    ZenohBridgeError,
    ZenohEndpoints,
    open_publisher_or_none,
    position_key,
)
from plant_sitl.parameters.params import ParameterTable

log = logging.getLogger(__name__)

GRAVITY_M_S2 = 9.80665
AIR_DENSITY_KG_M3 = 1.204
SUBSTEPS = 4
MAX_FLIGHT_S = 5.0
BALL_PARAMS = ("SIM_BALL_EN", "SIM_BALL_THROW", "SIM_BALL_ZPORT", "SIM_BALL_ZLISTEN")
_MOCAP_KEY = position_key("ball")
_TRUTH_KEY = position_key("ball", truth=True)


@dataclass(frozen=True, slots=True)
class BallProperties:
    """Physical constants of the ball and the air."""

    mass_kg: float = 0.006
    diameter_m: float = 0.033
    drag_coefficient: float = 0.5
    air_density_kg_m3: float = AIR_DENSITY_KG_M3
    gravity_m_s2: float = GRAVITY_M_S2

    @property
    def area_m2(self) -> float:
        """Cross-section π d² / 4."""
        return math.pi * self.diameter_m**2 / 4.0

    @property
    def drag_per_m(self) -> float:
        """k_D = ρ C_D A / (2 m): drag deceleration per speed squared (1/m)."""
        return self.air_density_kg_m3 * self.drag_coefficient * self.area_m2 / (2.0 * self.mass_kg)

    def lift_per_m(self, lift_coefficient: float) -> float:
        """k_L = ρ C_L A / (2 m): Magnus acceleration per speed squared (1/m)."""
        return self.air_density_kg_m3 * lift_coefficient * self.area_m2 / (2.0 * self.mass_kg)


def acceleration(v: Vec3, g: float, k_drag: float, k_lift: float, spin_axis: Vec3) -> Vec3:
    """dv/dt = g e_D − k_D |v| v + k_L |v| (ω̂ × v) (NED, m/s²)."""
    vn, ve, vd = v
    speed = math.sqrt(vn * vn + ve * ve + vd * vd)
    an, ae, ad = -k_drag * speed * vn, -k_drag * speed * ve, g - k_drag * speed * vd
    if k_lift:
        wn, we, wd = spin_axis
        c = k_lift * speed
        an += c * (we * vd - wd * ve)
        ae += c * (wd * vn - wn * vd)
        ad += c * (wn * ve - we * vn)
    return (an, ae, ad)


def rk4_step(
    p: Vec3, v: Vec3, dt_s: float, g: float, k_drag: float, k_lift: float = 0.0, spin_axis: Vec3 = (0.0, 0.0, 0.0)
) -> tuple[Vec3, Vec3]:
    """One classical Runge-Kutta step of the ball's position and velocity."""

    def acc(u: Vec3) -> Vec3:
        return acceleration(u, g, k_drag, k_lift, spin_axis)

    h2 = dt_s / 2.0
    a1 = acc(v)
    v2 = (v[0] + h2 * a1[0], v[1] + h2 * a1[1], v[2] + h2 * a1[2])
    a2 = acc(v2)
    v3 = (v[0] + h2 * a2[0], v[1] + h2 * a2[1], v[2] + h2 * a2[2])
    a3 = acc(v3)
    v4 = (v[0] + dt_s * a3[0], v[1] + dt_s * a3[1], v[2] + dt_s * a3[2])
    a4 = acc(v4)
    s = dt_s / 6.0
    p_new = tuple(p[i] + s * (v[i] + 2.0 * v2[i] + 2.0 * v3[i] + v4[i]) for i in range(3))
    v_new = tuple(v[i] + s * (a1[i] + 2.0 * a2[i] + 2.0 * a3[i] + a4[i]) for i in range(3))
    return (p_new[0], p_new[1], p_new[2]), (v_new[0], v_new[1], v_new[2])


@dataclass(frozen=True, slots=True)
class ThrowDistribution:
    """Where throws come from and where they go (every range uniform, see the module docstring)."""

    aim_ned_m: Vec3 = (0.0, 0.0, -0.6)
    reach_m: float = 0.5
    distance_m: tuple[float, float] = (2.5, 3.5)
    launch_altitude_m: tuple[float, float] = (1.0, 1.6)
    flight_time_s: tuple[float, float] = (1.1, 1.5)
    max_lift_coefficient: float = 0.0
    spin_roll_std_deg: float = 20.0


@dataclass(frozen=True, slots=True)
class Throw:
    """One throw: initial state, spin, and where and when it was aimed to cross the aim plane."""

    index: int
    launch_position_ned_m: Vec3
    launch_velocity_ned_m_s: Vec3
    spin_axis_ned: Vec3
    lift_coefficient: float
    aim_crossing_ned_m: Vec3
    aim_flight_time_s: float


def make_throw(
    seed: int, index: int, dist: ThrowDistribution, props: BallProperties, dt_s: float = 1.0 / (120 * SUBSTEPS)
) -> Throw:
    """Draw throw ``index`` of ``seed`` and shoot for its launch velocity (drag and Magnus included)."""
    rng = np.random.default_rng([int(seed), int(index)])
    radius = dist.reach_m * math.sqrt(rng.uniform())
    bearing = rng.uniform(0.0, 2.0 * math.pi)
    cross = (dist.aim_ned_m[0] + radius * math.cos(bearing), dist.aim_ned_m[1] + radius * math.sin(bearing),
             dist.aim_ned_m[2])
    distance = rng.uniform(*dist.distance_m)
    azimuth = rng.uniform(0.0, 2.0 * math.pi)
    launch = (dist.aim_ned_m[0] + distance * math.cos(azimuth), dist.aim_ned_m[1] + distance * math.sin(azimuth),
              -rng.uniform(*dist.launch_altitude_m))
    steps = max(1, round(rng.uniform(*dist.flight_time_s) / dt_s))
    c_l = rng.uniform(0.0, dist.max_lift_coefficient) if dist.max_lift_coefficient > 0 else 0.0
    roll = math.radians(rng.normal(0.0, dist.spin_roll_std_deg))
    dn, de = cross[0] - launch[0], cross[1] - launch[1]
    horizontal = math.hypot(dn, de) or 1.0
    un, ue = dn / horizontal, de / horizontal
    # topspin axis û × e_D = (ue, −un, 0), rolled about û towards e_D
    spin = (math.cos(roll) * ue, -math.cos(roll) * un, math.sin(roll))
    t = steps * dt_s
    g, k_d, k_l = props.gravity_m_s2, props.drag_per_m, props.lift_per_m(c_l)
    v = tuple((cross[i] - launch[i] - (0.5 * g * t * t if i == 2 else 0.0)) / t for i in range(3))
    for _ in range(8):  # shooting: the end point moves by about t per unit of launch velocity
        p, u = launch, (v[0], v[1], v[2])
        for _ in range(steps):
            p, u = rk4_step(p, u, dt_s, g, k_d, k_l, spin)
        miss = [p[i] - cross[i] for i in range(3)]
        v = tuple(v[i] - miss[i] / t for i in range(3))
        if max(abs(m) for m in miss) < 1e-6:
            break
    return Throw(int(index), launch, (v[0], v[1], v[2]), spin, c_l, cross, t)


@dataclass(slots=True)
class _Flying:
    throw: Throw
    k: int  # grid index (time = k * h)
    k_release: int
    position_ned_m: Vec3
    velocity_ned_m_s: Vec3
    k_drag: float
    k_lift: float
    gravity_m_s2: float
    noise_m: float
    rng: np.random.Generator


class BallSim:
    """The vehicle's ball: released by ``SIM_BALL_THROW``, advanced by :meth:`step` each control chunk.

    Args:
        params: The vehicle's parameter table (SIM_BALL_* are read at each release).
        flight_log: Where the truth goes (None: nowhere).
    """

    def __init__(self, params: ParameterTable, flight_log: FlightLog | None = None) -> None:
        self._params = params
        self._log = flight_log
        self._publisher: MocapPublisher | None = None
        self._zenoh_tried = False
        self._flying: _Flying | None = None
        self._time_s = 0.0
        self.faults = 0
        self.throws = 0
        for name in BALL_PARAMS:
            params.on_change(name, self._changed)
        if self._enabled:
            self._open_zenoh()

    @property
    def _enabled(self) -> bool:
        return bool(int(self._params.get("SIM_BALL_EN")))

    @property
    def _h(self) -> float:
        return 1.0 / (float(self._params.get("SIM_BALL_RATE")) * SUBSTEPS)

    @property
    def flying(self) -> bool:
        """True while a ball is in the air."""
        return self._flying is not None

    def _changed(self, name: str, value: object) -> None:
        try:
            if name in ("SIM_BALL_ZPORT", "SIM_BALL_ZLISTEN"):
                self._close_zenoh()
            elif name == "SIM_BALL_EN" and not int(value):  # type: ignore[call-overload]
                self._flying = None
                self._close_zenoh()
            elif name == "SIM_BALL_THROW" and int(value) >= 0 and self._enabled:  # type: ignore[call-overload]
                self._release(int(value))  # type: ignore[call-overload]
        except Exception:  # a ball fault must never veto a parameter or stop the vehicle
            self._fault("parameter change")

    def _open_zenoh(self) -> None:
        self._zenoh_tried = True
        port = int(self._params.get("SIM_BALL_ZPORT"))
        try:
            listen = int(self._params.get("SIM_BALL_ZLISTEN"))
            endpoints = ZenohEndpoints.listen_on(port) if listen else ZenohEndpoints.connect_to(port)
        except ZenohBridgeError as exc:
            log.warning("ball feed disabled: %s", exc)
            return
        self._publisher = open_publisher_or_none(endpoints)

    def _close_zenoh(self) -> None:
        if self._publisher is not None:
            self._publisher.close()
        self._publisher = None
        self._zenoh_tried = False

    def _release(self, index: int) -> None:
        get = self._params.get
        props = BallProperties(drag_coefficient=float(get("SIM_BALL_CD")))
        dist = ThrowDistribution(
            aim_ned_m=(float(get("SIM_BALL_AIM_N")), float(get("SIM_BALL_AIM_E")), float(get("SIM_BALL_AIM_D"))),
            reach_m=float(get("SIM_BALL_REACH")),
            max_lift_coefficient=float(get("SIM_BALL_CL")),
        )
        seed = int(get("SIM_BALL_SEED"))
        h = self._h
        throw = make_throw(seed, index, dist, props, h)
        # release on the next sample instant, so a feed reader can tell which samples must exist
        k = SUBSTEPS * math.ceil(self._time_s * float(get("SIM_BALL_RATE")) - 1e-9)
        self._flying = _Flying(
            throw, k, k, throw.launch_position_ned_m, throw.launch_velocity_ned_m_s, props.drag_per_m,
            props.lift_per_m(throw.lift_coefficient), props.gravity_m_s2, float(get("SIM_BALL_NOISE")),
            np.random.default_rng([seed, index, 1]),
        )
        self.throws += 1
        if self._log is not None:
            self._log.write("/ball/throw", k * h, {"index": index, "seed": seed, "release_time_s": k * h,
                                                   "drag_coefficient": props.drag_coefficient, "throw": throw})
        self._sample(self._flying, h)

    def step(self, t_s: float) -> None:
        """Advance a flying ball to ``t_s`` (simulated time) and publish the samples due on the way."""
        self._time_s = t_s
        ball = self._flying
        if ball is None:
            return
        try:
            h = self._h
            k_end = math.floor(t_s / h + 1e-6)  # t_s is a sum of physics steps: allow its rounding
            while ball.k < k_end and self._flying is ball:
                ball.position_ned_m, ball.velocity_ned_m_s = rk4_step(
                    ball.position_ned_m, ball.velocity_ned_m_s, h, ball.gravity_m_s2, ball.k_drag, ball.k_lift,
                    ball.throw.spin_axis_ned,
                )
                ball.k += 1
                if ball.k % SUBSTEPS == 0:
                    self._sample(ball, h)
                if ball.position_ned_m[2] >= 0.0 or (ball.k - ball.k_release) * h > MAX_FLIGHT_S:
                    self._landed(ball, h)
        except Exception:
            self._fault("step")

    def _sample(self, ball: _Flying, h: float) -> None:
        t = ball.k * h
        seq = ball.k // SUBSTEPS
        p = ball.position_ned_m
        noise = ball.rng.standard_normal(3) * ball.noise_m
        measured = (p[0] + float(noise[0]), p[1] + float(noise[1]), p[2] + float(noise[2]))
        if self._publisher is None and not self._zenoh_tried:
            self._open_zenoh()
        if self._publisher is not None:
            self._publisher.publish(_MOCAP_KEY, MocapSample(t, measured, seq))
            self._publisher.publish(_TRUTH_KEY, MocapSample(t, p, seq))
        if self._log is not None:
            self._log.write("/ball/truth", t, {"throw": ball.throw.index, "sequence": seq, "position_ned_m": p,
                                               "velocity_ned_m_s": ball.velocity_ned_m_s, "measured_ned_m": measured})

    def _landed(self, ball: _Flying, h: float) -> None:
        if self._log is not None:
            record = {"throw": ball.throw.index, "position_ned_m": ball.position_ned_m}
            self._log.write("/ball/landed", ball.k * h, record)
        self._flying = None

    def _fault(self, where: str) -> None:
        self.faults += 1
        self._flying = None
        log.exception("ball simulation fault in %s: ball disabled until the next throw", where)

    def close(self) -> None:
        """Close the zenoh session."""
        self._close_zenoh()


__all__ = [
    "AIR_DENSITY_KG_M3",
    "BALL_PARAMS",
    "GRAVITY_M_S2",
    "SUBSTEPS",
    "BallProperties",
    "BallSim",
    "Throw",
    "ThrowDistribution",
    "acceleration",
    "make_throw",
    "rk4_step",
]
