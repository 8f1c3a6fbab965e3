/* carcosim's FMI 2.0 co-simulation layer: the FMI 2.0 calls over the FMU contract (cc_contract.h), in FMI 2.0's
 * names and words. Beside fmi3_layer.c, never inside it: each hands its calls to the core (cc_core.c), which calls
 * the model implementation. What FMI 2.0 asks beyond the contract lives here: the fmuType, the resource URI, the
 * importer's variadic logger, the status queries and the calls this FMU does not offer. */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "cc_contract.h"

_Static_assert(sizeof(fmi2Integer) == sizeof(int32_t), "fmi2Integer is the contract's int32_t");
_Static_assert(sizeof(fmi2Boolean) == sizeof(int), "fmi2Boolean is the contract's int");
_Static_assert(sizeof(fmi2ValueReference) == sizeof(CcRef), "fmi2ValueReference is the contract's CcRef");

static const CcDialect FMI2 = {
    "FMI 2.0",
    {"instantiated", "initialization mode", "step complete", "step failed", "terminated", "error", "fatal"},
    {"Real", "Integer", "Boolean", "String", "other"},
    "fmi2Fatal",
    "fmi2FreeInstance",
    "fmi2SerializedFMUstateSize",
    "fmuResourceLocation",
};

/* the importer's logger, with the instance's name, as FMI 2.0 calls it */
static void sink(const CcInstance *c, CcStatus status, const char *category, const char *message) {
    fmi2CallbackLogger logger = (fmi2CallbackLogger)c->host_logger;
    if (logger != NULL) logger((fmi2ComponentEnvironment)c->host_env, c->name, (fmi2Status)status, category, "%s",
                               message);
}

static fmi2Status st2(CcStatus st) { return (fmi2Status)st; }

/* A file URI's path (file:///p, file:/p, file://localhost/p, or a plain absolute path), percent-decoded, without
 * trailing slashes; NULL when it is none. New memory. */
static char *uri_to_path(const char *uri) {
    if (uri == NULL) return NULL;
    const char *p = uri;
    if (strncmp(p, "file://localhost/", 17) == 0) p += 16;
    else if (strncmp(p, "file:///", 8) == 0) p += 7;
    else if (strncmp(p, "file:/", 6) == 0) p += 5;
    else if (p[0] != '/') return NULL;
    size_t n = strlen(p);
    char *out = malloc(n + 1), *o = out;
    if (out == NULL) return NULL;
    for (size_t i = 0; i < n; i++) {
        if (p[i] == '%' && i + 2 < n) {
            char hex[3] = {p[i + 1], p[i + 2], 0};
            char *end;
            long v = strtol(hex, &end, 16);
            if (*end == '\0' && v > 0) {
                *o++ = (char)v;
                i += 2;
                continue;
            }
        }
        *o++ = p[i];
    }
    *o = '\0';
    while (o > out + 1 && o[-1] == '/') *--o = '\0';
    return out;
}

/* ---- inquire the platform and version, set debug logging ----------------------------------------------------- */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)nCategories, (void)categories;
    return st2(cc_set_debug_logging(c, "fmi2SetDebugLogging", loggingOn != fmi2False));
}

/* ---- instances ------------------------------------------------------------------------------------------------ */
fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    const char *name = instanceName ? instanceName : "";
    fmi2CallbackLogger logger = functions ? functions->logger : NULL;
    void *env = functions ? functions->componentEnvironment : NULL;
    if (fmuType != fmi2CoSimulation) {
        if (logger != NULL)
            logger(env, name, fmi2Error, "logStatusError", "%s",
                   "fmi2Instantiate: this FMU supports co-simulation only");
        return NULL;
    }
    char *resources = uri_to_path(fmuResourceLocation);
    fmi2Component c = cc_instantiate("fmi2Instantiate", name, &FMI2, sink, (void (*)(void))logger, env,
                                     loggingOn != fmi2False, fmuGUID, resources, fmuResourceLocation,
                                     visible != fmi2False);
    free(resources);
    return c;
}

void fmi2FreeInstance(fmi2Component c) { cc_free_instance(c); }

/* ---- initialization, termination, reset ------------------------------------------------------------------------ */
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    return st2(cc_setup(c, "fmi2SetupExperiment", toleranceDefined != fmi2False, tolerance, startTime,
                        stopTimeDefined != fmi2False, stopTime));
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    return st2(cc_enter_initialization(c, "fmi2EnterInitializationMode"));
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    return st2(cc_exit_initialization(c, "fmi2ExitInitializationMode"));
}

fmi2Status fmi2Terminate(fmi2Component c) { return st2(cc_terminate(c, "fmi2Terminate")); }
fmi2Status fmi2Reset(fmi2Component c) { return st2(cc_reset(c, "fmi2Reset")); }

/* ---- get and set ------------------------------------------------------------------------------------------------ */
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    return st2(cc_get(c, "fmi2GetReal", T_REAL, vr, nvr, value));
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    return st2(cc_get(c, "fmi2GetInteger", T_INTEGER, vr, nvr, value));
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    return st2(cc_get(c, "fmi2GetBoolean", T_BOOLEAN, vr, nvr, value));
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    return st2(cc_get(c, "fmi2GetString", T_STRING, vr, nvr, value));
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    return st2(cc_set(c, "fmi2SetReal", T_REAL, vr, nvr, value));
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    return st2(cc_set(c, "fmi2SetInteger", T_INTEGER, vr, nvr, value));
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    return st2(cc_set(c, "fmi2SetBoolean", T_BOOLEAN, vr, nvr, value));
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    return st2(cc_set(c, "fmi2SetString", T_STRING, vr, nvr, value));
}

/* ---- stepping ------------------------------------------------------------------------------------------------- */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    return st2(cc_do_step(c, "fmi2DoStep", currentCommunicationPoint, communicationStepSize));
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    CcInstance *i = cc_checked(c, "fmi2CancelStep", CC_ANY_BUT_FATAL);
    if (i != NULL) cc_log(i, ST_ERROR, "fmi2CancelStep: no step is in progress (fmi2DoStep is synchronous)");
    return fmi2Error;
}

/* ---- FMU state -------------------------------------------------------------------------------------------------- */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    return st2(cc_get_state(c, "fmi2GetFMUstate", FMUstate));
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    return st2(cc_set_state(c, "fmi2SetFMUstate", FMUstate));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    return st2(cc_free_state(c, "fmi2FreeFMUstate", FMUstate));
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    return st2(cc_serialized_size(c, "fmi2SerializedFMUstateSize", FMUstate, size));
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    return st2(cc_serialize(c, "fmi2SerializeFMUstate", FMUstate, (unsigned char *)serializedState, size));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    return st2(cc_deserialize(c, "fmi2DeSerializeFMUstate", (const unsigned char *)serializedState, size,
                              FMUstate));
}

/* ---- what FMI 2.0 offers and this FMU does not ------------------------------------------------------------------ */
static fmi2Status not_offered(fmi2Component c, const char *call, const char *why) {
    CcInstance *i = cc_checked(c, call, CC_ANY_BUT_FATAL);
    if (i != NULL) cc_not_supported(i, call, why);
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    return not_offered(c, "fmi2SetRealInputDerivatives", "canInterpolateInputs = false");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    return not_offered(c, "fmi2GetRealOutputDerivatives", "maxOutputDerivativeOrder = 0");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    return not_offered(c, "fmi2GetDirectionalDerivative", "providesDirectionalDerivative = false");
}

/* fmi2Get*Status: fmi2LastSuccessfulTime and fmi2Terminated are answered; the others are not provided */
static fmi2Status status_query(fmi2Component comp, const char *call, int answered) {
    CcInstance *c = cc_checked(comp, call, M_STATUS);
    if (c == NULL) return fmi2Error;
    if (answered) return fmi2OK;
    cc_log(c, ST_DISCARD, "%s: this status is not provided (no asynchronous steps)", call);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s, (void)value;
    return status_query(c, "fmi2GetStatus", 0);
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    fmi2Status st = status_query(c, "fmi2GetRealStatus", s == fmi2LastSuccessfulTime && value != NULL);
    if (st == fmi2OK) *value = ((CcInstance *)c)->time;
    return st;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s, (void)value;
    return status_query(c, "fmi2GetIntegerStatus", 0);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    fmi2Status st = status_query(c, "fmi2GetBooleanStatus", s == fmi2Terminated && value != NULL);
    if (st == fmi2OK) *value = fmi2False;
    return st;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s, (void)value;
    return status_query(c, "fmi2GetStringStatus", 0);
}
