/* carcosim's native model implementation of the FMU contract (see native_model.h): the values of the parameters
 * and inputs, their checks, the FMU state's payload, over the model's hooks (model.c), with the messages of the
 * Python implementation (fmu_src/python_runtime/python_model.c), so that both flavours of an FMU answer every call
 * alike.
 *
 * - A parameter value of the wrong kind or outside its domain is refused by the set call that sets it (ST_ERROR,
 *   the message names the variable and the value); conditions between parameters when the set is next used
 *   (entering initialization at the latest).
 * - A restored or deserialized state is checked like a set of new values: every parameter within its domain, the
 *   set valid as a whole.
 * - Any number of instances in one process; no global of its own. Nothing but libc and libm.
 */
#include "guid.h" /* MODEL_GUID, MODEL_TAG */
#define CARCOSIM_VARIABLE_TABLE
#include "native_model.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef CARCOSIM_VERSION
#define CARCOSIM_VERSION "unknown"
#endif

#if defined(__GNUC__) && !defined(_WIN32)
__attribute__((visibility("default")))
#endif
const char carcosim_runtime_info[] = "carcosim native model " MODEL_NAME " " CARCOSIM_VERSION;

const unsigned cc_instance_tag = MODEL_TAG; /* each model its own (guid.h) */
const char cc_blob_magic[4] = {'C', 'C', 'N', '1'};
const uint32_t cc_blob_word = N_VARIABLES;  /* a state of a model with other variables is refused */

/* an FMU state's payload: the values and the model's state */
typedef struct {
    double real[N_VARIABLES];
    int integer[N_VARIABLES];
    int boolean[N_VARIABLES];
    ModelState m;
} Payload;

static NativeInstance *native(const CcInstance *c) { return (NativeInstance *)c->impl; }

/* ---- values ---------------------------------------------------------------------------------------------------- */
static void set_defaults(NativeInstance *c) {
    for (int i = 0; i < N_VARIABLES; i++) {
        const VariableInfo *v = &VARIABLES[i];
        c->real[i] = 0.0, c->integer[i] = 0, c->boolean[i] = 0;
        if (v->causality == C_OUTPUT) continue;
        if (v->type == T_REAL) c->real[i] = v->start;
        else if (v->type == T_INTEGER) c->integer[i] = (int)v->start;
        else if (v->type == T_BOOLEAN) c->boolean[i] = v->start != 0.0;
    }
}

static void repr_value(int type, double x, char buf[32]) {
    if (type == T_REAL) cc_repr(x, buf);
    else if (type == T_INTEGER) snprintf(buf, 32, "%d", (int)x);
    else strcpy(buf, x != 0.0 ? "True" : "False");
}

/* check_kind and Domain.check of core.params for one parameter value: 0, or 1 with SlaveError's message (the
 * catalogue's INVALID_PARAMETER) */
static int refuse_parameter(const VariableInfo *v, double x, char *msg) {
    char r[32], reason[MESSAGE_SIZE / 2];
    repr_value(v->type, x, r);
    int ok = (!v->has_lo || (v->lo_open ? x > v->lo : x >= v->lo)) &&
             (!v->has_hi || (v->hi_open ? x < v->hi : x <= v->hi));
    if (v->type == T_REAL && !isfinite(x)) snprintf(reason, sizeof reason, "%s must be finite, got %s", v->name, r);
    else if (!ok) snprintf(reason, sizeof reason, "%s %s, got %s", v->name, v->reason, r);
    else return 0;
    snprintf(msg, MESSAGE_SIZE, CC_MSG_INVALID_PARAMETER, v->name, r, reason);
    return 1;
}

/* the generated table: a value reference is its index */
const char *cc_impl_variable(const CcInstance *c, CcRef vr, int *type, int *causality, int *variability) {
    (void)c;
    if (vr >= N_VARIABLES) return NULL;
    const VariableInfo *v = &VARIABLES[vr];
    *type = v->type, *causality = v->causality, *variability = v->variability;
    return v->name;
}

CcRef cc_impl_variable_count(const CcInstance *c) {
    (void)c;
    return N_VARIABLES;
}

/* ---- instances --------------------------------------------------------------------------------------------- */
CcStatus cc_impl_instantiate(CcInstance *c, const char *call, const char *token, const char *resources,
                             const char *resources_text, int visible) {
    (void)resources, (void)resources_text, (void)visible; /* no resources needed */
    if (token == NULL || strcmp(token, MODEL_GUID) != 0) {
        cc_logc(c, ST_ERROR, CC_MSG_WRONG_GUID_CATEGORY, CC_MSG_WRONG_GUID, call, token ? token : "(null)",
                MODEL_GUID);
        return ST_ERROR;
    }
    NativeInstance *n = calloc(1, sizeof *n);
    if (n == NULL) return ST_ERROR;
    c->impl = n;
    set_defaults(n);
    model_reset(n);
    return ST_OK;
}

void cc_impl_free(CcInstance *c) {
    free(c->impl);
    c->impl = NULL;
}

CcStatus cc_impl_reset(CcInstance *c, const char *call) {
    (void)call;
    set_defaults(native(c));
    model_reset(native(c));
    return ST_OK;
}

CcStatus cc_impl_setup(CcInstance *c, const char *call, int tolerance_defined, double tolerance, double start,
                       int stop_defined, double stop) {
    (void)call, (void)tolerance_defined, (void)tolerance, (void)stop_defined, (void)stop;
    model_setup_experiment(native(c), start);
    return ST_OK;
}

static CcStatus ensure(CcInstance *c, const char *call) {
    char msg[MESSAGE_SIZE];
    if (model_ensure(native(c), msg) != 0) { /* a set of parameters that is not valid as a whole */
        cc_logc(c, ST_ERROR, CC_MSG_INVALID_PARAMETER_CATEGORY, "%s: %s", call, msg);
        return ST_ERROR;
    }
    return ST_OK;
}

CcStatus cc_impl_enter_initialization(CcInstance *c, const char *call) { return ensure(c, call); }
CcStatus cc_impl_exit_initialization(CcInstance *c, const char *call) { return ensure(c, call); }

CcStatus cc_impl_terminate(CcInstance *c, const char *call) {
    (void)c, (void)call;
    return ST_OK;
}

/* ---- get and set ------------------------------------------------------------------------------------------- */
CcStatus cc_impl_get(CcInstance *cc, const char *call, int type, const CcRef vr[], size_t nvr, void *values) {
    NativeInstance *c = native(cc);
    char msg[MESSAGE_SIZE];
    for (size_t i = 0; i < nvr; i++) {
        CcRef r = vr[i];
        if (type == T_REAL) {
            double x = c->real[r];
            if (VARIABLES[r].causality == C_OUTPUT && model_get_output(c, r, &x, msg) != 0) { /* the set refused */
                cc_logc(cc, ST_ERROR, CC_MSG_INVALID_PARAMETER_CATEGORY, "%s: %s", call, msg);
                return ST_ERROR;
            }
            ((double *)values)[i] = x;
        } else if (type == T_INTEGER) {
            ((int32_t *)values)[i] = c->integer[r];
        } else {
            ((int *)values)[i] = c->boolean[r] ? 1 : 0;
        }
    }
    return ST_OK;
}

/* Set the values one by one, as pythonfmu's slaves do: a refused value stops the call, those before it are set. */
CcStatus cc_impl_set(CcInstance *cc, const char *call, int type, const CcRef vr[], size_t nvr, const void *values) {
    NativeInstance *c = native(cc);
    char msg[MESSAGE_SIZE];
    for (size_t i = 0; i < nvr; i++) {
        CcRef r = vr[i];
        const VariableInfo *v = &VARIABLES[r];
        double x = type == T_REAL ? ((const double *)values)[i]
                 : type == T_INTEGER ? (double)((const int32_t *)values)[i]
                 : (double)(((const int *)values)[i] != 0);
        if (v->causality == C_PARAMETER && refuse_parameter(v, x, msg)) {
            cc_logc(cc, ST_ERROR, CC_MSG_INVALID_PARAMETER_CATEGORY, "%s: %s", call, msg);
            return ST_ERROR;
        }
        if (type == T_REAL) c->real[r] = x;
        else if (type == T_INTEGER) c->integer[r] = ((const int32_t *)values)[i];
        else c->boolean[r] = x != 0.0;
        if (v->causality == C_PARAMETER) model_parameter_changed(c);
        else model_input_changed(c);
    }
    return ST_OK;
}

/* ---- stepping ---------------------------------------------------------------------------------------------- */
CcStatus cc_impl_do_step(CcInstance *c, const char *call, double t, double h) {
    char msg[MESSAGE_SIZE];
    native(c)->category = NULL;
    CcStatus st = model_do_step(native(c), t, h, msg);
    if (st == ST_DISCARD) {
        cc_emit(c, ST_DISCARD, native(c)->category, msg); /* the catalogue's message, under its category */
    } else if (st != ST_OK) { /* the parameters, refused as a set */
        cc_logc(c, ST_ERROR, CC_MSG_INVALID_PARAMETER_CATEGORY, "%s: %s", call, msg);
        st = ST_ERROR;
    }
    return st;
}

/* ---- FMU state --------------------------------------------------------------------------------------------- */
CcStatus cc_impl_save(CcInstance *cc, const char *call, void **data) {
    (void)call;
    Payload *p = *data != NULL ? (Payload *)*data : malloc(sizeof *p);
    if (p == NULL) return ST_ERROR;
    NativeInstance *c = native(cc);
    memcpy(p->real, c->real, sizeof p->real);
    memcpy(p->integer, c->integer, sizeof p->integer);
    memcpy(p->boolean, c->boolean, sizeof p->boolean);
    p->m = c->m;
    *data = p;
    return ST_OK;
}

/* Restore p into c after checking it as hostile: every parameter within its domain, the set valid as a whole. */
static CcStatus restore(CcInstance *cc, NativeInstance *c, const char *call, const Payload *p) {
    char msg[MESSAGE_SIZE];
    for (int i = 0; i < N_VARIABLES; i++) {
        const VariableInfo *v = &VARIABLES[i];
        if (v->causality != C_PARAMETER) continue;
        double x = v->type == T_REAL ? p->real[i] : v->type == T_INTEGER ? (double)p->integer[i] : p->boolean[i];
        if ((v->type == T_BOOLEAN && p->boolean[i] != 0 && p->boolean[i] != 1) || refuse_parameter(v, x, msg)) {
            cc_logc(cc, ST_ERROR, CC_MSG_INVALID_STATE_VALUE_CATEGORY, "%s: " CC_MSG_INVALID_STATE_VALUE, call,
                    v->name);
            return ST_ERROR;
        }
    }
    NativeInstance backup = *c;
    memcpy(c->real, p->real, sizeof c->real);
    memcpy(c->integer, p->integer, sizeof c->integer);
    memcpy(c->boolean, p->boolean, sizeof c->boolean);
    c->m = p->m;
    if (model_restored(c, msg) != 0) {
        *c = backup;
        cc_logc(cc, ST_ERROR, CC_MSG_INVALID_PARAMETER_CATEGORY, "%s: %s", call, msg);
        return ST_ERROR;
    }
    return ST_OK;
}

CcStatus cc_impl_restore(CcInstance *c, const char *call, const void *data) {
    return restore(c, native(c), call, (const Payload *)data);
}

void cc_impl_release(CcInstance *c, void *data) {
    (void)c;
    free(data);
}

CcStatus cc_impl_payload_size(CcInstance *c, const char *call, void *data, size_t *size) {
    (void)c, (void)call, (void)data;
    *size = sizeof(Payload);
    return ST_OK;
}

CcStatus cc_impl_write_payload(CcInstance *c, const char *call, void *data, unsigned char *out, size_t size) {
    (void)c, (void)call;
    memcpy(out, data, size);
    return ST_OK;
}

CcStatus cc_impl_read_payload(CcInstance *c, const char *call, uint32_t word, const unsigned char *bytes,
                              size_t size, void **data) {
    if (word != N_VARIABLES || size != sizeof(Payload)) {
        cc_not_serialized(c, call, CC_BLOB_HEADER + size);
        return ST_ERROR;
    }
    Payload *p = malloc(sizeof *p);
    if (p == NULL) return ST_ERROR;
    memcpy(p, bytes, sizeof *p);
    /* checked as a restore will check it, on a scratch instance, so that a bad state is refused here */
    NativeInstance *scratch = malloc(sizeof *scratch);
    if (scratch == NULL) {
        free(p);
        return ST_ERROR;
    }
    *scratch = *native(c);
    CcStatus st = restore(c, scratch, call, p);
    free(scratch);
    if (st != ST_OK) {
        free(p);
        return st;
    }
    *data = p;
    return ST_OK;
}
