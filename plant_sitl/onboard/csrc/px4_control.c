/*
 * px4_control.c -- the PX4 cascade of the onboard inner loop:
 *
 *   attitude P (PX4 AttitudeControl.cpp, reduced/full attitude with yaw weight)
 *     -> body-rate setpoint (+ yaw-rate feed-forward), clamped to MC_*RATE_MAX
 *     -> rate PID, ideal form K*(P, I, D) + FF (PX4 rate_control.cpp), i_factor, anti-windup from the
 *        allocator's unallocated torque, integrator frozen while landed, reset while disarmed,
 *        yaw-torque low-pass (MC_YAW_TQ_CUTOFF).
 */
#include "kernel_math.h"

/* ------------------------------------------------------------------------------------------------------ */
/* Attitude controller: PX4 AttitudeControl::update (facts section 6, steps 1-5).                            */

void attitude_control(const double q[4], const double q_sp_in[4], double yaw_rate_ff, const Gains *g,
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
/* Rate controller: PX4 RateControl::update, then the yaw-torque AlphaFilter (MC_YAW_TQ_CUTOFF).            */

void px4_rate_control(State *s, const Gains *g, const double rsp[3], const double gyro[3], const double accel[3],
                      double dt_inner, int landed, double torque[3]) {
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
}
