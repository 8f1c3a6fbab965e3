/* What carcosim's two FMI 2.0 co-simulation layers share: the Python runtime (fmu_src/python_runtime) and the
 * native FMUs (fmu_src/native). One home for the state machine, its messages, logging and the calls both answer
 * alike, so that the two flavours of an FMU cannot drift apart.
 *
 * Begin the instance struct with FMI2_COMMON_FIELDS (the same initial fields, as CPython's PyObject_HEAD): the
 * functions here see any instance as an Fmi2Common. One source file of each library defines
 * FMI2_COMMON_IMPLEMENTATION, INSTANCE_MAGIC and STATE_MAGIC (the tags of an instance and of a saved FMU state,
 * whose struct begins with an unsigned tag) before including it: it then gets the shared
 * functions, among them the FMI functions whose answer does not depend on the model (the types platform, the
 * version, debug logging, the unsupported calls, the status queries).
 *
 * Pointers from the importer are checked before anything is read through them: the library keeps the list of the
 * instances it created and not yet freed (its one global, behind a lock), and each instance the list of the FMU
 * states it made. A freed or foreign instance (another FMU's, another library's) and a freed or foreign state
 * are refused without being dereferenced: a second fmi2FreeInstance does nothing, an IsmcController call on a
 * CarPlant instance is refused, and the states an instance still holds are freed with it.
 */
#ifndef CARCOSIM_FMI2_COMMON_H
#define CARCOSIM_FMI2_COMMON_H

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef CARCOSIM_FMI2_INTERNAL /* see fmu_src/native/fmi2_native.h */
#include "fmi2FunctionTypes.h"
#define fmi2Version "2.0"
#else
#include "fmi2Functions.h"
#endif

#if defined(__MINGW32__) /* built with __USE_MINGW_ANSI_STDIO: C99 printf (%zu, %a), as on the other platforms */
#define FMI2_PRINTF gnu_printf
#else
#define FMI2_PRINTF printf
#endif

typedef struct {
    void **items;
    size_t n, cap;
} Fmi2PtrList;

#define FMI2_COMMON_FIELDS                                                                                       \
    unsigned magic;                                                                                              \
    Fmi2PtrList states; /* the FMU states this instance made and has not freed */                                \
    char *name;                                                                                                  \
    fmi2CallbackLogger logger;                                                                                   \
    fmi2ComponentEnvironment env;                                                                                \
    int logging_on;                                                                                              \
    int state;                                                                                                   \
    double time;

typedef struct {
    FMI2_COMMON_FIELDS
} Fmi2Common;

/* A variable's type, causality and variability, numbered as pythonfmu numbers them (pythonfmu/enums.py, which the
 * Python runtime reads from the slave); the native layer's generated table uses the same names. */
enum { T_REAL, T_INTEGER, T_BOOLEAN, T_STRING, T_OTHER };
enum { C_PARAMETER = 0, C_CALCULATED_PARAMETER = 1, C_INPUT = 2, C_OUTPUT = 3, C_LOCAL = 4 };
enum { V_CONSTANT = 0, V_FIXED = 1, V_TUNABLE = 2, V_DISCRETE = 3, V_CONTINUOUS = 4 };

/* The variable behind value reference vr of instance c, for fmi2_check_refs: its name and kinds, or NULL when no
 * variable has it. Each layer answers from its own table. */
typedef const char *(*Fmi2VariableLookup)(void *c, fmi2ValueReference vr, int *type, int *causality,
                                          int *variability);

#endif

#ifdef FMI2_COMMON_IMPLEMENTATION
#ifndef CARCOSIM_FMI2_COMMON_IMPLEMENTED
#define CARCOSIM_FMI2_COMMON_IMPLEMENTED
#if !defined(INSTANCE_MAGIC) || !defined(STATE_MAGIC)
#error "define INSTANCE_MAGIC and STATE_MAGIC (the tags of an instance and of a saved FMU state) before including fmi2_common.h with FMI2_COMMON_IMPLEMENTATION"
#endif

/* ---- what this library handed out: its live instances, and each instance's FMU states ---------------------- */
static int ptr_list_add(Fmi2PtrList *l, void *p) {
    if (l->n == l->cap) {
        size_t cap = l->cap ? 2 * l->cap : 4;
        void **items = realloc(l->items, cap * sizeof *items);
        if (items == NULL) return -1;
        l->items = items;
        l->cap = cap;
    }
    l->items[l->n++] = p;
    return 0;
}

static int ptr_list_has(const Fmi2PtrList *l, const void *p) {
    for (size_t i = 0; i < l->n; i++)
        if (l->items[i] == p) return 1;
    return 0;
}

static int ptr_list_remove(Fmi2PtrList *l, const void *p) {
    for (size_t i = 0; i < l->n; i++)
        if (l->items[i] == p) {
            l->items[i] = l->items[--l->n];
            return 1;
        }
    return 0;
}

static Fmi2PtrList live_instances;
static char live_instances_lock;

static void registry_lock(void) {
    while (__atomic_test_and_set(&live_instances_lock, __ATOMIC_ACQUIRE)) { }
}

static void registry_unlock(void) { __atomic_clear(&live_instances_lock, __ATOMIC_RELEASE); }

/* A new instance, from fmi2Instantiate: 0 once it is on the list, -1 when memory is short. */
static int fmi2_register_instance(void *c) {
    registry_lock();
    int rc = ptr_list_add(&live_instances, c);
    registry_unlock();
    return rc;
}

/* fmi2FreeInstance: 1 when c was a live instance of this library (now off the list: the caller frees it), else 0
 * (NULL, freed already, or not this library's) and c must not be touched. */
static int fmi2_unregister_instance(const void *c) {
    registry_lock();
    int was = c != NULL && ptr_list_remove(&live_instances, c);
    if (live_instances.n == 0) {
        free(live_instances.items);
        live_instances.items = NULL;
        live_instances.cap = 0;
    }
    registry_unlock();
    return was;
}

static int fmi2_is_instance(const void *c) {
    registry_lock();
    int is = c != NULL && ptr_list_has(&live_instances, c);
    registry_unlock();
    return is;
}

/* Clear a tag so that the compiler keeps the store although the memory is freed next (a plain store before
 * free() is a dead store it may remove). */
static void fmi2_clear_tag(unsigned *tag) { *(volatile unsigned *)tag = 0; }

/* ---- states of FMI 2.0 co-simulation (section 4.2.4), as bits so that each call has a mask of its states -- */
typedef enum {
    S_INSTANTIATED = 1 << 0,
    S_INITIALIZATION = 1 << 1,
    S_STEP_COMPLETE = 1 << 2,
    S_STEP_FAILED = 1 << 3,
    S_TERMINATED = 1 << 4,
    S_ERROR = 1 << 5,
    S_FATAL = 1 << 6,
} State;

#define ANY_BUT_FATAL (S_INSTANTIATED | S_INITIALIZATION | S_STEP_COMPLETE | S_STEP_FAILED | S_TERMINATED | S_ERROR)
#define M_SET_DEBUG_LOGGING ANY_BUT_FATAL
#define M_SETUP_EXPERIMENT S_INSTANTIATED
#define M_ENTER_INITIALIZATION S_INSTANTIATED
#define M_EXIT_INITIALIZATION S_INITIALIZATION
#define M_TERMINATE (S_STEP_COMPLETE | S_STEP_FAILED)
#define M_RESET ANY_BUT_FATAL
#define M_GET (S_INITIALIZATION | S_STEP_COMPLETE | S_STEP_FAILED | S_TERMINATED | S_ERROR)
#define M_SET (S_INSTANTIATED | S_INITIALIZATION | S_STEP_COMPLETE)
#define M_FMU_STATE ANY_BUT_FATAL
#define M_DO_STEP S_STEP_COMPLETE
#define M_STATUS (S_STEP_COMPLETE | S_STEP_FAILED | S_TERMINATED)

static const char *state_name(int s) {
    switch (s) {
    case S_INSTANTIATED: return "instantiated";
    case S_INITIALIZATION: return "initialization mode";
    case S_STEP_COMPLETE: return "step complete";
    case S_STEP_FAILED: return "step failed";
    case S_TERMINATED: return "terminated";
    case S_ERROR: return "error";
    case S_FATAL: return "fatal";
    default: return "unknown";
    }
}

/* ---- logging: messages of status warning and above always reach the logger, fmi2OK ones with logging on -- */
static const char *category_of(fmi2Status status) {
    switch (status) {
    case fmi2Warning: return "logStatusWarning";
    case fmi2Discard: return "logStatusDiscard";
    case fmi2Error: return "logStatusError";
    case fmi2Fatal: return "logStatusFatal";
    default: return "logAll";
    }
}

static void emit(fmi2CallbackLogger logger, fmi2ComponentEnvironment env, const char *instance, int logging_on,
                 fmi2Status status, const char *category, const char *message) {
    if (logger == NULL || (status == fmi2OK && !logging_on)) return;
    logger(env, instance, status, category ? category : category_of(status), "%s", message);
}

static void vemit(fmi2CallbackLogger logger, fmi2ComponentEnvironment env, const char *instance, int logging_on,
                  fmi2Status status, const char *fmt, va_list ap) {
    char small[512];
    va_list copy;
    va_copy(copy, ap);
    int n = vsnprintf(small, sizeof small, fmt, copy);
    va_end(copy);
    if (n < 0) return;
    if ((size_t)n < sizeof small) {
        emit(logger, env, instance, logging_on, status, NULL, small);
        return;
    }
    char *big = malloc((size_t)n + 1);
    if (big == NULL) return;
    vsnprintf(big, (size_t)n + 1, fmt, ap);
    emit(logger, env, instance, logging_on, status, NULL, big);
    free(big);
}

/* A message of instance c (any instance struct beginning with FMI2_COMMON_FIELDS). */
static void logf_(void *c, fmi2Status status, const char *fmt, ...) __attribute__((format(FMI2_PRINTF, 3, 4)));
static void logf_(void *instance, fmi2Status status, const char *fmt, ...) {
    Fmi2Common *c = (Fmi2Common *)instance;
    va_list ap;
    va_start(ap, fmt);
    vemit(c->logger, c->env, c->name, c->logging_on, status, fmt, ap);
    va_end(ap);
}

/* A message before there is an instance (fmi2Instantiate). */
static void log_raw(const fmi2CallbackFunctions *f, const char *instance, fmi2Status status, const char *fmt, ...)
    __attribute__((format(FMI2_PRINTF, 4, 5)));
static void log_raw(const fmi2CallbackFunctions *f, const char *instance, fmi2Status status, const char *fmt, ...) {
    if (f == NULL) return;
    va_list ap;
    va_start(ap, fmt);
    vemit(f->logger, f->componentEnvironment, instance, 1, status, fmt, ap);
    va_end(ap);
}

static char *mask_text(int mask, char *buf, size_t n) {
    buf[0] = '\0';
    for (int bit = S_INSTANTIATED; bit <= S_FATAL; bit <<= 1) {
        if (!(mask & bit)) continue;
        if (buf[0]) strncat(buf, ", ", n - strlen(buf) - 1);
        strncat(buf, state_name(bit), n - strlen(buf) - 1);
    }
    return buf;
}

/* The instance behind comp when `call` is allowed in its state, else NULL (and a message). */
static Fmi2Common *fmi2_checked(fmi2Component comp, const char *call, int mask) {
    Fmi2Common *c = (Fmi2Common *)comp;
    if (!fmi2_is_instance(c) || c->magic != INSTANCE_MAGIC) return NULL; /* never read through a pointer we did not hand out */
    if (!(c->state & mask)) {
        char allowed[256];
        if (c->state == S_FATAL)
            logf_(c, fmi2Error, "%s: not allowed after fmi2Fatal; only fmi2FreeInstance may be called", call);
        else
            logf_(c, fmi2Error, "%s: not allowed in state '%s' (FMI 2.0 allows it in: %s)", call,
                  state_name(c->state), mask_text(mask, allowed, sizeof allowed));
        return NULL;
    }
    return c;
}

static const char *TYPE_NAMES[] = {"Real", "Integer", "Boolean", "String", "other"};
static const char *CAUSALITY_NAMES[] = {"parameter", "calculated parameter", "input", "output", "local"};
static const char *VARIABILITY_NAMES[] = {"constant", "fixed", "tunable", "discrete", "continuous"};

/* Whether a variable may be set in state: inputs always, parameters until initialization ends (tunable ones after
 * it too), nothing else. */
static int fmi2_settable(int causality, int variability, int state) {
    if (causality == C_INPUT) return 1;
    if (causality == C_PARAMETER)
        return variability != V_CONSTANT && (state != S_STEP_COMPLETE || variability == V_TUNABLE);
    return 0;
}

/* The arrays of a get or set call: 0 when present (or empty), else -1 and the message. */
static int fmi2_check_arrays(void *c, const char *call, const fmi2ValueReference vr[], size_t nvr, const void *values) {
    if (nvr > 0 && (vr == NULL || values == NULL)) {
        logf_(c, fmi2Error, "%s: %zu value references but a NULL array", call, nvr);
        return -1;
    }
    return 0;
}

/* The value references of a get (setting 0) or set (1) call of variables of `type`, each looked up in the layer's
 * table: 0 when all are usable, else -1 and the message naming the first that is not (none has it, another type,
 * not settable in this state). */
static int fmi2_check_refs(void *c, const char *call, const fmi2ValueReference vr[], size_t nvr, const void *values,
                           int type, int setting, Fmi2VariableLookup lookup) {
    if (fmi2_check_arrays(c, call, vr, nvr, values) != 0) return -1;
    int state = ((Fmi2Common *)c)->state;
    for (size_t i = 0; i < nvr; i++) {
        int t = T_OTHER, causality = C_LOCAL, variability = V_CONTINUOUS;
        const char *name = lookup(c, vr[i], &t, &causality, &variability);
        if (name == NULL) {
            logf_(c, fmi2Error, "%s: no variable has the value reference %u", call, (unsigned)vr[i]);
            return -1;
        }
        if (t != type) {
            logf_(c, fmi2Error, "%s: %s (value reference %u) is a %s variable, not a %s one", call, name,
                  (unsigned)vr[i], TYPE_NAMES[t], TYPE_NAMES[type]);
            return -1;
        }
        if (setting && !fmi2_settable(causality, variability, state)) {
            logf_(c, fmi2Error, "%s: %s (value reference %u) is a %s %s; it cannot be set in state '%s' (FMI 2.0 "
                  "sets inputs, and parameters before initialization ends, tunable ones after)", call, name,
                  (unsigned)vr[i], VARIABILITY_NAMES[variability], CAUSALITY_NAMES[causality], state_name(state));
            return -1;
        }
    }
    return 0;
}

/* An FMU state handed back by the importer (a struct of the layer beginning with its unsigned STATE_MAGIC tag), or
 * NULL and a message when it is none of this instance's: NULL, already freed, or another instance's or FMU's
 * (checked against the instance's list before it is read). */
static void *fmi2_saved(void *instance, const char *call, fmi2FMUstate s) {
    Fmi2Common *c = (Fmi2Common *)instance;
    if (s == NULL || !ptr_list_has(&c->states, s) || *(const unsigned *)s != STATE_MAGIC) {
        logf_(c, fmi2Error, "%s: not an FMU state of this instance (NULL, already freed, or another instance's)",
              call);
        return NULL;
    }
    return s;
}

/* A new zeroed FMU state of size bytes, on the instance's list (its tag is the layer's to set); NULL when memory is
 * short. */
static void *fmi2_new_state(void *instance, size_t size) {
    Fmi2Common *c = (Fmi2Common *)instance;
    void *s = calloc(1, size);
    if (s != NULL && ptr_list_add(&c->states, s) != 0) {
        free(s);
        s = NULL;
    }
    return s;
}

/* What fmi2GetFMUstate writes into: the state the importer hands back to be overwritten (checked as above), or a
 * new one; NULL (and a message when it is the importer's fault) when neither. */
static void *fmi2_state_to_fill(void *c, fmi2FMUstate *FMUstate, size_t size) {
    if (FMUstate == NULL) {
        logf_(c, fmi2Error, "fmi2GetFMUstate: FMUstate is NULL");
        return NULL;
    }
    return *FMUstate ? fmi2_saved(c, "fmi2GetFMUstate", *FMUstate) : fmi2_new_state(c, size);
}

/* A state made by fmi2_new_state that the layer gives up before handing it out (a failed fmi2GetFMUstate). */
static inline void fmi2_discard_state(void *instance, void *state) {
    ptr_list_remove(&((Fmi2Common *)instance)->states, state);
    free(state);
}

/* The end of fmi2FreeFMUstate, once the layer has released what the state holds: off the instance's list (a
 * second free of it is refused by fmi2_saved), its tag cleared, its memory freed, the importer's pointer reset. */
static fmi2Status fmi2_free_state(void *instance, void *state, fmi2FMUstate *FMUstate) {
    ptr_list_remove(&((Fmi2Common *)instance)->states, state);
    fmi2_clear_tag((unsigned *)state);
    free(state);
    *FMUstate = NULL;
    return fmi2OK;
}

/* fmi2FreeInstance's part for the states the instance still holds: each released by the layer's ``release``
 * (what it holds), then freed; the list itself freed. */
static void fmi2_free_all_states(void *instance, void (*release)(void *state)) {
    Fmi2Common *c = (Fmi2Common *)instance;
    for (size_t i = 0; i < c->states.n; i++) {
        if (release != NULL) release(c->states.items[i]);
        fmi2_clear_tag((unsigned *)c->states.items[i]);
        free(c->states.items[i]);
    }
    free(c->states.items);
    c->states.items = NULL;
    c->states.n = c->states.cap = 0;
}

/* fmi2SetupExperiment's arguments: 0 when usable, else -1 (and a message). */
static int fmi2_check_setup(Fmi2Common *c, double startTime, fmi2Boolean stopTimeDefined, double stopTime) {
    if (!isfinite(startTime) || (stopTimeDefined && !(stopTime >= startTime))) {
        logf_(c, fmi2Error, "fmi2SetupExperiment: startTime = %.17g, stopTime = %.17g: the start must be finite "
              "and the stop (when defined) not before it", startTime, stopTime);
        return -1;
    }
    return 0;
}

/* fmi2DoStep's arguments: 0 when the step starts where the last one ended and is finite and > 0, else -1. */
static int fmi2_check_step(Fmi2Common *c, double t, double h) {
    if (!(h > 0.0) || !isfinite(h) || !isfinite(t)) {
        logf_(c, fmi2Error, "fmi2DoStep: communicationStepSize = %.17g at t = %.17g; it must be finite and > 0", h,
              t);
        return -1;
    }
    double tolerance = 1e-9 * fmax(1.0, fabs(c->time));
    if (fabs(t - c->time) > tolerance) {
        logf_(c, fmi2Error, "fmi2DoStep: currentCommunicationPoint = %.17g, but this FMU is at t = %.17g (a step "
              "must start where the last one ended; restore an FMU state to go back)", t, c->time);
        return -1;
    }
    return 0;
}

/* ---- the FMI functions whose answer does not depend on the model ----------------------------------------- */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)nCategories, (void)categories;
    Fmi2Common *c = fmi2_checked(comp, "fmi2SetDebugLogging", M_SET_DEBUG_LOGGING);
    if (c == NULL) return fmi2Error;
    c->logging_on = loggingOn ? 1 : 0;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
    Fmi2Common *c = fmi2_checked(comp, "fmi2CancelStep", ANY_BUT_FATAL);
    if (c != NULL) logf_(c, fmi2Error, "fmi2CancelStep: no step is in progress (fmi2DoStep is synchronous)");
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    Fmi2Common *c = fmi2_checked(comp, "fmi2SetRealInputDerivatives", ANY_BUT_FATAL);
    if (c != NULL) logf_(c, fmi2Error, "fmi2SetRealInputDerivatives: not supported (canInterpolateInputs = false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    Fmi2Common *c = fmi2_checked(comp, "fmi2GetRealOutputDerivatives", ANY_BUT_FATAL);
    if (c != NULL) logf_(c, fmi2Error, "fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder = 0)");
    return fmi2Error;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    Fmi2Common *c = fmi2_checked(comp, "fmi2GetDirectionalDerivative", ANY_BUT_FATAL);
    if (c != NULL)
        logf_(c, fmi2Error, "fmi2GetDirectionalDerivative: not supported (providesDirectionalDerivative = false)");
    return fmi2Error;
}

/* fmi2Get*Status: fmi2LastSuccessfulTime and fmi2Terminated are answered; the others are not provided */
static fmi2Status status_query(fmi2Component comp, const char *call, int answered) {
    Fmi2Common *c = fmi2_checked(comp, call, M_STATUS);
    if (c == NULL) return fmi2Error;
    if (answered) return fmi2OK;
    logf_(c, fmi2Discard, "%s: this status is not provided (no asynchronous steps)", call);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s, (void)value;
    return status_query(c, "fmi2GetStatus", 0);
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    fmi2Status st = status_query(comp, "fmi2GetRealStatus", s == fmi2LastSuccessfulTime && value != NULL);
    if (st == fmi2OK) *value = ((Fmi2Common *)comp)->time;
    return st;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s, (void)value;
    return status_query(c, "fmi2GetIntegerStatus", 0);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value) {
    fmi2Status st = status_query(comp, "fmi2GetBooleanStatus", s == fmi2Terminated && value != NULL);
    if (st == fmi2OK) *value = fmi2False;
    return st;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s, (void)value;
    return status_query(c, "fmi2GetStringStatus", 0);
}

#endif
#endif
