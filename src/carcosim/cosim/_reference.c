/* The monolithic reference simulation in C: reference.py's simulate_sampled, step for step, on the native FMUs'
 * own equations (fmu_src/native/carcosim_core.c, compiled into this kernel; no further copy of them).
 *
 * The loop is the sampled-data loop of reference.py with the same order of operations: at each communication point
 * the controller samples the plant's pose (Gauss-Seidel), or, in Jacobi, gives the output evaluated with the
 * previous pose and then samples the new one; the plant holds the controller's output over the step. Each
 * block's state and evaluation follow CarPlantModel and IsmcControllerModel (core/plant.py, core/control.py) as the
 * native FMUs' model.c files do. Where the plant step would compute again what this loop has (the disturbance terms
 * at a time whose bits the previous step's end had, the trigonometry of the pose the controller just evaluated),
 * it takes the value instead (cc_plant_step_memo), and so does it with the disturbance terms a tape holds
 * (CcTermsTape: those another reference of the same perturbation computed at times of the same bits, as the modes
 * of a sweep's realization do): the same numbers, fewer calls to libm. The time scaling the controller's step
 * computed for its end is the next evaluation's. reference.py stays the executable specification:
 * tests/test_reference.py compares the two engines' results.csv bytes on every built-in scenario and on random
 * parameter sets, with and without a tape.
 *
 * What this loop does not reproduce it hands back (CC_REF_PYTHON) and Python runs the scenario itself: a singular
 * law (w1 = 0, or w1^2 underflowing), and any non-finite value in a row or the state, where Python's math functions
 * may raise (math.sin(inf), an overflow) where C's return NaN or inf. A loss of control
 * (control.loss_of_control) is reproduced: the rows up to it, and its message.
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "carcosim_core.h"

enum { CC_REF_OK = 0, CC_REF_LOST = 1, CC_REF_PYTHON = 2, CC_REF_CANCELLED = 3 };

#define CANCEL_EVERY 1024 /* steps between two looks at the cancel flag */

#define ROW_COLUMNS 21 /* io/results.py's COLUMNS: t, the plant's pose and inputs, the controller's outputs, its pose */

static int finite4(const double q[4]) { return isfinite(q[0]) && isfinite(q[1]) && isfinite(q[2]) && isfinite(q[3]); }

/* IsmcControllerModel's state */
typedef struct {
    const CcControllerParams *p;
    double q[4], time, w1, dw1, Z[2];
    double scaling[3]; /* cc_time_scaling at time, when have_scaling: the step computed it for its end */
    int started, ev_valid, have_scaling;
    CcEvaluation ev;
    CcPoseTrig trig; /* of q, from the evaluation: the plant's first stage takes it when it starts from q */
} Controller;

/* IsmcControllerModel.evaluation(): CC_OK, or why the law cannot be evaluated */
static int evaluation(Controller *c) {
    if (c->ev_valid) return CC_OK;
    int rc = cc_evaluate_control_trig(c->time, c->q, c->w1, c->dw1, c->Z, c->p, !c->started,
                                      c->have_scaling ? c->scaling : NULL, &c->ev, &c->trig);
    if (rc == CC_OK) c->ev_valid = 1;
    return rc;
}

static void set_pose(Controller *c, const double q[4]) {
    memcpy(c->q, q, sizeof c->q);
    c->ev_valid = 0;
}

/* Where the loop's rows go: into rows ((n_steps + 1) x 21), or, with rows NULL, each compared with the row of a
 * co-simulation (its plant.x and plant.y at x[n * stride] and y[n * stride], n < cmp_rows) and dropped. */
typedef struct {
    double *rows;
    const double *x, *y;
    int64_t stride, cmp_rows;
    double dev; /* max |x - x_ref|, |y - y_ref| so far; NaN once a difference is NaN (numpy's max) */
} Sink;

static int reference_loop(const CcPlantParams *pp, const CcControllerParams *cp, double t0, double h,
                          int64_t n_steps, int jacobi, Sink *sink, int64_t *rows_done, char *msg, int64_t msg_size,
                          const volatile int *cancel, CcTermsTape *tape) {
    double q_plant[4] = {pp->x0, pp->y0, pp->theta0, pp->phi0};
    const double ext[4] = {0.0, 0.0, 0.0, 0.0};
    Controller c;
    memset(&c, 0, sizeof c);
    c.p = cp;
    c.q[0] = cp->path.x_start, c.q[1] = cp->path.y_start, c.q[2] = 0.0, c.q[3] = 0.0;
    c.time = cp->path.t0;
    double s[2];
    cc_initial_controller_state(cp, s);
    c.w1 = s[0], c.dw1 = s[1], c.Z[0] = 0.0, c.Z[1] = 0.0;
    CcPlantMemo memo; /* what the plant step need not compute again: see carcosim_core.h */
    memset(&memo, 0, sizeof memo);
    if (tape != NULL) {
        cc_tape_begin(tape, &pp->perturbation, &pp->actuator);
        memo.tape = tape;
    }
    *rows_done = 0;
    if (msg_size > 0) msg[0] = '\0';
    for (int64_t n = 0; n <= n_steps; n++) {
        if (cancel != NULL && n % CANCEL_EVERY == 0 && *cancel) return CC_REF_CANCELLED;
        const double t = t0 + (double)n * h;
        CcEvaluation ev_out;
        double q_seen[4];
        if (jacobi && n > 0) {
            if (evaluation(&c) != CC_OK) return CC_REF_PYTHON; /* the output read after the previous step */
            ev_out = c.ev;
            memcpy(q_seen, c.q, sizeof q_seen);
            set_pose(&c, q_plant);
            if (evaluation(&c) != CC_OK) return CC_REF_PYTHON;
        } else {
            set_pose(&c, q_plant);
            if (evaluation(&c) != CC_OK) return CC_REF_PYTHON;
            ev_out = c.ev;
            memcpy(q_seen, c.q, sizeof q_seen);
        }
        const double u[2] = {ev_out.u1, ev_out.u2};
        double scratch[ROW_COLUMNS];
        double *row = sink->rows != NULL ? sink->rows + n * ROW_COLUMNS : scratch; /* make_row */
        row[0] = t;
        memcpy(row + 1, q_plant, 4 * sizeof(double));
        row[5] = u[0], row[6] = u[1];
        cc_controller_outputs(&ev_out, q_seen, row + 7);
        memcpy(row + 17, c.q, 4 * sizeof(double));
        for (int i = 0; i < ROW_COLUMNS; i++)
            if (!isfinite(row[i])) return CC_REF_PYTHON; /* where Python may have raised instead */
        if (sink->rows == NULL && n < sink->cmp_rows) {
            double dx = fabs(sink->x[n * sink->stride] - row[1]), dy = fabs(sink->y[n * sink->stride] - row[2]);
            if (isnan(dx) || isnan(dy)) sink->dev = NAN;
            else if (!isnan(sink->dev)) sink->dev = fmax(sink->dev, fmax(dx, dy));
        }
        *rows_done = n + 1;
        if (n == n_steps) break;
        if (cc_loss_of_control(c.q, c.w1, &c.ev, cp, msg, (size_t)msg_size)) return CC_REF_LOST;
        /* IsmcControllerModel.step */
        const double t_end = t + h;
        double next[4];
        cc_controller_time_scaling(t_end, cp, c.scaling); /* the next evaluation's, at t_end */
        cc_advance_controller_state(c.w1, c.dw1, &c.ev, c.scaling[0] - c.ev.sigma, next);
        c.w1 = next[0], c.dw1 = next[1], c.Z[0] = next[2], c.Z[1] = next[3];
        c.started = 1;
        c.time = t_end;
        c.have_scaling = 1;
        c.ev_valid = 0;
        /* CarPlantModel.step */
        double q_next[4];
        memo.have_trig = 1, memo.trig = c.trig; /* the last evaluation's pose: q_plant (both couplings) */
        cc_plant_step_memo(t, h, q_plant, u, pp->L, &pp->perturbation, pp->substeps, ext, &pp->actuator,
                           pp->phi_max, &memo, q_next);
        if (!finite4(q_next)) return CC_REF_PYTHON;
        memcpy(q_plant, q_next, sizeof q_plant);
    }
    return CC_REF_OK;
}

/* simulate_sampled of the scenario (pp, cp, start t0, step h, n_steps steps): rows (n_steps + 1) x 21 doubles in
 * io/results.py's column order, *rows_done of them written. Returns CC_REF_OK; CC_REF_LOST with the loss of
 * control's reason in msg (the rows up to its communication point written); CC_REF_PYTHON (see above); or
 * CC_REF_CANCELLED once *cancel (when not NULL) is found non-zero, every CANCEL_EVERY steps: the caller runs it on
 * a thread of its own and stops it so. tape: NULL, or the tape of disturbance terms this pass reads and records
 * (no other thread's meanwhile). */
int carcosim_reference(const CcPlantParams *pp, const CcControllerParams *cp, double t0, double h, int64_t n_steps,
                       int jacobi, double *rows, int64_t *rows_done, char *msg, int64_t msg_size,
                       const volatile int *cancel, CcTermsTape *tape) {
    Sink sink = {rows, NULL, NULL, 0, 0, 0.0};
    return reference_loop(pp, cp, t0, h, n_steps, jacobi, &sink, rows_done, msg, msg_size, cancel, tape);
}

/* The same loop, its rows compared with a co-simulation's instead of kept (the check agrees_with_reference without
 * the 21 columns of the reference in memory): *dev = max over n < min(cmp_rows, *rows_done) of |x[n * stride] -
 * x_ref|, |y[n * stride] - y_ref| (0 over no rows, NaN when a difference is NaN), the same statuses and message,
 * the same tape. */
int carcosim_reference_deviation(const CcPlantParams *pp, const CcControllerParams *cp, double t0, double h,
                                 int64_t n_steps, int jacobi, const double *x, const double *y, int64_t stride,
                                 int64_t cmp_rows, double *dev, int64_t *rows_done, char *msg, int64_t msg_size,
                                 CcTermsTape *tape) {
    Sink sink = {NULL, x, y, stride, cmp_rows, 0.0};
    int rc = reference_loop(pp, cp, t0, h, n_steps, jacobi, &sink, rows_done, msg, msg_size, NULL, tape);
    *dev = sink.dev;
    return rc;
}

/* A tape of disturbance terms (carcosim_core.h's CcTermsTape) the references of one process share: the runs of a
 * sweep's realization in its several modes step the same perturbation over the same times. NULL when out of
 * memory (the references then compute every term). It lives as long as the process (cosim/kernel.py). */
CcTermsTape *carcosim_tape_new(int64_t cap) { return cc_tape_new((long long)cap); }

/* The last pass's entries read back and computed, and the entries the tape holds */
void carcosim_tape_counts(const CcTermsTape *tape, int64_t out[3]) {
    out[0] = tape->read, out[1] = tape->computed, out[2] = tape->len;
}
