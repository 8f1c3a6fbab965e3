/* IsmcController: flatness planner, dynamic feedback linearization and ISMC as a native co-simulation model (FMI
 * 2.0 and 3.0). The adapter of fmu_src/ismc_controller/IsmcController.py, call for call (the outputs at a
 * communication point, the refusals and their messages); the contract's implementation is native_model.c, the
 * equations carcosim_core.c. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "native_model.h"

/* why the outputs are stale (ModelState.has_error), each a message of the catalogue (carcosim_messages.h) */
enum { ERROR_NONE = 0, ERROR_POSE = 1, ERROR_LAW = 2, ERROR_OUTPUT = 3 };
static const char *const ERROR_CATEGORIES[] = {NULL, CC_MSG_POSE_NOT_FINITE_CATEGORY, CC_MSG_LAW_NOT_EVALUABLE_CATEGORY,
                                               CC_MSG_OUTPUT_NOT_FINITE_CATEGORY};

static const CcRef INPUT_VRS[4] = {VR_x, VR_y, VR_theta, VR_phi};
static const CcRef OUTPUT_VRS[10] = {VR_u1, VR_u2, VR_x_r, VR_y_r, VR_theta_r, VR_phi_r, VR_e_x,
                                                   VR_e_y, VR_s1, VR_s2};

static void params_of(const NativeInstance *c, CcControllerParams *p) { /* carcosim_params_of: generated in variables.h */
    carcosim_params_of(c->real, c->integer, c->boolean, p);
}

void model_reset(NativeInstance *c) {
    memset(&c->m, 0, sizeof c->m);
    c->m.start_time = VARIABLES[VR_t0].start;
}

void model_parameter_changed(NativeInstance *c) { c->m.built = 0; }
void model_input_changed(NativeInstance *c) { c->m.fresh = 0; }

void model_setup_experiment(NativeInstance *c, double start) {
    c->m.start_time = start;
    c->m.built = 0;
}

int model_ensure(NativeInstance *c, char *msg) { /* _ensure_model: IsmcControllerModel(params, t0=start_time) */
    ModelState *m = &c->m;
    if (m->built) return 0;
    m->fresh = 0;
    params_of(c, &m->p);
    if (cc_check_controller(&m->p, msg, MESSAGE_SIZE) != 0) return 1;
    m->q[0] = m->p.path.x_start, m->q[1] = m->p.path.y_start, m->q[2] = 0.0, m->q[3] = 0.0;
    m->time = m->start_time;
    double s[2];
    cc_initial_controller_state(&m->p, s);
    m->w1 = s[0], m->dw1 = s[1], m->Z[0] = 0.0, m->Z[1] = 0.0;
    m->started = 0;
    m->ev_valid = 0;
    m->built = 1;
    return 0;
}

/* evaluation(): CC_OK, or why the law cannot be evaluated */
static int evaluation(ModelState *m) {
    if (m->ev_valid) return CC_OK;
    int rc = cc_evaluate_control(m->time, m->q, m->w1, m->dw1, m->Z, &m->p, !m->started, NULL, &m->ev);
    if (rc == CC_OK) m->ev_valid = 1;
    return rc;
}

/* _outputs(): the outputs for the current inputs; on a non-finite input or a law that cannot be evaluated, the
 * last finite outputs, and the reason kept for the next doStep. 0, or 1 when the parameters are refused. */
static int outputs(NativeInstance *c, char *msg) {
    if (model_ensure(c, msg) != 0) return 1;
    ModelState *m = &c->m;
    if (m->fresh) return 0;
    char t[32];
    double q[4];
    for (int i = 0; i < 4; i++) q[i] = c->real[INPUT_VRS[i]];
    if (!isfinite(q[0] + q[1] + q[2] + q[3])) { /* a nan or an inf among them (or an overflowing sum) */
        char bad[256] = "", r[32];
        for (int i = 0; i < 4; i++) {
            if (isfinite(q[i])) continue;
            size_t k = strlen(bad);
            snprintf(bad + k, sizeof bad - k, "%s%s = %s", k ? ", " : "", VARIABLES[INPUT_VRS[i]].name,
                     cc_repr(q[i], r));
        }
        if (bad[0]) {
            snprintf(m->error, sizeof m->error, CC_MSG_POSE_NOT_FINITE, bad, cc_repr(m->time, t));
            m->has_error = ERROR_POSE;
            return 0;
        }
    }
    memcpy(m->q, q, sizeof q); /* set_pose */
    m->ev_valid = 0;
    int rc = evaluation(m);
    if (rc != CC_OK) {
        snprintf(m->error, sizeof m->error, CC_MSG_LAW_NOT_EVALUABLE, cc_repr(m->time, t),
                 rc == CC_SINGULAR ? "the linearizing feedback (18) is singular at w1 = 0" : "float division by zero");
        m->has_error = ERROR_LAW;
        return 0;
    }
    double out[10];
    cc_controller_outputs(&m->ev, q, out);
    for (int i = 0; i < 10; i++) {
        if (!isfinite(out[i])) {
            snprintf(m->error, sizeof m->error, CC_MSG_OUTPUT_NOT_FINITE, cc_repr(m->time, t));
            m->has_error = ERROR_OUTPUT;
            return 0;
        }
    }
    m->has_error = 0;
    memcpy(m->last, out, sizeof out);
    m->fresh = 1;
    return 0;
}

int model_get_output(NativeInstance *c, CcRef vr, double *value, char *msg) {
    if (outputs(c, msg) != 0) return 1;
    for (int i = 0; i < 10; i++)
        if (OUTPUT_VRS[i] == vr) *value = c->m.last[i];
    return 0;
}

CcStatus model_do_step(NativeInstance *c, double t, double h, char *msg) {
    ModelState *m = &c->m;
    if (model_ensure(c, msg) != 0) return ST_ERROR;
    if (!m->fresh && outputs(c, msg) != 0) return ST_ERROR;
    if (m->has_error) {
        snprintf(msg, MESSAGE_SIZE, "%s", m->error);
        c->category = ERROR_CATEGORIES[m->has_error];
        return ST_DISCARD;
    }
    if (evaluation(m) != CC_OK) { /* never: fresh outputs come from a valid evaluation */
        snprintf(msg, MESSAGE_SIZE, "the control law cannot be evaluated; step refused");
        return ST_DISCARD;
    }
    char lost[400];
    if (cc_loss_of_control(m->q, m->w1, &m->ev, &m->p, lost, sizeof lost)) {
        char tt[32];
        snprintf(msg, MESSAGE_SIZE, CC_MSG_LOSS_OF_CONTROL, cc_repr(m->time, tt), lost);
        c->category = CC_MSG_LOSS_OF_CONTROL_CATEGORY;
        return ST_DISCARD;
    }
    /* IsmcControllerModel.step */
    double t_end = t + h;
    double scaling[3], next[4];
    cc_controller_time_scaling(t_end, &m->p, scaling);
    cc_advance_controller_state(m->w1, m->dw1, &m->ev, scaling[0] - m->ev.sigma, next);
    m->w1 = next[0], m->dw1 = next[1], m->Z[0] = next[2], m->Z[1] = next[3];
    m->started = 1;
    m->time = t_end;
    m->ev_valid = 0;
    m->fresh = 0;
    return ST_OK;
}

int model_restored(NativeInstance *c, char *msg) {
    ModelState *m = &c->m;
    m->error[sizeof m->error - 1] = '\0';
    m->fresh = 0; /* as the Python slave: the outputs are evaluated again */
    m->ev_valid = 0;
    m->built = m->built ? 1 : 0;
    m->started = m->started ? 1 : 0;
    if (m->has_error < 0 || m->has_error > ERROR_OUTPUT) m->has_error = ERROR_POSE;
    if (!isfinite(m->start_time)) m->start_time = VARIABLES[VR_t0].start;
    if (!m->built) return 0;
    params_of(c, &m->p); /* the parameters from the restored values, never from the state's copy */
    return cc_check_controller(&m->p, msg, MESSAGE_SIZE);
}
