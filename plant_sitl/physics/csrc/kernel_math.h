/* kernel_math.h -- small vector / quaternion helpers and PX4's filters, shared by the kernel's C files. */
#ifndef PLANT_SITL_KERNEL_MATH_H
#define PLANT_SITL_KERNEL_MATH_H

#include <math.h>

#include "kernel.h"

/* ------------------------------------------------------------------------------------------------------ */
/* Small vector / quaternion helpers (Hamilton product, w first).                                           */

static inline void quat_mul(const double a[4], const double b[4], double r[4]) {
    double w = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3];
    double x = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2];
    double y = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1];
    double z = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0];
    r[0] = w; r[1] = x; r[2] = y; r[3] = z;
}

static inline void quat_conj(const double q[4], double r[4]) {
    r[0] = q[0]; r[1] = -q[1]; r[2] = -q[2]; r[3] = -q[3];
}

static inline int quat_normalize(double q[4]) {
    double n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    if (!(n > 1e-12) || !isfinite(n)) return 0;
    q[0] /= n; q[1] /= n; q[2] /= n; q[3] /= n;
    return 1;
}

/* v_ned = R(q) v_frd */
static inline void rotate(const double q[4], const double v[3], double r[3]) {
    double w = q[0], x = q[1], y = q[2], z = q[3];
    r[0] = (1 - 2 * (y * y + z * z)) * v[0] + 2 * (x * y - w * z) * v[1] + 2 * (x * z + w * y) * v[2];
    r[1] = 2 * (x * y + w * z) * v[0] + (1 - 2 * (x * x + z * z)) * v[1] + 2 * (y * z - w * x) * v[2];
    r[2] = 2 * (x * z - w * y) * v[0] + 2 * (y * z + w * x) * v[1] + (1 - 2 * (x * x + y * y)) * v[2];
}

/* v_frd = R(q)^T v_ned */
static inline void rotate_inv(const double q[4], const double v[3], double r[3]) {
    double w = q[0], x = q[1], y = q[2], z = q[3];
    r[0] = (1 - 2 * (y * y + z * z)) * v[0] + 2 * (x * y + w * z) * v[1] + 2 * (x * z - w * y) * v[2];
    r[1] = 2 * (x * y - w * z) * v[0] + (1 - 2 * (x * x + z * z)) * v[1] + 2 * (y * z + w * x) * v[2];
    r[2] = 2 * (x * z + w * y) * v[0] + 2 * (y * z - w * x) * v[1] + (1 - 2 * (x * x + y * y)) * v[2];
}

static inline double clampd(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }

static inline double wrap_pi(double a) {
    if (a > -PI_D && a <= PI_D) return a;
    a = fmod(a + PI_D, 2.0 * PI_D);
    if (a <= 0.0) a += 2.0 * PI_D;
    return a - PI_D;
}

/* ZYX Euler angles (roll, pitch, yaw) of a unit quaternion; pitch clamped at +-90 deg */
static inline void quat_to_euler(const double q[4], double e[3]) {
    e[0] = atan2(2.0 * (q[0] * q[1] + q[2] * q[3]), 1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2]));
    e[1] = asin(clampd(2.0 * (q[0] * q[2] - q[1] * q[3]), -1.0, 1.0));
    e[2] = atan2(2.0 * (q[0] * q[3] + q[1] * q[2]), 1.0 - 2.0 * (q[2] * q[2] + q[3] * q[3]));
}

/* ------------------------------------------------------------------------------------------------------ */
/* Filters (PX4 LowPassFilter2p direct form II, AlphaFilter).                                               */

static inline double biquad_apply(const double c[5], double *d1, double *d2, double x) {
    double d0 = x - *d1 * c[3] - *d2 * c[4];
    double y = d0 * c[0] + *d1 * c[1] + *d2 * c[2];
    *d2 = *d1;
    *d1 = d0;
    return y;
}

static inline void biquad_reset(const double c[5], double *d1, double *d2, double x) {
    double den = 1.0 + c[3] + c[4];
    double v = fabs(den) > FLT_EPS ? x / den : x;
    *d1 = v;
    *d2 = v;
}

#endif
