/*
 * inner_loop.c -- one update of the onboard inner loop (every `inner_divider` physics steps):
 * checks the setpoint (a non-finite one is replaced by a safe value and counted), runs the selected attitude law
 * (CfoGains.inner_loop: LOOP_PX4 or LOOP_CFO_MCC; body-rate setpoints always use the PX4 rate loop) or takes
 * the output of a plug-in loop that runs outside the kernel (KIND_TORQUE, KIND_MOTORS; plant_sitl/onboard/
 * inner_loops/registry.py), and allocates torque + collective to the motors. Switching laws is bumpless (see cfo_mcc.c and below).
 */
#include "kernel_math.h"

/* The output of a plug-in inner loop that runs outside the kernel (KIND_TORQUE: normalized torques for the
 * mixer; KIND_MOTORS: motor commands, the torque demand is then what they achieve). No rate setpoint. */
static void external_setpoint(State *s, const Inputs *in, double torque[4], double rsp[3]) {
    for (int i = 0; i < 3; i++) {
        double t = in->kind == KIND_TORQUE ? in->torque_sp[i] : 0.0;
        if (!isfinite(t)) { t = 0; s->fault_count += 1; }
        torque[i] = t;
        rsp[i] = 0.0;
    }
}

/* ------------------------------------------------------------------------------------------------------ */
/* Inner loop: one PX4 attitude + rate (or CFO-MCC) + allocation update (dt_inner seconds).                 */

void inner_loop(State *s, const Gains *g, const CfoGains *cg, const Mixer *mx, const Inputs *in, double dt_inner) {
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
    int external = in->kind == KIND_TORQUE || in->kind == KIND_MOTORS;
    if (external) {
        external_setpoint(s, in, torque, rsp);
    } else if (in->kind == KIND_BODY_RATES) {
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
    if (external) {
        for (int i = 0; i < 3; i++) s->rates_sp_out[i] = rsp[i];
        s->yaw_tq_filt = torque[2]; /* as after CFO-MCC: a switch back to PX4 starts from this torque */
        s->cfo_valid = 0;
        s->law_last = LAW_EXTERNAL;
    } else if (use_cfo) {
        for (int i = 0; i < 3; i++) s->rates_sp_out[i] = rsp[i];
        s->yaw_tq_filt = torque[2]; /* keeps the PX4 yaw filter where a switch back expects it */
        s->law_last = LAW_CFO_MCC;
    } else {
        if (s->law_last == LAW_CFO_MCC || s->law_last == LAW_EXTERNAL) {
            /* bumpless CFO-MCC or plug-in -> PX4: the integrator takes over the torque */
            for (int i = 0; i < 3; i++) s->rate_int[i] = clampd(s->torque_alloc[i], -g->int_lim[i], g->int_lim[i]);
        }
        s->cfo_valid = 0;
        /* rate controller (PX4 RateControl::update) */
        px4_rate_control(s, g, rsp, gyro, accel, dt_inner, landed, torque);
        s->law_last = LAW_PX4_RATE;
    }
    torque[3] = -thrust;
    for (int i = 0; i < 3; i++) s->torque_sp[i] = torque[i];
    s->thrust_sp = thrust;
    if (in->kind == KIND_MOTORS) {
        for (int i = 0; i < 4; i++) {
            double u = in->motor_sp[i];
            if (!isfinite(u)) { u = 0; s->fault_count += 1; }
            s->motor_cmd[i] = clampd(u, 0.0, 1.0);
        }
        allocation_feedback(mx, torque, s->motor_cmd, s);
        for (int i = 0; i < 3; i++) s->torque_sp[i] = s->torque_alloc[i];
    } else {
        allocate(mx, torque, s->motor_cmd, s);
    }
    /* the torque the CFO integrates over the next interval: what the mixer achieved, in N m */
    for (int i = 0; i < 3; i++) s->cfo_u[i] = s->torque_alloc[i] * cg->torque_per_unit[i];
}
