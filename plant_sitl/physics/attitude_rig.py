"""Seed 000's attitude test rig (TCMPC paper, Fig 14) and the fan of its wind test (section IV.B, Figs 19-22).

``SIM_ATT_RIG = 1`` pins the vehicle at its centre of mass, free in roll, pitch and yaw only [paper: "limit
quadrotor motion to three degrees of freedom ... the center of mass should be on the rotation center"]: the C
kernel (``physics/csrc/rigid_body.c``, :meth:`~plant_sitl.physics.kernel.Quadrotor.set_attitude_rig`) holds
position and velocity where they are, so the rotational equation (seed 000 eq 1: rotor torques, rotor gyroscopic
term, ``w x I w``, rotational drag) is exactly the free-flight one, without the ground plane or ground effect
[chosen: the stand holds the rotors clear of the floor].

A pinned vehicle feels wind only as a torque. The plant's drag acts at the centre of mass, which on the rig is
the pivot, so no wind would move it; the paper's fan does ("the wind gusts produced greater disturbance").
[chosen] the air-relative drag ``F = diag(k_v) v_air`` (the airframe's linear drag, ``v_air`` in body axes: the
NED wind rotated into the body plus the fan's body-axis wind) acts at a centre of pressure ``SIM_RIG_CP_M`` above
the pivot (the rotor plane, where a multirotor's drag comes from, sits above the rig's pivot; 0.05 m default),
``M = r x F`` with ``r = (0, 0, -h)`` FRD: ``M = (h F_y, -h F_x, 0)``. The fan [paper]: ``V_B = [1.3, 2.8, 0.2]``
m/s in body axes from 9.5 s to 18 s (``SIM_FAN_X/Y/Z``, ``SIM_FAN_T0``, ``SIM_FAN_T1``, set by the scenario);
[chosen] its unsteadiness ``SIM_FAN_TI``: the fan speed times ``1 + TI n(t)`` with ``n`` a unit first-order
Gauss-Markov process (time constant 0.2 s, 10 ms grid, seeded by SIM_SEED), the draws every controller meets.

``SIM_CP_FREE = 1`` [chosen, for seed 000 section IV.A] applies the same torque in free flight, on the
air-relative velocity ``wind - v``: the paper's simulated gust enters the attitude rates (eq 4's ``W_At``), which
drag at the centre of mass alone would never do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mavlink_bridge.types import Vec3
from plant_sitl.parameters.group import ParamGroup, check_finite, check_ranges, choice, real
from plant_sitl.physics.airframe import Airframe
from plant_sitl.physics.kernel_types import EnvironmentInputs, Vec4

FAN_TIME_CONSTANT_S = 0.2
"""[chosen] correlation time of the fan's speed fluctuation."""
FAN_UPDATE_S = 0.01


@dataclass(frozen=True, slots=True)
class AttitudeRigParams(ParamGroup):
    """SIM_ATT_RIG and the rig's fan (seed 000 section IV.B); all off by default."""

    group_name = "attitude rig"

    enabled: bool = choice(
        "SIM_ATT_RIG", 0, {0: "Free flight", 1: "Attitude rig"}, "Pinned at the CoM, free in roll/pitch/yaw only",
        as_bool=True,
    )
    cp_height_m: float = real("SIM_RIG_CP_M", 0.05, 0, 1, "m", "Rig: centre of pressure above the pivot")
    fan_x_m_s: float = real("SIM_FAN_X", 0.0, -20, 20, "m/s", "Rig fan wind, body x (seed 000: 1.3)")
    fan_y_m_s: float = real("SIM_FAN_Y", 0.0, -20, 20, "m/s", "Rig fan wind, body y (seed 000: 2.8)")
    fan_z_m_s: float = real("SIM_FAN_Z", 0.0, -20, 20, "m/s", "Rig fan wind, body z (seed 000: 0.2)")
    fan_on_s: float = real("SIM_FAN_T0", -1.0, -1, 36000, "s", "Rig fan on at this time (-1: never)")
    fan_off_s: float = real("SIM_FAN_T1", -1.0, -1, 36000, "s", "Rig fan off at this time (-1: stays on)")
    fan_intensity: float = real("SIM_FAN_TI", 0.0, 0, 1, "", "Rig fan turbulence intensity (speed fluctuation)")
    free_flight_torque: bool = choice(
        "SIM_CP_FREE", 0, {0: "Rig only", 1: "Also in free flight"}, "Wind torque at SIM_RIG_CP_M in free flight too",
        as_bool=True,
    )

    def __post_init__(self) -> None:
        check_finite(self)
        check_ranges(self)


RIG_PARAMS = frozenset(AttitudeRigParams.px4_names())


def _rotate_inv(q: Vec4, v: Vec3) -> Vec3:
    """``R(q)^T v``: NED to FRD for a Hamilton w,x,y,z quaternion rotating FRD to NED."""
    w, x, y, z = q
    r00, r01, r02 = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    r10, r11, r12 = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    r20, r21, r22 = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    return (
        r00 * v[0] + r10 * v[1] + r20 * v[2],
        r01 * v[0] + r11 * v[1] + r21 * v[2],
        r02 * v[0] + r12 * v[1] + r22 * v[2],
    )


class AttitudeRig:
    """The rig's wind torque for one run (deterministic for a seed: depends only on the times it is queried at)."""

    def __init__(self, params: AttitudeRigParams, airframe: Airframe, seed: int) -> None:
        self.params = params
        self._drag = airframe.drag.linear_n_s_m
        self._rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x716]))
        self._k = -1
        self._n = 0.0
        self._phi = math.exp(-FAN_UPDATE_S / FAN_TIME_CONSTANT_S)

    def fan_body_m_s(self, t_s: float) -> Vec3:
        """The fan's wind in body axes at ``t_s`` (query non-decreasing), zero outside [T0, T1)."""
        p = self.params
        target = math.floor(t_s / FAN_UPDATE_S + 1e-9)
        while self._k < target:  # unit-variance Gauss-Markov on a fixed grid
            self._n = self._phi * self._n + math.sqrt(1.0 - self._phi**2) * float(self._rng.standard_normal())
            self._k += 1
        on = p.fan_on_s >= 0.0 and t_s >= p.fan_on_s and (p.fan_off_s < 0.0 or t_s < p.fan_off_s)
        if not on:
            return (0.0, 0.0, 0.0)
        g = 1.0 + p.fan_intensity * self._n
        return (g * p.fan_x_m_s, g * p.fan_y_m_s, g * p.fan_z_m_s)

    def torque_frd_n_m(
        self, t_s: float, attitude_wxyz: Vec4, wind_ned_m_s: Vec3, velocity_ned_m_s: Vec3 = (0.0, 0.0, 0.0)
    ) -> Vec3:
        """``r x F``: drag of the air moving past the vehicle, acting ``SIM_RIG_CP_M`` above the pivot / CoM."""
        fan = self.fan_body_m_s(t_s)
        w, v = wind_ned_m_s, velocity_ned_m_s
        air = (w[0] - v[0], w[1] - v[1], w[2] - v[2])
        wind = _rotate_inv(attitude_wxyz, air)
        fx = self._drag[0] * (wind[0] + fan[0])
        fy = self._drag[1] * (wind[1] + fan[1])
        h = self.params.cp_height_m
        return (h * fy, -h * fx, 0.0)

    def inputs(
        self, env: EnvironmentInputs, t_s: float, attitude_wxyz: Vec4, velocity_ned_m_s: Vec3 = (0.0, 0.0, 0.0)
    ) -> EnvironmentInputs:
        """``env`` with the wind torque added to its torque disturbance."""
        m = self.torque_frd_n_m(t_s, attitude_wxyz, env.wind_ned_m_s, velocity_ned_m_s)
        d = env.torque_disturbance_frd_n_m
        return EnvironmentInputs(
            env.wind_ned_m_s, env.force_disturbance_ned_n, (d[0] + m[0], d[1] + m[1], d[2] + m[2])
        )


__all__ = ["FAN_TIME_CONSTANT_S", "RIG_PARAMS", "AttitudeRig", "AttitudeRigParams"]
