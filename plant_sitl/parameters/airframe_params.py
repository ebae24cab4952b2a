"""The airframe's physical values as a parameter group (PX4 SIH names), so a GCS can change them.

PX4's SIH exposes its model as SIH_* parameters (``src/modules/simulation/simulator_sih/sih_params.c``); this SITL
does the same on top of the airframe file: the file gives the defaults (:func:`airframe_defaults`), the parameters
win (:func:`effective_airframe`). SIH_T_MAX / SIH_Q_MAX are the per-rotor maximum thrust and torque (they set k_f
and k_m at the airframe's maximum rotor speed), SIH_KDV / SIH_KDW the linear and rotational drag (all three axes;
the files' drag is isotropic), SIM_GE_COEF the ground-effect coefficient (-1: the file's), SIM_MASS_SCALE a true
mass / nominal mass factor for model-mismatch studies. MPC_THR_HOVER follows the effective airframe at start-up
(PX4 users set it from a hover flight; we know the truth). The group is one of the
:mod:`plant_sitl.parameters.group` mechanism's, like the onboard modules' groups.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

from plant_sitl.parameters.group import ParamGroup, real
from plant_sitl.physics.airframe import Airframe


@dataclass(frozen=True, slots=True)
class AirframeParams(ParamGroup):
    """SIH_* / SIM_* values of the simulated airframe; the declared defaults are PX4 SIH's (the file's replace them)."""

    group_name = "airframe"

    ground_effect_coefficient: float = real(
        "SIM_GE_COEF", -1.0, -1, 10, "", "Ground effect coefficient (-1: airframe default, 0: off)"
    )
    mass_kg: float = real("SIH_MASS", 1.0, 0.01, 50, "kg", "Vehicle mass")
    inertia_xx_kg_m2: float = real("SIH_IXX", 0.025, 1e-6, 10, "kg m^2", "Inertia about body x")
    inertia_yy_kg_m2: float = real("SIH_IYY", 0.025, 1e-6, 10, "kg m^2", "Inertia about body y")
    inertia_zz_kg_m2: float = real("SIH_IZZ", 0.030, 1e-6, 10, "kg m^2", "Inertia about body z")
    max_rotor_thrust_n: float = real("SIH_T_MAX", 5.0, 0.01, 1000, "N", "Maximum thrust of one rotor")
    max_rotor_torque_n_m: float = real("SIH_Q_MAX", 0.1, 1e-6, 50, "N m", "Maximum reaction torque of one rotor")
    drag_linear_n_s_m: float = real(
        "SIH_KDV", 1.0, 0, 100, "N s/m", "Linear drag on the air-relative velocity (all axes)"
    )
    drag_rotational_n_m_s_rad: float = real("SIH_KDW", 0.025, 0, 10, "N m s/rad", "Rotational drag (all axes)")
    motor_time_constant_s: float = real(
        "SIH_T_TAU", 0.05, 0.001, 1, "s", "Motor time constant (rotor speed, or thrust: motor_model)"
    )
    mass_scale: float = real(
        "SIM_MASS_SCALE", 1.0, 0.5, 2.0, "", "True mass / airframe mass (model uncertainty; 1: nominal)"
    )


AIRFRAME_PARAMS = frozenset(AirframeParams.px4_names())
_FROM_FILE = ("SIH_MASS", "SIH_IXX", "SIH_IYY", "SIH_IZZ", "SIH_T_MAX", "SIH_Q_MAX", "SIH_KDV", "SIH_KDW", "SIH_T_TAU")


def airframe_defaults(a: Airframe) -> dict[str, float]:
    """The SIH_* defaults an airframe file sets (SIM_GE_COEF and SIM_MASS_SCALE keep the group's)."""
    values = AirframeParams(
        mass_kg=a.mass_kg,
        inertia_xx_kg_m2=a.inertia_kg_m2[0],
        inertia_yy_kg_m2=a.inertia_kg_m2[1],
        inertia_zz_kg_m2=a.inertia_kg_m2[2],
        max_rotor_thrust_n=a.max_rotor_thrust_n,
        max_rotor_torque_n_m=a.max_rotor_torque_n_m,
        drag_linear_n_s_m=sum(a.drag.linear_n_s_m) / 3.0,
        drag_rotational_n_m_s_rad=sum(a.drag.rotational_n_m_s_rad) / 3.0,
        motor_time_constant_s=a.rotor.motor_time_constant_s,
    ).as_px4_dict()
    return {name: values[name] for name in _FROM_FILE}


def effective_airframe(a: Airframe, get: Callable[[str], float]) -> Airframe:
    """The airframe with the group's parameters (read by ``get``) applied; unchanged values keep the file's numbers."""
    defaults = airframe_defaults(a)
    values = AirframeParams.from_params(get).as_px4_dict()

    def changed(name: str) -> float | None:
        value = values[name]
        return value if abs(value - defaults[name]) > 1e-6 * max(1.0, abs(defaults[name])) else None

    mass = changed("SIH_MASS") or a.mass_kg
    mass *= values["SIM_MASS_SCALE"]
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
    ge = values["SIM_GE_COEF"]
    ground = dataclasses.replace(a.ground_effect, coefficient=ge) if ge >= 0 else a.ground_effect
    return dataclasses.replace(
        a, mass_kg=mass, inertia_kg_m2=inertia, rotor=rotor, drag=drag, ground_effect=ground  # type: ignore[arg-type]
    )


__all__ = ["AIRFRAME_PARAMS", "AirframeParams", "airframe_defaults", "effective_airframe"]
