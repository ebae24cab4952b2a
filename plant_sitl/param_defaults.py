"""The PX4 parameters the SITL vehicle honours, with their defaults and ranges.

:func:`default_px4_parameters` lists every PX4 parameter this SITL reads (PX4 ``main`` defaults, with
``rc.mc_defaults`` overrides) and the simulator's own ``SIM_*`` parameters (wind, disturbance, faults).
:meth:`plant_sitl.params.ParameterTable.px4_default` builds a table from it.
"""

from __future__ import annotations

from collections.abc import Mapping

from plant_sitl.params import ParamSpec, ParamType


def _f(name: str, default: float, lo: float, hi: float, unit: str, description: str) -> ParamSpec:
    return ParamSpec(name, ParamType.REAL32, default, lo, hi, unit, description)


def _i(name: str, default: int, lo: int, hi: int, unit: str, description: str) -> ParamSpec:
    return ParamSpec(name, ParamType.INT32, default, lo, hi, unit, description)


def _e(name: str, default: int, values: Mapping[int, str], description: str) -> ParamSpec:
    return ParamSpec(name, ParamType.INT32, default, min(values), max(values), "", description, tuple(values.items()))


_OFF_ON = {0: "Disabled", 1: "Enabled"}


def default_px4_parameters() -> list[ParamSpec]:
    """Every parameter the SITL honours, with PX4 defaults and ranges.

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
        _f("COM_RC_LOSS_T", 0.5, 0, 35, "s", "Manual control (MANUAL_CONTROL) loss timeout before NAV_RCL_ACT"),
        _f("COM_DISARM_LAND", 2.0, -1, 60, "s", "Auto-disarm delay after landing (<= 0 disables)"),
        _f("COM_DISARM_PRFLT", 10.0, -1, 60, "s", "Auto-disarm if no takeoff this long after arming (<= 0 disables)"),
        _f("COM_FAIL_ACT_T", 5.0, 0, 25, "s", "Hold this long after a failsafe triggers, then act (0: at once)"),
        _f("COM_SPOOLUP_TIME", 1.0, 0, 30, "s", "Time from arming until the position controller may take off"),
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
        # Mission, takeoff and return (navigator).
        _f("MIS_TAKEOFF_ALT", 2.5, 0, 1000, "m", "Takeoff altitude above home when the command gives none"),
        _f("MIS_DIST_1WP", 900.0, 0, 10000, "m", "Maximum distance from home to the first waypoint (0: no check)"),
        _f("MIS_DIST_WPS", 900.0, 0, 10000, "m", "Maximum distance between two waypoints (0: no check)"),
        _f("NAV_ACC_RAD", 2.0, 0.05, 200, "m", "Mission waypoint acceptance radius (rc.mc_defaults 2 m)"),
        _f("NAV_MC_ALT_RAD", 0.8, 0.05, 200, "m", "Multicopter altitude acceptance radius (waypoints, takeoff)"),
        _f("RTL_RETURN_ALT", 30.0, 0, 1000, "m", "Return altitude above home (rc.mc_defaults 30 m)"),
        _f("RTL_DESCEND_ALT", 10.0, 0, 1000, "m", "Return loiter altitude above home before landing"),
        _f("RTL_LAND_DELAY", 0.0, -1, 300, "s", "Loiter time at RTL_DESCEND_ALT before landing (-1: never land)"),
        _i("RTL_CONE_ANG", 45, 0, 90, "deg", "Half-angle of the return altitude cone around home (0: no cone)"),
        _f("RTL_MIN_DIST", 10.0, 0.5, 100, "m", "Radius around home within which the RTL_CONE_ANG cone applies"),
        # Multicopter position control (mc_pos_control).
        _f("MPC_THR_HOVER", 0.5, 0.1, 0.8, "norm", "Hover thrust (the vehicle sets the airframe's true value)"),
        _f("MPC_THR_MIN", 0.12, 0.05, 0.5, "norm", "Minimum collective thrust in climb-rate modes"),
        _f("MPC_THR_MAX", 1.0, 0, 1, "norm", "Maximum collective thrust in climb-rate modes"),
        _f("MPC_THR_XY_MARG", 0.3, 0, 0.5, "norm", "Horizontal thrust margin kept when vertical thrust saturates"),
        _f("MPC_MANTHR_MIN", 0.08, 0, 1, "norm", "Minimum collective thrust in Stabilized mode (land detector)"),
        _f("MPC_TILTMAX_AIR", 45.0, 20, 89, "deg", "Maximum tilt in velocity/acceleration controlled modes"),
        _f("MPC_TILTMAX_LND", 12.0, 5, 89, "deg", "Maximum tilt during the initial takeoff ramp"),
        _e("MPC_ACC_DECOUPLE", 1, _OFF_ON, "Decouple tilt from vertical acceleration"),
        _f("MPC_XY_P", 0.95, 0, 2, "", "Horizontal position gain (m/s per m)"),
        _f("MPC_Z_P", 1.0, 0.1, 1.5, "", "Vertical position gain (m/s per m)"),
        _f("MPC_XY_VEL_P_ACC", 1.8, 1.2, 5, "", "Horizontal velocity P gain (m/s^2 per m/s)"),
        _f("MPC_XY_VEL_I_ACC", 0.4, 0, 60, "", "Horizontal velocity I gain (m/s^2 per m)"),
        _f("MPC_XY_VEL_D_ACC", 0.2, 0.1, 2, "", "Horizontal velocity D gain (m/s^2 per m/s^2)"),
        _f("MPC_Z_VEL_P_ACC", 4.0, 2, 15, "", "Vertical velocity P gain (m/s^2 per m/s)"),
        _f("MPC_Z_VEL_I_ACC", 2.0, 0.2, 3, "", "Vertical velocity I gain (m/s^2 per m)"),
        _f("MPC_Z_VEL_D_ACC", 0.0, 0, 2, "", "Vertical velocity D gain (m/s^2 per m/s^2)"),
        _f("MPC_VELD_LP", 5.0, 0, 50, "Hz", "Low-pass cutoff of the velocity derivative (0 disables)"),
        _f("MPC_XY_VEL_MAX", 12.0, 0, 20, "m/s", "Maximum horizontal velocity, all modes"),
        _f("MPC_Z_VEL_MAX_UP", 3.0, 0.5, 8, "m/s", "Maximum ascent velocity (offboard and manual)"),
        _f("MPC_Z_VEL_MAX_DN", 1.5, 0.5, 4, "m/s", "Maximum descent velocity (offboard and manual)"),
        _f("MPC_VEL_MANUAL", 10.0, 3, 20, "m/s", "Maximum horizontal velocity in Position mode (full stick)"),
        _f("MPC_MAN_TILT_MAX", 35.0, 0, 90, "deg", "Maximum tilt in Altitude mode (full stick)"),
        _f("MPC_MAN_Y_MAX", 150.0, 0, 400, "deg/s", "Maximum yaw rate in manual modes (full stick)"),
        _f("MPC_HOLD_DZ", 0.1, 0, 1, "norm", "Stick dead zone of Position and Altitude mode"),
        _f("MPC_XY_CRUISE", 5.0, 3, 20, "m/s", "Horizontal speed in autonomous modes"),
        _f("MPC_Z_V_AUTO_UP", 3.0, 0.5, 8, "m/s", "Ascent speed in autonomous modes"),
        _f("MPC_Z_V_AUTO_DN", 1.5, 0.5, 4, "m/s", "Descent speed in autonomous modes"),
        _f("MPC_LAND_SPEED", 0.7, 0.6, 5, "m/s", "Descent speed below MPC_LAND_ALT2"),
        _f("MPC_LAND_ALT1", 10.0, 0, 122, "m", "Below this height descent slows towards MPC_LAND_SPEED"),
        _f("MPC_LAND_ALT2", 5.0, 0, 122, "m", "Below this height descent is MPC_LAND_SPEED"),
        _f("MPC_ACC_HOR", 3.0, 2, 15, "m/s^2", "Horizontal acceleration in autonomous modes"),
        _f("MPC_ACC_UP_MAX", 4.0, 2, 15, "m/s^2", "Maximum upward acceleration in climb-rate controlled modes"),
        _f("MPC_ACC_DOWN_MAX", 3.0, 2, 15, "m/s^2", "Maximum downward acceleration in climb-rate controlled modes"),
        _f("MPC_TKO_SPEED", 1.5, 1, 5, "m/s", "Takeoff climb rate"),
        _f("MPC_TKO_RAMP_T", 3.0, 0, 5, "s", "Smooth takeoff ramp time constant (0 disables the ramp)"),
        _f("MPC_YAWRAUTO_MAX", 60.0, 5, 360, "deg/s", "Maximum yaw rate in autonomous modes"),
        # Multicopter land detector. LNDMC_Z_VEL_MAX keeps the detector's 0.5 m/s (PX4 main has lowered it to 0.25).
        _f("LNDMC_Z_VEL_MAX", 0.5, 0, 10, "m/s", "Vertical speed below which the vehicle may be on the ground"),
        _f("LNDMC_XY_VEL_MAX", 1.5, 0, 20, "m/s", "Horizontal speed below which the vehicle may be on the ground"),
        _f("LNDMC_ROT_MAX", 20.0, 0, 360, "deg/s", "Roll/pitch rate below which the vehicle may be landed"),
        _f("LNDMC_TRIG_TIME", 1.0, 0.1, 10, "s", "Time through the three land detector stages"),
        # Multicopter attitude and rate control (mc_att_control, mc_rate_control), control allocation.
        _f("MC_ROLL_P", 4.0, 0, 12, "", "Roll attitude gain (rad/s per rad)"),
        _f("MC_PITCH_P", 4.0, 0, 12, "", "Pitch attitude gain (rad/s per rad)"),
        _f("MC_YAW_P", 2.8, 0, 5, "", "Yaw attitude gain (rad/s per rad)"),
        _f("MC_YAW_WEIGHT", 0.4, 0, 1, "", "Yaw priority relative to roll/pitch in the attitude error"),
        _f("MC_ROLLRATE_MAX", 220.0, 0, 1800, "deg/s", "Roll rate limit of the attitude loop"),
        _f("MC_PITCHRATE_MAX", 220.0, 0, 1800, "deg/s", "Pitch rate limit of the attitude loop"),
        _f("MC_YAWRATE_MAX", 200.0, 0, 1800, "deg/s", "Yaw rate limit of the attitude loop"),
        _f("MC_ROLLRATE_P", 0.15, 0.01, 0.5, "", "Roll rate P gain"),
        _f("MC_ROLLRATE_I", 0.2, 0, 10, "", "Roll rate I gain"),
        _f("MC_ROLLRATE_D", 0.003, 0, 0.01, "", "Roll rate D gain"),
        _f("MC_ROLLRATE_FF", 0.0, 0, 30, "", "Roll rate feed-forward"),
        _f("MC_ROLLRATE_K", 1.0, 0.01, 5, "", "Roll rate controller gain (scales P, I, D)"),
        _f("MC_RR_INT_LIM", 0.3, 0, 10, "", "Roll rate integrator limit (normalized torque)"),
        _f("MC_PITCHRATE_P", 0.15, 0.01, 0.6, "", "Pitch rate P gain"),
        _f("MC_PITCHRATE_I", 0.2, 0, 10, "", "Pitch rate I gain"),
        _f("MC_PITCHRATE_D", 0.003, 0, 1, "", "Pitch rate D gain"),
        _f("MC_PITCHRATE_FF", 0.0, 0, 30, "", "Pitch rate feed-forward"),
        _f("MC_PITCHRATE_K", 1.0, 0.01, 5, "", "Pitch rate controller gain (scales P, I, D)"),
        _f("MC_PR_INT_LIM", 0.3, 0, 10, "", "Pitch rate integrator limit (normalized torque)"),
        _f("MC_YAWRATE_P", 0.2, 0, 0.6, "", "Yaw rate P gain"),
        _f("MC_YAWRATE_I", 0.1, 0, 10, "", "Yaw rate I gain"),
        _f("MC_YAWRATE_D", 0.0, 0, 1, "", "Yaw rate D gain"),
        _f("MC_YAWRATE_FF", 0.0, 0, 30, "", "Yaw rate feed-forward"),
        _f("MC_YAWRATE_K", 1.0, 0.01, 5, "", "Yaw rate controller gain (scales P, I, D)"),
        _f("MC_YR_INT_LIM", 0.3, 0, 10, "", "Yaw rate integrator limit (normalized torque)"),
        _f("MC_YAW_TQ_CUTOFF", 2.0, 0, 10, "Hz", "Low-pass cutoff on the yaw torque setpoint (0 disables)"),
        _f("IMU_GYRO_CUTOFF", 40.0, 0, 1000, "Hz", "Gyro low-pass cutoff for the rate loop (0 disables)"),
        _f("IMU_DGYRO_CUTOFF", 20.0, 0, 1000, "Hz", "Cutoff of the gyro derivative used by the rate D term"),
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
        _f("SIM_MOT0_EFF", 1.0, 0, 1, "norm", "Effectiveness of motor 0 (1 healthy, 0 failed)"),
        _f("SIM_MOT1_EFF", 1.0, 0, 1, "norm", "Effectiveness of motor 1 (1 healthy, 0 failed)"),
        _f("SIM_MOT2_EFF", 1.0, 0, 1, "norm", "Effectiveness of motor 2 (1 healthy, 0 failed)"),
        _f("SIM_MOT3_EFF", 1.0, 0, 1, "norm", "Effectiveness of motor 3 (1 healthy, 0 failed)"),
        _i("SIM_MOT_FAIL_IDX", -1, -1, 3, "", "Motor that fails at SIM_MOT_FAIL_T (-1: none)"),
        _f("SIM_MOT_FAIL_T", -1.0, -1, 36000, "s", "Time of the scheduled motor failure (-1: none)"),
        _f("SIM_MOT_FAIL_EFF", 0.0, 0, 1, "norm", "Effectiveness left to the motor after the scheduled failure"),
        # Simulator: model options.
        _f("SIM_GE_COEF", -1.0, -1, 10, "", "Ground effect coefficient (-1: airframe default, 0: off)"),
        # The airframe file's physical values (PX4 SIH names); the vehicle sets the defaults from the file.
        _f("SIH_MASS", 1.0, 0.01, 50, "kg", "Vehicle mass"),
        _f("SIH_IXX", 0.025, 1e-6, 10, "kg m^2", "Inertia about body x"),
        _f("SIH_IYY", 0.025, 1e-6, 10, "kg m^2", "Inertia about body y"),
        _f("SIH_IZZ", 0.030, 1e-6, 10, "kg m^2", "Inertia about body z"),
        _f("SIH_T_MAX", 5.0, 0.01, 1000, "N", "Maximum thrust of one rotor"),
        _f("SIH_Q_MAX", 0.1, 1e-6, 50, "N m", "Maximum reaction torque of one rotor"),
        _f("SIH_KDV", 1.0, 0, 100, "N s/m", "Linear drag on the air-relative velocity (all axes)"),
        _f("SIH_KDW", 0.025, 0, 10, "N m s/rad", "Rotational drag (all axes)"),
        _f("SIH_T_TAU", 0.05, 0.001, 1, "s", "Motor (rotor speed) time constant"),
        _f("SIM_MASS_SCALE", 1.0, 0.5, 2.0, "", "True mass / airframe mass (model uncertainty; 1: nominal)"),
        _e("SIM_NOISE_EN", 1, _OFF_ON, "Sensor noise (SIH-like Gaussian IMU noise)"),
        _i("SIM_SEED", 1234, 0, 2_000_000_000, "", "Seed of every random process in the simulation"),
        # Later issues add 1 = CFO-MCC, 2 = attitude MPC, 3 = SMC, 4 = backstepping; until then they are refused.
        _e(
            "SIM_INNER_LOOP",
            0,
            {0: "PX4-like cascaded attitude P + rate PID", 1: "CFO-MCC (seed 003 section 3.3)"},
            "Inner-loop controller of the vehicle",
        ),
        # CFO-MCC inner loop (seed 003 section 3.3): bandwidths of the high-order differentiator (H),
        # compensation function observer (E) and model-compensation law (M; kp = a^2, kd = 2a).
        _f("CFO_ALPHA_H", 60.0, 0.1, 1000, "rad/s", "CFO-MCC roll/pitch setpoint differentiator bandwidth"),
        _f("CFO_ALPHA_E", 100.0, 0.1, 1000, "rad/s", "CFO-MCC roll/pitch observer bandwidth"),
        _f("CFO_ALPHA_M", 14.0, 0.1, 1000, "rad/s", "CFO-MCC roll/pitch control bandwidth"),
        _f("CFO_YAW_ALPHA_H", 40.0, 0.1, 1000, "rad/s", "CFO-MCC yaw setpoint differentiator bandwidth"),
        _f("CFO_YAW_ALPHA_E", 40.0, 0.1, 1000, "rad/s", "CFO-MCC yaw observer bandwidth"),
        _f("CFO_YAW_ALPHA_M", 8.0, 0.1, 1000, "rad/s", "CFO-MCC yaw control bandwidth"),
        _f("CFO_ACT_TAU", -1.0, -1, 1, "s", "CFO-MCC observer motor model (-1: airframe, 0: none as in seed 003)"),
        # Thrown ball of seed 002's ball catching and its motion-capture feed over zenoh (plant_sitl/ball.py).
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


__all__ = ["default_px4_parameters"]
