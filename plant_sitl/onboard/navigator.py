"""AUTO flight modes of the SITL vehicle: Takeoff, Hold, Land, Return and Mission (PX4 navigator + FlightTaskAuto).

Each mode turns the current :class:`NavState` and a time into a :class:`TrajectorySetpoint` for
:class:`plant_sitl.onboard.position_control.PositionController`. Motion between points is a straight line with a
trapezoidal speed profile (position + velocity + acceleration feed-forward), speed- and acceleration-limited
per direction (``MPC_XY_CRUISE`` / ``MPC_Z_V_AUTO_UP/DN``, ``MPC_ACC_HOR`` / ``MPC_ACC_UP_MAX`` / ``_DOWN_MAX``),
so the position loop never sees a step. PX4 uses a jerk-limited generator instead; the speeds, limits and
the behaviour it produces are the same:

* Takeoff (``takeoff.cpp``): climb at ``MPC_TKO_SPEED`` to the resolved altitude at the current position, never
  below the current altitude; done within ``NAV_MC_ALT_RAD``. While landed it commands a plain climb rate
  (what triggers the position controller's takeoff ramp).
* Hold (``loiter.cpp``): brake to the stopping point, or go to a given point; ``reposition`` is DO_REPOSITION.
* Land (``FlightTaskAuto::_prepareLandSetpoints``): hold x/y, descend at ``MPC_Z_V_AUTO_DN`` above
  ``MPC_LAND_ALT1``, at ``MPC_LAND_SPEED`` below ``MPC_LAND_ALT2``, linearly in between; done when landed.
* Return (``rtl_direct_land``): climb to ``RTL_RETURN_ALT`` if lower, fly home at ``MPC_XY_CRUISE``, descend to
  ``RTL_DESCEND_ALT``, wait ``RTL_LAND_DELAY`` (< 0: forever), land.
* Mission (``mission_block.cpp``): NAV_WAYPOINT / NAV_LOITER_TIME (param1 hold s, param2 acceptance radius,
  param4 yaw deg), NAV_TAKEOFF, NAV_LAND, NAV_RETURN_TO_LAUNCH; reached within the acceptance radius and
  ``NAV_MC_ALT_RAD``; other commands are skipped. Started on the ground it takes off first.

Heights are above ``home_ned_m`` (NED z = home z - altitude).

This module is the navigator's public face; the code is in :mod:`plant_sitl.parameters.px4_groups` (NavigatorParams),
:mod:`plant_sitl.onboard.nav_trajectory` (line, yaw and stopping-point primitives),
:mod:`plant_sitl.onboard.nav_modes` (Takeoff,
Hold, Land, Return) and :mod:`plant_sitl.onboard.nav_mission` (MissionExecutor and its items and events).
"""

from __future__ import annotations

from plant_sitl.onboard.nav_mission import MissionEvent, MissionEventKind, MissionExecutor, MissionItem, NavCommand
from plant_sitl.onboard.nav_modes import Hold, Land, NavMode, ReturnToLaunch, RtlPhase, Takeoff
from plant_sitl.onboard.position_control import NavState
from plant_sitl.parameters.px4_groups import NavigatorParams

__all__ = [
    "Hold",
    "Land",
    "MissionEvent",
    "MissionEventKind",
    "MissionExecutor",
    "MissionItem",
    "NavCommand",
    "NavMode",
    "NavState",
    "NavigatorParams",
    "ReturnToLaunch",
    "RtlPhase",
    "Takeoff",
]
