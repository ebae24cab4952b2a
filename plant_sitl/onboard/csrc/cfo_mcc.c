/*
 * cfo_mcc.c -- CFO-MCC attitude law (CfoGains.inner_loop = LOOP_CFO_MCC): the compensation function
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
 */
#include "kernel_math.h"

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
void cfo_clear(State *s) {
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
void cfo_mcc_control(State *s, const CfoGains *cg, const double qsp[4], double yaw_rate_ff,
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
