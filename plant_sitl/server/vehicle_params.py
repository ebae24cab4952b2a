"""The vehicle's parameter side: airframe defaults into the table, and every PARAM_SET routed to its module.

A mixin of :class:`plant_sitl.server.vehicle.SitlVehicle` (like :mod:`plant_sitl.server.vehicle_commands`): the
airframe file gives the defaults of its PX4 inner-loop gains and SIH_* values, ``--param`` / scenario overrides
win, and a change in flight reaches the plant at once (inner-loop gains, airframe, inner-loop choice, actuator
faults through :mod:`plant_sitl.server.vehicle_faults`) or marks the environment or the onboard controllers for a
rebuild at the next chunk (PX4 modules re-read their parameters on ``parameter_update``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from plant_sitl.onboard.inner_loops.registry import INNER_LOOPS, plugin, plugin_of_param
from plant_sitl.parameters.airframe_params import AIRFRAME_PARAMS, airframe_defaults, effective_airframe
from plant_sitl.physics.attitude_rig import RIG_PARAMS, AttitudeRig, AttitudeRigParams
from plant_sitl.physics.sim_config import ENVIRONMENT_PARAMS
from plant_sitl.server.vehicle_faults import HANDLED_PARAMS as FAULT_HANDLED_PARAMS

if TYPE_CHECKING:
    from mavlink_bridge.flight_log import FlightLog
    from plant_sitl.parameters.params import ParameterTable
    from plant_sitl.physics.airframe import Airframe
    from plant_sitl.physics.kernel import Quadrotor
    from plant_sitl.server.vehicle_config import VehicleConfig
    from plant_sitl.server.vehicle_faults import VehicleFaults


class VehicleParams:
    """Parameter handling; mixed into SitlVehicle, which provides these members."""

    config: VehicleConfig
    params: ParameterTable
    airframe: Airframe
    physics_airframe: Airframe
    plant: Quadrotor
    faults: VehicleFaults
    flight_log: FlightLog | None
    _env_dirty: bool
    rig: AttitudeRig
    _control_dirty: bool
    _param_broadcast: set[str]

    @property
    def time_s(self) -> float:
        """Simulated time (SitlVehicle)."""
        raise NotImplementedError

    def _init_params(self) -> None:
        t = self.params
        t.set_default("MAV_SYS_ID", self.config.system_id)
        for name, value in (self.airframe.inner_loop.as_px4_dict() | airframe_defaults(self.airframe)).items():
            if name in t:
                t.set_default(name, value)
        t.apply_overrides(self.config.params, self.config.params_source)
        self.physics_airframe = effective_airframe(self.airframe, self._param)
        t.set_default("MPC_THR_HOVER", round(self.physics_airframe.hover_thrust_normalized, 4))
        for name in t.names():
            t.on_change(name, self._param_changed)

    def _apply_plant_params(self) -> None:
        """Push every inner loop's group and the SIM_INNER_LOOP choice into the plant (faults: VehicleFaults)."""
        for loop in INNER_LOOPS:
            loop.configure(self.plant, loop.group.from_params(self._param))
        self._select_inner_loop(int(self.params.get("SIM_INNER_LOOP")))

    def _select_inner_loop(self, value: int) -> None:
        loop = plugin(value)
        loop.select(self.plant, loop.group.from_params(self._param))

    def _rig_changed(self) -> AttitudeRig:
        """SIM_ATT_RIG / SIM_RIG_* / SIM_FAN_*: pin or free the vehicle and rebuild the fan (seeded by SIM_SEED)."""
        rig = AttitudeRigParams.from_params(self._param)
        self.plant.set_attitude_rig(rig.enabled)
        return AttitudeRig(rig, self.physics_airframe, int(self.params.get("SIM_SEED")))

    def _param(self, name: str) -> float:
        return float(self.params.get(name))

    def _param_changed(self, name: str, value: object) -> None:
        if name in ENVIRONMENT_PARAMS:
            self._env_dirty = True
        elif (loop := plugin_of_param(name)) is not None:
            loop.configure(self.plant, loop.group.from_params(self._param))
        elif name in AIRFRAME_PARAMS:
            self.physics_airframe = effective_airframe(self.airframe, self._param)
            self.plant.set_airframe(self.physics_airframe)
        elif name in RIG_PARAMS:
            self.rig = self._rig_changed()
        elif name == "SIM_INNER_LOOP":
            self._select_inner_loop(int(value))  # type: ignore[call-overload]
        elif name in FAULT_HANDLED_PARAMS:
            self.faults.param_changed(name)
        else:
            self._control_dirty = True
        self._param_broadcast.add(name)
        if self.flight_log is not None:
            self.flight_log.write("/vehicle/param", self.time_s, {"name": name, "value": value})

    def _log_params(self) -> None:
        if self.flight_log is not None:
            self.flight_log.write("/vehicle/params", 0.0, dict(self.params.items()))


__all__ = ["VehicleParams"]
