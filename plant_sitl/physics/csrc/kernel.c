/*
 * kernel.c -- the exported API of the SITL kernel (see kernel.h for the files and their concerns).
 *
 * kernel_advance() advances n steps of dt; the inner loop (onboard/csrc/inner_loop.c) runs on the steps where
 * inner_phase == 0, every `divider` steps, then the rigid body (rigid_body.c) integrates the step.
 */
#include "kernel_math.h"

/* ------------------------------------------------------------------------------------------------------ */
/* Exported API.                                                                                            */

int64_t kernel_abi(int64_t sizes[7]) {
    sizes[0] = KERNEL_ABI_VERSION;
    sizes[1] = (int64_t)sizeof(PlantParams);
    sizes[2] = (int64_t)sizeof(Gains);
    sizes[3] = (int64_t)sizeof(Inputs);
    sizes[4] = (int64_t)sizeof(State);
    sizes[5] = (int64_t)sizeof(CfoGains);
    sizes[6] = (int64_t)sizeof(Mixer);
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
int64_t kernel_advance(State *s, const PlantParams *p, const Gains *g, const CfoGains *cg, const Mixer *mx,
                       const Inputs *in, double dt, int64_t divider, int64_t n) {
    if (!(dt > 0.0) || divider < 1 || n < 0) return -1;
    double motor_decay = p->motor_time_constant_s > 0.0 ? exp(-dt / p->motor_time_constant_s) : 0.0;
    double ground_decay = p->ground_damping_time_s > 0.0 ? exp(-dt / p->ground_damping_time_s) : 0.0;
    double dt_inner = dt * (double)divider;
    for (int64_t k = 0; k < n; k++) {
        if (s->inner_phase == 0) inner_loop(s, g, cg, mx, in, dt_inner);
        s->inner_phase = (s->inner_phase + 1) % divider;
        physics_step(s, p, in, dt, motor_decay, ground_decay);
        s->step_count += 1;
    }
    return n;
}
