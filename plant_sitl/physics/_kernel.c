/*
 * _kernel.c -- hot loop of the quadrotor SITL plant: PX4-like onboard inner loop + rigid-body physics.
 *
 * Loaded with ctypes by plant_sitl/kernel.py (no CPython API). One call, kernel_advance(), advances the
 * vehicle by n fixed steps of dt seconds. Every `inner_divider` steps the inner loop runs once:
 *
 *   attitude P (PX4 AttitudeControl.cpp, reduced/full attitude with yaw weight)
 *     -> body-rate setpoint (+ yaw-rate feed-forward), clamped to MC_*RATE_MAX
 *     -> rate PID, ideal form K*(P, I, D) + FF (PX4 rate_control.cpp), i_factor, anti-windup from the
 *        allocator's unallocated torque, integrator frozen while landed, reset while disarmed,
 *        yaw-torque low-pass (MC_YAW_TQ_CUTOFF)
 *     -> normalized X-quad allocation with sequential desaturation, airmode off
 *        (PX4 ControlAllocationSequentialDesaturation::mixAirmodeDisabled / mixYaw)
 *     -> motor commands u_i in [0, 1].
 *
 * Physics per step (NED world, FRD body, Hamilton quaternion w,x,y,z rotating FRD->NED):
 *   rotor speed setpoint   w_sp,i = w_max * sqrt(alpha_i * u_i)      (THR_MDL_FAC = 0: static thrust linear in u;
 *                                                                     alpha_i = loss of effectiveness, seed 004 eq 65)
 *   rotor dynamics         dw_i/dt = (w_sp,i - w_i) / tau            (seed 004 eq 7), exact exponential discretisation
 *   rotor forces           T_i = k_f w_i^2 * g_IGE,  Q_i = k_m w_i^2  (seed 000 eq 3, 001 eq 11, 004 eq 8-9)
 *   ground effect          g_IGE = 1 / (1 - k (R / 4h)^2), clamped    (Cheeseman-Bennett; seed 002 measured +6 %)
 *   translational          m dv/dt = m g e_z + R(q) (F_rotor + F_drag) + F_dist,
 *                          F_drag = -diag(k_v) R(q)^T (v - v_wind)    (air-relative, seed 003 D, seed 004 eq 1)
 *   rotational             I dw/dt = M_rotor - diag(k_w) w - w x (J_r Omega_r e_z) - w x I w + M_dist
 *                          Omega_r = sum_i s_i w_i, s_i = -1 CCW, +1 CW   (seed 000 eq 1, seed 004 eq 1-2)
 *   integration            classical RK4 on (p, v, q, w), rotor forces held over the step, q renormalised
 *   ground                 plane z_ned = 0: clamp, remove downward velocity, damp horizontal velocity and rates,
 *                          level the attitude keeping yaw, report contact.
 *
 * Selectable inner loop (CfoGains.inner_loop): LOOP_PX4 (above) or LOOP_CFO_MCC, the compensation function
 * observer based model compensation controller of seed 003 section 3.3 on the ZYX Euler angles, one channel
 * per axis (roll, pitch, yaw with b = 1/J_axis):
 *   HOD  (3.3-1)  e_h = phi_d - v1,  v1' = v2 + l1 e_h,  v2' = v3 + l2 e_h,  v3' = l3 e_h,
 *                 l1 = 3 a_h, l2 = 3 a_h^2, l3 = a_h^3           -> phi_d^ = v1, phi_d^' = v2, phi_d^'' = v3
 *   CFO  (3.3-2)  e_c = phi - z1,    z1' = z2 + le1 e_c,  z2' = z3 + le2 e_c + b u,  z3' = le3 e_c,
 *                 le1 = 9 a_e, le2 = 12 a_e^2, le3 = 4 a_e^3     -> phi^ = z1, p^ = z2, f^ = z3
 *   MCC  (3.3-3)  u = (kp (phi_d - phi^) + kd (phi_d^' - p^) + phi_d^'' - f^) / b,  kp = a_m^2, kd = 2 a_m
 * The torques u [N m] go through the same allocation as the PX4 loop (normalized by the mixer's torque per
 * unit). The CFO's u is the torque the mixer actually allocated (so saturation does not wind f^ up), passed
 * through a first-order motor model (actuator_tau_s; 0 = seed 003 as written): with 50 ms motors the raw
 * command makes f^ carry the motor lag, and the compensation rings.
 * Body-rate setpoints always use the PX4 rate loop. Switching between laws is bumpless (observers start
 * from the measured state and the last torque; the PX4 rate integrator starts from the CFO's last torque).
 *
 * Deterministic, no allocation, no global state. All structs are mirrored by ctypes.Structure classes in
 * kernel.py; kernel_abi() reports their sizes so a mismatch is detected at load time.
 */
#include <math.h>
#include <stdint.h>

#define KERNEL_ABI_VERSION 2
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

enum { KIND_ATTITUDE = 0, KIND_BODY_RATES = 1 };
enum { LOOP_PX4 = 0, LOOP_CFO_MCC = 1 };
enum { LAW_NONE = 0, LAW_PX4_RATE = 1, LAW_CFO_MCC = 2 }; /* which law produced the last torque */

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
    int32_t kind;               /* KIND_ATTITUDE or KIND_BODY_RATES */
    int32_t armed;
    double q_sp[4];             /* attitude setpoint w,x,y,z */
    double rates_sp[3];         /* body-rate setpoint FRD [rad/s] */
    double yaw_rate_ff;         /* world yaw-rate feed-forward [rad/s], NaN = none */
    double thrust;              /* collective thrust, normalized [0, 1] */
    double wind_ned[3];         /* [m/s] */
    double force_dist_ned[3];   /* [N]   */
    double torque_dist_frd[3];  /* [N m] */
    double motor_effectiveness[4]; /* alpha_i in [0, 1], 0 = failed motor */
} Inputs;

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

/* ------------------------------------------------------------------------------------------------------ */
/* Small vector / quaternion helpers (Hamilton product, w first).                                           */

static void quat_mul(const double a[4], const double b[4], double r[4]) {
    double w = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3];
    double x = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2];
    double y = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1];
    double z = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0];
    r[0] = w; r[1] = x; r[2] = y; r[3] = z;
}

static void quat_conj(const double q[4], double r[4]) {
    r[0] = q[0]; r[1] = -q[1]; r[2] = -q[2]; r[3] = -q[3];
}

static int quat_normalize(double q[4]) {
    double n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    if (!(n > 1e-12) || !isfinite(n)) return 0;
    q[0] /= n; q[1] /= n; q[2] /= n; q[3] /= n;
    return 1;
}

/* v_ned = R(q) v_frd */
static void rotate(const double q[4], const double v[3], double r[3]) {
    double w = q[0], x = q[1], y = q[2], z = q[3];
    r[0] = (1 - 2 * (y * y + z * z)) * v[0] + 2 * (x * y - w * z) * v[1] + 2 * (x * z + w * y) * v[2];
    r[1] = 2 * (x * y + w * z) * v[0] + (1 - 2 * (x * x + z * z)) * v[1] + 2 * (y * z - w * x) * v[2];
    r[2] = 2 * (x * z - w * y) * v[0] + 2 * (y * z + w * x) * v[1] + (1 - 2 * (x * x + y * y)) * v[2];
}

/* v_frd = R(q)^T v_ned */
static void rotate_inv(const double q[4], const double v[3], double r[3]) {
    double w = q[0], x = q[1], y = q[2], z = q[3];
    r[0] = (1 - 2 * (y * y + z * z)) * v[0] + 2 * (x * y + w * z) * v[1] + 2 * (x * z - w * y) * v[2];
    r[1] = 2 * (x * y - w * z) * v[0] + (1 - 2 * (x * x + z * z)) * v[1] + 2 * (y * z + w * x) * v[2];
    r[2] = 2 * (x * z + w * y) * v[0] + 2 * (y * z - w * x) * v[1] + (1 - 2 * (x * x + y * y)) * v[2];
}

static double clampd(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }

static double wrap_pi(double a) {
    if (a > -PI_D && a <= PI_D) return a;
    a = fmod(a + PI_D, 2.0 * PI_D);
    if (a <= 0.0) a += 2.0 * PI_D;
    return a - PI_D;
}

/* ZYX Euler angles (roll, pitch, yaw) of a unit quaternion; pitch clamped at +-90 deg */
static void quat_to_euler(const double q[4], double e[3]) {
    e[0] = atan2(2.0 * (q[0] * q[1] + q[2] * q[3]), 1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2]));
    e[1] = asin(clampd(2.0 * (q[0] * q[2] - q[1] * q[3]), -1.0, 1.0));
    e[2] = atan2(2.0 * (q[0] * q[3] + q[1] * q[2]), 1.0 - 2.0 * (q[2] * q[2] + q[3] * q[3]));
}

/* ------------------------------------------------------------------------------------------------------ */
/* Filters (PX4 LowPassFilter2p direct form II, AlphaFilter).                                               */

static double biquad_apply(const double c[5], double *d1, double *d2, double x) {
    double d0 = x - *d1 * c[3] - *d2 * c[4];
    double y = d0 * c[0] + *d1 * c[1] + *d2 * c[2];
    *d2 = *d1;
    *d1 = d0;
    return y;
}

static void biquad_reset(const double c[5], double *d1, double *d2, double x) {
    double den = 1.0 + c[3] + c[4];
    double v = fabs(den) > FLT_EPS ? x / den : x;
    *d1 = v;
    *d2 = v;
}

/* ------------------------------------------------------------------------------------------------------ */
/* Attitude controller: PX4 AttitudeControl::update (facts section 6, steps 1-5).                            */

static void attitude_control(const double q[4], const double q_sp_in[4], double yaw_rate_ff, const Gains *g,
                             double rates_sp[3]) {
    double qd[4] = {q_sp_in[0], q_sp_in[1], q_sp_in[2], q_sp_in[3]};
    /* e_z = R(q)[:,2], e_z_d = R(qd)[:,2]: current and desired thrust axes in NED */
    double ez[3] = {2 * (q[1] * q[3] + q[0] * q[2]), 2 * (q[2] * q[3] - q[0] * q[1]),
                    1 - 2 * (q[1] * q[1] + q[2] * q[2])};
    double ezd[3] = {2 * (qd[1] * qd[3] + qd[0] * qd[2]), 2 * (qd[2] * qd[3] - qd[0] * qd[1]),
                     1 - 2 * (qd[1] * qd[1] + qd[2] * qd[2])};
    /* shortest-arc rotation e_z -> e_z_d (matrix::Quaternion(src, dst)) */
    double cr[3] = {ez[1] * ezd[2] - ez[2] * ezd[1], ez[2] * ezd[0] - ez[0] * ezd[2], ez[0] * ezd[1] - ez[1] * ezd[0]};
    double dt = ez[0] * ezd[0] + ez[1] * ezd[1] + ez[2] * ezd[2];
    double qred[4];
    double crn = sqrt(cr[0] * cr[0] + cr[1] * cr[1] + cr[2] * cr[2]);
    if (crn < 1e-5 && dt < 0) {
        /* antiparallel thrust axes: any perpendicular axis (same choice as matrix::Quaternion) */
        double a0 = fabs(ez[0]), a1 = fabs(ez[1]), a2 = fabs(ez[2]);
        if (a0 < a1) {
            if (a0 < a2) { cr[0] = 0; cr[1] = ez[2]; cr[2] = -ez[1]; }
            else { cr[0] = ez[1]; cr[1] = -ez[0]; cr[2] = 0; }
        } else {
            if (a1 < a2) { cr[0] = -ez[2]; cr[1] = 0; cr[2] = ez[0]; }
            else { cr[0] = ez[1]; cr[1] = -ez[0]; cr[2] = 0; }
        }
        qred[0] = 0;
    } else {
        qred[0] = dt + 1.0; /* sqrt(|src|^2 |dst|^2) = 1 for unit axes */
    }
    qred[1] = cr[0]; qred[2] = cr[1]; qred[3] = cr[2];
    quat_normalize(qred);
    if (fabs(qred[1]) > 1.0 - 1e-5 || fabs(qred[2]) > 1.0 - 1e-5) {
        qred[0] = qd[0]; qred[1] = qd[1]; qred[2] = qd[2]; qred[3] = qd[3];
    } else {
        double t[4];
        quat_mul(qred, q, t); /* rotation current->desired thrust axis, applied in the world frame */
        qred[0] = t[0]; qred[1] = t[1]; qred[2] = t[2]; qred[3] = t[3];
    }
    /* mix reduced and full attitude with the yaw weight */
    double qred_inv[4], qmix[4];
    quat_conj(qred, qred_inv);
    quat_mul(qred_inv, qd, qmix);
    if (qmix[0] < 0) { qmix[0] = -qmix[0]; qmix[1] = -qmix[1]; qmix[2] = -qmix[2]; qmix[3] = -qmix[3]; }
    qmix[0] = clampd(qmix[0], -1.0, 1.0);
    qmix[3] = clampd(qmix[3], -1.0, 1.0);
    double qyaw[4] = {cos(g->yaw_weight * acos(qmix[0])), 0, 0, sin(g->yaw_weight * asin(qmix[3]))};
    quat_mul(qred, qyaw, qd);
    /* error quaternion qe = q^-1 qd, e = 2 * canonical(qe).xyz */
    double qinv[4], qe[4];
    quat_conj(q, qinv);
    quat_mul(qinv, qd, qe);
    double sgn = qe[0] < 0 ? -2.0 : 2.0;
    for (int i = 0; i < 3; i++) rates_sp[i] = sgn * qe[i + 1] * g->att_p[i];
    if (isfinite(yaw_rate_ff)) {
        /* world z axis in body frame = third row of R(q) */
        double zb[3] = {2 * (q[1] * q[3] - q[0] * q[2]), 2 * (q[2] * q[3] + q[0] * q[1]),
                        1 - 2 * (q[1] * q[1] + q[2] * q[2])};
        for (int i = 0; i < 3; i++) rates_sp[i] += zb[i] * yaw_rate_ff;
    }
    for (int i = 0; i < 3; i++) rates_sp[i] = clampd(rates_sp[i], -g->rate_max[i], g->rate_max[i]);
}

/* ------------------------------------------------------------------------------------------------------ */
/* Control allocation: normalized PX4 X-quad mix (facts section 6, "Derived"), sequential desaturation.      */

/* columns: roll, pitch, yaw, thrust_z (thrust_z setpoint is -T, as PX4's vehicle_thrust_setpoint) */
static const double MIX[4][4] = {
    {-SQRT1_2, +SQRT1_2, +1.0, -1.0}, /* 0 front-right, CCW */
    {+SQRT1_2, -SQRT1_2, +1.0, -1.0}, /* 1 rear-left,   CCW */
    {+SQRT1_2, +SQRT1_2, -1.0, -1.0}, /* 2 front-left,  CW  */
    {-SQRT1_2, -SQRT1_2, -1.0, -1.0}, /* 3 rear-right,  CW  */
};

static double desaturation_gain(const double vec[4], const double u[4], double umax) {
    double k_min = 0, k_max = 0;
    for (int i = 0; i < 4; i++) {
        if (fabs(vec[i]) < FLT_EPS) continue;
        if (u[i] < 0.0) {
            double k = (0.0 - u[i]) / vec[i];
            if (k < k_min) k_min = k;
            if (k > k_max) k_max = k;
        }
        if (u[i] > umax) {
            double k = (umax - u[i]) / vec[i];
            if (k < k_min) k_min = k;
            if (k > k_max) k_max = k;
        }
    }
    return k_min + k_max;
}

static void desaturate(double u[4], const double vec[4], int increase_only, double umax) {
    double gain = desaturation_gain(vec, u, umax);
    if (increase_only && gain < 0) return;
    for (int i = 0; i < 4; i++) u[i] += gain * vec[i];
    gain = 0.5 * desaturation_gain(vec, u, umax);
    if (increase_only && gain < 0) return;
    for (int i = 0; i < 4; i++) u[i] += gain * vec[i];
}

/* c = (roll, pitch, yaw, thrust_z); returns clipped u and the saturation flags for the rate integrator */
static void allocate(const double c[4], double u[4], State *s) {
    double col[4][4];
    for (int i = 0; i < 4; i++)
        for (int k = 0; k < 4; k++) col[k][i] = MIX[i][k];
    /* mixAirmodeDisabled: roll, pitch, thrust first; never raise thrust to unsaturate */
    for (int i = 0; i < 4; i++) u[i] = MIX[i][0] * c[0] + MIX[i][1] * c[1] + MIX[i][3] * c[3];
    desaturate(u, col[3], 1, 1.0);
    desaturate(u, col[0], 0, 1.0);
    desaturate(u, col[1], 0, 1.0);
    /* mixYaw: yaw gives way first, 15 % allowance above max, then thrust is reduced again */
    for (int i = 0; i < 4; i++) u[i] += MIX[i][2] * c[2];
    desaturate(u, col[2], 0, 1.0 + MINIMUM_YAW_MARGIN);
    desaturate(u, col[3], 1, 1.0);
    for (int i = 0; i < 4; i++) u[i] = clampd(u[i], 0.0, 1.0);
    /* allocated control = projection of u on the orthogonal mix columns; unallocated -> saturation flags */
    double un[3], nsq = 0;
    static const double col_norm_sq[3] = {2.0, 2.0, 4.0};
    for (int k = 0; k < 3; k++) {
        double a = 0;
        for (int i = 0; i < 4; i++) a += MIX[i][k] * u[i];
        s->torque_alloc[k] = a / col_norm_sq[k];
        un[k] = c[k] - s->torque_alloc[k];
        nsq += un[k] * un[k];
    }
    int achieved = nsq < 1e-6;
    for (int k = 0; k < 3; k++) {
        s->sat_pos[k] = (!achieved && un[k] > FLT_EPS) ? 1.0 : 0.0;
        s->sat_neg[k] = (!achieved && un[k] < -FLT_EPS) ? 1.0 : 0.0;
    }
}

/* ------------------------------------------------------------------------------------------------------ */
/* CFO-MCC attitude controller (seed 003 section 3.3): one HOD + CFO + MCC channel per ZYX Euler angle.      */

/* Euler-angle rates from body rates (ZYX kinematics), pitch kept off +-90 deg */
static void euler_rates_of(const double e[3], const double w[3], double de[3]) {
    double sr = sin(e[0]), cr = cos(e[0]), cp = cos(e[1]);
    if (fabs(cp) < CFO_COS_PITCH_MIN) cp = CFO_COS_PITCH_MIN;
    double a = w[1] * sr + w[2] * cr;
    de[0] = w[0] + a * sin(e[1]) / cp;
    de[1] = w[1] * cr - w[2] * sr;
    de[2] = a / cp;
}

/* body rates from Euler-angle rates (inverse kinematics, regular everywhere) */
static void body_rates_of(const double e[3], const double de[3], double w[3]) {
    double sr = sin(e[0]), cr = cos(e[0]), sp = sin(e[1]), cp = cos(e[1]);
    w[0] = de[0] - de[2] * sp;
    w[1] = de[1] * cr + de[2] * sr * cp;
    w[2] = -de[1] * sr + de[2] * cr * cp;
}

/* HOD, seed 003 eq (3.3-1), one forward-Euler step of h toward the held setpoint.
 * wrap: the channel lives on the circle, so e_h is wrapped and v1 re-based into (-pi, pi]. */
static void hod_step(double v[3], double setpoint, double a_h, double h, int wrap) {
    double eh = setpoint - v[0];
    if (wrap) eh = wrap_pi(eh);
    double l1 = 3.0 * a_h, l2 = 3.0 * a_h * a_h, l3 = a_h * a_h * a_h;
    double d1 = v[1] + l1 * eh, d2 = v[2] + l2 * eh, d3 = l3 * eh;
    v[0] += h * d1; v[1] += h * d2; v[2] += h * d3;
    if (wrap) v[0] = wrap_pi(v[0]);
}

/* CFO, seed 003 eq (3.3-2), one forward-Euler step of h with the measured angle y and b*u. */
static void cfo_step(double z[3], double y, double bu, double a_e, double h, int wrap) {
    double ec = y - z[0];
    if (wrap) ec = wrap_pi(ec);
    double le1 = 9.0 * a_e, le2 = 12.0 * a_e * a_e, le3 = 4.0 * a_e * a_e * a_e;
    double d1 = z[1] + le1 * ec, d2 = z[2] + le2 * ec + bu, d3 = le3 * ec;
    z[0] += h * d1; z[1] += h * d2; z[2] += h * d3;
    if (wrap) z[0] = wrap_pi(z[0]);
}

/* Bumpless start: HOD at rest on the setpoint, CFO on the measured angles and Euler rates, and
 * f^ = -b u_last, the lumped term that the last allocated torque was holding in equilibrium (0 on the ground,
 * where contact forces, not a disturbance, balance it). */
static void cfo_init(State *s, const CfoGains *cg, const double e_d[3], const double e[3], const double de[3],
                     int landed) {
    for (int i = 0; i < 3; i++) {
        double u_last = s->law_last != LAW_NONE ? s->torque_alloc[i] * cg->torque_per_unit[i] : 0.0;
        s->hod_v[i][0] = e_d[i]; s->hod_v[i][1] = 0.0; s->hod_v[i][2] = 0.0;
        s->cfo_z[i][0] = e[i]; s->cfo_z[i][1] = de[i];
        s->cfo_z[i][2] = landed ? 0.0 : -u_last / cg->inertia_kg_m2[i];
        s->cfo_u_applied[i] = u_last;
    }
    s->cfo_valid = 1.0;
}

/* Forget everything (reset, disarm): the next CFO-MCC update starts from scratch. */
static void cfo_clear(State *s) {
    for (int i = 0; i < 3; i++) {
        for (int k = 0; k < 3; k++) { s->hod_v[i][k] = 0; s->cfo_z[i][k] = 0; }
        s->cfo_u[i] = 0; s->cfo_u_applied[i] = 0; s->torque_alloc[i] = 0;
    }
    s->cfo_valid = 0;
    s->law_last = LAW_NONE;
}

static int cfo_state_finite(const State *s) {
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 3; k++)
            if (!isfinite(s->hod_v[i][k]) || !isfinite(s->cfo_z[i][k]) || !isfinite(s->cfo_u_applied[i])) return 0;
    return 1;
}

/* One CFO-MCC update over dt seconds: normalized torques for the mixer and the desired body rates. */
static void cfo_mcc_control(State *s, const CfoGains *cg, const double qsp[4], double yaw_rate_ff,
                            const double gyro[3], double dt, int landed, double torque[3], double rates_sp[3]) {
    static const int wrap[3] = {1, 0, 1}; /* roll and yaw are angles on the circle, pitch is in [-pi/2, pi/2] */
    double e[3], e_d[3], de[3];
    quat_to_euler(s->q, e);
    quat_to_euler(qsp, e_d);
    euler_rates_of(e, gyro, de);
    if (!(s->cfo_valid > 0.5) || landed) {
        cfo_init(s, cg, e_d, e, de, landed); /* frozen on the ground like PX4's rate integrator */
    } else {
        for (int i = 0; i < 3; i++) {
            double a_e = fmin(cg->alpha_e[i], CFO_ALPHA_E_DT_MAX / dt);
            /* fastest closed-observer pole: CFO -(4 + 2 sqrt 3) a_e ~ -7.46 a_e, HOD triple pole -a_h */
            double fastest = fmax(7.5 * a_e, 3.0 * cg->alpha_h[i]);
            int n = (int)ceil(dt * fastest / CFO_EULER_STEP_MAX);
            n = n < 1 ? 1 : (n > CFO_SUBSTEPS_MAX ? CFO_SUBSTEPS_MAX : n);
            double h = dt / n;
            /* applied torque: the rotors follow the allocated torque with the motor lag (exact for a held u) */
            double decay = cg->actuator_tau_s > 0.0 ? exp(-h / cg->actuator_tau_s) : 0.0;
            for (int k = 0; k < n; k++) {
                double *ua = &s->cfo_u_applied[i];
                *ua = s->cfo_u[i] + (*ua - s->cfo_u[i]) * decay;
                hod_step(s->hod_v[i], e_d[i], cg->alpha_h[i], h, wrap[i]);
                cfo_step(s->cfo_z[i], e[i], *ua / cg->inertia_kg_m2[i], a_e, h, wrap[i]);
            }
        }
        if (!cfo_state_finite(s)) { s->fault_count += 1; cfo_init(s, cg, e_d, e, de, landed); }
    }
    double rate_d[3], angle_d[3];
    for (int i = 0; i < 3; i++) {
        const double *v = s->hod_v[i], *z = s->cfo_z[i];
        double am = cg->alpha_m[i], kp = am * am, kd = 2.0 * am;
        rate_d[i] = v[1];
        /* PX4 AttitudeControl adds the world yaw-rate feed-forward to the yaw demand; same semantics here */
        if (i == 2 && isfinite(yaw_rate_ff)) rate_d[i] += yaw_rate_ff;
        angle_d[i] = v[0];
        double ep = e_d[i] - z[0];
        if (wrap[i]) ep = wrap_pi(ep);
        /* MCC, seed 003 eq (3.3-3): u = (kp (phi_d - phi^) + kd (phi_d^' - p^) + phi_d^'' - f^) / b */
        double u = (kp * ep + kd * (rate_d[i] - z[1]) + v[2] - z[2]) * cg->inertia_kg_m2[i];
        double c = u / cg->torque_per_unit[i];
        if (!isfinite(c)) { c = 0.0; s->fault_count += 1; s->cfo_valid = 0.0; }
        torque[i] = c;
    }
    body_rates_of(angle_d, rate_d, rates_sp);
}

/* ------------------------------------------------------------------------------------------------------ */
/* Inner loop: one PX4 attitude + rate (or CFO-MCC) + allocation update (dt_inner seconds).                 */

static void inner_loop(State *s, const Gains *g, const CfoGains *cg, const Inputs *in, double dt_inner) {
    double gyro[3], accel[3];
    for (int i = 0; i < 3; i++) {
        gyro[i] = biquad_apply(g->gyro_lpf, &s->gyro_d1[i], &s->gyro_d2[i], s->w[i]);
        double raw = (s->w[i] - s->gyro_prev[i]) / dt_inner; /* derivative of the unfiltered gyro */
        s->gyro_prev[i] = s->w[i];
        accel[i] = biquad_apply(g->dgyro_lpf, &s->dgyro_d1[i], &s->dgyro_d2[i], raw);
    }
    if (!in->armed) {
        for (int i = 0; i < 3; i++) {
            s->rate_int[i] = 0; s->rates_sp_out[i] = 0; s->torque_sp[i] = 0; s->sat_pos[i] = 0; s->sat_neg[i] = 0;
        }
        cfo_clear(s);
        s->yaw_tq_filt = 0;
        s->thrust_sp = 0;
        for (int i = 0; i < 4; i++) s->motor_cmd[i] = 0;
        return;
    }
    double thrust = in->thrust;
    if (!isfinite(thrust)) { thrust = 0; s->fault_count += 1; }
    thrust = clampd(thrust, 0.0, 1.0);
    double rsp[3], torque[4];
    int landed = s->contact > 0.5;
    int use_cfo = 0;
    if (in->kind == KIND_BODY_RATES) {
        for (int i = 0; i < 3; i++) {
            rsp[i] = in->rates_sp[i];
            if (!isfinite(rsp[i])) { rsp[i] = 0; s->fault_count += 1; }
        }
    } else {
        double qsp[4] = {in->q_sp[0], in->q_sp[1], in->q_sp[2], in->q_sp[3]};
        int ok = isfinite(qsp[0]) && isfinite(qsp[1]) && isfinite(qsp[2]) && isfinite(qsp[3]) && quat_normalize(qsp);
        if (!ok) { /* hold the current attitude rather than fly an invalid setpoint */
            for (int i = 0; i < 4; i++) qsp[i] = s->q[i];
            s->fault_count += 1;
        }
        use_cfo = cg->inner_loop == LOOP_CFO_MCC;
        if (use_cfo) cfo_mcc_control(s, cg, qsp, in->yaw_rate_ff, gyro, dt_inner, landed, torque, rsp);
        else attitude_control(s->q, qsp, in->yaw_rate_ff, g, rsp);
    }
    if (use_cfo) {
        for (int i = 0; i < 3; i++) s->rates_sp_out[i] = rsp[i];
        s->yaw_tq_filt = torque[2]; /* keeps the PX4 yaw filter where a switch back expects it */
        s->law_last = LAW_CFO_MCC;
    } else {
        if (s->law_last == LAW_CFO_MCC) { /* bumpless CFO-MCC -> PX4: the integrator takes over the torque */
            for (int i = 0; i < 3; i++) s->rate_int[i] = clampd(s->torque_alloc[i], -g->int_lim[i], g->int_lim[i]);
        }
        s->cfo_valid = 0;
        /* rate controller (PX4 RateControl::update) */
        for (int i = 0; i < 3; i++) {
            double e = rsp[i] - gyro[i];
            torque[i] = g->rate_p[i] * e + s->rate_int[i] - g->rate_d[i] * accel[i] + g->rate_ff[i] * rsp[i];
            if (!landed) {
                if (s->sat_pos[i] > 0.5 && e > 0) e = 0;
                if (s->sat_neg[i] > 0.5 && e < 0) e = 0;
                double f = e / I_FACTOR_RATE_RAD_S;
                f = 1.0 - f * f;
                if (f < 0) f = 0;
                double ri = s->rate_int[i] + f * g->rate_i[i] * e * dt_inner;
                if (isfinite(ri)) s->rate_int[i] = clampd(ri, -g->int_lim[i], g->int_lim[i]);
            }
            if (!isfinite(torque[i])) torque[i] = 0;
            s->rates_sp_out[i] = rsp[i];
        }
        s->yaw_tq_filt += g->yaw_tq_alpha * (torque[2] - s->yaw_tq_filt);
        torque[2] = s->yaw_tq_filt;
        s->law_last = LAW_PX4_RATE;
    }
    torque[3] = -thrust;
    for (int i = 0; i < 3; i++) s->torque_sp[i] = torque[i];
    s->thrust_sp = thrust;
    allocate(torque, s->motor_cmd, s);
    /* the torque the CFO integrates over the next interval: what the mixer achieved, in N m */
    for (int i = 0; i < 3; i++) s->cfo_u[i] = s->torque_alloc[i] * cg->torque_per_unit[i];
}

/* ------------------------------------------------------------------------------------------------------ */
/* Rigid-body derivative for RK4. x = (p[3], v[3], q[4], w[3]).                                             */

typedef struct {
    double f_rotor_frd[3];   /* rotor thrust in body frame */
    double m_rotor_frd[3];   /* rotor moments + disturbance torque */
    double h_rotor;          /* J_r * Omega_r: rotor angular momentum along body z */
} StepForces;

static void derivative(const double x[13], const PlantParams *p, const Inputs *in, const StepForces *f,
                       double dx[13]) {
    const double *v = x + 3, *q = x + 6, *w = x + 10;
    double vair_ned[3] = {v[0] - in->wind_ned[0], v[1] - in->wind_ned[1], v[2] - in->wind_ned[2]};
    double vair_frd[3], fb[3], fn[3];
    rotate_inv(q, vair_ned, vair_frd);
    for (int i = 0; i < 3; i++) fb[i] = f->f_rotor_frd[i] - p->drag_linear[i] * vair_frd[i];
    rotate(q, fb, fn);
    double inv_m = 1.0 / p->mass_kg;
    dx[0] = v[0]; dx[1] = v[1]; dx[2] = v[2];
    dx[3] = (fn[0] + in->force_dist_ned[0]) * inv_m;
    dx[4] = (fn[1] + in->force_dist_ned[1]) * inv_m;
    dx[5] = (fn[2] + in->force_dist_ned[2]) * inv_m + p->gravity;
    /* q_dot = 1/2 q (x) (0, w) */
    dx[6] = 0.5 * (-q[1] * w[0] - q[2] * w[1] - q[3] * w[2]);
    dx[7] = 0.5 * (q[0] * w[0] + q[2] * w[2] - q[3] * w[1]);
    dx[8] = 0.5 * (q[0] * w[1] - q[1] * w[2] + q[3] * w[0]);
    dx[9] = 0.5 * (q[0] * w[2] + q[1] * w[1] - q[2] * w[0]);
    const double *I = p->inertia_kg_m2;
    double Iw[3] = {I[0] * w[0], I[1] * w[1], I[2] * w[2]};
    /* w x (I w) and the rotor gyroscopic torque -w x (0, 0, h) = (-w_y h, w_x h, 0) */
    double wxIw[3] = {w[1] * Iw[2] - w[2] * Iw[1], w[2] * Iw[0] - w[0] * Iw[2], w[0] * Iw[1] - w[1] * Iw[0]};
    double gyro[3] = {-w[1] * f->h_rotor, w[0] * f->h_rotor, 0.0};
    for (int i = 0; i < 3; i++)
        dx[10 + i] = (f->m_rotor_frd[i] - p->drag_rotational[i] * w[i] + gyro[i] - wxIw[i]) / I[i];
}

/* Cheeseman-Bennett in-ground-effect thrust ratio at rotor-plane height h above the ground. */
static double ground_effect_gain(const PlantParams *p, double h) {
    if (!(p->ground_effect_coeff > 0.0) || !(p->rotor_radius_m > 0.0)) return 1.0;
    double gmax = p->ground_effect_max_gain > 1.0 ? p->ground_effect_max_gain : 1.0;
    if (!(h > 0.0)) return gmax;
    double r = p->rotor_radius_m / (4.0 * h);
    double den = 1.0 - p->ground_effect_coeff * r * r;
    if (den <= 1.0 / gmax) return gmax;
    return 1.0 / den;
}

static void physics_step(State *s, const PlantParams *p, const Inputs *in, double dt, double motor_decay,
                         double ground_decay) {
    /* (b) rotor dynamics, exact for a zero-order-held setpoint */
    StepForces f = {{0, 0, 0}, {0, 0, 0}, 0};
    double h_ige = p->rotor_plane_height_m - s->pos[2];
    double gain = ground_effect_gain(p, h_ige);
    double thrust_sum = 0, omega_r = 0;
    for (int i = 0; i < 4; i++) {
        double alpha = clampd(in->motor_effectiveness[i], 0.0, 1.0);
        if (!isfinite(in->motor_effectiveness[i])) alpha = 1.0;
        double w_sp = p->max_rotor_speed * sqrt(alpha * clampd(s->motor_cmd[i], 0.0, 1.0));
        s->rotor[i] = w_sp + (s->rotor[i] - w_sp) * motor_decay;
        double w2 = s->rotor[i] * s->rotor[i];
        double t = p->thrust_coeff * w2 * gain;
        thrust_sum += t;
        /* r x (0, 0, -T) = (-y T, x T, 0); drag torque along body z with the spin sign */
        f.m_rotor_frd[0] += -p->rotor_y_m[i] * t;
        f.m_rotor_frd[1] += p->rotor_x_m[i] * t;
        f.m_rotor_frd[2] += p->spin[i] * p->torque_coeff * w2;
        omega_r += -p->spin[i] * s->rotor[i]; /* CCW (spin +) rotor momentum points up = -z FRD */
    }
    f.f_rotor_frd[2] = -thrust_sum;
    for (int i = 0; i < 3; i++) f.m_rotor_frd[i] += in->torque_dist_frd[i];
    f.h_rotor = p->rotor_inertia * omega_r;

    /* (c) RK4 */
    double x[13], k1[13], k2[13], k3[13], k4[13], xt[13];
    for (int i = 0; i < 3; i++) { x[i] = s->pos[i]; x[3 + i] = s->vel[i]; x[10 + i] = s->w[i]; }
    for (int i = 0; i < 4; i++) x[6 + i] = s->q[i];
    derivative(x, p, in, &f, k1);
    for (int i = 0; i < 13; i++) xt[i] = x[i] + 0.5 * dt * k1[i];
    derivative(xt, p, in, &f, k2);
    for (int i = 0; i < 13; i++) xt[i] = x[i] + 0.5 * dt * k2[i];
    derivative(xt, p, in, &f, k3);
    for (int i = 0; i < 13; i++) xt[i] = x[i] + dt * k3[i];
    derivative(xt, p, in, &f, k4);
    double v_old[3] = {s->vel[0], s->vel[1], s->vel[2]};
    for (int i = 0; i < 13; i++) x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    if (!quat_normalize(x + 6)) { x[6] = 1; x[7] = 0; x[8] = 0; x[9] = 0; s->fault_count += 1; }
    for (int i = 0; i < 3; i++) { s->pos[i] = x[i]; s->vel[i] = x[3 + i]; s->w[i] = x[10 + i]; }
    for (int i = 0; i < 4; i++) s->q[i] = x[6 + i];

    /* (d) ground plane z_ned = 0: the skids rest on it */
    if (s->pos[2] >= 0.0) {
        s->pos[2] = 0.0;
        if (s->vel[2] > 0.0) s->vel[2] = 0.0;
        s->vel[0] *= ground_decay;
        s->vel[1] *= ground_decay;
        double *q = s->q;
        double yaw = atan2(2.0 * (q[0] * q[3] + q[1] * q[2]), 1.0 - 2.0 * (q[2] * q[2] + q[3] * q[3]));
        q[0] = cos(0.5 * yaw); q[1] = 0.0; q[2] = 0.0; q[3] = sin(0.5 * yaw);
        s->w[0] = 0.0; s->w[1] = 0.0; s->w[2] *= ground_decay;
        s->contact = 1.0;
    } else {
        s->contact = 0.0;
    }
    /* IMU specific force = (dv/dt - g e_z) in the body frame */
    double fn[3] = {(s->vel[0] - v_old[0]) / dt, (s->vel[1] - v_old[1]) / dt, (s->vel[2] - v_old[2]) / dt - p->gravity};
    rotate_inv(s->q, fn, s->specific_force);
}

/* ------------------------------------------------------------------------------------------------------ */
/* Exported API.                                                                                            */

int64_t kernel_abi(int64_t sizes[6]) {
    sizes[0] = KERNEL_ABI_VERSION;
    sizes[1] = (int64_t)sizeof(PlantParams);
    sizes[2] = (int64_t)sizeof(Gains);
    sizes[3] = (int64_t)sizeof(Inputs);
    sizes[4] = (int64_t)sizeof(State);
    sizes[5] = (int64_t)sizeof(CfoGains);
    return KERNEL_ABI_VERSION;
}

/* Reset the inner-loop memory to the current body rates (filters settled, integrators zero, CFO-MCC
 * observers re-initialised at their next update). */
void kernel_reset_controller(State *s, const Gains *g) {
    for (int i = 0; i < 3; i++) {
        s->rate_int[i] = 0;
        biquad_reset(g->gyro_lpf, &s->gyro_d1[i], &s->gyro_d2[i], s->w[i]);
        biquad_reset(g->dgyro_lpf, &s->dgyro_d1[i], &s->dgyro_d2[i], 0.0);
        s->gyro_prev[i] = s->w[i];
        s->sat_pos[i] = 0; s->sat_neg[i] = 0;
        s->rates_sp_out[i] = 0; s->torque_sp[i] = 0;
    }
    cfo_clear(s);
    s->yaw_tq_filt = 0;
    s->thrust_sp = 0;
    s->inner_phase = 0;
}

/* Advance n steps of dt; the inner loop runs on steps where inner_phase == 0 (every `divider` steps). */
int64_t kernel_advance(State *s, const PlantParams *p, const Gains *g, const CfoGains *cg, const Inputs *in,
                       double dt, int64_t divider, int64_t n) {
    if (!(dt > 0.0) || divider < 1 || n < 0) return -1;
    double motor_decay = p->motor_time_constant_s > 0.0 ? exp(-dt / p->motor_time_constant_s) : 0.0;
    double ground_decay = p->ground_damping_time_s > 0.0 ? exp(-dt / p->ground_damping_time_s) : 0.0;
    double dt_inner = dt * (double)divider;
    for (int64_t k = 0; k < n; k++) {
        if (s->inner_phase == 0) inner_loop(s, g, cg, in, dt_inner);
        s->inner_phase = (s->inner_phase + 1) % divider;
        physics_step(s, p, in, dt, motor_decay, ground_decay);
        s->step_count += 1;
    }
    return n;
}
