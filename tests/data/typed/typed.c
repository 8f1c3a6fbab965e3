/* An FMU of Integer and Boolean inputs and outputs for carcosim's tests, FMI 2.0 co-simulation or, with -DFMI3, FMI
 * 3.0 (Int32 and Boolean). Each doStep: ticks += 1; tock = ticks odd; if enable, total += n; odd = total odd.
 * Value references: 0 ticks (Integer output), 1 tock (Boolean output), 2 total (Integer output), 3 odd (Boolean
 * output), 4 n (Integer input, start 1), 5 enable (Boolean input, start true). No output depends on an input at
 * the same time. Functions not defined here are stubs returning an error (tests/foreign_fmus.py). */
#include <stdbool.h>
#include <stdlib.h>
#ifdef FMI3
#include "fmi3Functions.h"
#else
#include "fmi2Functions.h"
#endif

typedef struct {
    int ticks, total, n;
    bool enable;
} Typed;

static Typed *create(void) {
    Typed *m = calloc(1, sizeof(Typed));
    if (m) { m->n = 1; m->enable = true; }
    return m;
}

static void step(Typed *m) {
    m->ticks += 1;
    if (m->enable) m->total += m->n;
}

static int get_int(const Typed *m, unsigned vr, int *v) {
    if (vr == 0) *v = m->ticks; else if (vr == 2) *v = m->total; else if (vr == 4) *v = m->n; else return 1;
    return 0;
}

static int get_bool(const Typed *m, unsigned vr, bool *v) {
    if (vr == 1) *v = m->ticks % 2 != 0; else if (vr == 3) *v = m->total % 2 != 0; else if (vr == 5) *v = m->enable;
    else return 1;
    return 0;
}

#ifdef FMI3
fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res, fmi3Boolean vis,
        fmi3Boolean logOn, fmi3Boolean evMode, fmi3Boolean early, const fmi3ValueReference req[], size_t nReq,
        fmi3InstanceEnvironment env, fmi3LogMessageCallback log, fmi3IntermediateUpdateCallback upd) {
    (void)name; (void)token; (void)res; (void)vis; (void)logOn; (void)evMode; (void)early; (void)req; (void)nReq;
    (void)env; (void)log; (void)upd;
    return create();
}
void fmi3FreeInstance(fmi3Instance i) { free(i); }
const char *fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance i, fmi3Boolean on, size_t n, const fmi3String c[]) {
    (void)i; (void)on; (void)n; (void)c; return fmi3OK;
}
fmi3Status fmi3EnterInitializationMode(fmi3Instance i, fmi3Boolean tolDef, fmi3Float64 tol, fmi3Float64 t0,
        fmi3Boolean stopDef, fmi3Float64 stop) {
    (void)i; (void)tolDef; (void)tol; (void)t0; (void)stopDef; (void)stop; return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance i) { (void)i; return fmi3OK; }
fmi3Status fmi3EnterStepMode(fmi3Instance i) { (void)i; return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance i) { (void)i; return fmi3OK; }
fmi3Status fmi3DoStep(fmi3Instance i, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSet, fmi3Boolean *event,
        fmi3Boolean *terminate, fmi3Boolean *early, fmi3Float64 *last) {
    (void)noSet;
    step(i);
    *event = fmi3False; *terminate = fmi3False; *early = fmi3False; *last = t + h;
    return fmi3OK;
}
fmi3Status fmi3GetInt32(fmi3Instance i, const fmi3ValueReference vr[], size_t n, fmi3Int32 v[], size_t nv) {
    if (nv != n) return fmi3Error;
    for (size_t k = 0; k < n; k++) { int x; if (get_int(i, vr[k], &x)) return fmi3Error; v[k] = x; }
    return fmi3OK;
}
fmi3Status fmi3GetBoolean(fmi3Instance i, const fmi3ValueReference vr[], size_t n, fmi3Boolean v[], size_t nv) {
    if (nv != n) return fmi3Error;
    for (size_t k = 0; k < n; k++) { bool x; if (get_bool(i, vr[k], &x)) return fmi3Error; v[k] = x; }
    return fmi3OK;
}
fmi3Status fmi3SetInt32(fmi3Instance i, const fmi3ValueReference vr[], size_t n, const fmi3Int32 v[], size_t nv) {
    if (nv != n) return fmi3Error;
    for (size_t k = 0; k < n; k++) { if (vr[k] != 4) return fmi3Error; ((Typed *)i)->n = v[k]; }
    return fmi3OK;
}
fmi3Status fmi3SetBoolean(fmi3Instance i, const fmi3ValueReference vr[], size_t n, const fmi3Boolean v[],
        size_t nv) {
    if (nv != n) return fmi3Error;
    for (size_t k = 0; k < n; k++) { if (vr[k] != 5) return fmi3Error; ((Typed *)i)->enable = v[k]; }
    return fmi3OK;
}
#else
fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
        const fmi2CallbackFunctions *f, fmi2Boolean vis, fmi2Boolean logOn) {
    (void)name; (void)guid; (void)res; (void)f; (void)vis; (void)logOn;
    return type == fmi2CoSimulation ? create() : NULL;
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)c; (void)on; (void)n; (void)cat; return fmi2OK;
}
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0, fmi2Boolean sd,
        fmi2Real t1) {
    (void)c; (void)td; (void)tol; (void)t0; (void)sd; (void)t1; return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSet) {
    (void)t; (void)h; (void)noSet; step(c); return fmi2OK;
}
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    (void)c; (void)vr; (void)v; return n == 0 ? fmi2OK : fmi2Error;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    (void)c; (void)vr; (void)v; return n == 0 ? fmi2OK : fmi2Error;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    for (size_t k = 0; k < n; k++) if (get_int(c, vr[k], &v[k])) return fmi2Error;
    return fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    for (size_t k = 0; k < n; k++) { bool x; if (get_bool(c, vr[k], &x)) return fmi2Error; v[k] = x; }
    return fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    for (size_t k = 0; k < n; k++) { if (vr[k] != 4) return fmi2Error; ((Typed *)c)->n = v[k]; }
    return fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    for (size_t k = 0; k < n; k++) { if (vr[k] != 5) return fmi2Error; ((Typed *)c)->enable = v[k] != 0; }
    return fmi2OK;
}
#endif
