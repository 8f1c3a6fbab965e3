/* carcosim's native FMI 3.0 co-simulation layer: the FMI 2.0 layer (fmi2_native.c, included below with its
 * functions internal to the library) under the FMI 3.0 calls, so that one model (model.c, carcosim_core.c) has one
 * state machine, one set of checks and one set of messages whichever standard the importer speaks.
 *
 * Each FMI 3.0 call checks what FMI 3.0 adds (the types Float64, Int32 and Boolean of the variables, nValues,
 * the arguments of fmi3DoStep, the modes this FMU does not have) and hands the rest to the FMI 2.0 call of the
 * same meaning: fmi3EnterInitializationMode is fmi2SetupExperiment and fmi2EnterInitializationMode, Step Mode is
 * FMI 2.0's step complete. The inner layer's messages reach the importer's logMessage through relay(), which
 * names the FMI 3.0 call in progress in place of the inner one. What FMI 3.0 offers and this FMU does not (event
 * mode, clocks, configuration mode, derivatives, model exchange, scheduled execution) is refused with fmi3Error
 * and a message; the model description says so (hasEventMode = false, no clocks, no structural parameters).
 *
 * The instance handed to the importer is the inner instance itself: every pointer from the importer is checked
 * against the library's list of live instances before it is read (fmi2_common.h). */
#define CARCOSIM_FMI2_INTERNAL
#include "fmi2_native.c" /* the FMI 2.0 layer, internal here: fmi3Functions.h alone marks what is exported */

#include <stdbool.h>

#include "fmi3Functions.h"

/* what an instance's FMI 3.0 side needs, passed to the inner instance as its componentEnvironment */
typedef struct {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    const char *call; /* the FMI 3.0 call in progress, named in the inner layer's messages */
} Fmi3Side;

static const char *TYPE3_NAMES[] = {"Float64", "Int32", "Boolean", "String"};

/* the independent variable of the FMI 3.0 model description, after the model's variables (0 .. N_VARIABLES - 1):
 * its value is the instance's time, changed only by the calls that move time */
#define VR_TIME N_VARIABLES

static void log3(Fmi3Side *s, fmi3Status status, const char *category, const char *message) {
    if (s->log != NULL) s->log(s->env, status, category, message);
}

/* Replace every `from` in text (at most n bytes with its NUL) by `to`. */
static void replace_all(char *text, size_t n, const char *from, const char *to) {
    size_t lf = strlen(from), lt = strlen(to);
    for (char *p = strstr(text, from); p != NULL; p = strstr(p + lt, from)) {
        size_t tail = strlen(p + lf);
        if ((size_t)(p - text) + lt + tail + 1 > n) return; /* no room: the rest keeps its FMI 2.0 words */
        memmove(p + lt, p + lf, tail + 1);
        memcpy(p, to, lt);
    }
}

/* The inner layer's logger: its message with the FMI 3.0 call in progress in place of the FMI 2.0 one that begins
 * it ("fmi2SetReal: ..." from fmi3SetFloat64 reads "fmi3SetFloat64: ..."), and FMI 3.0's words for the rest. */
static void relay(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status, fmi2String category,
                  fmi2String format, ...) {
    (void)instance;
    Fmi3Side *s = (Fmi3Side *)env;
    if (s == NULL || s->log == NULL) return;
    char text[2048];
    va_list ap;
    va_start(ap, format);
    vsnprintf(text, sizeof text - 64, format, ap);
    va_end(ap);
    size_t head = strncmp(text, "fmi2", 4) == 0 ? strcspn(text, ": ") : 0;
    char out[sizeof text + 64];
    if (head > 0 && text[head] == ':') snprintf(out, sizeof out, "%s%s", s->call, text + head);
    else snprintf(out, sizeof out, "%s", text);
    replace_all(out, sizeof out, "FMI 2.0", "FMI 3.0");
    replace_all(out, sizeof out, "step complete", "step mode");
    replace_all(out, sizeof out, "fmi2Fatal", "fmi3Fatal");
    replace_all(out, sizeof out, "fmi2FreeInstance", "fmi3FreeInstance");
    replace_all(out, sizeof out, "fmi2SerializedFMUstateSize", "fmi3SerializedFMUStateSize");
    log3(s, (fmi3Status)status, category, out);
}

/* The FMI 3.0 side of instance, now in `call`; NULL when instance is not a live instance of this library. */
static Fmi3Side *enter(fmi3Instance instance, const char *call) {
    Fmi3Side *s = carcosim_instance_environment(instance);
    if (s != NULL) s->call = call;
    return s;
}

static fmi3Status status3(fmi2Status st) { return (fmi3Status)st; } /* the same numbers, fmi2Pending aside */

static void logf3(Fmi3Side *s, fmi3Status status, const char *fmt, ...) __attribute__((format(FMI2_PRINTF, 3, 4)));
static void logf3(Fmi3Side *s, fmi3Status status, const char *fmt, ...) {
    char text[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    log3(s, status, category_of((fmi2Status)status), text);
}

/* The variable value reference vr names, the model's or time: its name and type, or NULL. */
static const char *variable_of(fmi3ValueReference vr, int *type) {
    if (vr == VR_TIME) {
        *type = T_REAL;
        return "time";
    }
    if (vr >= N_VARIABLES) return NULL;
    *type = VARIABLES[vr].type;
    return VARIABLES[vr].name;
}

/* The refusal of variable `name` (value reference vr, of type `is`) in a call for `wanted`, with a note. */
static void refuse_type(Fmi3Side *s, fmi3ValueReference vr, const char *name, const char *is, const char *wanted,
                        const char *note) {
    logf3(s, fmi3Error, "%s: %s (value reference %u) is a %s variable, not a%s %s one%s", s->call, name,
          (unsigned)vr, is, strchr("AEIOU", wanted[0]) ? "n" : "", wanted, note);
}

/* What FMI 3.0 asks of a get or set call beyond FMI 2.0: nValues = nValueReferences (all variables are scalars),
 * and each variable of the call's type. 0 when usable, else -1 and the message. Unknown value references are the
 * inner layer's to refuse. */
static int check_typed(Fmi3Side *s, const fmi3ValueReference vr[], size_t nvr, size_t nValues, int type) {
    if (nValues != nvr) {
        logf3(s, fmi3Error, "%s: nValues = %zu, but the %zu variables are scalars (nValues must be %zu)", s->call,
              nValues, nvr, nvr);
        return -1;
    }
    if (nvr > 0 && vr == NULL) return 0; /* the inner layer refuses it */
    for (size_t i = 0; i < nvr; i++) {
        int is = type;
        const char *name = variable_of(vr[i], &is);
        if (name != NULL && is != type) {
            refuse_type(s, vr[i], name, TYPE3_NAMES[is], TYPE3_NAMES[type], "");
            return -1;
        }
    }
    return 0;
}

/* A call of a type no variable of this FMU has (Float32, Int8, ..., Binary, Clock): nothing to get or set, so any
 * value reference given is refused, as the inner layer refuses one of the wrong type. */
static fmi3Status no_such_type(fmi3Instance instance, const char *call, const fmi3ValueReference vr[], size_t nvr,
                               const char *type) {
    Fmi3Side *s = enter(instance, call);
    if (s == NULL) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    if (vr == NULL) {
        logf3(s, fmi3Error, "%s: %zu value references but a NULL array", call, nvr);
        return fmi3Error;
    }
    int is = T_REAL;
    const char *name = variable_of(vr[0], &is);
    char note[96];
    snprintf(note, sizeof note, " (this FMU has no %s variables)", type);
    if (name == NULL) logf3(s, fmi3Error, "%s: no variable has the value reference %u", call, (unsigned)vr[0]);
    else refuse_type(s, vr[0], name, TYPE3_NAMES[is], type, note);
    return fmi3Error;
}

static fmi3Status unsupported(fmi3Instance instance, const char *call, const char *why) {
    Fmi3Side *s = enter(instance, call);
    if (s != NULL) logf3(s, fmi3Error, "%s: not supported (%s)", call, why);
    return fmi3Error;
}

/* ---- inquire the version, set debug logging ---------------------------------------------------------------- */
const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    if (enter(instance, "fmi3SetDebugLogging") == NULL) return fmi3Error;
    return status3(fmi2SetDebugLogging(instance, loggingOn ? fmi2True : fmi2False, nCategories, categories));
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
    Fmi3Side *s = calloc(1, sizeof *s);
    if (s == NULL) return NULL;
    s->env = instanceEnvironment;
    s->log = logMessage;
    s->call = "fmi3InstantiateCoSimulation";
    if (eventModeUsed || nRequiredIntermediateVariables > 0) {
        logf3(s, fmi3Error, "fmi3InstantiateCoSimulation: %s", eventModeUsed
              ? "eventModeUsed = true, but this FMU has no event mode (hasEventMode = false)"
              : "this FMU provides no intermediate updates (providesIntermediateUpdate = false)");
        free(s);
        return NULL;
    }
    fmi2CallbackFunctions functions = {relay, NULL, NULL, NULL, s};
    fmi2Component c = fmi2Instantiate(instanceName, fmi2CoSimulation, instantiationToken, resourcePath, &functions,
                                      visible ? fmi2True : fmi2False, loggingOn ? fmi2True : fmi2False);
    if (c == NULL) free(s);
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

void fmi3FreeInstance(fmi3Instance instance) {
    Fmi3Side *s = enter(instance, "fmi3FreeInstance");
    if (s == NULL) return; /* NULL, freed already, or not an instance of this FMU */
    fmi2FreeInstance(instance);
    free(s);
}

/* ---- initialization, termination, reset ---------------------------------------------------------------------- */
fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    if (enter(instance, "fmi3EnterInitializationMode") == NULL) return fmi3Error;
    fmi2Status st = fmi2SetupExperiment(instance, toleranceDefined ? fmi2True : fmi2False, tolerance, startTime,
                                        stopTimeDefined ? fmi2True : fmi2False, stopTime);
    if (st != fmi2OK) return status3(st);
    return status3(fmi2EnterInitializationMode(instance)); /* refused: still instantiated, nothing changed */
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    if (enter(instance, "fmi3ExitInitializationMode") == NULL) return fmi3Error;
    return status3(fmi2ExitInitializationMode(instance));
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterEventMode", "this FMU has no event mode: hasEventMode = false");
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    if (enter(instance, "fmi3Terminate") == NULL) return fmi3Error;
    return status3(fmi2Terminate(instance));
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    if (enter(instance, "fmi3Reset") == NULL) return fmi3Error;
    return status3(fmi2Reset(instance));
}

/* ---- get and set: Float64 (FMI 2.0's Real), Int32 (Integer), Boolean (bool here, int there) ------------------ */
fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[],
                          size_t nValues) {
    Fmi3Side *s = enter(instance, "fmi3GetFloat64");
    if (s == NULL || check_typed(s, vr, nvr, nValues, T_REAL) != 0) return fmi3Error;
    size_t i = 0;
    while (vr != NULL && values != NULL && i < nvr && vr[i] != VR_TIME) i++;
    if (i == nvr || vr == NULL || values == NULL) return status3(fmi2GetReal(instance, vr, nvr, values));
    /* time among them: one at a time, time from the instance (allowed where the others are) */
    for (i = 0; i < nvr; i++) {
        fmi2Status st = vr[i] == VR_TIME ? fmi2GetReal(instance, NULL, 0, NULL)
                                         : fmi2GetReal(instance, vr + i, 1, values + i);
        if (st > fmi2Warning) return status3(st);
        if (vr[i] == VR_TIME) values[i] = ((Instance *)instance)->time;
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    Fmi3Side *s = enter(instance, "fmi3SetFloat64");
    if (s == NULL || check_typed(s, vr, nvr, nValues, T_REAL) != 0) return fmi3Error;
    for (size_t i = 0; vr != NULL && i < nvr; i++)
        if (vr[i] == VR_TIME) {
            logf3(s, fmi3Error, "fmi3SetFloat64: time (value reference %u) is the independent variable; it "
                  "cannot be set (fmi3EnterInitializationMode and fmi3DoStep move it)", (unsigned)vr[i]);
            return fmi3Error;
        }
    return status3(fmi2SetReal(instance, vr, nvr, values));
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 values[],
                        size_t nValues) {
    Fmi3Side *s = enter(instance, "fmi3GetInt32");
    if (s == NULL || check_typed(s, vr, nvr, nValues, T_INTEGER) != 0) return fmi3Error;
    return status3(fmi2GetInteger(instance, vr, nvr, values)); /* fmi2Integer is int, fmi3Int32 int32_t */
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 values[],
                        size_t nValues) {
    Fmi3Side *s = enter(instance, "fmi3SetInt32");
    if (s == NULL || check_typed(s, vr, nvr, nValues, T_INTEGER) != 0) return fmi3Error;
    return status3(fmi2SetInteger(instance, vr, nvr, values));
}

/* Booleans one at a time (fmi3Boolean is one byte, fmi2Boolean an int): a refused value stops the call, the ones
 * before it are set, as in the inner layer */
fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean values[],
                          size_t nValues) {
    Fmi3Side *s = enter(instance, "fmi3GetBoolean");
    if (s == NULL || check_typed(s, vr, nvr, nValues, T_BOOLEAN) != 0) return fmi3Error;
    if (nvr > 0 && values == NULL) return status3(fmi2GetBoolean(instance, vr, nvr, NULL)); /* refused there */
    for (size_t i = 0; i < nvr; i++) {
        fmi2Boolean b = fmi2False;
        fmi2Status st = fmi2GetBoolean(instance, vr + i, 1, &b);
        if (st > fmi2Warning) return status3(st);
        values[i] = b != fmi2False;
    }
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues) {
    Fmi3Side *s = enter(instance, "fmi3SetBoolean");
    if (s == NULL || check_typed(s, vr, nvr, nValues, T_BOOLEAN) != 0) return fmi3Error;
    if (nvr > 0 && values == NULL) return status3(fmi2SetBoolean(instance, vr, nvr, NULL)); /* refused there */
    for (size_t i = 0; i < nvr; i++) {
        fmi2Boolean b = values[i] ? fmi2True : fmi2False;
        fmi2Status st = fmi2SetBoolean(instance, vr + i, 1, &b);
        if (st > fmi2Warning) return status3(st);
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
    Fmi3Side *s = enter(instance, "fmi3DoStep");
    if (s == NULL) return fmi3Error;
    if (eventHandlingNeeded == NULL || terminateSimulation == NULL || earlyReturn == NULL ||
        lastSuccessfulTime == NULL) {
        logf3(s, fmi3Error, "fmi3DoStep: eventHandlingNeeded, terminateSimulation, earlyReturn and "
              "lastSuccessfulTime must point at the importer's variables (one is NULL)");
        return fmi3Error;
    }
    fmi2Status st = fmi2DoStep(instance, currentCommunicationPoint, communicationStepSize,
                               noSetFMUStatePriorToCurrentPoint ? fmi2True : fmi2False);
    *eventHandlingNeeded = false, *terminateSimulation = false, *earlyReturn = false;
    *lastSuccessfulTime = ((Instance *)instance)->time; /* t + h, or t for a refused step (no progress) */
    return status3(st);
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
    if (enter(instance, "fmi3GetFMUState") == NULL) return fmi3Error;
    return status3(fmi2GetFMUstate(instance, FMUState));
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    if (enter(instance, "fmi3SetFMUState") == NULL) return fmi3Error;
    return status3(fmi2SetFMUstate(instance, FMUState));
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    if (enter(instance, "fmi3FreeFMUState") == NULL) return fmi3Error;
    return status3(fmi2FreeFMUstate(instance, FMUState));
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    if (enter(instance, "fmi3SerializedFMUStateSize") == NULL) return fmi3Error;
    return status3(fmi2SerializedFMUstateSize(instance, FMUState, size));
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    if (enter(instance, "fmi3SerializeFMUState") == NULL) return fmi3Error;
    return status3(fmi2SerializeFMUstate(instance, FMUState, (fmi2Byte *)serializedState, size));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    if (enter(instance, "fmi3DeserializeFMUState") == NULL) return fmi3Error;
    return status3(fmi2DeSerializeFMUstate(instance, (const fmi2Byte *)serializedState, size, FMUState));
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
