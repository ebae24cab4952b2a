"""The airframe's physical values as parameters (PX4 SIH names), so a GCS can change them.

PX4's SIH exposes its model as SIH_* parameters; this SITL does the same on top of the
airframe file: the file gives the defaults, the parameters win. SIH_T_MAX / SIH_Q_MAX are the
per-rotor maximum thrust and torque (they set k_f and k_m at the airframe's maximum rotor
speed), SIH_KDV / SIH_KDW the linear and rotational drag (all three axes; the files' drag is
isotropic), SIM_GE_COEF the ground-effect coefficient (-1: the file's), SIM_MASS_SCALE a true
mass / nominal mass factor for model-mismatch studies. MPC_THR_HOVER follows the effective
airframe at start-up (PX4 users set it from a hover flight; we know the truth).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from plant_sitl.physics.airframe import Airframe

AIRFRAME_PARAMS = frozenset(
    {"SIH_MASS", "SIH_IXX", "SIH_IYY", "SIH_IZZ", "SIH_T_MAX", "SIH_Q_MAX", "SIH_KDV", "SIH_KDW", "SIH_T_TAU",
     "SIM_GE_COEF", "SIM_MASS_SCALE"}
)


def airframe_defaults(a: Airframe) -> dict[str, float]:
    """Parameter defaults taken from an airframe file."""
    return {
        "SIH_MASS": a.mass_kg,
        "SIH_IXX": a.inertia_kg_m2[0],
        "SIH_IYY": a.inertia_kg_m2[1],
        "SIH_IZZ": a.inertia_kg_m2[2],
        "SIH_T_MAX": a.max_rotor_thrust_n,
        "SIH_Q_MAX": a.max_rotor_torque_n_m,
        "SIH_KDV": sum(a.drag.linear_n_s_m) / 3.0,
        "SIH_KDW": sum(a.drag.rotational_n_m_s_rad) / 3.0,
        "SIH_T_TAU": a.rotor.motor_time_constant_s,
    }


def effective_airframe(a: Airframe, get: Callable[[str], float]) -> Airframe:
    """The airframe with the parameters applied (unchanged values keep the file's exact numbers)."""
    defaults = airframe_defaults(a)

    def changed(name: str) -> float | None:
        value = float(get(name))
        return value if abs(value - defaults[name]) > 1e-6 * max(1.0, abs(defaults[name])) else None

    mass = changed("SIH_MASS") or a.mass_kg
    mass *= float(get("SIM_MASS_SCALE"))
    inertia = tuple(changed(n) or a.inertia_kg_m2[i] for i, n in enumerate(("SIH_IXX", "SIH_IYY", "SIH_IZZ")))
    w2 = a.rotor.max_rotor_speed_rad_s**2
    t_max, q_max, tau = changed("SIH_T_MAX"), changed("SIH_Q_MAX"), changed("SIH_T_TAU")
    rotor = dataclasses.replace(
        a.rotor,
        thrust_coefficient_n_s2=t_max / w2 if t_max else a.rotor.thrust_coefficient_n_s2,
        torque_coefficient_n_m_s2=q_max / w2 if q_max else a.rotor.torque_coefficient_n_m_s2,
        motor_time_constant_s=tau or a.rotor.motor_time_constant_s,
    )
    kdv, kdw = changed("SIH_KDV"), changed("SIH_KDW")
    drag = dataclasses.replace(
        a.drag,
        linear_n_s_m=(kdv, kdv, kdv) if kdv is not None else a.drag.linear_n_s_m,
        rotational_n_m_s_rad=(kdw, kdw, kdw) if kdw is not None else a.drag.rotational_n_m_s_rad,
    )
    ge = float(get("SIM_GE_COEF"))
    ground = dataclasses.replace(a.ground_effect, coefficient=ge) if ge >= 0 else a.ground_effect
    return dataclasses.replace(
        a, mass_kg=mass, inertia_kg_m2=inertia, rotor=rotor, drag=drag, ground_effect=ground  # type: ignore[arg-type]
    )


__all__ = ["AIRFRAME_PARAMS", "airframe_defaults", "effective_airframe"]
