"""The PX4 parameters the SITL vehicle honours, with their defaults and ranges, and the table of them.

:func:`default_px4_parameters` collects every parameter this SITL reads (PX4 ``main`` defaults, with
``rc.mc_defaults`` overrides): the groups that modules declare with :mod:`plant_sitl.parameters.group`
(position control, navigator, land detector, each onboard inner loop and the SIM_INNER_LOOP choice of them),
and below the rest, which modules read by name (commander, failsafe, the simulator's own ``SIM_*`` wind,
disturbance, faults and ball) and the airframe's SIH_* group. :func:`default_table` builds the vehicle's table
from it. This module is the collector, the one place in :mod:`plant_sitl.parameters` that imports the modules
declaring groups.
"""

from __future__ import annotations

from collections.abc import Mapping

from plant_sitl.onboard.inner_loops.registry import INNER_LOOPS, sim_inner_loop_spec
from plant_sitl.parameters.airframe_params import AirframeParams
from plant_sitl.parameters.group import ParamGroup, collect_specs
from plant_sitl.parameters.param_spec import ParamSpec, ParamType
from plant_sitl.parameters.params import ParameterTable
from plant_sitl.parameters.px4_groups import PX4_GROUPS
from plant_sitl.physics.attitude_rig import AttitudeRigParams


def _f(name: str, default: float, lo: float, hi: float, unit: str, description: str) -> ParamSpec:
    return ParamSpec(name, ParamType.REAL32, default, lo, hi, unit, description)


def _i(name: str, default: int, lo: int, hi: int, unit: str, description: str) -> ParamSpec:
    return ParamSpec(name, ParamType.INT32, default, lo, hi, unit, description)


def _e(name: str, default: int, values: Mapping[int, str], description: str) -> ParamSpec:
    return ParamSpec(name, ParamType.INT32, default, min(values), max(values), "", description, tuple(values.items()))


_OFF_ON = {0: "Disabled", 1: "Enabled"}


def default_px4_parameters() -> list[ParamSpec]:
    """Every parameter the SITL honours, with PX4 defaults and ranges: the groups' and :func:`_by_name_parameters`.

    Raises:
        ParamError: two groups declare one parameter differently.
    """
    groups: tuple[type[ParamGroup], ...] = (*PX4_GROUPS, *(loop.group for loop in INNER_LOOPS))
    specs = [*(spec for group in groups for spec in group.specs()), sim_inner_loop_spec(), *_by_name_parameters()]
    return collect_specs(specs)


def default_table() -> ParameterTable:
    """A parameter table of :func:`default_px4_parameters`, every value at its default."""
    return ParameterTable(default_px4_parameters())


def _by_name_parameters() -> list[ParamSpec]:
    """The parameters that modules read by name rather than through a group.

    Where PX4 declares no bound, a generous bound is chosen here. ``rc.mc_defaults`` values are used for
    NAV_ACC_RAD (2 m), RTL_RETURN_ALT (30 m) and RTL_DESCEND_ALT (10 m); an indoor airframe may lower them
    with :meth:`ParameterTable.set_default`. MPC_THR_HOVER keeps PX4's 0.5 and the vehicle replaces it
    with the airframe's true hover thrust.
    """
    return [
        # Commander, failsafe and system (commander_params.yaml, navigator, mavlink).
        _f("COM_OF_LOSS_T", 1.0, 0, 60, "s", "Offboard signal loss timeout before COM_OBL_RC_ACT"),
        _e(
            "COM_OBL_RC_ACT",
            0,
            {
                0: "Position",
                1: "Altitude",
                2: "Stabilized",
                3: "Return",
                4: "Land",
                5: "Hold",
                6: "Terminate",
                7: "Disarm",
            },
            "Offboard loss action (0-2 fall back to NAV_RCL_ACT when manual control is also lost)",
        ),
        _e(
            "NAV_RCL_ACT",
            2,
            {1: "Hold", 2: "Return", 3: "Land", 5: "Terminate", 6: "Disarm", 7: "Hold (no failsafe)"},
            "Manual control loss action (no RC in SITL: always lost)",
        ),
        _e(
            "NAV_DLL_ACT",
            0,
            {0: "Disabled", 1: "Hold", 2: "Return", 3: "Land", 5: "Terminate", 6: "Disarm"},
            "GCS connection loss action",
        ),
        _i("COM_DL_LOSS_T", 10, 5, 300, "s", "GCS heartbeat loss timeout before NAV_DLL_ACT"),
        _i("COM_DLL_EXCEPT", 0, 0, 7, "", "Modes without NAV_DLL_ACT (bit 0 Mission, 1 Hold, 2 Offboard)"),
        _f("COM_RC_LOSS_T", 0.5, 0, 35, "s", "Manual control (MANUAL_CONTROL) loss timeout before NAV_RCL_ACT"),
        # Manual (stick) modes of mc_pos_control (plant_sitl.onboard.manual_control).
        _f("MPC_VEL_MANUAL", 10.0, 3, 20, "m/s", "Maximum horizontal velocity in Position mode (full stick)"),
        _f("MPC_MAN_TILT_MAX", 35.0, 0, 90, "deg", "Maximum tilt in Altitude mode (full stick)"),
        _f("MPC_MAN_Y_MAX", 150.0, 0, 400, "deg/s", "Maximum yaw rate in manual modes (full stick)"),
        _f("MPC_HOLD_DZ", 0.1, 0, 1, "norm", "Stick dead zone of Position and Altitude mode"),
        # Stabilized / Acro (plant_sitl.onboard.manual_attitude).
        _e("MPC_THR_CURVE", 0, {0: "Rescale to hover thrust", 1: "No rescale"}, "Stabilized mode throttle curve"),
        _f("MC_ACRO_R_MAX", 100.0, 0, 1800, "deg/s", "Maximum roll rate in Acro mode (full stick)"),
        _f("MC_ACRO_P_MAX", 100.0, 0, 1800, "deg/s", "Maximum pitch rate in Acro mode (full stick)"),
        _f("MC_ACRO_Y_MAX", 100.0, 0, 1800, "deg/s", "Maximum yaw rate in Acro mode (full stick)"),
        _f("COM_DISARM_LAND", 2.0, -1, 60, "s", "Auto-disarm delay after landing (<= 0 disables)"),
        _f("COM_DISARM_PRFLT", 10.0, -1, 60, "s", "Auto-disarm if no takeoff this long after arming (<= 0 disables)"),
        _f("COM_FAIL_ACT_T", 5.0, 0, 25, "s", "Hold this long after a failsafe triggers, then act (0: at once)"),
        _e(
            "COM_RC_IN_MODE",
            1,
            {
                0: "RC only",
                1: "MAVLink only",
                2: "RC or MAVLink with fallback",
                3: "RC or MAVLink keep first",
                4: "Disable manual control",
            },
            "Manual control source (SITL sets 1; this SITL has no RC)",
        ),
        _e(
            "COM_ARM_WO_GPS",
            1,
            {0: "Deny arming", 1: "Allow arming (with warning)", 2: "Allow arming (no warning)"},
            "Arming without GNSS",
        ),
        _e("SYS_FAILURE_EN", 0, _OFF_ON, "Allow failure injection with MAV_CMD_INJECT_FAILURE"),
        _i("SYS_AUTOSTART", 10040, 0, 9999999, "", "Airframe id (10040 = sihsim_quadx)"),
        _i("MAV_SYS_ID", 1, 1, 250, "", "MAVLink system id of the vehicle"),
        # Control allocation (the MC_* attitude and rate gains are the PX4 inner loop's group).
        _f("THR_MDL_FAC", 0.0, 0, 1, "", "Thrust model factor f: rel_thrust = f*s^2 + (1-f)*s"),
        # Simulator: wind, gusts, turbulence.
        _f("SIM_WIND_N", 0.0, -30, 30, "m/s", "Steady wind velocity, north component (air moves north)"),
        _f("SIM_WIND_E", 0.0, -30, 30, "m/s", "Steady wind velocity, east component"),
        _f("SIM_WIND_D", 0.0, -10, 10, "m/s", "Steady wind velocity, down component"),
        _f("SIM_GUST_T0", 0.0, 0, 36000, "s", "Start time of the 1-cos gust"),
        _f("SIM_GUST_DUR", 0.0, 0, 600, "s", "Duration of the 1-cos gust (0: no gust)"),
        _f("SIM_GUST_N", 0.0, -30, 30, "m/s", "Gust peak, north: v = peak/2 * (1 - cos(2 pi (t - T0) / DUR))"),
        _f("SIM_GUST_E", 0.0, -30, 30, "m/s", "Gust peak, east"),
        _f("SIM_GUST_D", 0.0, -10, 10, "m/s", "Gust peak, down"),
        _f("SIM_TURB_INT", 0.0, 0, 10, "m/s", "Dryden turbulence intensity sigma (0: off)"),
        _f("SIM_TURB_LEN", 0.0, 0, 1000, "m", "Dryden length scale (0: MIL-F-8785C low-altitude scale from height)"),
        # Simulator: bounded disturbance of seed 003, sigma = a sin(omega t) + N(0, s^2), clipped to the bounds.
        _f("SIM_DIST_F_BND", 0.0, 0, 100, "N", "Bound epsilon_D on the force disturbance norm (0: none)"),
        _f("SIM_DIST_T_BND", 0.0, 0, 10, "N m", "Bound epsilon_d on the torque disturbance norm (0: none)"),
        _f("SIM_DIST_AMP", 0.0, 0, 100, "", "Amplitude a of the periodic term (N for force, N m for torque)"),
        _f("SIM_DIST_OMG", 0.0, 0, 1000, "rad/s", "Angular frequency omega of the periodic disturbance term"),
        _f("SIM_DIST_SIG", 0.0, 0, 100, "", "Standard deviation s of the Gaussian disturbance term"),
        # Simulator: faults.
        _f("SIM_MOT0_EFF", 1.0, 0, 1, "norm", "Motor 0 effectiveness alpha: u -> alpha u (seed 004 eq 65; 0 failed)"),
        _f("SIM_MOT1_EFF", 1.0, 0, 1, "norm", "Motor 1 effectiveness alpha: u -> alpha u (seed 004 eq 65; 0 failed)"),
        _f("SIM_MOT2_EFF", 1.0, 0, 1, "norm", "Motor 2 effectiveness alpha: u -> alpha u (seed 004 eq 65; 0 failed)"),
        _f("SIM_MOT3_EFF", 1.0, 0, 1, "norm", "Motor 3 effectiveness alpha: u -> alpha u (seed 004 eq 65; 0 failed)"),
        # SET_ACTUATOR_CONTROL_TARGET group 0 in OFFBOARD (plant_sitl/server/actuator_offboard.py): the mixer loaded.
        _e("SIM_ACT_MIX", 0, {0: "Airframe mixer", 1: "Pass-through"}, "Mixer of actuator group 0 in offboard"),
        _i("SIM_MOT_FAIL_IDX", -1, -1, 3, "", "Motor that fails at SIM_MOT_FAIL_T (-1: none)"),
        _f("SIM_MOT_FAIL_T", -1.0, -1, 36000, "s", "Time of the scheduled motor failure (-1: none)"),
        _f("SIM_MOT_FAIL_EFF", 0.0, 0, 1, "norm", "Effectiveness left to the motor after the scheduled failure"),
        # Actuator faults of seed 004 (plant_sitl/physics/actuator_faults.py): SIM_MOT{i}_EFF above is alpha_i.
        _f("SIM_THR_EFF", 1.0, 0, 1, "norm", "Total-thrust effectiveness: multiplies every motor's (1 healthy)"),
        _f("SIM_PROP0_DMG", 0.0, 0, 1, "norm", "Propeller 0 damage: thrust coefficient fraction lost (0 healthy)"),
        _f("SIM_PROP1_DMG", 0.0, 0, 1, "norm", "Propeller 1 damage: thrust coefficient fraction lost (0 healthy)"),
        _f("SIM_PROP2_DMG", 0.0, 0, 1, "norm", "Propeller 2 damage: thrust coefficient fraction lost (0 healthy)"),
        _f("SIM_PROP3_DMG", 0.0, 0, 1, "norm", "Propeller 3 damage: thrust coefficient fraction lost (0 healthy)"),
        _f("SIM_FLT_T", -1.0, -1, 36000, "s", "Onset time of the timed fault, simulated s since boot (-1: none)"),
        _e(
            "SIM_FLT_KIND",
            0,
            {0: "None", 1: "Motor loss of effectiveness", 2: "Total thrust loss", 3: "Propeller damage",
             4: "Motor failure"},
            "Kind of the timed fault",
        ),
        _i("SIM_FLT_MOT", 0, 0, 3, "", "Motor (PX4 index) of the timed fault; unused for a total thrust loss"),
        _f("SIM_FLT_LOSS", 0.0, 0, 1, "norm", "Fraction lost at the timed fault's onset (effectiveness or thrust)"),
        # Simulator: model options and the airframe file's physical values (PX4 SIH names; the vehicle sets the
        # defaults from the file): the airframe parameter group.
        *AirframeParams.specs(),
        *AttitudeRigParams.specs(),  # SIM_ATT_RIG: seed 000's attitude rig (Fig 14) and its fan
        _e("SIM_NOISE_EN", 1, _OFF_ON, "Sensor noise (SIH-like Gaussian IMU noise)"),
        _i("SIM_SEED", 1234, 0, 2_000_000_000, "", "Seed of every random process in the simulation"),
        # Thrown ball of seed 002's ball catching and its motion-capture feed over zenoh (plant_sitl/physics/ball.py).
        _e("SIM_BALL_EN", 0, _OFF_ON, "Thrown-ball simulation and its 120 Hz motion-capture feed (zenoh)"),
        _i("SIM_BALL_SEED", 1, 0, 2_000_000_000, "", "Seed of the throws: throw n draws from (seed, n)"),
        _i("SIM_BALL_THROW", -1, -1, 1_000_000, "", "Set to n >= 0 to release throw n now (-1: none)"),
        _f("SIM_BALL_NOISE", 0.001, 0, 0.1, "m", "Motion-capture position noise sigma per axis (Vicon ~1 mm)"),
        _f("SIM_BALL_CD", 0.5, 0, 2, "", "Ball drag coefficient C_D (6 g, 33 mm ball)"),
        _f("SIM_BALL_CL", 0.0, 0, 0.5, "", "Largest Magnus lift coefficient; per throw C_L ~ U(0, CL) (0: no spin)"),
        _f("SIM_BALL_RATE", 120.0, 10, 1000, "Hz", "Motion-capture sample rate"),
        _f("SIM_BALL_REACH", 0.5, 0, 3, "m", "Radius of the disc of aimed crossing points on the aim plane"),
        _f("SIM_BALL_AIM_N", 0.0, -100, 100, "m", "Centre of the aimed crossing points, north"),
        _f("SIM_BALL_AIM_E", 0.0, -100, 100, "m", "Centre of the aimed crossing points, east"),
        _f("SIM_BALL_AIM_D", -0.6, -10, 0, "m", "Aim plane, down (cup of a vehicle hovering at 0.5 m)"),
        _i("SIM_BALL_ZPORT", 7447, 1, 65535, "", "Zenoh TCP port on 127.0.0.1 of the motion-capture feed"),
        _e("SIM_BALL_ZLISTEN", 0, {0: "Connect", 1: "Listen"}, "Zenoh: connect to the port or listen on it"),
    ]


__all__ = ["default_px4_parameters", "default_table"]
