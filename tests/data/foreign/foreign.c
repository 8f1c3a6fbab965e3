/* A small FMU written against the FMI headers that fmpy ships, for testing a validator on FMUs carcosim did not
 * write: x' = k u (x a Real output), a step counter (Integer), x > 0 (Boolean) and a label (String).
 * FMI 2.0 (co-simulation and model exchange functions) or, with -DFMI3, FMI 3.0 co-simulation.
 * Misbehaviours chosen at compile time:
 *   -DCRASH_IN_INSTANTIATE  dereferences NULL in the instantiate function
 *   -DHANG_IN_DOSTEP        loops for ever in the third doStep
 *   -DNAN_AFTER=N           x becomes NaN after N steps
 *   -DEAT_MEMORY            allocates and touches memory in doStep until malloc fails, then aborts
 *   -DLOG_EVERY_STEP        logs a line at every step (an FMU that prints)
 *   -DCLOSE_FDS_IN_DOSTEP   closes every file descriptor from 3 to 1023 in the second doStep (what it inherited)
 *   -DSIGNAL_PARENT=SIG     sends its parent process the signal SIG (SIGTERM, SIGINT, ...) in the second doStep,
 *                           then sleeps 0.5 s in it
 *   -DREFUSE_AT=N           refuses step N (discard), logging carcosim's words of a loss of control under the
 *                           category REFUSE_CATEGORY (a string; default "logStatusDiscard")
 *   -DTERMINATE_AFTER=N     (FMI 3.0) asks the importer to terminate (terminateSimulation) from step N on
 *   -DFORK_HELPER           forks a helper in the first doStep that sleeps 60 s holding the descriptors it inherits
 *   -DSTART_DAEMON          starts `sleep 61 &` through system() in the first doStep
 *   -DFLOOD_OUTPUT=MB       writes MB megabytes to its standard output in the first doStep
 *   -DRAISE_MEMORY_LIMIT    raises its address-space limits to unlimited, then allocates and touches 700 MiB
 *   -DMANY_OUTPUTS          answers the Real value references from 100 on (x + vr): with many_outputs() below;
 *                           with -DINF_IN_Y12345, y12345 is infinite from the third step on
 *   -DGAIN                  x = k u at once (direct feed-through; its model description must say so: gain())
 *   -DSTATES                gets, sets and (de)serializes its state (x, u, k, time, count); without it those
 *                           functions return an error (its model description must declare it: with_states())
 *   -DBROKEN_SET_STATE      with -DSTATES, setting a state returns OK and restores nothing
 *   -DCRASH_IN_GET_STATE    with -DSTATES, dereferences NULL when asked for its state
 *   -DLAX_STATES            steps in any state of the FMI state machine (before initialization, after termination)
 *                           instead of returning an error
 *   -DCALLBACK_MEMORY       (FMI 2.0) allocates its instance, and a buffer at every step, through the importer's
 *                           allocateMemory and frees them through its freeMemory, as FMUs of many tools do
 *                           (an error when the importer passes no allocator; not a misbehaviour)
 * Functions this file does not define are generated as stubs returning an error (the test builder does it). */
#if defined(FORK_HELPER) || defined(START_DAEMON) || defined(FLOOD_OUTPUT) || defined(RAISE_MEMORY_LIMIT) || \
    defined(CLOSE_FDS_IN_DOSTEP) || defined(SIGNAL_PARENT)
#define _DEFAULT_SOURCE
#include <signal.h>
#include <stdio.h>
#include <sys/resource.h>
#include <unistd.h>
#endif
#include <math.h>
#include <stdlib.h>
#include <string.h>
#ifdef FMI3
#include "fmi3Functions.h"
#define STATUS fmi3Status
#define OK fmi3OK
#define ERR fmi3Error
#define DISCARD fmi3Discard
#else
#include "fmi2Functions.h"
#define STATUS fmi2Status
#define OK fmi2OK
#define ERR fmi2Error
#define DISCARD fmi2Discard
#endif

typedef struct {
    double x, u, k, time;
    int count;
    int stepping; /* between the end of initialization and termination: where a step is allowed */
#ifdef FMI3
    fmi3LogMessageCallback log;
    fmi3InstanceEnvironment env;
#else
    fmi2CallbackFunctions cb;
#endif
    char name[64];
} Model;

static void say(Model *m, const char *text) {
#ifdef FMI3
    if (m->log) m->log(m->env, fmi3OK, "logAll", text);
#else
    if (m->cb.logger) m->cb.logger(m->cb.componentEnvironment, m->name, fmi2OK, "logAll", text);
#endif
}

#ifdef REFUSE_AT
#ifndef REFUSE_CATEGORY
#define REFUSE_CATEGORY "logStatusDiscard"
#endif
static void refuse(Model *m) {
    const char *text = "loss of control at t = 0.004: |phi| = 2.0 rad reached max_steering = 1.57 rad; step refused";
#ifdef FMI3
    if (m->log) m->log(m->env, fmi3Discard, REFUSE_CATEGORY, text);
#else
    if (m->cb.logger) m->cb.logger(m->cb.componentEnvironment, m->name, fmi2Discard, REFUSE_CATEGORY, text);
#endif
}
#endif

static void init(Model *m, const char *name) {
    m->u = 1.0;
    m->k = 1.0;
    strncpy(m->name, name ? name : "", sizeof m->name - 1);
}

static Model *create(const char *name) {
#ifdef CRASH_IN_INSTANTIATE
    *(volatile int *)0 = 1;
#endif
    Model *m = calloc(1, sizeof(Model));
    if (!m) return NULL;
    init(m, name);
    return m;
}

static STATUS step(Model *m, double h) {
#ifndef LAX_STATES
    if (!m->stepping) return ERR;
#endif
#ifdef FORK_HELPER
    if (m->count == 0 && fork() == 0) { sleep(60); _exit(0); }
#endif
#ifdef START_DAEMON
    if (m->count == 0 && system("sleep 61 &") != 0) return ERR;
#endif
#ifdef FLOOD_OUTPUT
    if (m->count == 0) {
        static char line[1024];
        memset(line, 'x', sizeof line - 1);
        line[sizeof line - 1] = '\n';
        for (long k = 0; k < (long)FLOOD_OUTPUT * 1024; k++) fwrite(line, 1, sizeof line, stdout);
        fflush(stdout);
    }
#endif
#ifdef RAISE_MEMORY_LIMIT
    if (m->count == 0) {
        struct rlimit unlimited = {RLIM_INFINITY, RLIM_INFINITY};
        setrlimit(RLIMIT_AS, &unlimited);
        size_t n = (size_t)700 << 20;
        char *p = malloc(n);
        if (!p) return ERR;
        memset(p, 1, n);
        free(p);
    }
#endif
#ifdef HANG_IN_DOSTEP
    if (m->count == 2) for (volatile int spin = 1; spin;) { }
#endif
#ifdef CLOSE_FDS_IN_DOSTEP
    if (m->count == 1) for (int fd = 3; fd < 1024; fd++) close(fd);
#endif
#ifdef SIGNAL_PARENT
    if (m->count == 1) {
        kill(getppid(), SIGNAL_PARENT);
        usleep(500000); /* still in this call when its parent looks at where it is */
    }
#endif
#ifdef REFUSE_AT
    if (m->count + 1 == REFUSE_AT) {
        refuse(m);
        return DISCARD;
    }
#endif
#ifdef EAT_MEMORY
    for (;;) {
        char *p = malloc(16 << 20);
        if (!p) abort();
        memset(p, 1, 16 << 20);
    }
#endif
#if defined(CALLBACK_MEMORY) && !defined(FMI3)
    /* a buffer the size of a few pages, written at both ends, freed at once: a truncated pointer faults here */
    unsigned char *buf = m->cb.allocateMemory(4096, 4);
    if (!buf) return ERR;
    buf[0] = buf[4096 * 4 - 1] = 1;
    m->cb.freeMemory(buf);
#endif
    m->x += h * m->k * m->u;
    m->count++;
    m->time += h;
#ifdef NAN_AFTER
    if (m->count >= NAN_AFTER) m->x = NAN;
#endif
#ifdef LOG_EVERY_STEP
    say(m, "stepped");
#endif
    return OK;
}

/* value references: 0 x, 1 u, 2 count, 3 positive, 4 label, 5 k, 6 der(x) */
static STATUS get_real(Model *m, unsigned vr, double *v) {
#ifdef MANY_OUTPUTS
    if (vr >= 100) {  /* y<k>, value reference 100 + k */
        *v = m->x + vr;
#ifdef INF_IN_Y12345
        if (vr == 100 + 12345 && m->count >= 3) *v = INFINITY;
#endif
        return OK;
    }
#endif
    switch (vr) {
#ifdef GAIN
    case 0: *v = m->k * m->u; return OK; /* a gain: x = k u, read through at once */
#else
    case 0: *v = m->x; return OK;
#endif
    case 1: *v = m->u; return OK;
    case 5: *v = m->k; return OK;
    case 6: *v = m->k * m->u; return OK;
    }
    return ERR;
}

static STATUS set_real(Model *m, unsigned vr, double v) {
    if (vr == 1) { m->u = v; return OK; }
    if (vr == 5) { m->k = v; return OK; }
    if (vr == 0) { m->x = v; return OK; }
    return ERR;
}

/* an FMU state: what a step changes or the importer sets */
typedef struct { double x, u, k, time; int count; } State;

static STATUS get_state(const Model *m, void **st) {
#ifndef STATES
    (void)m; (void)st; return ERR;
#else
#ifdef CRASH_IN_GET_STATE
    *(volatile int *)0 = 1;
#endif
    State *s = *st ? *st : malloc(sizeof(State));
    if (!s) return ERR;
    s->x = m->x; s->u = m->u; s->k = m->k; s->time = m->time; s->count = m->count;
    *st = s;
    return OK;
#endif
}

static STATUS set_state(Model *m, const State *s) {
#ifndef STATES
    (void)m; (void)s; return ERR;
#else
    if (!s) return ERR;
#ifndef BROKEN_SET_STATE
    m->x = s->x; m->u = s->u; m->k = s->k; m->time = s->time; m->count = s->count;
#else
    (void)m;
#endif
    return OK;
#endif
}

static STATUS free_state(void **st) {
#ifndef STATES
    (void)st; return ERR;
#else
    if (st) { free(*st); *st = NULL; }
    return OK;
#endif
}

static STATUS serialize(const State *s, unsigned char *b, size_t n) {
#ifndef STATES
    (void)s; (void)b; (void)n; return ERR;
#else
    if (!s || n < sizeof(State)) return ERR;
    memcpy(b, s, sizeof(State));
    return OK;
#endif
}

static STATUS deserialize(const unsigned char *b, size_t n, void **st) {
#ifndef STATES
    (void)b; (void)n; (void)st; return ERR;
#else
    if (n != sizeof(State)) return ERR;
    State *s = malloc(sizeof(State));
    if (!s) return ERR;
    memcpy(s, b, sizeof(State));
    *st = s;
    return OK;
#endif
}

#ifdef FMI3
/* ---------------------------------------------------------------- FMI 3.0 co-simulation */
fmi3Status fmi3GetFMUState(fmi3Instance i, fmi3FMUState *st) { return get_state(i, st); }
fmi3Status fmi3SetFMUState(fmi3Instance i, fmi3FMUState st) { return set_state(i, st); }
fmi3Status fmi3FreeFMUState(fmi3Instance i, fmi3FMUState *st) { (void)i; return free_state(st); }
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance i, fmi3FMUState st, size_t *n) {
    (void)i; (void)st; *n = sizeof(State); return fmi3OK;
}
fmi3Status fmi3SerializeFMUState(fmi3Instance i, fmi3FMUState st, fmi3Byte b[], size_t n) {
    (void)i; return serialize(st, b, n);
}
fmi3Status fmi3DeserializeFMUState(fmi3Instance i, const fmi3Byte b[], size_t n, fmi3FMUState *st) {
    (void)i; return deserialize(b, n, st);
}
const char *fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance i, fmi3Boolean on, size_t n, const fmi3String c[]) {
    (void)i; (void)on; (void)n; (void)c; return fmi3OK;
}
fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res, fmi3Boolean vis,
        fmi3Boolean logOn, fmi3Boolean evMode, fmi3Boolean early, const fmi3ValueReference req[], size_t nReq,
        fmi3InstanceEnvironment env, fmi3LogMessageCallback log, fmi3IntermediateUpdateCallback upd) {
    (void)token; (void)res; (void)vis; (void)logOn; (void)evMode; (void)early; (void)req; (void)nReq; (void)upd;
    Model *m = create(name);
    if (m) { m->log = log; m->env = env; }
    return m;
}
void fmi3FreeInstance(fmi3Instance i) { free(i); }
fmi3Status fmi3EnterInitializationMode(fmi3Instance i, fmi3Boolean tolDef, fmi3Float64 tol, fmi3Float64 start,
        fmi3Boolean stopDef, fmi3Float64 stop) {
    (void)tolDef; (void)tol; (void)stopDef; (void)stop; ((Model *)i)->time = start; return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance i) { ((Model *)i)->stepping = 1; return fmi3OK; }
fmi3Status fmi3EnterStepMode(fmi3Instance i) { (void)i; return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance i) { ((Model *)i)->stepping = 0; return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance i) { Model *m = i; m->x = 0; m->count = 0; m->stepping = 0; return fmi3OK; }
fmi3Status fmi3DoStep(fmi3Instance i, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSet, fmi3Boolean *event,
        fmi3Boolean *terminate, fmi3Boolean *early, fmi3Float64 *last) {
    (void)t; (void)noSet;
    fmi3Status s = step(i, h);
    *event = fmi3False; *terminate = fmi3False; *early = fmi3False; *last = ((Model *)i)->time;
#ifdef TERMINATE_AFTER
    *terminate = ((Model *)i)->count >= TERMINATE_AFTER;
#endif
    return s;
}
fmi3Status fmi3GetFloat64(fmi3Instance i, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[], size_t nv) {
    if (nv != n) return fmi3Error;
    for (size_t k = 0; k < n; k++) if (get_real(i, vr[k], &v[k]) != fmi3OK) return fmi3Error;
    return fmi3OK;
}
fmi3Status fmi3SetFloat64(fmi3Instance i, const fmi3ValueReference vr[], size_t n, const fmi3Float64 v[], size_t nv) {
    if (nv != n) return fmi3Error;
    for (size_t k = 0; k < n; k++) if (set_real(i, vr[k], v[k]) != fmi3OK) return fmi3Error;
    return fmi3OK;
}
fmi3Status fmi3GetInt32(fmi3Instance i, const fmi3ValueReference vr[], size_t n, fmi3Int32 v[], size_t nv) {
    for (size_t k = 0; k < n && k < nv; k++) { if (vr[k] != 2) return fmi3Error; v[k] = ((Model *)i)->count; }
    return fmi3OK;
}
fmi3Status fmi3GetBoolean(fmi3Instance i, const fmi3ValueReference vr[], size_t n, fmi3Boolean v[], size_t nv) {
    for (size_t k = 0; k < n && k < nv; k++) { if (vr[k] != 3) return fmi3Error; v[k] = ((Model *)i)->x > 0; }
    return fmi3OK;
}
fmi3Status fmi3GetString(fmi3Instance i, const fmi3ValueReference vr[], size_t n, fmi3String v[], size_t nv) {
    (void)i;
    for (size_t k = 0; k < n && k < nv; k++) { if (vr[k] != 4) return fmi3Error; v[k] = "ok"; }
    return fmi3OK;
}
#else
/* ---------------------------------------------------------------- FMI 2.0 */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *st) { return get_state(c, st); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate st) { return set_state(c, st); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *st) { (void)c; return free_state(st); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate st, size_t *n) {
    (void)c; (void)st; *n = sizeof(State); return fmi2OK;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate st, fmi2Byte b[], size_t n) {
    (void)c; return serialize(st, (unsigned char *)b, n);
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *st) {
    (void)c; return deserialize((const unsigned char *)b, n, st);
}
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)c; (void)on; (void)n; (void)cat; return fmi2OK;
}
fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
        const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logOn) {
    (void)type; (void)guid; (void)res; (void)visible; (void)logOn;
#ifdef CALLBACK_MEMORY
    if (!cb || !cb->allocateMemory || !cb->freeMemory) return NULL;
    Model *m = cb->allocateMemory(1, sizeof(Model));
    if (!m) return NULL;
    for (size_t i = 0; i < sizeof(Model); i++)  /* calloc's contract: zeroed */
        if (((unsigned char *)m)[i]) { cb->freeMemory(m); return NULL; }
    init(m, name);
#else
    Model *m = create(name);
#endif
    if (m && cb) m->cb = *cb;
    return m;
}
void fmi2FreeInstance(fmi2Component c) {
#ifdef CALLBACK_MEMORY
    Model *m = c;
    if (m) m->cb.freeMemory(m);
#else
    free(c);
#endif
}
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start,
        fmi2Boolean stopDef, fmi2Real stop) {
    (void)tolDef; (void)tol; (void)stopDef; (void)stop; ((Model *)c)->time = start; return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { ((Model *)c)->stepping = 1; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { ((Model *)c)->stepping = 0; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { Model *m = c; m->x = 0; m->count = 0; m->stepping = 0; return fmi2OK; }
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    for (size_t k = 0; k < n; k++) if (get_real(c, vr[k], &v[k]) != fmi2OK) return fmi2Error;
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    for (size_t k = 0; k < n; k++) if (set_real(c, vr[k], v[k]) != fmi2OK) return fmi2Error;
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    for (size_t k = 0; k < n; k++) { if (vr[k] != 2) return fmi2Error; v[k] = ((Model *)c)->count; }
    return fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    for (size_t k = 0; k < n; k++) { if (vr[k] != 3) return fmi2Error; v[k] = ((Model *)c)->x > 0; }
    return fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    (void)c;
    for (size_t k = 0; k < n; k++) { if (vr[k] != 4) return fmi2Error; v[k] = "ok"; }
    return fmi2OK;
}
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSet) {
    (void)t; (void)noSet; return step(c, h);
}
/* model exchange: the state x, its derivative k u, no event indicators */
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { ((Model *)c)->time = t; return fmi2OK; }
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n) {
    if (n != 1) return fmi2Error;
    ((Model *)c)->x = x[0];
#ifdef NAN_AFTER
    if (((Model *)c)->time > 0.05) ((Model *)c)->x = NAN;  /* past half the DefaultExperiment */
#endif
    return fmi2OK;
}
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    if (n != 1) return fmi2Error; x[0] = ((Model *)c)->x; return fmi2OK;
}
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real d[], size_t n) {
    if (n != 1) return fmi2Error; d[0] = ((Model *)c)->k * ((Model *)c)->u; return fmi2OK;
}
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    (void)c; for (size_t k = 0; k < n; k++) x[k] = 1.0; return fmi2OK;
}
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real e[], size_t n) { (void)c; (void)e; (void)n; return fmi2OK; }
fmi2Status fmi2EnterEventMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    (void)c;
    info->newDiscreteStatesNeeded = fmi2False; info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False; info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False; info->nextEventTime = 0.0;
    return fmi2OK;
}
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSet, fmi2Boolean *enter, fmi2Boolean *term) {
    (void)c; (void)noSet; *enter = fmi2False; *term = fmi2False; return fmi2OK;
}
#endif
