"""SIH_* / SIM_* airframe parameters reach the physics (plant_sitl/parameters/airframe_params.py)."""

from __future__ import annotations

import pytest

from mavlink_bridge.link import MemoryLink
from plant_sitl.parameters.airframe_params import AIRFRAME_PARAMS, AirframeParams, airframe_defaults, effective_airframe
from plant_sitl.parameters.group import ParamGroup
from plant_sitl.parameters.param_defaults import default_table
from plant_sitl.physics.airframe import load_airframe
from plant_sitl.server.streams import Profile
from plant_sitl.server.vehicle import SitlVehicle, VehicleConfig


def _vehicle(**params: float) -> SitlVehicle:
    link, _peer = MemoryLink.pair((1, 1), (1, 191))
    return SitlVehicle(VehicleConfig(params=dict(params)), [(link, Profile.ONBOARD)])


@pytest.mark.parametrize("name", ["px4_sih_quad", "tube_mpc_sim", "asctec_pelican", "parrot_minidrone"])
def test_untouched_parameters_keep_the_file_exactly(name: str) -> None:
    a = load_airframe(name)
    defaults = airframe_defaults(a)
    eff = effective_airframe(a, lambda n: defaults[n] if n in defaults else (1.0 if n == "SIM_MASS_SCALE" else -1.0))
    assert eff == a


def test_mass_override_sets_the_true_hover_thrust() -> None:
    nominal = _vehicle()
    heavier = _vehicle(SIH_MASS=1.2)
    assert heavier.params.get("MPC_THR_HOVER") == pytest.approx(1.2 * nominal.params.get("MPC_THR_HOVER"), rel=1e-3)
    assert heavier.plant.airframe.mass_kg == pytest.approx(1.2)


def test_parameters_change_the_plant_in_flight() -> None:
    v = _vehicle()
    v.params.set("SIM_MASS_SCALE", 1.5)
    assert v.plant.airframe.mass_kg == pytest.approx(1.5)
    v.params.set("SIH_KDV", 0.0)
    assert v.plant.airframe.drag.linear_n_s_m == (0.0, 0.0, 0.0)
    v.params.set("SIH_T_MAX", 6.0)
    assert v.plant.airframe.max_rotor_thrust_n == pytest.approx(6.0, rel=1e-6)
    v.params.set("SIM_GE_COEF", 0.0)
    assert v.plant.airframe.ground_effect.coefficient == 0.0


def test_heavier_vehicle_sinks_at_the_nominal_hover_thrust() -> None:
    from plant_sitl.physics.kernel import InnerLoopCommand, SetpointKind

    v = _vehicle(SIM_MASS_SCALE=1.2)
    a = v.plant.airframe
    v.plant.reset((0.0, 0.0, -5.0), 0.0, rotor_speeds_rad_s=load_airframe("px4_sih_quad").hover_rotor_speed_rad_s)
    nominal_hover = load_airframe("px4_sih_quad").hover_thrust_normalized
    v.plant.advance(500, InnerLoopCommand(SetpointKind.ATTITUDE, thrust_normalized=nominal_hover, armed=True))
    assert a.mass_kg == pytest.approx(1.2)
    assert v.plant.snapshot().velocity_ned_m_s[2] > 0.5  # falling: nominal thrust no longer holds it


def test_airframe_parameters_are_one_group_of_the_shared_mechanism() -> None:
    """SIH_* / SIM_GE_COEF / SIM_MASS_SCALE are declared once, as a ParamGroup, and the table serves them."""
    assert issubclass(AirframeParams, ParamGroup)
    assert AIRFRAME_PARAMS == set(AirframeParams.px4_names())
    table = default_table()
    for spec in AirframeParams.specs():
        assert table.get(spec.name) == pytest.approx(spec.default)
    a = load_airframe("asctec_pelican")
    assert set(airframe_defaults(a)) <= AIRFRAME_PARAMS
    with pytest.raises(ValueError, match="SIH_MAS"):
        AirframeParams.from_dict({"SIH_MAS": 1.0}, "test")
