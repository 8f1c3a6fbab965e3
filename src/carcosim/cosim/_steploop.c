/* carcosim's step kernel: the master's fixed-step loop over FMI 2.0 and FMI 3.0 co-simulation slaves, in C.
 *
 * The master (carcosim/cosim/execution.py) loads the FMUs with fmpy, instantiates and initializes them, and compiles the
 * exchange of one step into a plan: a list of operations on one row of doubles (the time, then each slave's
 * outputs and inputs). This kernel executes that plan for a range of steps, calling the FMUs' own fmi2SetReal,
 * fmi2GetReal and fmi2DoStep (an FMI 3.0 slave's fmi3SetFloat64, fmi3GetFloat64 and fmi3DoStep), and for Integer
 * and Boolean connections their set and get, through the function pointers fmpy's library handle gives, applies
 * the connections' maps and tables (unit conversions, transformations), the system's input table, and copies the row of
 * every communication point into the caller's block. It allocates nothing, and returns at the first failed call
 * or non-finite output with enough to name the culprit; Python raises the error. cosim/execution.py holds a loop in
 * Python with the same semantics, used when this file could not be compiled.
 *
 * Called through ctypes; the only Python API used is the module init that makes the file importable.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "fmi2FunctionTypes.h" /* the FMI 2.0 standard's types (fmu_src/fmi2_headers): the calls the kernel makes */
#include "fmi3FunctionTypes.h" /* and FMI 3.0's (fmu_src/fmi3_headers) */

/* one slave: its instance, its three functions (FMI 2.0's or FMI 3.0's, by fmi_version), the value references it
 * exchanges and where they sit in the row */
typedef struct {
    void *component;
    void *set_real;   /* fmi2SetRealTYPE or fmi3SetFloat64TYPE */
    void *get_real;   /* fmi2GetRealTYPE or fmi3GetFloat64TYPE */
    void *do_step;    /* fmi2DoStepTYPE or fmi3DoStepTYPE */
    const fmi2ValueReference *in_vr; /* fmi3ValueReference is the same 32-bit unsigned integer */
    const fmi2ValueReference *out_vr;
    int64_t n_in, n_out;
    int64_t in_off, out_off;
    int64_t fmi_version; /* 2 or 3 */
    /* the Integer and Boolean inputs and outputs: after the Reals in the row and in in_vr / out_vr, Integers first
     * (the counts below), then Booleans (the rest); their set and get (fmi2SetInteger, fmi2GetInteger,
     * fmi2SetBoolean, fmi2GetBoolean or FMI 3.0's Int32 and Boolean ones, NULL when none is exchanged), and a
     * scratch buffer of max(n_in, n_out) 4-byte values the conversions go through */
    void *set_int, *get_int, *set_bool, *get_bool;
    int64_t n_in_real, n_in_int, n_out_real, n_out_int;
    void *scratch;
} cc_slave;

enum { CC_COPY = 0, CC_SET = 1, CC_GET = 2, CC_STEP = 3, CC_MAP = 4, CC_TABLE = 5, CC_INPUT = 6 };

/* one operation: COPY row[a] = row[b]; MAP row[a] = row[b] * maps[2 slave] + maps[2 slave + 1] (a connection's unit
 * conversion and linear transformation, slave indexing the run's maps); TABLE row[a] = the target of row[b] in the
 * table at tables + slave (its number of entries, then (source, target) pairs; a value it does not list passes
 * unchanged: an Integer or Boolean mapping transformation); INPUT row[a] = column slave of the input table's row
 * of this step (the system's inputs, sampled at each communication point by the caller); SET, GET, STEP act on
 * slaves[slave] */
typedef struct {
    int64_t kind, slave, a, b;
} cc_op;

/* one call's arguments, fixed for a run: the slaves, the plan (pre and post), the row, the block the rows of the
 * communication points go to (its capacity in rows), the clock, and the optional timers (n_pre + n_post each) */
typedef struct {
    const cc_slave *slaves;
    int64_t n_slaves;
    const cc_op *pre;
    int64_t n_pre;
    const cc_op *post;
    int64_t n_post;
    double *row;
    int64_t row_len;
    double *block;
    int64_t block_rows;
    double start, step;
    int64_t n_steps;
    double *op_time;
    int64_t *op_count;
    const double *maps; /* (factor, offset) pairs of the MAP operations */
    const double *tables; /* the tables of the TABLE operations */
    const double *inputs; /* the input table: n_inputs values for each step 0 .. n_steps, row after row */
    int64_t n_inputs;
} cc_run;

/* where a range of steps ended */
typedef struct {
    int64_t rows;    /* rows copied into the block */
    int64_t n;       /* the step index of the failure (or the next index to run) */
    int64_t op;      /* failed operation: index into pre (< n_pre) or n_pre + index into post; -1 if none */
    int64_t status;  /* the FMI status it returned, -1 for a non-finite output (Python finds which), -2 for a
                        range of steps that does not fit the block (nothing was called), -3 for an FMI 3.0 step
                        that asked to terminate the simulation */
} cc_result;

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* The Integer, then the Boolean inputs of s set from the row (an Integer converted from its double exactly, a
 * Boolean true when non-zero), through the scratch buffer; the first status above warning, else the last. */
static int set_typed(const cc_slave *s, const double *row)
{
    const int64_t n_int = s->n_in_int, n_bool = s->n_in - s->n_in_real - s->n_in_int;
    const double *in = row + s->in_off + s->n_in_real;
    int status = 0;
    if (n_int > 0) {
        int32_t *v = s->scratch;
        for (int64_t i = 0; i < n_int; i++)
            v[i] = (int32_t)in[i];
        if (s->fmi_version == 3)
            status = ((fmi3SetInt32TYPE *)s->set_int)(s->component, s->in_vr + s->n_in_real, (size_t)n_int, v,
                                                      (size_t)n_int);
        else
            status = ((fmi2SetIntegerTYPE *)s->set_int)(s->component, s->in_vr + s->n_in_real, (size_t)n_int, v);
        if (status > 1)
            return status;
    }
    if (n_bool > 0) {
        const fmi2ValueReference *vr = s->in_vr + s->n_in_real + n_int;
        if (s->fmi_version == 3) {
            fmi3Boolean *v = s->scratch;
            for (int64_t i = 0; i < n_bool; i++)
                v[i] = in[n_int + i] != 0.0;
            status = ((fmi3SetBooleanTYPE *)s->set_bool)(s->component, vr, (size_t)n_bool, v, (size_t)n_bool);
        } else {
            int32_t *v = s->scratch;
            for (int64_t i = 0; i < n_bool; i++)
                v[i] = in[n_int + i] != 0.0;
            status = ((fmi2SetBooleanTYPE *)s->set_bool)(s->component, vr, (size_t)n_bool, v);
        }
    }
    return status;
}

/* The Integer, then the Boolean outputs of s read into the row (as doubles: an Integer exactly, a Boolean 0 or 1);
 * the first status above warning, else the last. */
static int get_typed(const cc_slave *s, double *row)
{
    const int64_t n_int = s->n_out_int, n_bool = s->n_out - s->n_out_real - s->n_out_int;
    double *out = row + s->out_off + s->n_out_real;
    int status = 0;
    if (n_int > 0) {
        int32_t *v = s->scratch;
        if (s->fmi_version == 3)
            status = ((fmi3GetInt32TYPE *)s->get_int)(s->component, s->out_vr + s->n_out_real, (size_t)n_int, v,
                                                      (size_t)n_int);
        else
            status = ((fmi2GetIntegerTYPE *)s->get_int)(s->component, s->out_vr + s->n_out_real, (size_t)n_int, v);
        if (status > 1)
            return status;
        for (int64_t i = 0; i < n_int; i++)
            out[i] = (double)v[i];
    }
    if (n_bool > 0) {
        const fmi2ValueReference *vr = s->out_vr + s->n_out_real + n_int;
        if (s->fmi_version == 3) {
            fmi3Boolean *v = s->scratch;
            status = ((fmi3GetBooleanTYPE *)s->get_bool)(s->component, vr, (size_t)n_bool, v, (size_t)n_bool);
            if (status > 1)
                return status;
            for (int64_t i = 0; i < n_bool; i++)
                out[n_int + i] = v[i] ? 1.0 : 0.0;
        } else {
            int32_t *v = s->scratch;
            status = ((fmi2GetBooleanTYPE *)s->get_bool)(s->component, vr, (size_t)n_bool, v);
            if (status > 1)
                return status;
            for (int64_t i = 0; i < n_bool; i++)
                out[n_int + i] = v[i] ? 1.0 : 0.0;
        }
    }
    return status;
}

/* returns 0, or 1 with res->status set */
static int run_op(const cc_slave *slaves, const double *maps, const double *tables, const double *inputs,
                  const cc_op *op, double *row, double t, double h, cc_result *res)
{
    const cc_slave *s;
    int status;
    switch (op->kind) {
    case CC_COPY:
        row[op->a] = row[op->b];
        return 0;
    case CC_MAP:
        row[op->a] = row[op->b] * maps[2 * op->slave] + maps[2 * op->slave + 1];
        return 0;
    case CC_INPUT:
        row[op->a] = inputs[op->slave];
        return 0;
    case CC_TABLE: {
        const double *table = tables + op->slave, x = row[op->b];
        const int64_t n = (int64_t)table[0];
        row[op->a] = x;
        for (int64_t i = 0; i < n; i++) {
            if (table[1 + 2 * i] == x) {
                row[op->a] = table[2 + 2 * i];
                break;
            }
        }
        return 0;
    }
    case CC_SET:
        s = slaves + op->slave;
        status = 0;
        if (s->n_in_real > 0) {
            if (s->fmi_version == 3)
                status = ((fmi3SetFloat64TYPE *)s->set_real)(s->component, s->in_vr, (size_t)s->n_in_real,
                                                             row + s->in_off, (size_t)s->n_in_real);
            else
                status = ((fmi2SetRealTYPE *)s->set_real)(s->component, s->in_vr, (size_t)s->n_in_real,
                                                          row + s->in_off);
        }
        if (status <= 1 && s->n_in > s->n_in_real)
            status = set_typed(s, row);
        break;
    case CC_GET:
        s = slaves + op->slave;
        status = 0;
        if (s->n_out_real > 0) {
            if (s->fmi_version == 3)
                status = ((fmi3GetFloat64TYPE *)s->get_real)(s->component, s->out_vr, (size_t)s->n_out_real,
                                                             row + s->out_off, (size_t)s->n_out_real);
            else
                status = ((fmi2GetRealTYPE *)s->get_real)(s->component, s->out_vr, (size_t)s->n_out_real,
                                                          row + s->out_off);
            if (status <= 1) {
                for (int64_t i = 0; i < s->n_out_real; i++) {
                    if (!isfinite(row[s->out_off + i])) {
                        res->status = -1;
                        return 1;
                    }
                }
            }
        }
        if (status <= 1 && s->n_out > s->n_out_real)
            status = get_typed(s, row);
        break;
    case CC_STEP:
        s = slaves + op->slave;
        if (s->fmi_version == 3) {
            fmi3Boolean event = false, terminate = false, early = false;
            fmi3Float64 last = t;
            status = ((fmi3DoStepTYPE *)s->do_step)(s->component, t, h, true, &event, &terminate, &early, &last);
            if (status <= 1 && terminate) {
                res->status = -3; /* terminateSimulation: the FMU cannot go on */
                return 1;
            }
        } else {
            status = ((fmi2DoStepTYPE *)s->do_step)(s->component, t, h, 1);
        }
        break;
    default:
        status = 3;
    }
    if (status > 1) { /* fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending */
        res->status = status;
        return 1;
    }
    return 0;
}

/* Run ops[0 .. n_ops - 1] at t over [t, t + h], each FMI call timed into op_time / op_count when they are given
 * (copies are not timed). Returns the index of the first failed operation, or -1. */
static int64_t run_ops(const cc_slave *slaves, const double *maps, const double *tables, const double *inputs,
                       const cc_op *ops, int64_t n_ops, double *row, double t, double h, double *op_time,
                       int64_t *op_count, cc_result *res)
{
    for (int64_t i = 0; i < n_ops; i++) {
        int failed;
        const int64_t kind = ops[i].kind;
        if (op_time != NULL && kind != CC_COPY && kind != CC_MAP && kind != CC_TABLE && kind != CC_INPUT) {
            const double t0 = now();
            failed = run_op(slaves, maps, tables, inputs, ops + i, row, t, h, res);
            op_time[i] += now() - t0;
            op_count[i]++;
        } else {
            failed = run_op(slaves, maps, tables, inputs, ops + i, row, t, h, res);
        }
        if (failed) {
            return i;
        }
    }
    return -1;
}

/* Steps n = n_from .. n_to - 1 (n_to <= n_steps + 1) of the run r: at t_n = start + n * step, run pre (the
 * exchange), copy the row into the block (row_len doubles a row), then, unless n == n_steps, run post (doStep of
 * each slave over [t_n, t_n + step], then the reads) with t_n. With op_time and op_count (pre's first), the
 * seconds spent in each FMI call, and the calls, are added to them. Returns 0, or 1 at the first failure (res
 * says where). The plan's indices were checked by the caller (cosim/kernel.py, check_plan) before the first
 * call; the block's capacity is checked here. */
int carcosim_run_steps(const cc_run *r, int64_t n_from, int64_t n_to, cc_result *res)
{
    const cc_slave *slaves = r->slaves;
    const double *maps = r->maps, *tables = r->tables;
    const cc_op *pre = r->pre, *post = r->post;
    const int64_t n_pre = r->n_pre, n_post = r->n_post, row_len = r->row_len, n_steps = r->n_steps;
    const double start = r->start, step = r->step;
    double *row = r->row, *block = r->block, *op_time = r->op_time;
    int64_t *op_count = r->op_count;
    double *post_time = op_time != NULL ? op_time + n_pre : NULL;
    int64_t *post_count = op_count != NULL ? op_count + n_pre : NULL;
    res->rows = 0;
    res->op = -1;
    res->status = 0;
    res->n = n_from;
    if (n_to - n_from > r->block_rows || n_from < 0 || n_to > n_steps + 1) {
        res->status = -2;
        return 1;
    }
    for (int64_t n = n_from; n < n_to; n++) {
        const double t = start + (double)n * step;
        int64_t failed;
        res->n = n;
        row[0] = t;
        /* the input table's row of step n (INPUT operations run in pre only) */
        const double *inputs = r->inputs != NULL ? r->inputs + n * r->n_inputs : NULL;
        failed = run_ops(slaves, maps, tables, inputs, pre, n_pre, row, t, step, op_time, op_count, res);
        if (failed >= 0) {
            res->op = failed;
            return 1;
        }
        memcpy(block + res->rows * row_len, row, (size_t)row_len * sizeof(double));
        res->rows++;
        if (n == n_steps) {
            continue;
        }
        failed = run_ops(slaves, maps, tables, NULL, post, n_post, row, t, step, post_time, post_count, res);
        if (failed >= 0) {
            res->op = n_pre + failed;
            return 1;
        }
    }
    res->n = n_to;
    return 0;
}

/* the layout of the structures above: cosim/kernel.py's ABI, which setup.py passes in; cosim/kernel.py refuses a
 * kernel built with another one */
#ifndef CARCOSIM_KERNEL_ABI
#error "CARCOSIM_KERNEL_ABI is defined by setup.py from cosim/kernel.py"
#endif
int carcosim_kernel_abi(void) { return CARCOSIM_KERNEL_ABI; }

/* the BLAKE2b-256 of the kernel's sources as built (setup.py defines it), so that a stale build is recognised */
#ifndef CARCOSIM_KERNEL_SOURCE
#define CARCOSIM_KERNEL_SOURCE "unknown"
#endif
const char *carcosim_kernel_source(void) { return CARCOSIM_KERNEL_SOURCE; }

/* The exit guard (carcosim.interrupts.arm_exit_guard): while a command has FMU code loaded, an exit() from C code
 * (an FMU's: exit(0) inside fmi2DoStep ended `carcosim run` with status 0 and no result) calls the command's
 * callback, which marks its folder failed, says so and ends the process with status 1; were the callback to return,
 * the process ends with status 1 here. No callback armed: the exit goes on as it was called. glibc's on_exit gives
 * the status exit() was called with; elsewhere atexit, and the status is unknown (-1). */
typedef void (*cc_exit_callback)(int status);
static cc_exit_callback volatile exit_callback = NULL;
static int exit_handler_registered = 0;

static void exit_guard(int status)
{
    cc_exit_callback cb = exit_callback;
    if (cb == NULL)
        return;
    exit_callback = NULL;
    cb(status);
    _exit(1);
}

#if defined(__GLIBC__)
static void exit_handler(int status, void *arg)
{
    (void)arg;
    exit_guard(status);
}
#else
static void exit_handler(void) { exit_guard(-1); }
#endif

/* arm the guard with cb, or disarm it (NULL); 0, or the error of registering the handler (then nothing is armed) */
int carcosim_guard_exit(cc_exit_callback cb)
{
    if (!exit_handler_registered && cb != NULL) {
#if defined(__GLIBC__)
        if (on_exit(exit_handler, NULL) != 0)
            return -1;
#else
        if (atexit(exit_handler) != 0)
            return -1;
#endif
        exit_handler_registered = 1;
    }
    exit_callback = cb;
    return 0;
}

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_steploop",
                                    "carcosim's step kernel, called through ctypes (carcosim_run_steps).", -1, NULL,
                                    NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__steploop(void) { return PyModule_Create(&module); }
