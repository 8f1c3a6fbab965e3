/* A kinematic car-like robot written for carcosim's tests independently of carcosim's CarPlant: its own names, its
 * own units (headings and steering in degrees, the rates in degrees per second) and its own integrator (Heun's
 * method, 10 sub-steps per communication step, inputs held). FMI 2.0 co-simulation, or FMI 3.0 with -DFMI3.
 *   d px/dt = v cos(heading),  d py/dt = v sin(heading),  d heading/dt = v tan(steer) / wheelbase,  d steer/dt = w
 * Value references: 0 px, 1 py, 2 heading, 3 steer (outputs, no direct feed-through); 4 speed v, 5 steer_rate w
 * (inputs); 6 wheelbase, 7 px0, 8 py0, 9 heading0, 10 steer0 (parameters). Functions not defined here are generated
 * as stubs returning an error (tests/foreign_fmus.py). */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#ifdef FMI3
#include "fmi3Functions.h"
#else
#include "fmi2Functions.h"
#endif

#define DEG (3.14159265358979323846 / 180.0)
#define SUBSTEPS 10

typedef struct {
    double q[4];   /* px [m], py [m], heading [rad], steer [rad]: the state, in radians inside */
    double in[2];  /* v [m/s], w [deg/s] */
    double par[5]; /* wheelbase [m], px0 [m], py0 [m], heading0 [deg], steer0 [deg] */
} Car;

static void rhs(const Car *c, const double q[4], double d[4]) {
    const double v = c->in[0];
    d[0] = v * cos(q[2]);
    d[1] = v * sin(q[2]);
    d[2] = v * tan(q[3]) / c->par[0];
    d[3] = c->in[1] * DEG;
}

static void heun(Car *c, double h) {
    const double dt = h / SUBSTEPS;
    for (int k = 0; k < SUBSTEPS; k++) {
        double d1[4], d2[4], p[4];
        rhs(c, c->q, d1);
        for (int i = 0; i < 4; i++) p[i] = c->q[i] + dt * d1[i];
        rhs(c, p, d2);
        for (int i = 0; i < 4; i++) c->q[i] += 0.5 * dt * (d1[i] + d2[i]);
    }
}

static Car *create(void) {
    Car *c = calloc(1, sizeof(Car));
    if (c) c->par[0] = 1.0;
    return c;
}

static void start(Car *c) {
    c->q[0] = c->par[1];
    c->q[1] = c->par[2];
    c->q[2] = c->par[3] * DEG;
    c->q[3] = c->par[4] * DEG;
}

static int get(const Car *c, unsigned vr, double *v) {
    if (vr < 2) *v = c->q[vr];
    else if (vr < 4) *v = c->q[vr] / DEG;
    else if (vr < 6) *v = c->in[vr - 4];
    else if (vr < 11) *v = c->par[vr - 6];
    else return 1;
    return 0;
}

static int set(Car *c, unsigned vr, double v) {
    if (vr >= 4 && vr < 6) c->in[vr - 4] = v;
    else if (vr >= 6 && vr < 11) {
        if (vr == 6 && !(v > 0)) return 1;
        c->par[vr - 6] = v;
        start(c);
    } else return 1;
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
    (void)tolDef; (void)tol; (void)t0; (void)stopDef; (void)stop; start(i); return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance i) { (void)i; return fmi3OK; }
fmi3Status fmi3EnterStepMode(fmi3Instance i) { (void)i; return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance i) { (void)i; return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance i) { Car *c = i; memset(c, 0, sizeof *c); c->par[0] = 1.0; return fmi3OK; }
fmi3Status fmi3DoStep(fmi3Instance i, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSet, fmi3Boolean *event,
        fmi3Boolean *terminate, fmi3Boolean *early, fmi3Float64 *last) {
    (void)noSet;
    heun(i, h);
    *event = fmi3False; *terminate = fmi3False; *early = fmi3False; *last = t + h;
    return fmi3OK;
}
fmi3Status fmi3GetFloat64(fmi3Instance i, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[], size_t nv) {
    if (nv != n) return fmi3Error;
    for (size_t k = 0; k < n; k++) if (get(i, vr[k], &v[k])) return fmi3Error;
    return fmi3OK;
}
fmi3Status fmi3SetFloat64(fmi3Instance i, const fmi3ValueReference vr[], size_t n, const fmi3Float64 v[],
        size_t nv) {
    if (nv != n) return fmi3Error;
    for (size_t k = 0; k < n; k++) if (set(i, vr[k], v[k])) return fmi3Error;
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
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { start(c); return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { Car *m = c; memset(m, 0, sizeof *m); m->par[0] = 1.0; return fmi2OK; }
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSet) {
    (void)t; (void)noSet; heun(c, h); return fmi2OK;
}
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    for (size_t k = 0; k < n; k++) if (get(c, vr[k], &v[k])) return fmi2Error;
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    for (size_t k = 0; k < n; k++) if (set(c, vr[k], v[k])) return fmi2Error;
    return fmi2OK;
}
#endif
