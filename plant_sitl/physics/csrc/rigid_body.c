/*
 * rigid_body.c -- physics of one step (NED world, FRD body, Hamilton quaternion w,x,y,z rotating FRD->NED):
 *
 *   rotor speed setpoint   w_sp,i = w_max * sqrt(alpha_i * u_i)      (THR_MDL_FAC = 0: static thrust linear in u;
 *                                                                     alpha_i = loss of effectiveness, seed 004 eq 65:
 *                                                                     u_i -> alpha_i u_i)
 *   rotor dynamics         MOTOR_SPEED_LAG:  dw_i/dt = (w_sp,i - w_i) / tau          (first-order motor lag)
 *                          MOTOR_THRUST_LAG: d(w_i^2)/dt = (w_sp,i^2 - w_i^2) / tau  (seed 004 eq 7: the thrust
 *                                            k_f w^2 is T = K w_b/(s + w_b) u with tau = 1/w_b; w is reported)
 *                          both discretised exactly for a zero-order-held command (decay exp(-dt / tau))
 *   rotor forces           T_i = s_T,i k_f w_i^2 * g_IGE,  Q_i = s_Q,i k_m w_i^2  (seed 000 eq 3, 001 eq 11,
 *                          004 eq 8-9; s_T, s_Q = propeller damage scales, 1 healthy, see kernel.py)
 *   ground effect          g_IGE = 1 / (1 - k (R / 4h)^2), clamped    (Cheeseman-Bennett; seed 002 measured +6 %)
 *   translational          m dv/dt = m g e_z + R(q) (F_rotor + F_drag) + F_dist,
 *                          F_drag = -diag(k_v) R(q)^T (v - v_wind)    (air-relative, seed 003 D, seed 004 eq 1)
 *   rotational             I dw/dt = M_rotor - diag(k_w) w - w x (J_r Omega_r e_z) - w x I w + M_dist
 *                          Omega_r = sum_i s_i w_i, s_i = -1 CCW, +1 CW   (seed 000 eq 1, seed 004 eq 1-2)
 *   integration            classical RK4 on (p, v, q, w), rotor forces held over the step, q renormalised
 *   ground                 plane z_ned = 0: clamp, remove downward velocity, damp horizontal velocity and rates,
 *                          level the attitude keeping yaw, report contact.
 *   attitude rig           attitude_rig = 1 (SIM_ATT_RIG, seed 000 Fig 14): the vehicle turns about a pivot at its
 *                          centre of mass, so p and v stay where they are (dp/dt = dv/dt = 0, v = 0), the rotational
 *                          equation above is unchanged; no ground plane and no ground effect (the stand holds the
 *                          rotors clear of the floor) [chosen].
 */
#include "kernel_math.h"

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
    if (p->attitude_rig) for (int i = 0; i < 6; i++) dx[i] = 0.0; /* the rig's pivot carries every force */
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

void physics_step(State *s, const PlantParams *p, const Inputs *in, double dt, double motor_decay,
                         double ground_decay) {
    /* (b) rotor dynamics, exact for a zero-order-held setpoint */
    StepForces f = {{0, 0, 0}, {0, 0, 0}, 0};
    double h_ige = p->rotor_plane_height_m - s->pos[2];
    double gain = p->attitude_rig ? 1.0 : ground_effect_gain(p, h_ige);
    double thrust_sum = 0, omega_r = 0;
    for (int i = 0; i < 4; i++) {
        double alpha = clampd(in->motor_effectiveness[i], 0.0, 1.0);
        if (!isfinite(in->motor_effectiveness[i])) alpha = 1.0;
        double u = alpha * clampd(s->motor_cmd[i], 0.0, 1.0);
        double w2;
        if (p->motor_model == MOTOR_THRUST_LAG) {
            double w2_sp = p->max_rotor_speed * p->max_rotor_speed * u;
            w2 = w2_sp + (s->rotor[i] * s->rotor[i] - w2_sp) * motor_decay;
            if (!(w2 > 0.0)) w2 = 0.0;
            s->rotor[i] = sqrt(w2);
        } else {
            double w_sp = p->max_rotor_speed * sqrt(u);
            s->rotor[i] = w_sp + (s->rotor[i] - w_sp) * motor_decay;
            w2 = s->rotor[i] * s->rotor[i];
        }
        /* 1.0 for a healthy propeller: k_f * 1.0 is k_f exactly, so a fault-free run is unchanged bit for bit */
        double kt = isfinite(in->rotor_thrust_scale[i]) ? clampd(in->rotor_thrust_scale[i], 0.0, 1.0) : 1.0;
        double kq = isfinite(in->rotor_torque_scale[i]) ? clampd(in->rotor_torque_scale[i], 0.0, 1.0) : 1.0;
        double t = p->thrust_coeff * kt * w2 * gain;
        thrust_sum += t;
        /* r x (0, 0, -T) = (-y T, x T, 0); drag torque along body z with the spin sign */
        f.m_rotor_frd[0] += -p->rotor_y_m[i] * t;
        f.m_rotor_frd[1] += p->rotor_x_m[i] * t;
        f.m_rotor_frd[2] += p->spin[i] * (p->torque_coeff * kq) * w2;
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

    /* (d) ground plane z_ned = 0: the skids rest on it (not on the attitude rig, which holds the vehicle clear) */
    if (p->attitude_rig) {
        s->vel[0] = 0.0; s->vel[1] = 0.0; s->vel[2] = 0.0;
        s->contact = 0.0;
    } else if (s->pos[2] >= 0.0) {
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
