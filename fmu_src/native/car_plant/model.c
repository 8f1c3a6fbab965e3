/* CarPlant: the perturbed kinematic car-like robot (4), (36) as a native co-simulation model (FMI 2.0 and 3.0).
 * The adapter of fmu_src/car_plant/CarPlant.py, call for call: the contract's implementation is native_model.c,
 * the equations carcosim_core.c. */
#include <math.h>
#include <stdio.h>

#include "native_model.h"

static const CcRef INPUT_VRS[6] = {VR_u1, VR_u2, VR_d_x, VR_d_y, VR_d_theta, VR_d_phi};

static void params_of(const NativeInstance *c, CcPlantParams *p) { /* carcosim_params_of: generated in variables.h */
    carcosim_params_of(c->real, c->integer, c->boolean, p);
}

void model_reset(NativeInstance *c) { c->m.built = 0; }
void model_parameter_changed(NativeInstance *c) { c->m.built = 0; }
void model_input_changed(NativeInstance *c) { (void)c; }
void model_setup_experiment(NativeInstance *c, double start) { (void)c, (void)start; }

int model_ensure(NativeInstance *c, char *msg) {
    ModelState *m = &c->m;
    if (m->built) return 0;
    params_of(c, &m->p);
    if (cc_check_plant(&m->p, msg, MESSAGE_SIZE) != 0) return 1;
    m->q[0] = m->p.x0, m->q[1] = m->p.y0, m->q[2] = m->p.theta0, m->q[3] = m->p.phi0;
    m->built = 1;
    return 0;
}

int model_get_output(NativeInstance *c, CcRef vr, double *value, char *msg) {
    if (model_ensure(c, msg) != 0) return 1;
    *value = c->m.q[vr == VR_x ? 0 : vr == VR_y ? 1 : vr == VR_theta ? 2 : 3];
    return 0;
}

CcStatus model_do_step(NativeInstance *c, double t, double h, char *msg) {
    if (model_ensure(c, msg) != 0) return ST_ERROR;
    ModelState *m = &c->m;
    const double *r = c->real;
    double u[2] = {r[VR_u1], r[VR_u2]};
    double ext[4] = {r[VR_d_x], r[VR_d_y], r[VR_d_theta], r[VR_d_phi]};
    if (!isfinite(u[0] + u[1] + ext[0] + ext[1] + ext[2] + ext[3])) { /* a nan, an inf (or an overflow) */
        for (int i = 0; i < 6; i++) {
            double x = r[INPUT_VRS[i]];
            if (!isfinite(x)) {
                char a[32], b[32];
                snprintf(msg, MESSAGE_SIZE, CC_MSG_INPUT_NOT_FINITE, VARIABLES[INPUT_VRS[i]].name, cc_repr(x, a),
                         cc_repr(t, b));
                c->category = CC_MSG_INPUT_NOT_FINITE_CATEGORY;
                return ST_DISCARD;
            }
        }
    }
    double q[4];
    const CcPlantParams *p = &m->p;
    cc_plant_step(t, h, m->q, u, p->L, &p->perturbation, p->substeps, ext, &p->actuator, p->phi_max, q);
    if (!(isfinite(q[0]) && isfinite(q[1]) && isfinite(q[2]) && isfinite(q[3]))) {
        char a[32], b[32];
        snprintf(msg, MESSAGE_SIZE, CC_MSG_STATE_NOT_FINITE, cc_repr(t, a), cc_repr(t + h, b));
        c->category = CC_MSG_STATE_NOT_FINITE_CATEGORY;
        return ST_DISCARD;
    }
    m->q[0] = q[0], m->q[1] = q[1], m->q[2] = q[2], m->q[3] = q[3];
    return ST_OK;
}

int model_restored(NativeInstance *c, char *msg) {
    ModelState *m = &c->m;
    if (m->built != 0 && m->built != 1) m->built = 0;
    if (!m->built) return 0;
    params_of(c, &m->p); /* the parameters from the restored values, never from the state's copy */
    return cc_check_plant(&m->p, msg, MESSAGE_SIZE);
}
