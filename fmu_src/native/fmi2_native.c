/* carcosim's native FMI 2.0 co-simulation layer (see fmi2_native.h): the state machine, the variability rules,
 * the checks of every value set, logging, FMU state, with the messages of carcosim's Python runtime
 * (fmu_src/python_runtime/fmi2_python.c), so that both flavours of an FMU answer every call alike.
 *
 * - A call in the wrong state, an unknown value reference, a variable of the wrong type, a fixed parameter set
 *   after initialization, a doStep whose time is not the FMU's time, a non-positive step: fmi2Error with a
 *   message naming the call; the instance stays as it was. The model is never called in a state FMI forbids.
 * - A parameter value of the wrong kind or outside its domain is refused by the fmi2Set* call that sets it
 *   (fmi2Error, the message names the variable and the value); conditions between parameters when the set is
 *   next used (fmi2EnterInitializationMode at the latest).
 * - Messages of status warning and above always reach the logger; fmi2OK messages only with logging on.
 * - Any number of instances in one process; the one global is fmi2_common.h's list of live instances, against
 *   which every instance pointer is checked before use. Nothing but libc and libm.
 */
#include "guid.h" /* MODEL_GUID, MODEL_TAG */
#define CARCOSIM_VARIABLE_TABLE
#define FMI2_COMMON_IMPLEMENTATION
#define INSTANCE_MAGIC MODEL_TAG            /* each model its own (guid.h) */
#define STATE_MAGIC (MODEL_TAG ^ 0x20202020u) /* the same letters, the other case */
#include "fmi2_native.h"

#include <math.h>
#include <stdarg.h>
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
#ifdef CARCOSIM_FMI2_INTERNAL
const char carcosim_runtime_info[] = "carcosim native FMI 3.0 " MODEL_NAME " " CARCOSIM_VERSION;

/* The environment the FMI 3.0 layer gave fmi2Instantiate, or NULL when comp is not a live instance of this library
 * (checked before it is read, as every call here checks it). */
void *carcosim_instance_environment(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    return fmi2_is_instance(c) && c->magic == INSTANCE_MAGIC ? c->env : NULL;
}
#else
const char carcosim_runtime_info[] = "carcosim native FMI 2.0 " MODEL_NAME " " CARCOSIM_VERSION;
#endif

#define BLOB_MAGIC "CCN1"          /* serialized FMU state: magic, the number of variables, the saved state */
#define BLOB_HEADER 8

typedef struct {
    unsigned magic;
    double time;
    double real[N_VARIABLES];
    int integer[N_VARIABLES];
    int boolean[N_VARIABLES];
    ModelState m;
} SavedState;

#define checked(comp, call, mask) ((Instance *)fmi2_checked(comp, call, mask))

/* ---- values ---------------------------------------------------------------------------------------------------- */
static void set_defaults(Instance *c) {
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

/* check_kind and Domain.check of core.params for one parameter value: 0, or 1 with SlaveError's message */
static int refuse_parameter(const VariableInfo *v, double x, char *msg) {
    char r[32];
    repr_value(v->type, x, r);
    if (v->type == T_REAL && !isfinite(x)) {
        snprintf(msg, MESSAGE_SIZE, "invalid parameter %s = %s: %s must be finite, got %s", v->name, r, v->name, r);
        return 1;
    }
    int ok = (!v->has_lo || (v->lo_open ? x > v->lo : x >= v->lo)) &&
             (!v->has_hi || (v->hi_open ? x < v->hi : x <= v->hi));
    if (!ok) {
        snprintf(msg, MESSAGE_SIZE, "invalid parameter %s = %s: %s %s, got %s", v->name, r, v->name, v->reason, r);
        return 1;
    }
    return 0;
}

/* fmi2_check_refs's view of the generated table: a value reference is its index */
static const char *lookup(void *c, fmi2ValueReference vr, int *type, int *causality, int *variability) {
    (void)c;
    if (vr >= N_VARIABLES) return NULL;
    const VariableInfo *v = &VARIABLES[vr];
    *type = v->type, *causality = v->causality, *variability = v->variability;
    return v->name;
}

/* ---- instances --------------------------------------------------------------------------------------------- */
fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)fmuResourceLocation, (void)visible; /* no resources needed */
    const char *name = instanceName ? instanceName : "";
    if (fmuGUID == NULL || strcmp(fmuGUID, MODEL_GUID) != 0) {
        log_raw(functions, name, fmi2Error, "fmi2Instantiate: the GUID %s is not this FMU's (%s): the model "
                "description and the binary belong to different FMUs", fmuGUID ? fmuGUID : "(null)", MODEL_GUID);
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        log_raw(functions, name, fmi2Error, "fmi2Instantiate: this FMU supports co-simulation only");
        return NULL;
    }
    Instance *c = calloc(1, sizeof *c);
    if (c == NULL) return NULL;
    c->name = malloc(strlen(name) + 1);
    if (c->name != NULL) strcpy(c->name, name);
    if (c->name == NULL) {
        free(c);
        return NULL;
    }
    if (fmi2_register_instance(c) != 0) {
        free(c->name);
        free(c);
        return NULL;
    }
    c->magic = INSTANCE_MAGIC;
    c->logger = functions ? functions->logger : NULL;
    c->env = functions ? functions->componentEnvironment : NULL;
    c->logging_on = loggingOn ? 1 : 0;
    c->state = S_INSTANTIATED;
    set_defaults(c);
    model_reset(c);
    return c;
}

void fmi2FreeInstance(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!fmi2_unregister_instance(c)) return; /* NULL, freed already, or not an instance of this FMU */
    fmi2_free_all_states(c, NULL);           /* the states it still holds hold nothing else */
    fmi2_clear_tag(&c->magic);
    free(c->name);
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined, (void)tolerance;
    Instance *c = checked(comp, "fmi2SetupExperiment", M_SETUP_EXPERIMENT);
    if (c == NULL) return fmi2Error;
    if (fmi2_check_setup((Fmi2Common *)c, startTime, stopTimeDefined, stopTime) != 0) return fmi2Error;
    model_setup_experiment(c, startTime);
    c->time = startTime;
    return fmi2OK;
}

static fmi2Status transition(fmi2Component comp, const char *call, int mask, int next, int build) {
    Instance *c = checked(comp, call, mask);
    if (c == NULL) return fmi2Error;
    char msg[MESSAGE_SIZE];
    if (build && model_ensure(c, msg) != 0) {
        logf_(c, fmi2Error, "%s: %s", call, msg);
        return fmi2Error;
    }
    c->state = next;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    return transition(c, "fmi2EnterInitializationMode", M_ENTER_INITIALIZATION, S_INITIALIZATION, 1);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    return transition(c, "fmi2ExitInitializationMode", M_EXIT_INITIALIZATION, S_STEP_COMPLETE, 1);
}

fmi2Status fmi2Terminate(fmi2Component c) { return transition(c, "fmi2Terminate", M_TERMINATE, S_TERMINATED, 0); }

fmi2Status fmi2Reset(fmi2Component comp) {
    Instance *c = checked(comp, "fmi2Reset", M_RESET);
    if (c == NULL) return fmi2Error;
    set_defaults(c);
    model_reset(c);
    c->state = S_INSTANTIATED;
    c->time = 0.0;
    return fmi2OK;
}

/* ---- get and set ------------------------------------------------------------------------------------------- */
static fmi2Status get_values(fmi2Component comp, const char *call, int type, const fmi2ValueReference vr[],
                             size_t nvr, void *values) {
    Instance *c = checked(comp, call, M_GET);
    if (c == NULL) return fmi2Error;
    if (fmi2_check_refs(c, call, vr, nvr, values, type, 0, lookup) != 0) return fmi2Error;
    char msg[MESSAGE_SIZE];
    for (size_t i = 0; i < nvr; i++) {
        fmi2ValueReference r = vr[i];
        if (type == T_REAL) {
            double x = c->real[r];
            if (VARIABLES[r].causality == C_OUTPUT && model_get_output(c, r, &x, msg) != 0) {
                logf_(c, fmi2Error, "%s: %s", call, msg);
                return fmi2Error;
            }
            ((fmi2Real *)values)[i] = x;
        } else if (type == T_INTEGER) {
            ((fmi2Integer *)values)[i] = c->integer[r];
        } else {
            ((fmi2Boolean *)values)[i] = c->boolean[r] ? fmi2True : fmi2False;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    return get_values(c, "fmi2GetReal", T_REAL, vr, nvr, value);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    return get_values(c, "fmi2GetInteger", T_INTEGER, vr, nvr, value);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    return get_values(c, "fmi2GetBoolean", T_BOOLEAN, vr, nvr, value);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    return get_values(c, "fmi2GetString", T_STRING, vr, nvr, value);
}

/* Set the values one by one, as pythonfmu's slaves do: a refused value stops the call, those before it are set. */
static fmi2Status set_values(fmi2Component comp, const char *call, int type, const fmi2ValueReference vr[],
                             size_t nvr, const void *values) {
    Instance *c = checked(comp, call, M_SET);
    if (c == NULL) return fmi2Error;
    if (fmi2_check_refs(c, call, vr, nvr, values, type, 1, lookup) != 0) return fmi2Error;
    char msg[MESSAGE_SIZE];
    for (size_t i = 0; i < nvr; i++) {
        fmi2ValueReference r = vr[i];
        const VariableInfo *v = &VARIABLES[r];
        double x = type == T_REAL ? ((const fmi2Real *)values)[i]
                 : type == T_INTEGER ? (double)((const fmi2Integer *)values)[i]
                 : (double)(((const fmi2Boolean *)values)[i] != fmi2False);
        if (v->causality == C_PARAMETER && refuse_parameter(v, x, msg)) {
            logf_(c, fmi2Error, "%s: %s", call, msg);
            return fmi2Error;
        }
        if (type == T_REAL) c->real[r] = x;
        else if (type == T_INTEGER) c->integer[r] = ((const fmi2Integer *)values)[i];
        else c->boolean[r] = x != 0.0;
        if (v->causality == C_PARAMETER) model_parameter_changed(c);
        else model_input_changed(c);
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    return set_values(c, "fmi2SetReal", T_REAL, vr, nvr, value);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    return set_values(c, "fmi2SetInteger", T_INTEGER, vr, nvr, value);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    return set_values(c, "fmi2SetBoolean", T_BOOLEAN, vr, nvr, value);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    return set_values(c, "fmi2SetString", T_STRING, vr, nvr, value);
}

/* ---- stepping ---------------------------------------------------------------------------------------------- */
fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    Instance *c = checked(comp, "fmi2DoStep", M_DO_STEP);
    if (c == NULL) return fmi2Error;
    double t = currentCommunicationPoint, h = communicationStepSize;
    if (fmi2_check_step((Fmi2Common *)c, t, h) != 0) return fmi2Error;
    char msg[MESSAGE_SIZE];
    fmi2Status st = model_do_step(c, t, h, msg);
    if (st == fmi2OK) {
        c->time = t + h;
    } else if (st == fmi2Discard) {
        logf_(c, fmi2Discard, "%s", msg);
        c->state = S_STEP_FAILED;
    } else {
        logf_(c, fmi2Error, "fmi2DoStep: %s", msg);
        st = fmi2Error;
    }
    return st;
}

/* ---- FMU state --------------------------------------------------------------------------------------------- */
#define saved(c, call, s) ((SavedState *)fmi2_saved(c, call, s))

static void save_into(const Instance *c, SavedState *s) {
    s->magic = STATE_MAGIC;
    s->time = c->time;
    memcpy(s->real, c->real, sizeof s->real);
    memcpy(s->integer, c->integer, sizeof s->integer);
    memcpy(s->boolean, c->boolean, sizeof s->boolean);
    s->m = c->m;
}

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    Instance *c = checked(comp, "fmi2GetFMUstate", M_FMU_STATE);
    if (c == NULL) return fmi2Error;
    SavedState *state = fmi2_state_to_fill(c, FMUstate, sizeof *state);
    if (state == NULL) return fmi2Error;
    save_into(c, state);
    *FMUstate = state;
    return fmi2OK;
}

/* Restore s into c after checking it as hostile: every parameter within its domain, the set valid as a whole. */
static fmi2Status restore(Instance *c, const char *call, const SavedState *s) {
    char msg[MESSAGE_SIZE];
    if (!isfinite(s->time)) {
        logf_(c, fmi2Error, "%s: the state has a non-finite time", call);
        return fmi2Error;
    }
    for (int i = 0; i < N_VARIABLES; i++) {
        const VariableInfo *v = &VARIABLES[i];
        if (v->causality != C_PARAMETER) continue;
        double x = v->type == T_REAL ? s->real[i] : v->type == T_INTEGER ? (double)s->integer[i] : s->boolean[i];
        if ((v->type == T_BOOLEAN && s->boolean[i] != 0 && s->boolean[i] != 1) || refuse_parameter(v, x, msg)) {
            logf_(c, fmi2Error, "%s: the state holds an invalid value of %s", call, v->name);
            return fmi2Error;
        }
    }
    Instance backup = *c;
    c->time = s->time;
    memcpy(c->real, s->real, sizeof c->real);
    memcpy(c->integer, s->integer, sizeof c->integer);
    memcpy(c->boolean, s->boolean, sizeof c->boolean);
    c->m = s->m;
    if (model_restored(c, msg) != 0) {
        *c = backup;
        logf_(c, fmi2Error, "%s: %s", call, msg);
        return fmi2Error;
    }
    if (c->state == S_STEP_FAILED) c->state = S_STEP_COMPLETE;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate) {
    Instance *c = checked(comp, "fmi2SetFMUstate", M_FMU_STATE);
    if (c == NULL) return fmi2Error;
    SavedState *state = saved(c, "fmi2SetFMUstate", FMUstate);
    if (state == NULL) return fmi2Error;
    return restore(c, "fmi2SetFMUstate", state);
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    Instance *c = checked(comp, "fmi2FreeFMUstate", M_FMU_STATE);
    if (c == NULL) return fmi2Error;
    if (FMUstate == NULL || *FMUstate == NULL) return fmi2OK;
    SavedState *state = saved(c, "fmi2FreeFMUstate", *FMUstate);
    if (state == NULL) return fmi2Error;
    return fmi2_free_state(c, state, FMUstate);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate, size_t *size) {
    Instance *c = checked(comp, "fmi2SerializedFMUstateSize", M_FMU_STATE);
    if (c == NULL) return fmi2Error;
    SavedState *state = saved(c, "fmi2SerializedFMUstateSize", FMUstate);
    if (state == NULL || size == NULL) return fmi2Error;
    *size = BLOB_HEADER + sizeof(SavedState);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    Instance *c = checked(comp, "fmi2SerializeFMUstate", M_FMU_STATE);
    if (c == NULL) return fmi2Error;
    SavedState *state = saved(c, "fmi2SerializeFMUstate", FMUstate);
    if (state == NULL || serializedState == NULL) return fmi2Error;
    if (size != BLOB_HEADER + sizeof(SavedState)) {
        logf_(c, fmi2Error, "fmi2SerializeFMUstate: size %zu is not the one fmi2SerializedFMUstateSize gave (%zu)",
              size, BLOB_HEADER + sizeof(SavedState));
        return fmi2Error;
    }
    uint32_t n = N_VARIABLES;
    memcpy(serializedState, BLOB_MAGIC, 4);
    memcpy(serializedState + 4, &n, 4);
    memcpy(serializedState + BLOB_HEADER, state, sizeof(SavedState));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    Instance *c = checked(comp, "fmi2DeSerializeFMUstate", M_FMU_STATE);
    if (c == NULL) return fmi2Error;
    uint32_t n = 0;
    if (serializedState != NULL && size >= BLOB_HEADER) memcpy(&n, serializedState + 4, 4);
    SavedState s;
    if (serializedState == NULL || FMUstate == NULL || size != BLOB_HEADER + sizeof s ||
        memcmp(serializedState, BLOB_MAGIC, 4) != 0 || n != N_VARIABLES) {
        logf_(c, fmi2Error, "fmi2DeSerializeFMUstate: not a serialized state of this FMU (%zu bytes)", size);
        return fmi2Error;
    }
    memcpy(&s, serializedState + BLOB_HEADER, sizeof s);
    if (!isfinite(s.time)) {
        logf_(c, fmi2Error, "fmi2DeSerializeFMUstate: the serialized state has a non-finite time");
        return fmi2Error;
    }
    /* check it as fmi2SetFMUstate will, on a scratch instance, so that a bad state is refused here */
    Instance *scratch = malloc(sizeof *scratch);
    if (scratch == NULL) return fmi2Error;
    *scratch = *c;
    fmi2Status st = restore(scratch, "fmi2DeSerializeFMUstate", &s);
    free(scratch);
    if (st != fmi2OK) return st;
    SavedState *state = fmi2_new_state(c, sizeof *state);
    if (state == NULL) return fmi2Error;
    *state = s;
    state->magic = STATE_MAGIC;
    *FMUstate = state;
    return fmi2OK;
}
