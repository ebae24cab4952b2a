"""The parameter requests a flight sends before arming (PARAM_SET / PARAM_REQUEST_READ through the vehicle link).

* every ``[params]`` value of the mission is set, and MIS_TAKEOFF_ALT when PX4 flies the takeoff;
* every parameter an ``[[event]]`` will set in flight is read now: PX4 answers PARAM_SET of an unknown name
  with nothing, so an event on a parameter the vehicle lacks would otherwise be ignored silently in flight;
* MPC_THR_HOVER is read last (the controllers' hover thrust): the flight reads it as the last request's value.
"""

from __future__ import annotations

from typing import Any

from companion.runtime.mission_config import Mission


def mission_parameter_requests(vehicle: Any, mission: Mission) -> list[Any]:
    """Start the requests on ``vehicle`` (a :class:`~mavlink_bridge.vehicle_link.VehicleLink`); MPC_THR_HOVER last."""
    wanted: dict[str, float] = dict(mission.params)
    if mission.takeoff == "px4":
        wanted["MIS_TAKEOFF_ALT"] = mission.takeoff_altitude_m
    requests = [vehicle.set_param(k, x) for k, x in wanted.items()]
    requests += [vehicle.get_param(n) for n in sorted({e.param for e in mission.events} - {*wanted})]
    requests.append(vehicle.get_param("MPC_THR_HOVER"))
    return requests


__all__ = ["mission_parameter_requests"]
