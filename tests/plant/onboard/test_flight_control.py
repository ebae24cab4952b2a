from __future__ import annotations

from mavlink_bridge.types import AttitudeSetpoint, FlightMode
from plant_sitl.onboard.flight_control import FlightControl
from plant_sitl.onboard.position_control import NavState
from plant_sitl.parameters.param_defaults import default_table


def _control() -> FlightControl:
    table = default_table()
    return FlightControl(lambda name: float(table.get(name)))


def _offboard(control: FlightControl, sp: AttitudeSetpoint, armed: bool = True):  # type: ignore[no-untyped-def]
    state = NavState(1.0, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0), 0.0)
    return control.update(mode=FlightMode.OFFBOARD, armed=armed, state=state, body_rates_frd_rad_s=(0.0, 0.0, 0.0),
                          ground_contact=False, offboard=sp, time_s=1.0, dt_s=0.004)  # fmt: skip


def test_a_held_attitude_setpoint_is_one_command_and_a_new_one_is_flown() -> None:
    control = _control()
    sp = AttitudeSetpoint((1.0, 0.0, 0.0, 0.0), 0.5)
    first = _offboard(control, sp).command
    assert _offboard(control, sp).command is first  # held over chunks: the kernel copies nothing in again
    new = _offboard(control, AttitudeSetpoint((1.0, 0.0, 0.0, 0.0), 0.6)).command
    assert new is not first and new.thrust_normalized == 0.6
    disarmed = _offboard(control, sp, armed=False).command
    assert not disarmed.armed and disarmed.thrust_normalized == 0.5
