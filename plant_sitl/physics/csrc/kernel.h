/*
 * kernel.h -- shared declarations of the quadrotor SITL kernel (one ctypes-loaded extension, several C files).
 *
 * Loaded with ctypes by plant_sitl/physics/kernel.py (no CPython API). One call, kernel_advance()
 * (physics/csrc/kernel.c), advances the vehicle by n fixed steps of dt seconds. Every `inner_divider` steps the
 * onboard inner loop (onboard/csrc/inner_loop.c) runs once, then the rigid body (physics/csrc/rigid_body.c)
 * integrates one step. The files, one concern each:
 *
 *   physics/csrc/kernel.h          the structs (mirrored by plant_sitl/physics/kernel_abi.py), constants, prototypes
 *   physics/csrc/kernel_math.h     vector / quaternion helpers and the PX4 filters (static inline)
 *   physics/csrc/rigid_body.c      rotors, forces, RK4, ground plane
 *   physics/csrc/kernel.c          the exported API: kernel_abi, kernel_reset_controller, kernel_advance
 *   onboard/csrc/inner_loop.c      one inner-loop update: setpoint checks, law selection, allocation
 *   onboard/csrc/px4_control.c     PX4 attitude P (AttitudeControl.cpp) and rate PID (rate_control.cpp)
 *   onboard/csrc/cfo_mcc.c         seed 003 section 3.3's CFO-MCC attitude law
 *   onboard/csrc/mixer.c           PX4 control allocation with sequential desaturation (X or + geometry)
 *
 * Frames: NED world, FRD body, Hamilton quaternion w,x,y,z rotating FRD->NED.
 * Deterministic, no allocation, no global state. All structs are mirrored by ctypes.Structure classes;
 * kernel_abi() reports their sizes so a mismatch is detected at load time.
 */
#ifndef PLANT_SITL_KERNEL_H
#define PLANT_SITL_KERNEL_H

#include <math.h>
#include <stdint.h>

#define KERNEL_ABI_VERSION 4
#define SQRT1_2 0.70710678118654752440
#define MINIMUM_YAW_MARGIN 0.15 /* PX4 ControlAllocationSequentialDesaturation.hpp */
#define I_FACTOR_RATE_RAD_S 6.98131700797731814 /* radians(400): PX4 RateControl::updateIntegral */
#define FLT_EPS 1.1920929e-07                   /* PX4 compares in float; keep its thresholds */
#define PI_D 3.14159265358979323846
#define CFO_EULER_STEP_MAX 0.5   /* forward-Euler substep: |fastest observer pole| * h <= this */
#define CFO_SUBSTEPS_MAX 64
#define CFO_COS_PITCH_MIN 1e-3  /* Euler-rate kinematics are singular at pitch +-90 deg */
#define CFO_ALPHA_E_DT_MAX 0.25 /* a_e * dt_inner cap: a faster observer than the loop that samples it destabilises
                                   the compensation (measured unstable at a_e dt ~ 0.5) */

/* What the inner loop is given: an attitude or body-rate setpoint (SET_ATTITUDE_TARGET) for the C laws, or the
 * output of an inner loop that runs outside the kernel (a Python plug-in): torques + collective for the mixer,
 * or the motor commands themselves. */
enum { KIND_ATTITUDE = 0, KIND_BODY_RATES = 1, KIND_TORQUE = 2, KIND_MOTORS = 3 };
enum { LOOP_PX4 = 0, LOOP_CFO_MCC = 1 };
enum { LAW_NONE = 0, LAW_PX4_RATE = 1, LAW_CFO_MCC = 2, LAW_EXTERNAL = 3 }; /* which law produced the last torque */
/* Rotor model (PlantParams.motor_model): the first-order lag acts on the rotor speed (PX4 SIH-like, static thrust
 * k_f w^2 linear in u) or on the thrust itself (seed 004 eq 7, T = K w/(s + w) u: the lag acts on w^2). */
enum { MOTOR_SPEED_LAG = 0, MOTOR_THRUST_LAG = 1 };

typedef struct {
    double mass_kg;
    double inertia_kg_m2[3];     /* diagonal, FRD */
    double rotor_x_m[4];         /* rotor positions in FRD, PX4 numbering 0 FR, 1 RL, 2 FL, 3 RR */
    double rotor_y_m[4];
    double spin[4];              /* +1: yaw reaction positive (PX4 KM > 0, rotor spins CCW seen from above) */
    double thrust_coeff;         /* k_f  [N s^2]   */
    double torque_coeff;         /* k_m  [N m s^2] */
    double rotor_inertia;        /* J_r  [kg m^2]  */
    double max_rotor_speed;      /* w_max [rad/s]  */
    double motor_time_constant_s;
    double drag_linear[3];       /* body-frame linear drag [N s/m]       */
    double drag_rotational[3];   /* body-frame rotational drag [N m s/rad] */
    double rotor_radius_m;
    double rotor_plane_height_m; /* rotor plane above the ground when resting (z_ned = 0) */
    double ground_effect_coeff;  /* k in 1/(1 - k (R/4h)^2); 0 disables */
    double ground_effect_max_gain;
    double gravity;
    double ground_damping_time_s;
    int32_t motor_model;         /* MOTOR_SPEED_LAG or MOTOR_THRUST_LAG */
    int32_t attitude_rig;        /* 1: pinned at the centre of mass, free in roll, pitch, yaw only (SIM_ATT_RIG,
                                    seed 000 Fig 14): no translation, no ground plane, no ground effect */
} PlantParams;

typedef struct {
    double att_p[3];      /* MC_ROLL_P, MC_PITCH_P, MC_YAW_P / yaw_weight (compensated by the caller) */
    double yaw_weight;    /* MC_YAW_WEIGHT clamped to [0, 1] */
    double rate_max[3];   /* MC_*RATE_MAX in rad/s */
    double rate_p[3];     /* K * P */
    double rate_i[3];     /* K * I */
    double rate_d[3];     /* K * D */
    double rate_ff[3];    /* FF (not scaled by K, as in PX4) */
    double int_lim[3];    /* MC_*_INT_LIM */
    double gyro_lpf[5];   /* 2nd-order Butterworth b0 b1 b2 a1 a2 (IMU_GYRO_CUTOFF); b0=1 rest 0 = bypass */
    double dgyro_lpf[5];  /* same for the gyro derivative (IMU_DGYRO_CUTOFF) */
    double yaw_tq_alpha;  /* AlphaFilter gain for MC_YAW_TQ_CUTOFF; 1 = bypass */
} Gains;

typedef struct {
    int32_t inner_loop;          /* LOOP_PX4 or LOOP_CFO_MCC (attitude setpoints only) */
    int32_t reserved;
    double alpha_h[3];           /* HOD bandwidth a_h per channel roll, pitch, yaw [rad/s] */
    double alpha_e[3];           /* CFO bandwidth a_e [rad/s] */
    double alpha_m[3];           /* MCC bandwidth a_m [rad/s] */
    double inertia_kg_m2[3];     /* the controller's model J_axis: b = 1 / J_axis */
    double torque_per_unit[3];   /* N m of body torque per unit of normalized mixer torque */
    double actuator_tau_s;       /* the controller's first-order motor model for the torque the CFO integrates;
                                    0 = the allocated torque itself (seed 003 as written) */
} CfoGains;

typedef struct {
    int32_t kind;               /* KIND_* */
    int32_t armed;
    double q_sp[4];             /* attitude setpoint w,x,y,z */
    double rates_sp[3];         /* body-rate setpoint FRD [rad/s] */
    double yaw_rate_ff;         /* world yaw-rate feed-forward [rad/s], NaN = none */
    double thrust;              /* collective thrust, normalized [0, 1] */
    double wind_ned[3];         /* [m/s] */
    double force_dist_ned[3];   /* [N]   */
    double torque_dist_frd[3];  /* [N m] */
    double motor_effectiveness[4]; /* alpha_i in [0, 1], 0 = failed motor */
    double torque_sp[3];        /* KIND_TORQUE: normalized mixer torque (roll, pitch, yaw) */
    double motor_sp[4];         /* KIND_MOTORS: motor commands u_i in [0, 1] */
    double rotor_thrust_scale[4]; /* k_f,i / k_f in [0, 1]: propeller damage (1 = healthy propeller) */
    double rotor_torque_scale[4]; /* k_m,i / k_m in [0, 1]: the same damage's drag torque */
} Inputs;

typedef struct {
    double mix[4][4];           /* rows: motors (PX4 numbering), columns: roll, pitch, yaw, thrust_z (-T) */
    double col_norm_sq[3];      /* squared norms of the roll, pitch and yaw columns (projection of u back) */
    double reserved;
} Mixer;

typedef struct {
    /* physical state */
    double pos[3], vel[3], q[4], w[3], rotor[4];
    /* inner-loop memory */
    double rate_int[3];
    double gyro_d1[3], gyro_d2[3];     /* biquad delay elements */
    double dgyro_d1[3], dgyro_d2[3];
    double gyro_prev[3];               /* previous raw gyro sample for the derivative */
    double yaw_tq_filt;
    double sat_pos[3], sat_neg[3];     /* allocator saturation flags (1/0) from the previous allocation */
    /* outputs */
    double motor_cmd[4];
    double specific_force[3];          /* FRD [m/s^2], mean over the last step (includes contact impulses) */
    double rates_sp_out[3];
    double torque_sp[3];               /* normalized torque setpoint after the yaw filter */
    double thrust_sp;
    double contact;                    /* 1 while resting on the ground plane */
    double fault_count;                /* non-finite setpoints replaced by safe values */
    int64_t step_count;
    int64_t inner_phase;
    /* CFO-MCC memory (seed 003 section 3.3), rows = channel roll, pitch, yaw */
    double hod_v[3][3];                /* HOD v1, v2, v3 */
    double cfo_z[3][3];                /* CFO z1, z2, z3 */
    double cfo_u[3];                   /* torque allocated at the last update [N m] */
    double cfo_u_applied[3];           /* motor-model estimate of the torque the rotors apply [N m]: the CFO's u */
    double torque_alloc[3];            /* normalized torque the mixer achieved at the last allocation */
    double cfo_valid;                  /* 0: (re)initialise HOD and CFO at the next CFO-MCC update */
    double law_last;                   /* LAW_* that produced the last torque */
} State;

/* rigid_body.c */
void physics_step(State *s, const PlantParams *p, const Inputs *in, double dt, double motor_decay, double ground_decay);
/* mixer.c */
void allocate(const Mixer *mx, const double c[4], double u[4], State *s);
void allocation_feedback(const Mixer *mx, const double c[4], const double u[4], State *s);
/* px4_control.c */
void attitude_control(const double q[4], const double q_sp_in[4], double yaw_rate_ff, const Gains *g,
                      double rates_sp[3]);
void px4_rate_control(State *s, const Gains *g, const double rsp[3], const double gyro[3], const double accel[3],
                      double dt_inner, int landed, double torque[3]);
/* cfo_mcc.c */
void cfo_clear(State *s);
void cfo_mcc_control(State *s, const CfoGains *cg, const double qsp[4], double yaw_rate_ff, const double gyro[3],
                     double dt, int landed, double torque[3], double rates_sp[3]);
/* inner_loop.c */
void inner_loop(State *s, const Gains *g, const CfoGains *cg, const Mixer *mx, const Inputs *in, double dt_inner);

#endif
