/* carcosim's FMI 3.0 co-simulation layer: the FMI 3.0 calls over the FMU contract (cc_contract.h), in FMI 3.0's
 * names and words. Beside fmi2_layer.c, never inside it: each hands its calls to the core (cc_core.c), which calls
 * the model implementation, so one model has one state machine, one set of checks and one set of messages
 * whichever standard the importer speaks.
 *
 * What FMI 3.0 asks beyond the contract lives here: the types Float64, Int32 and Boolean (one byte) of the
 * variables, nValues, the independent variable time (value reference: after the model's variables), the arguments
 * of fmi3DoStep, and the modes this FMU does not have. What FMI 3.0 offers and this FMU does not (event mode,
 * clocks, configuration mode, derivatives, model exchange, scheduled execution) is refused with fmi3Error and a
 * message; the model description says so (hasEventMode = false, no clocks, no structural parameters). */
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "cc_contract.h"

_Static_assert(sizeof(fmi3Int32) == sizeof(int32_t), "fmi3Int32 is the contract's int32_t");
_Static_assert(sizeof(fmi3ValueReference) == sizeof(CcRef), "fmi3ValueReference is the contract's CcRef");

static const CcDialect FMI3 = {
    "FMI 3.0",
    {"instantiated", "initialization mode", "step mode", "step failed", "terminated", "error", "fatal"},
    {"Float64", "Int32", "Boolean", "String", "other"},
    "fmi3Fatal",
    "fmi3FreeInstance",
    "fmi3SerializedFMUStateSize",
    "resourcePath",
};

/* the importer's logMessage, as FMI 3.0 calls it (no instance name: the environment identifies the instance) */
static void sink(const CcInstance *c, CcStatus status, const char *category, const char *message) {
    fmi3LogMessageCallback log = (fmi3LogMessageCallback)c->host_logger;
    if (log != NULL) log((fmi3InstanceEnvironment)c->host_env, (fmi3Status)status, category, message);
}

static fmi3Status st3(CcStatus st) { return (fmi3Status)st; }

/* The variable value reference vr names, the model's or time (after them): its name and type, or NULL. */
static const char *variable_of(const CcInstance *c, fmi3ValueReference vr, int *type) {
    if (vr == cc_impl_variable_count(c)) {
        *type = T_REAL;
        return "time";
    }
    int causality, variability;
    return cc_impl_variable(c, vr, type, &causality, &variability);
}

/* The refusal of variable `name` (value reference vr, of type `is`) in a call for `wanted`, with a note. */
static void refuse_type(const CcInstance *c, const char *call, fmi3ValueReference vr, const char *name, int is,
                        const char *wanted, const char *note) {
    cc_refuse_type(c, call, vr, name, FMI3.type_names[is], wanted, note);
}

/* What FMI 3.0 asks of a get or set call beyond the contract: nValues = nValueReferences (all variables are
 * scalars), and each variable of the call's type. The instance, or NULL and the message. Unknown value references
 * are the core's to refuse. */
static CcInstance *typed(fmi3Instance instance, const char *call, const fmi3ValueReference vr[], size_t nvr,
                         size_t nValues, int type) {
    CcInstance *c = cc_instance(instance);
    if (c == NULL) return NULL;
    if (nValues != nvr) {
        cc_log(c, ST_ERROR, "%s: nValues = %zu, but the %zu variables are scalars (nValues must be %zu)", call,
               nValues, nvr, nvr);
        return NULL;
    }
    for (size_t i = 0; vr != NULL && i < nvr; i++) {
        int is = type;
        const char *name = variable_of(c, vr[i], &is);
        if (name != NULL && is != type) {
            refuse_type(c, call, vr[i], name, is, FMI3.type_names[type], "");
            return NULL;
        }
    }
    return c;
}

/* Whether time (the independent variable) is among vr. */
static int has_time(const CcInstance *c, const fmi3ValueReference vr[], size_t nvr) {
    for (size_t i = 0; vr != NULL && i < nvr; i++)
        if (vr[i] == cc_impl_variable_count(c)) return 1;
    return 0;
}

/* A call of a type no variable of this FMU has (Float32, Int8, ..., Binary, Clock): nothing to get or set, so any
 * value reference given is refused, as the core refuses one of the wrong type. */
static fmi3Status no_such_type(fmi3Instance instance, const char *call, const fmi3ValueReference vr[], size_t nvr,
                               const char *type) {
    CcInstance *c = cc_instance(instance);
    if (c == NULL) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    if (vr == NULL) {
        cc_null_array(c, call, nvr);
        return fmi3Error;
    }
    int is = T_REAL;
    const char *name = variable_of(c, vr[0], &is);
    char note[96];
    snprintf(note, sizeof note, " (this FMU has no %s variables)", type);
    if (name == NULL) cc_unknown_reference(c, call, vr[0]);
    else refuse_type(c, call, vr[0], name, is, type, note);
    return fmi3Error;
}

static fmi3Status unsupported(fmi3Instance instance, const char *call, const char *why) {
    return st3(cc_unsupported(instance, call, why));
}

/* ---- inquire the version, set debug logging ---------------------------------------------------------------- */
const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    (void)nCategories, (void)categories;
    return st3(cc_set_debug_logging(instance, "fmi3SetDebugLogging", loggingOn));
}

/* ---- instances --------------------------------------------------------------------------------------------- */
fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)earlyReturnAllowed, (void)requiredIntermediateVariables, (void)intermediateUpdate; /* never returns early */
    if (eventModeUsed || nRequiredIntermediateVariables > 0) {
        if (logMessage != NULL)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError", eventModeUsed
                       ? "fmi3InstantiateCoSimulation: eventModeUsed = true, but this FMU has no event mode "
                         "(hasEventMode = false)"
                       : "fmi3InstantiateCoSimulation: this FMU provides no intermediate updates "
                         "(providesIntermediateUpdate = false)");
        return NULL;
    }
    /* resourcePath is a path already (with a trailing separator); the implementation gets it without one */
    char *resources = NULL;
    if (resourcePath != NULL && resourcePath[0] != '\0') {
        size_t n = strlen(resourcePath);
        resources = malloc(n + 1);
        if (resources == NULL) return NULL;
        memcpy(resources, resourcePath, n + 1);
        while (n > 1 && (resources[n - 1] == '/' || resources[n - 1] == '\\')) resources[--n] = '\0';
    }
    fmi3Instance c = cc_instantiate("fmi3InstantiateCoSimulation", instanceName ? instanceName : "", &FMI3, sink,
                                    (void (*)(void))logMessage, instanceEnvironment, loggingOn, instantiationToken,
                                    resources, resourcePath, visible);
    free(resources);
    return c;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible, (void)loggingOn;
    if (logMessage != NULL)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateModelExchange: this FMU supports co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible, (void)loggingOn;
    (void)clockUpdate, (void)lockPreemption, (void)unlockPreemption;
    if (logMessage != NULL)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: this FMU supports co-simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { cc_free_instance(instance); }

/* ---- initialization, termination, reset ---------------------------------------------------------------------- */
fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    const char *call = "fmi3EnterInitializationMode";
    CcStatus st = cc_setup(instance, call, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime);
    if (st != ST_OK) return st3(st);
    return st3(cc_enter_initialization(instance, call)); /* refused: still instantiated, nothing changed */
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    return st3(cc_exit_initialization(instance, "fmi3ExitInitializationMode"));
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterEventMode", "this FMU has no event mode: hasEventMode = false");
}

fmi3Status fmi3Terminate(fmi3Instance instance) { return st3(cc_terminate(instance, "fmi3Terminate")); }
fmi3Status fmi3Reset(fmi3Instance instance) { return st3(cc_reset(instance, "fmi3Reset")); }

/* ---- get and set: Float64, Int32, Boolean (one byte here, an int across the contract) ------------------------ */
fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[],
                          size_t nValues) {
    const char *call = "fmi3GetFloat64";
    CcInstance *c = typed(instance, call, vr, nvr, nValues, T_REAL);
    if (c == NULL) return fmi3Error;
    if (values == NULL || !has_time(c, vr, nvr)) return st3(cc_get(c, call, T_REAL, vr, nvr, values));
    /* time among them: one at a time, time from the instance (allowed where the others are) */
    for (size_t i = 0; i < nvr; i++) {
        int is_time = vr[i] == cc_impl_variable_count(c);
        CcStatus st = is_time ? cc_get(c, call, T_REAL, NULL, 0, NULL) : cc_get(c, call, T_REAL, vr + i, 1, values + i);
        if (st > ST_WARNING) return st3(st);
        if (is_time) values[i] = c->time;
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    const char *call = "fmi3SetFloat64";
    CcInstance *c = typed(instance, call, vr, nvr, nValues, T_REAL);
    if (c == NULL) return fmi3Error;
    for (size_t i = 0; vr != NULL && i < nvr; i++)
        if (vr[i] == cc_impl_variable_count(c)) {
            cc_log(c, ST_ERROR, "fmi3SetFloat64: time (value reference %u) is the independent variable; it cannot "
                   "be set (fmi3EnterInitializationMode and fmi3DoStep move it)", (unsigned)vr[i]);
            return fmi3Error;
        }
    return st3(cc_set(c, call, T_REAL, vr, nvr, values));
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 values[],
                        size_t nValues) {
    CcInstance *c = typed(instance, "fmi3GetInt32", vr, nvr, nValues, T_INTEGER);
    return c == NULL ? fmi3Error : st3(cc_get(c, "fmi3GetInt32", T_INTEGER, vr, nvr, values));
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 values[],
                        size_t nValues) {
    CcInstance *c = typed(instance, "fmi3SetInt32", vr, nvr, nValues, T_INTEGER);
    return c == NULL ? fmi3Error : st3(cc_set(c, "fmi3SetInt32", T_INTEGER, vr, nvr, values));
}

/* Booleans one at a time (fmi3Boolean is one byte, the contract's an int): a refused value stops the call, the
 * ones before it are set */
fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean values[],
                          size_t nValues) {
    const char *call = "fmi3GetBoolean";
    CcInstance *c = typed(instance, call, vr, nvr, nValues, T_BOOLEAN);
    if (c == NULL) return fmi3Error;
    if (nvr > 0 && values == NULL) return st3(cc_get(c, call, T_BOOLEAN, vr, nvr, NULL)); /* refused there */
    for (size_t i = 0; i < nvr; i++) {
        int b = 0;
        CcStatus st = cc_get(c, call, T_BOOLEAN, vr + i, 1, &b);
        if (st > ST_WARNING) return st3(st);
        values[i] = b != 0;
    }
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues) {
    const char *call = "fmi3SetBoolean";
    CcInstance *c = typed(instance, call, vr, nvr, nValues, T_BOOLEAN);
    if (c == NULL) return fmi3Error;
    if (nvr > 0 && values == NULL) return st3(cc_set(c, call, T_BOOLEAN, vr, nvr, NULL)); /* refused there */
    for (size_t i = 0; i < nvr; i++) {
        int b = values[i] ? 1 : 0;
        CcStatus st = cc_set(c, call, T_BOOLEAN, vr + i, 1, &b);
        if (st > ST_WARNING) return st3(st);
    }
    return fmi3OK;
}

/* the types this FMU has no variable of */
#define NO_SUCH_TYPE(T, CT)                                                                                      \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, CT values[],         \
                          size_t nValues) {                                                                      \
        (void)values, (void)nValues;                                                                             \
        return no_such_type(instance, "fmi3Get" #T, vr, nvr, #T);                                                \
    }                                                                                                            \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const CT values[],   \
                          size_t nValues) {                                                                      \
        (void)values, (void)nValues;                                                                             \
        return no_such_type(instance, "fmi3Set" #T, vr, nvr, #T);                                                \
    }
NO_SUCH_TYPE(Float32, fmi3Float32)
NO_SUCH_TYPE(Int8, fmi3Int8)
NO_SUCH_TYPE(UInt8, fmi3UInt8)
NO_SUCH_TYPE(Int16, fmi3Int16)
NO_SUCH_TYPE(UInt16, fmi3UInt16)
NO_SUCH_TYPE(UInt32, fmi3UInt32)
NO_SUCH_TYPE(Int64, fmi3Int64)
NO_SUCH_TYPE(UInt64, fmi3UInt64)
NO_SUCH_TYPE(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues) {
    (void)valueSizes, (void)values, (void)nValues;
    return no_such_type(instance, "fmi3GetBinary", vr, nvr, "Binary");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    (void)valueSizes, (void)values, (void)nValues;
    return no_such_type(instance, "fmi3SetBinary", vr, nvr, "Binary");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]) {
    (void)values;
    return no_such_type(instance, "fmi3GetClock", vr, nvr, "Clock");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[]) {
    (void)values;
    return no_such_type(instance, "fmi3SetClock", vr, nvr, "Clock");
}

/* ---- stepping ------------------------------------------------------------------------------------------------ */
fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    (void)noSetFMUStatePriorToCurrentPoint;
    CcInstance *c = cc_instance(instance);
    if (c == NULL) return fmi3Error;
    if (eventHandlingNeeded == NULL || terminateSimulation == NULL || earlyReturn == NULL ||
        lastSuccessfulTime == NULL) {
        cc_log(c, ST_ERROR, "fmi3DoStep: eventHandlingNeeded, terminateSimulation, earlyReturn and "
               "lastSuccessfulTime must point at the importer's variables (one is NULL)");
        return fmi3Error;
    }
    CcStatus st = cc_do_step(c, "fmi3DoStep", currentCommunicationPoint, communicationStepSize);
    *eventHandlingNeeded = false, *terminateSimulation = false, *earlyReturn = false;
    *lastSuccessfulTime = c->time; /* t + h, or t for a refused step (no progress) */
    return st3(st);
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterStepMode", "it leaves event mode, which this FMU does not have");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues) {
    (void)vr, (void)nvr, (void)orders, (void)values, (void)nValues;
    return unsupported(instance, "fmi3GetOutputDerivatives", "maxOutputDerivativeOrder = 0");
}

/* ---- FMU state ---------------------------------------------------------------------------------------------- */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    return st3(cc_get_state(instance, "fmi3GetFMUState", FMUState));
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    return st3(cc_set_state(instance, "fmi3SetFMUState", FMUState));
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    return st3(cc_free_state(instance, "fmi3FreeFMUState", FMUState));
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    return st3(cc_serialized_size(instance, "fmi3SerializedFMUStateSize", FMUState, size));
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    return st3(cc_serialize(instance, "fmi3SerializeFMUState", FMUState, serializedState, size));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    return st3(cc_deserialize(instance, "fmi3DeserializeFMUState", serializedState, size, FMUState));
}

/* ---- what FMI 3.0 offers and this FMU does not --------------------------------------------------------------- */
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference, (void)nDependencies;
    return unsupported(instance, "fmi3GetNumberOfVariableDependencies",
                       "providesPerElementDependencies = false; the model description has the dependencies");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent, (void)elementIndicesOfDependent, (void)independents, (void)elementIndicesOfIndependents;
    (void)dependencyKinds, (void)nDependencies;
    return unsupported(instance, "fmi3GetVariableDependencies",
                       "providesPerElementDependencies = false; the model description has the dependencies");
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns, (void)nUnknowns, (void)knowns, (void)nKnowns, (void)seed, (void)nSeed, (void)sensitivity;
    (void)nSensitivity;
    return unsupported(instance, "fmi3GetDirectionalDerivative", "providesDirectionalDerivatives = false");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns, (void)nUnknowns, (void)knowns, (void)nKnowns, (void)seed, (void)nSeed, (void)sensitivity;
    (void)nSensitivity;
    return unsupported(instance, "fmi3GetAdjointDerivative", "providesAdjointDerivatives = false");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterConfigurationMode", "this FMU has no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3ExitConfigurationMode", "this FMU has no structural parameters");
}

#define NO_CLOCKS "this FMU has no clocks"
fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    (void)vr, (void)nvr, (void)intervals, (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)vr, (void)nvr, (void)counters, (void)resolutions, (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Float64 shifts[]) {
    (void)vr, (void)nvr, (void)shifts;
    return unsupported(instance, "fmi3GetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)vr, (void)nvr, (void)counters, (void)resolutions;
    return unsupported(instance, "fmi3GetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[]) {
    (void)vr, (void)nvr, (void)intervals;
    return unsupported(instance, "fmi3SetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr, (void)nvr, (void)counters, (void)resolutions;
    return unsupported(instance, "fmi3SetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[]) {
    (void)vr, (void)nvr, (void)shifts;
    return unsupported(instance, "fmi3SetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr, (void)nvr, (void)counters, (void)resolutions;
    return unsupported(instance, "fmi3SetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return unsupported(instance, "fmi3EvaluateDiscreteStates", NO_CLOCKS);
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    (void)discreteStatesNeedUpdate, (void)terminateSimulation, (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged, (void)nextEventTimeDefined, (void)nextEventTime;
    return unsupported(instance, "fmi3UpdateDiscreteStates", "this FMU has no event mode: hasEventMode = false");
}

/* model exchange and scheduled execution: never instantiated (see above), so any instance here is refused */
#define CO_SIMULATION_ONLY "this FMU supports co-simulation only"
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterContinuousTimeMode", CO_SIMULATION_ONLY);
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint, (void)enterEventMode, (void)terminateSimulation;
    return unsupported(instance, "fmi3CompletedIntegratorStep", CO_SIMULATION_ONLY);
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    (void)time;
    return unsupported(instance, "fmi3SetTime", CO_SIMULATION_ONLY);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    (void)continuousStates, (void)nContinuousStates;
    return unsupported(instance, "fmi3SetContinuousStates", CO_SIMULATION_ONLY);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    (void)derivatives, (void)nContinuousStates;
    return unsupported(instance, "fmi3GetContinuousStateDerivatives", CO_SIMULATION_ONLY);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    (void)eventIndicators, (void)nEventIndicators;
    return unsupported(instance, "fmi3GetEventIndicators", CO_SIMULATION_ONLY);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    (void)continuousStates, (void)nContinuousStates;
    return unsupported(instance, "fmi3GetContinuousStates", CO_SIMULATION_ONLY);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates) {
    (void)nominals, (void)nContinuousStates;
    return unsupported(instance, "fmi3GetNominalsOfContinuousStates", CO_SIMULATION_ONLY);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    (void)nEventIndicators;
    return unsupported(instance, "fmi3GetNumberOfEventIndicators", CO_SIMULATION_ONLY);
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    (void)nContinuousStates;
    return unsupported(instance, "fmi3GetNumberOfContinuousStates", CO_SIMULATION_ONLY);
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference, (void)activationTime;
    return unsupported(instance, "fmi3ActivateModelPartition", CO_SIMULATION_ONLY);
}
