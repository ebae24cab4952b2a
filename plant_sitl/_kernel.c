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
 * Deterministic, no allocation, no global state. All structs are mirrored by ctypes.Structure classes in
 * kernel.py; kernel_abi() reports their sizes so a mismatch is detected at load time.
 */
#include <math.h>
#include <stdint.h>

#define KERNEL_ABI_VERSION 1
#define SQRT1_2 0.70710678118654752440
#define MINIMUM_YAW_MARGIN 0.15 /* PX4 ControlAllocationSequentialDesaturation.hpp */
#define I_FACTOR_RATE_RAD_S 6.98131700797731814 /* radians(400): PX4 RateControl::updateIntegral */
#define FLT_EPS 1.1920929e-07                   /* PX4 compares in float; keep its thresholds */

enum { KIND_ATTITUDE = 0, KIND_BODY_RATES = 1 };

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
        un[k] = c[k] - a / col_norm_sq[k];
        nsq += un[k] * un[k];
    }
    int achieved = nsq < 1e-6;
    for (int k = 0; k < 3; k++) {
        s->sat_pos[k] = (!achieved && un[k] > FLT_EPS) ? 1.0 : 0.0;
        s->sat_neg[k] = (!achieved && un[k] < -FLT_EPS) ? 1.0 : 0.0;
    }
}

/* ------------------------------------------------------------------------------------------------------ */
/* Inner loop: one PX4 attitude + rate + allocation update (dt_inner seconds).                              */

static void inner_loop(State *s, const Gains *g, const Inputs *in, double dt_inner) {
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
        s->yaw_tq_filt = 0;
        s->thrust_sp = 0;
        for (int i = 0; i < 4; i++) s->motor_cmd[i] = 0;
        return;
    }
    double thrust = in->thrust;
    if (!isfinite(thrust)) { thrust = 0; s->fault_count += 1; }
    thrust = clampd(thrust, 0.0, 1.0);
    double rsp[3];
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
        attitude_control(s->q, qsp, in->yaw_rate_ff, g, rsp);
    }
    /* rate controller (PX4 RateControl::update) */
    double torque[4];
    int landed = s->contact > 0.5;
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
    torque[3] = -thrust;
    for (int i = 0; i < 3; i++) s->torque_sp[i] = torque[i];
    s->thrust_sp = thrust;
    allocate(torque, s->motor_cmd, s);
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

int64_t kernel_abi(int64_t sizes[5]) {
    sizes[0] = KERNEL_ABI_VERSION;
    sizes[1] = (int64_t)sizeof(PlantParams);
    sizes[2] = (int64_t)sizeof(Gains);
    sizes[3] = (int64_t)sizeof(Inputs);
    sizes[4] = (int64_t)sizeof(State);
    return KERNEL_ABI_VERSION;
}

/* Reset the inner-loop memory to the current body rates (filters settled, integrators zero). */
void kernel_reset_controller(State *s, const Gains *g) {
    for (int i = 0; i < 3; i++) {
        s->rate_int[i] = 0;
        biquad_reset(g->gyro_lpf, &s->gyro_d1[i], &s->gyro_d2[i], s->w[i]);
        biquad_reset(g->dgyro_lpf, &s->dgyro_d1[i], &s->dgyro_d2[i], 0.0);
        s->gyro_prev[i] = s->w[i];
        s->sat_pos[i] = 0; s->sat_neg[i] = 0;
        s->rates_sp_out[i] = 0; s->torque_sp[i] = 0;
    }
    s->yaw_tq_filt = 0;
    s->thrust_sp = 0;
    s->inner_phase = 0;
}

/* Advance n steps of dt; the inner loop runs on steps where inner_phase == 0 (every `divider` steps). */
int64_t kernel_advance(State *s, const PlantParams *p, const Gains *g, const Inputs *in, double dt,
                       int64_t divider, int64_t n) {
    if (!(dt > 0.0) || divider < 1 || n < 0) return -1;
    double motor_decay = p->motor_time_constant_s > 0.0 ? exp(-dt / p->motor_time_constant_s) : 0.0;
    double ground_decay = p->ground_damping_time_s > 0.0 ? exp(-dt / p->ground_damping_time_s) : 0.0;
    double dt_inner = dt * (double)divider;
    for (int64_t k = 0; k < n; k++) {
        if (s->inner_phase == 0) inner_loop(s, g, in, dt_inner);
        s->inner_phase = (s->inner_phase + 1) % divider;
        physics_step(s, p, in, dt, motor_decay, ground_decay);
        s->step_count += 1;
    }
    return n;
}
