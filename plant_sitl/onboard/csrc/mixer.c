/*
 * mixer.c -- normalized quad allocation with sequential desaturation, airmode off
 * (PX4 ControlAllocationSequentialDesaturation::mixAirmodeDisabled / mixYaw) -> motor commands u_i in [0, 1].
 * The mix matrix is the airframe's (Mixer, filled by plant_sitl/onboard/allocation.py): PX4's normalized
 * pseudo-inverse of the X or + rotor geometry (CA_ROTORi_PX/PY/KM).
 */
#include "kernel_math.h"

/* ------------------------------------------------------------------------------------------------------ */
/* Control allocation: normalized PX4 quad mix (facts section 6, "Derived"), sequential desaturation.        */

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
void allocate(const Mixer *mx, const double c[4], double u[4], State *s) {
    const double (*MIX)[4] = mx->mix;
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
    allocation_feedback(mx, c, u, s);
}

/* What the motors u achieve: the projection of u on the orthogonal mix columns (torque_alloc, normalized), and the
 * unallocated part of the demand c as the saturation flags that stop PX4's rate integrator winding up. */
void allocation_feedback(const Mixer *mx, const double c[4], const double u[4], State *s) {
    double un[3], nsq = 0;
    for (int k = 0; k < 3; k++) {
        double a = 0;
        for (int i = 0; i < 4; i++) a += mx->mix[i][k] * u[i];
        s->torque_alloc[k] = a / mx->col_norm_sq[k];
        un[k] = c[k] - s->torque_alloc[k];
        nsq += un[k] * un[k];
    }
    int achieved = nsq < 1e-6;
    for (int k = 0; k < 3; k++) {
        s->sat_pos[k] = (!achieved && un[k] > FLT_EPS) ? 1.0 : 0.0;
        s->sat_neg[k] = (!achieved && un[k] < -FLT_EPS) ? 1.0 : 0.0;
    }
}
