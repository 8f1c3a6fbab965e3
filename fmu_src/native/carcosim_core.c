/* carcosim's equations in C, operation for operation as in src/carcosim/core (see carcosim_core.h). */
#include "carcosim_core.h"
#include "carcosim_messages.h"
#include "repr_layout.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* No fused multiply-add: Python evaluates a * b + c with two roundings. (GCC on x86-64 emits no FMA unless told
 * to with -march; clang honours this pragma; carcosim's build also passes -ffp-contract=off.) */
#ifdef __clang__
#pragma STDC FP_CONTRACT OFF
#endif

static const double PI = 3.141592653589793; /* math.pi */

/* ---- plant.py -------------------------------------------------------------------------------------------------- */
void cc_perturbation_terms(double t, const CcPerturbation *p, double out[4]) { /* perturbation_terms */
    if (!p->enabled) {
        out[0] = out[1] = out[2] = out[3] = 0.0;
        return;
    }
    out[0] = p->on1 ? p->a1 * sin(p->f1 * t + p->ph1) : 0.0;
    out[1] = p->on2 ? p->a2 * cos(p->f2 * t + p->ph2) : 0.0;
    out[2] = p->on3 ? p->a3 * sin(p->f3 * t + p->ph3) : 0.0;
    out[3] = p->on4 ? p->a4 * sin(p->f4 * t + p->ph4) : 0.0;
}

void cc_disturbance_terms(double t, const CcPerturbation *p, const CcActuatorDisturbance *a, double out[6]) {
    cc_perturbation_terms(t, p, out); /* disturbance_terms */
    out[4] = a->a_u1 != 0.0 ? a->a_u1 * sin(a->f_u1 * t + a->ph_u1) : 0.0;
    out[5] = a->a_u2 != 0.0 ? a->a_u2 * sin(a->f_u2 * t + a->ph_u2) : 0.0;
}

/* car_rhs_at with cos(theta), sin(theta) and tan(phi) given: the one body of cc_car_rhs_at and the plant step */
static void car_rhs_trig(double u1, double u2, double L, const CcPoseTrig *tr, const double terms[6],
                         const double ext[4], double out[4]) {
    double c = tr->c;
    double s = tr->s;
    double sc = s * c;
    double v1 = u1 + terms[4];
    out[0] = v1 * c + terms[0] * sc + ext[0];
    out[1] = v1 * s + terms[1] * sc + ext[1];
    out[2] = v1 * tr->tan_phi / L + terms[2] + ext[2];
    out[3] = u2 + terms[5] + terms[3] + ext[3];
}

void cc_pose_trig(double theta, double phi, CcPoseTrig *out) {
    out->theta = theta, out->phi = phi;
    out->c = cos(theta);
    out->s = sin(theta);
    out->tan_phi = tan(phi);
}

void cc_car_rhs_at(double x, double y, double theta, double phi, double u1, double u2, double L,
                   const double terms[6], const double ext[4], double out[4]) { /* car_rhs_at */
    (void)x, (void)y;
    CcPoseTrig tr;
    cc_pose_trig(theta, phi, &tr);
    car_rhs_trig(u1, u2, L, &tr, terms, ext, out);
}

double cc_saturate(double phi, double phi_max) { /* saturate */
    if (phi_max > 0.0) {
        if (phi > phi_max) return phi_max;
        if (phi < -phi_max) return -phi_max;
    }
    return phi;
}

/* The same bits of one double: the key of a value computed before (== would take -0.0 for 0.0, and the sine of
 * a phase may tell them apart) */
static int same_bits(double a, double b) { return memcmp(&a, &b, sizeof a) == 0; }

CcTermsTape *cc_tape_new(long long cap) {
    if (cap < 1) return NULL;
    CcTermsTape *tape = calloc(1, sizeof *tape);
    if (tape == NULL) return NULL;
    tape->t = malloc((size_t)cap * sizeof(double));
    tape->terms = malloc((size_t)cap * 6 * sizeof(double));
    if (tape->t == NULL || tape->terms == NULL) {
        cc_tape_free(tape);
        return NULL;
    }
    tape->cap = cap;
    return tape;
}

void cc_tape_free(CcTermsTape *tape) {
    if (tape == NULL) return;
    free(tape->t);
    free(tape->terms);
    free(tape);
}

void cc_tape_begin(CcTermsTape *tape, const CcPerturbation *pert, const CcActuatorDisturbance *act) {
    /* the key by its bytes: padding that differs only empties the tape (never a wrong entry read back) */
    if (!tape->keyed || memcmp(&tape->key_pert, pert, sizeof *pert) != 0 ||
        memcmp(&tape->key_act, act, sizeof *act) != 0) {
        memcpy(&tape->key_pert, pert, sizeof *pert);
        memcpy(&tape->key_act, act, sizeof *act);
        tape->keyed = 1;
        tape->len = 0;
    }
    tape->pos = 0;
    tape->read = tape->computed = 0;
}

/* cc_disturbance_terms at t, through the memo's tape when it has one */
static void disturbance_terms(double t, const CcPerturbation *p, const CcActuatorDisturbance *a, CcPlantMemo *memo,
                              double out[6]) {
    CcTermsTape *tape = memo != NULL ? memo->tape : NULL;
    if (tape == NULL) {
        cc_disturbance_terms(t, p, a, out);
        return;
    }
    long long k = tape->pos;
    if (k < tape->len && same_bits(tape->t[k], t)) {
        memcpy(out, tape->terms + 6 * k, 6 * sizeof(double));
        tape->read++;
    } else {
        cc_disturbance_terms(t, p, a, out);
        tape->computed++;
        if (k < tape->cap) {
            tape->t[k] = t;
            memcpy(tape->terms + 6 * k, out, 6 * sizeof(double));
            tape->len = k + 1;
        }
    }
    if (k < tape->cap) tape->pos = k + 1;
}

/* cc_disturbance_terms at t, or the memo's terms when they are of the same t */
static void disturbance_terms_at(double t, const CcPerturbation *p, const CcActuatorDisturbance *a,
                                 CcPlantMemo *memo, double out[6]) {
    if (memo != NULL && memo->have_terms && same_bits(memo->terms_t, t)) memcpy(out, memo->terms, sizeof memo->terms);
    else disturbance_terms(t, p, a, memo, out);
}

void cc_plant_step_memo(double t, double h, const double q[4], const double u[2], double L,
                        const CcPerturbation *pert, int substeps, const double ext[4],
                        const CcActuatorDisturbance *act, double phi_max, CcPlantMemo *memo, double out[4]) {
    double dt = h / (double)substeps;
    double half = 0.5 * dt;
    double sixth = dt / 6.0;
    double x = q[0], y = q[1], th = q[2], ph = q[3];
    double u1 = u[0], u2 = u[1];
    double a[4], b[4], c[4], d[4], start[6], mid[6], end[6];
    CcPoseTrig tr;
    for (int k = 0; k < substeps; k++) {
        double tk = t + (double)k * dt;
        disturbance_terms(tk + half, pert, act, memo, mid);
        disturbance_terms_at(tk, pert, act, memo, start);
        if (memo != NULL && memo->have_trig && same_bits(memo->trig.theta, th) && same_bits(memo->trig.phi, ph))
            tr = memo->trig;
        else
            cc_pose_trig(th, ph, &tr);
        car_rhs_trig(u1, u2, L, &tr, start, ext, a);
        cc_pose_trig(th + half * a[2], ph + half * a[3], &tr);
        car_rhs_trig(u1, u2, L, &tr, mid, ext, b);
        cc_pose_trig(th + half * b[2], ph + half * b[3], &tr);
        car_rhs_trig(u1, u2, L, &tr, mid, ext, c);
        disturbance_terms(tk + dt, pert, act, memo, end);
        cc_pose_trig(th + dt * c[2], ph + dt * c[3], &tr);
        car_rhs_trig(u1, u2, L, &tr, end, ext, d);
        x += sixth * (a[0] + 2.0 * (b[0] + c[0]) + d[0]);
        y += sixth * (a[1] + 2.0 * (b[1] + c[1]) + d[1]);
        th += sixth * (a[2] + 2.0 * (b[2] + c[2]) + d[2]);
        ph = cc_saturate(ph + sixth * (a[3] + 2.0 * (b[3] + c[3]) + d[3]), phi_max);
        if (memo != NULL) { /* the end's terms: the next step's start when its time has the same bits */
            memo->have_terms = 1, memo->terms_t = tk + dt;
            memcpy(memo->terms, end, sizeof end);
        }
    }
    out[0] = x, out[1] = y, out[2] = th, out[3] = ph;
}

void cc_plant_step(double t, double h, const double q[4], const double u[2], double L, const CcPerturbation *pert,
                   int substeps, const double ext[4], const CcActuatorDisturbance *act, double phi_max,
                   double out[4]) { /* plant_step */
    cc_plant_step_memo(t, h, q, u, L, pert, substeps, ext, act, phi_max, NULL, out);
}

/* ---- planner.py ------------------------------------------------------------------------------------------------ */
void cc_quintic(double tau, double out[4]) { /* quintic */
    if (tau <= 0.0) {
        out[0] = out[1] = out[2] = out[3] = 0.0;
        return;
    }
    if (tau >= 1.0) {
        out[0] = 1.0, out[1] = out[2] = out[3] = 0.0;
        return;
    }
    double t2 = tau * tau;
    out[0] = t2 * tau * (10.0 + tau * (-15.0 + 6.0 * tau));
    out[1] = 30.0 * t2 * (1.0 - tau) * (1.0 - tau);
    out[2] = 60.0 * tau * (1.0 + tau * (-3.0 + 2.0 * tau));
    out[3] = 60.0 + tau * (-360.0 + 360.0 * tau);
}

void cc_time_scaling(double t, const CcPathParams *path, double out[3]) { /* time_scaling */
    double T = path->tf - path->t0;
    double dx = path->x_final - path->x_start;
    double s[4];
    cc_quintic((t - path->t0) / T, s);
    out[0] = path->x_start + dx * s[0];
    out[1] = dx * s[1] / T;
    out[2] = dx * s[2] / (T * T);
}

void cc_blended_time_scaling(double t, const CcPathParams *path, double beta, double out[3]) {
    double T = path->tf - path->t0; /* blended_time_scaling */
    double dx = path->x_final - path->x_start;
    double tau = (t - path->t0) / T;
    if (tau < 0.0) {
        out[0] = path->x_start, out[1] = 0.0, out[2] = 0.0;
        return;
    }
    if (tau > 1.0) {
        out[0] = path->x_final, out[1] = 0.0, out[2] = 0.0;
        return;
    }
    double s[4];
    cc_quintic(tau, s);
    double a = 1.0 - beta;
    out[0] = path->x_start + dx * (a * s[0] + beta * tau);
    out[1] = dx * (a * s[1] + beta) / T;
    out[2] = dx * (a * s[2]) / (T * T);
}

double cc_peak_sigma_dot(const CcPathParams *path) { /* peak_sigma_dot */
    return fabs(path->x_final - path->x_start) * 1.875 / (path->tf - path->t0);
}

void cc_flat_output(double sigma, const CcPathParams *path, double out[4]) { /* flat_output */
    double dx = path->x_final - path->x_start;
    double dy = path->y_final - path->y_start;
    double s[4];
    cc_quintic((sigma - path->x_start) / dx, s);
    double r = dy / dx;
    out[0] = path->y_start + dy * s[0];
    out[1] = r * s[1];
    out[2] = r * s[2] / dx;
    out[3] = r * s[3] / (dx * dx);
}

void cc_curvature(double dp, double d2p, double d3p, double out[2]) { /* curvature */
    double g = 1.0 + dp * dp;
    out[0] = d2p / (g * sqrt(g));
    out[1] = d3p / (g * sqrt(g)) - 3.0 * dp * d2p * d2p / (g * g * sqrt(g));
}

void cc_reference_angles(double t, const CcPathParams *path, double L, double out[2]) { /* reference_state */
    double sc[3], f[4], k[2];
    cc_time_scaling(t, path, sc);
    cc_flat_output(sc[0], path, f);
    cc_curvature(f[1], f[2], f[3], k);
    out[0] = atan(f[1]);
    out[1] = atan(L * k[0]);
}

/* ---- control.py ------------------------------------------------------------------------------------------------ */
/* error_state with the trigonometry of q given: the one body of cc_error_state and the control law */
static void error_state_trig(const double q[4], const CcPoseTrig *tr, double w1, double dw1, double sigma, double p,
                             double dp, double d2p, double L, double out[6]) {
    double c = tr->c;
    double s = tr->s;
    double k = tr->tan_phi / L * w1 * w1;
    out[0] = q[0] - sigma;
    out[1] = w1 * c - 1.0;
    out[2] = dw1 * c - s * k;
    out[3] = q[1] - p;
    out[4] = w1 * s - dp;
    out[5] = dw1 * s + c * k - d2p;
}

void cc_error_state(const double q[4], double w1, double dw1, double sigma, double p, double dp, double d2p,
                    double L, double out[6]) { /* error_state */
    CcPoseTrig tr;
    cc_pose_trig(q[2], q[3], &tr);
    error_state_trig(q, &tr, w1, dw1, sigma, p, dp, d2p, L, out);
}

/* linearizing_feedback with the trigonometry of (theta, phi) given */
static int linearizing_feedback_trig(const CcPoseTrig *tr, double w1, double dw1, double v1, double v2, double L,
                                     double out[2]) {
    if (w1 == 0.0) return CC_SINGULAR;
    double c = tr->c;
    double s = tr->s;
    double r = tr->tan_phi / L;
    double W1 = v1 * c + v2 * s + w1 * w1 * w1 * r * r;
    double cp = cos(tr->phi);
    double den = w1 * w1;
    if (den == 0.0) return CC_ZERO_DIVISION; /* Python: ZeroDivisionError */
    out[0] = W1;
    out[1] = L * (cp * cp) / den * (v2 * c - v1 * s - 3.0 * w1 * dw1 * r);
    return CC_OK;
}

int cc_linearizing_feedback(double theta, double phi, double w1, double dw1, double v1, double v2, double L,
                            double out[2]) { /* linearizing_feedback */
    CcPoseTrig tr;
    cc_pose_trig(theta, phi, &tr);
    return linearizing_feedback_trig(&tr, w1, dw1, v1, v2, L, out);
}

void cc_continuous_control(const double zeta[6], double k1, double k2, double k3, double out[2]) {
    out[0] = -k1 * zeta[2] - k2 * zeta[1] - k3 * zeta[0]; /* continuous_control */
    out[1] = -k1 * zeta[5] - k2 * zeta[4] - k3 * zeta[3];
}

void cc_sliding_surface(const double zeta[6], const double Z[2], double lambda1, double lambda2, double out[4]) {
    double s01 = zeta[2] + lambda2 * zeta[1] + lambda1 * zeta[0]; /* sliding_surface */
    double s02 = zeta[5] + lambda2 * zeta[4] + lambda1 * zeta[3];
    out[0] = s01, out[1] = s02, out[2] = s01 + Z[0], out[3] = s02 + Z[1];
}

void cc_integral_rate(const double zeta[6], const double vc[2], double lambda1, double lambda2, double out[2]) {
    out[0] = -(lambda1 * zeta[1] + lambda2 * zeta[2] + vc[0]); /* integral_rate */
    out[1] = -(lambda1 * zeta[4] + lambda2 * zeta[5] + vc[1]);
}

void cc_controller_time_scaling(double t, const CcControllerParams *p, double out[3]) { /* controller_time_scaling */
    if (p->remedy & CC_TIMING_LAW) cc_blended_time_scaling(t, &p->path, p->timing_blend, out);
    else cc_time_scaling(t, &p->path, out);
}

double cc_gain_schedule(double sigma_dot, const CcControllerParams *p) { /* gain_schedule */
    double ref = cc_peak_sigma_dot(&p->path);
    double floor_ = ref / p->gain_cap;
    double a = fabs(sigma_dot);
    return ref / (a > floor_ ? a : floor_);
}

void cc_discontinuous_control(double s1, double s2, double M1, double M2, double boundary_layer, double out[2]) {
    double a, b; /* discontinuous_control */
    if (boundary_layer > 0.0) {
        a = s1 / boundary_layer;
        b = s2 / boundary_layer;
        a = a > 1.0 ? 1.0 : (a < -1.0 ? -1.0 : a);
        b = b > 1.0 ? 1.0 : (b < -1.0 ? -1.0 : b);
    } else {
        a = s1 > 0.0 ? 1.0 : (s1 < 0.0 ? -1.0 : 0.0);
        b = s2 > 0.0 ? 1.0 : (s2 < 0.0 ? -1.0 : 0.0);
    }
    out[0] = -M1 * a;
    out[1] = -M2 * b;
}

int cc_evaluate_control_trig(double t, const double q[4], double w1, double dw1, const double Z_in[2],
                             const CcControllerParams *p, int initialize, const double *scaling, CcEvaluation *ev,
                             CcPoseTrig *trig) { /* evaluate_control */
    const CcPathParams *path = &p->path;
    double L = p->L;
    double sc[3];
    if (scaling == NULL) cc_controller_time_scaling(t, p, sc);
    else sc[0] = scaling[0], sc[1] = scaling[1], sc[2] = scaling[2];
    double sigma = sc[0], sigma_dot = sc[1];
    double f[4];
    cc_flat_output(sigma, path, f);
    double pp = f[0], dp = f[1], d2p = f[2], d3p = f[3];
    double zeta[6], vc[2], ss[4], Z[2] = {Z_in[0], Z_in[1]};
    CcPoseTrig tr; /* of q: error_state's and linearizing_feedback's, once */
    cc_pose_trig(q[2], q[3], &tr);
    error_state_trig(q, &tr, w1, dw1, sigma, pp, dp, d2p, L, zeta);
    cc_continuous_control(zeta, p->k1, p->k2, p->k3, vc);
    cc_sliding_surface(zeta, Z, p->lambda1, p->lambda2, ss);
    double s01 = ss[0], s02 = ss[1], s1 = ss[2], s2 = ss[3];
    if (initialize) {
        Z[0] = -s01, Z[1] = -s02;
        s1 = s01 + Z[0];
        s2 = s02 + Z[1];
    }
    double v1 = vc[0], v2 = vc[1];
    if (p->ismc) {
        double d[2];
        double M1 = p->M1, M2 = p->M2;
        if (p->remedy & CC_SCHEDULED_GAIN) {
            double rho = cc_gain_schedule(sigma_dot, p);
            M1 = M1 * rho;
            M2 = M2 * rho;
        }
        cc_discontinuous_control(s1, s2, M1, M2, p->boundary_layer, d);
        v1 += d[0];
        v2 += d[1];
    }
    if (p->feedforward) v2 += d3p;
    double W[2];
    int rc = linearizing_feedback_trig(&tr, w1, dw1, v1, v2, L, W);
    if (rc != CC_OK) return rc;
    if (trig != NULL) *trig = tr;
    ev->t = t;
    ev->sigma = sigma;
    ev->sigma_dot = sigma_dot;
    ev->u1 = w1 * sigma_dot;
    ev->u2 = W[1] * sigma_dot;
    ev->W1 = W[0];
    ev->w2 = W[1];
    memcpy(ev->zeta, zeta, sizeof zeta);
    ev->v[0] = v1, ev->v[1] = v2;
    ev->vc[0] = vc[0], ev->vc[1] = vc[1];
    ev->Z[0] = Z[0], ev->Z[1] = Z[1];
    ev->s[0] = s1, ev->s[1] = s2;
    cc_integral_rate(zeta, vc, p->lambda1, p->lambda2, ev->dZ);
    ev->x_r = sigma;
    ev->y_r = pp;
    double g = 1.0 + dp * dp;
    ev->theta_r = atan(dp);
    ev->phi_r = atan(L * d2p / (g * sqrt(g)));
    return CC_OK;
}

int cc_evaluate_control(double t, const double q[4], double w1, double dw1, const double Z[2],
                        const CcControllerParams *p, int initialize, const double *scaling, CcEvaluation *ev) {
    return cc_evaluate_control_trig(t, q, w1, dw1, Z, p, initialize, scaling, ev, NULL);
}

void cc_advance_controller_state(double w1, double dw1, const CcEvaluation *ev, double dsigma, double out[4]) {
    double W1 = ev->W1; /* advance_controller_state: (w1, dw1, Z1, Z2) */
    out[0] = w1 + dsigma * (dw1 + 0.5 * W1 * dsigma);
    out[1] = dw1 + W1 * dsigma;
    out[2] = ev->Z[0] + ev->dZ[0] * dsigma;
    out[3] = ev->Z[1] + ev->dZ[1] * dsigma;
}

void cc_initial_controller_state(const CcControllerParams *p, double out[2]) { /* initial_controller_state */
    double sc[3], f[4];
    cc_controller_time_scaling(p->path.t0, p, sc);
    cc_flat_output(sc[0], &p->path, f);
    double w1 = sqrt(1.0 + f[1] * f[1]);
    out[0] = w1;
    out[1] = f[1] * f[2] / w1;
}

void cc_controller_outputs(const CcEvaluation *ev, const double q[4], double out[10]) { /* controller_outputs */
    out[0] = ev->u1, out[1] = ev->u2, out[2] = ev->x_r, out[3] = ev->y_r, out[4] = ev->theta_r;
    out[5] = ev->phi_r, out[6] = q[0] - ev->x_r, out[7] = q[1] - ev->y_r, out[8] = ev->s[0], out[9] = ev->s[1];
}

int cc_loss_of_control(const double q[4], double w1, const CcEvaluation *ev, const CcControllerParams *p, char *msg,
                       size_t n) { /* loss_of_control */
    char a[32], b[32];
    double phi = q[3];
    if (!(fabs(phi) < p->max_steering)) {
        snprintf(msg, n, "|phi| = %s rad reached max_steering = %s rad", cc_repr(fabs(phi), a),
                 cc_repr(p->max_steering, b));
        return 1;
    }
    double e = q[2] - ev->theta_r;
    if (!(fabs(e) <= p->max_heading_error)) {
        snprintf(msg, n, "|theta - theta_r| = %s rad exceeds max_heading_error = %s rad", cc_repr(fabs(e), a),
                 cc_repr(p->max_heading_error, b));
        return 1;
    }
    if (!(fabs(w1) >= p->min_w1)) {
        snprintf(msg, n, "|w1| = %s fell below min_w1 = %s", cc_repr(fabs(w1), a), cc_repr(p->min_w1, b));
        return 1;
    }
    return 0;
}

/* ---- params.py: the conditions between parameters, with InvalidParameter's messages ------------------------- */
static int invalid(char *msg, size_t n, const char *flat, const char *value, const char *qualified,
                   const char *reason) {
    char why[1024];
    snprintf(why, sizeof why, "%s %s, got %s", qualified, reason, value);
    snprintf(msg, n, CC_MSG_INVALID_PARAMETER, flat, value, why); /* the catalogue's INVALID_PARAMETER */
    return 1;
}

int cc_check_plant(const CcPlantParams *p, char *msg, size_t n) {
    char v[32], w[32], reason[128];
    if (p->phi_max > 0.0 && !(fabs(p->phi0) <= p->phi_max)) {
        snprintf(reason, sizeof reason, "must lie within the steering stop phi_max = %s rad", cc_repr(p->phi_max, w));
        return invalid(msg, n, "phi0", cc_repr(p->phi0, v), "plant.phi0", reason);
    }
    return 0;
}

static int hurwitz_cubic(double a, double b, double c) { return a > 0.0 && b > 0.0 && c > 0.0 && a * b > c; }

int cc_check_controller(const CcControllerParams *p, char *msg, size_t n) {
    const CcPathParams *path = &p->path;
    char v[32], w[32], reason[256], tuple[128], a[32], b[32], c[32];
    /* PathParams.__post_init__ */
    if (!(path->tf > path->t0)) {
        snprintf(reason, sizeof reason, "must be > t0 = %s", cc_repr(path->t0, w));
        return invalid(msg, n, "tf", cc_repr(path->tf, v), "path.tf", reason);
    }
    double T = path->tf - path->t0;
    if (!(T * T > 0.0)) {
        snprintf(reason, sizeof reason, "must exceed t0 = %s by more than 1e-154 s", cc_repr(path->t0, w));
        return invalid(msg, n, "tf", cc_repr(path->tf, v), "path.tf", reason);
    }
    if (path->x_final == path->x_start) {
        snprintf(reason, sizeof reason, "must differ from x_start = %s (the path is parameterised as y = p(x))",
                 cc_repr(path->x_start, w));
        return invalid(msg, n, "x_final", cc_repr(path->x_final, v), "path.x_final", reason);
    }
    double dx = path->x_final - path->x_start;
    if (!(dx * dx > 0.0)) {
        snprintf(reason, sizeof reason, "must differ from x_start = %s by more than 1e-154 m", cc_repr(path->x_start, w));
        return invalid(msg, n, "x_final", cc_repr(path->x_final, v), "path.x_final", reason);
    }
    /* ControllerParams.__post_init__ (the single values' domains were checked when they were set) */
    if (!hurwitz_cubic(p->k1, p->k2, p->k3)) {
        snprintf(tuple, sizeof tuple, "(%s, %s, %s)", cc_repr(p->k1, a), cc_repr(p->k2, b), cc_repr(p->k3, c));
        return invalid(msg, n, "k1,k2,k3", tuple, "controller.k1,k2,k3",
                       "must make p^3 + k1 p^2 + k2 p + k3 Hurwitz (k1, k2, k3 > 0 and k1*k2 > k3)");
    }
    if (!(p->lambda2 > 0.0 && p->lambda1 > 0.0)) {
        snprintf(tuple, sizeof tuple, "(%s, %s)", cc_repr(p->lambda1, a), cc_repr(p->lambda2, b));
        return invalid(msg, n, "lambda1,lambda2", tuple, "controller.lambda1,lambda2",
                       "must make p^2 + lambda2 p + lambda1 Hurwitz (both > 0)");
    }
    /* planner.check_path */
    char repr[256], r[6][32];
    snprintf(repr, sizeof repr, "PathParams(t0=%s, tf=%s, x_start=%s, y_start=%s, x_final=%s, y_final=%s)",
             cc_repr(path->t0, r[0]), cc_repr(path->tf, r[1]), cc_repr(path->x_start, r[2]),
             cc_repr(path->y_start, r[3]), cc_repr(path->x_final, r[4]), cc_repr(path->y_final, r[5]));
    const int samples = 401;
    double worst_theta = 0.0, worst_phi = 0.0;
    for (int i = 0; i < samples; i++) {
        double t = path->t0 + (path->tf - path->t0) * (double)i / (double)(samples - 1);
        double ang[2];
        cc_reference_angles(t, path, p->L, ang);
        if (!(isfinite(ang[0]) && isfinite(ang[1]))) {
            snprintf(reason, sizeof reason, "gives a non-finite reference at t = %s", cc_repr(t, w));
            return invalid(msg, n, "path", repr, "controller.path", reason);
        }
        worst_theta = fmax(worst_theta, fabs(ang[0]));
        worst_phi = fmax(worst_phi, fabs(ang[1]));
    }
    double limit = 0.5 * PI * (1.0 - 1e-9);
    if (worst_theta >= limit)
        return invalid(msg, n, "path", repr, "controller.path", "needs |theta_r| < pi/2 along the planned path");
    if (worst_phi >= limit)
        return invalid(msg, n, "path", repr, "controller.path", "needs |phi_r| < pi/2 along the planned path");
    return 0;
}

/* ---- repr(float) ------------------------------------------------------------------------------------------------ */
/* The next decimal above e's in magnitude with as many digits ("%.*e" form: its last digit plus one, carried);
 * 0 if the carry would reach the exponent (a shorter form, found at a lower precision, then reads back already). */
static int next_decimal_up(char *e) {
    for (char *d = strchr(e, 'e') - 1; d >= e && *d != '-'; d--) {
        if (*d == '.')
            continue;
        if (*d < '9') {
            ++*d;
            return 1;
        }
        *d = '0';
    }
    return 0;
}

/* libc gives the digits: at each precision printf rounds x correctly, and the first precision whose digits read back
 * gives the shortest digits, the closest of them. One exception: at a power of 2 the doubles below x are twice as
 * close as those above, so the closest decimal can lie below x and not read back while the next one above does;
 * that one is then repr's. repr_layout.h lays the digits out. Messages only: the up to 17 tries cost nothing that
 * matters. */
char *cc_repr(double x, char buf[32]) {
    char e[40] = "", up[40];
    if (isfinite(x))
        for (int p = 1; p <= 17; p++) { /* the shortest precision that reads back as x */
            snprintf(e, sizeof e, "%.*e", p - 1, x);
            if (strtod(e, NULL) == x)
                break;
            memcpy(up, e, sizeof e);
            if (fabs(strtod(e, NULL)) < fabs(x) && next_decimal_up(up) && strtod(up, NULL) == x) {
                memcpy(e, up, sizeof e);
                break;
            }
        }
    *cc_repr_layout(buf, x, e) = '\0';
    return buf;
}
