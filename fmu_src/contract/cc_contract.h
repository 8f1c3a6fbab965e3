/* carcosim's FMU contract: what lies between an FMI API layer and a model implementation, in no FMI version's
 * types.
 *
 *     fmi2_layer.c   fmi3_layer.c        the FMI 2.0 and FMI 3.0 calls, each in its own standard's names and words
 *            \         /
 *           cc_core.c                    the state machine, written once: call rules, the instance registry, each
 *               |                        instance's FMU states, the checks of arguments, logging, serialization
 *    cc_impl_* (this header)             the hooks a model implementation defines
 *        /            \
 *  native/native_model.c   python_runtime/python_model.c
 *  (+ model.c, the C model)  (the pythonfmu slave in Python)
 *
 * An FMU's library is one implementation, the core, and one layer. A layer never includes another layer or an
 * implementation; an implementation never names an FMI call: each hook gets the name of the call in progress (the
 * layer's) for its messages, and the core words its own messages with the layer's CcDialect (the standard's name,
 * its states, its types), so nothing is rewritten on the way to the importer.
 *
 * Statuses are numbered as FMI 2.0 and 3.0 number theirs (OK 0 ... Fatal 4), so a layer hands them over as they
 * are. A value reference is a 32-bit unsigned number in both standards. Booleans cross the contract as int (0 or 1),
 * integers as int32_t, reals as double, strings as const char *.
 */
#ifndef CARCOSIM_CC_CONTRACT_H
#define CARCOSIM_CC_CONTRACT_H

#include <stddef.h>
#include <stdint.h>

#if defined(__MINGW32__) /* built with __USE_MINGW_ANSI_STDIO: C99 printf (%zu, %a), as on the other platforms */
#define CC_PRINTF gnu_printf
#else
#define CC_PRINTF printf
#endif

#define CC_BLOB_HEADER 16 /* the bytes of a serialized state before the implementation's payload */

typedef enum { ST_OK = 0, ST_WARNING = 1, ST_DISCARD = 2, ST_ERROR = 3, ST_FATAL = 4 } CcStatus;
typedef uint32_t CcRef;

/* A variable's type, causality and variability, numbered as pythonfmu numbers them (pythonfmu/enums.py, which the
 * Python implementation reads from the slave); the native implementation's generated table uses the same names. */
enum { T_REAL, T_INTEGER, T_BOOLEAN, T_STRING, T_OTHER };
enum { C_PARAMETER = 0, C_CALCULATED_PARAMETER = 1, C_INPUT = 2, C_OUTPUT = 3, C_LOCAL = 4 };
enum { V_CONSTANT = 0, V_FIXED = 1, V_TUNABLE = 2, V_DISCRETE = 3, V_CONTINUOUS = 4 };

/* The states of the co-simulation state machine (without event mode: FMI 2.0's, and FMI 3.0's for an FMU that
 * has none), one bit each so that a call's rule is a mask. */
enum {
    S_INSTANTIATED = 1 << 0,
    S_INITIALIZATION = 1 << 1,
    S_STEP_COMPLETE = 1 << 2, /* FMI 2.0's "step complete", FMI 3.0's "step mode" */
    S_STEP_FAILED = 1 << 3,
    S_TERMINATED = 1 << 4,
    S_ERROR = 1 << 5,
    S_FATAL = 1 << 6,
};
#define CC_N_STATES 7
#define CC_ANY_BUT_FATAL (S_INSTANTIATED | S_INITIALIZATION | S_STEP_COMPLETE | S_STEP_FAILED | S_TERMINATED | S_ERROR)
/* the call rules: in which states each kind of call is allowed */
#define M_SET_DEBUG_LOGGING CC_ANY_BUT_FATAL
#define M_SETUP_EXPERIMENT S_INSTANTIATED
#define M_ENTER_INITIALIZATION S_INSTANTIATED
#define M_EXIT_INITIALIZATION S_INITIALIZATION
#define M_TERMINATE (S_STEP_COMPLETE | S_STEP_FAILED)
#define M_RESET CC_ANY_BUT_FATAL
#define M_GET (S_INITIALIZATION | S_STEP_COMPLETE | S_STEP_FAILED | S_TERMINATED | S_ERROR)
#define M_SET (S_INSTANTIATED | S_INITIALIZATION | S_STEP_COMPLETE)
#define M_FMU_STATE CC_ANY_BUT_FATAL
#define M_DO_STEP S_STEP_COMPLETE
#define M_STATUS (S_STEP_COMPLETE | S_STEP_FAILED | S_TERMINATED)

/* The words of the importer's standard, given by the layer: the core's messages are written with them. */
typedef struct {
    const char *standard;                  /* "FMI 2.0" */
    const char *state_names[CC_N_STATES];  /* by bit, S_INSTANTIATED first */
    const char *type_names[T_OTHER + 1];   /* "Real", ... or "Float64", ... */
    const char *fatal_status;              /* "fmi2Fatal" */
    const char *free_instance;             /* "fmi2FreeInstance" */
    const char *state_size_call;           /* "fmi2SerializedFMUstateSize" */
    const char *resource_argument;         /* "fmuResourceLocation" */
} CcDialect;

typedef struct CcInstance CcInstance;

/* Where a message goes: the layer's function, which hands it to the importer's logger in its standard's form. */
typedef void (*CcSink)(const CcInstance *c, CcStatus status, const char *category, const char *message);

typedef struct {
    void **items;
    size_t n, cap;
} CcPtrList;

struct CcInstance {
    unsigned magic;
    CcPtrList states;        /* the FMU states this instance made and has not freed */
    char *name;
    const CcDialect *dialect;
    CcSink sink;
    void (*host_logger)(void); /* the importer's logger and its environment, for the layer's sink */
    void *host_env;
    int logging_on;
    int state;
    double time;
    int stop_defined;        /* the experiment's stopTime, when it declared one: no step goes past it */
    double stop;
    void *impl;              /* the implementation's instance */
};

/* ==== the hooks: what an implementation defines (native_model.c, python_model.c) ============================ *
 * `call` is the FMI call in progress, for messages ("<call>: <what>"). A hook that refuses logs its message with
 * cc_log and returns its status; ST_FATAL makes the instance unusable (the core moves it to S_FATAL). */
extern const unsigned cc_instance_tag;   /* the tag of this implementation's instances (a 32-bit constant) */
extern const char cc_blob_magic[4];      /* the first bytes of its serialized FMU states */

/* The variable of value reference vr (name, type, causality, variability), or NULL when none has it. */
const char *cc_impl_variable(const CcInstance *c, CcRef vr, int *type, int *causality, int *variability);
/* One more than the highest value reference of the model's variables (FMI 3.0 numbers time after them). */
CcRef cc_impl_variable_count(const CcInstance *c);
/* Make c->impl: token is the importer's GUID or instantiation token, resources the path of the FMU's resources
 * folder (NULL when the layer could not make one of the importer's text `resources_text`). */
CcStatus cc_impl_instantiate(CcInstance *c, const char *call, const char *token, const char *resources,
                             const char *resources_text, int visible);
void cc_impl_free(CcInstance *c);  /* c->impl and what it holds (with the states' payloads released first) */
CcStatus cc_impl_reset(CcInstance *c, const char *call);
CcStatus cc_impl_setup(CcInstance *c, const char *call, int tolerance_defined, double tolerance, double start,
                       int stop_defined, double stop);
CcStatus cc_impl_enter_initialization(CcInstance *c, const char *call);
CcStatus cc_impl_exit_initialization(CcInstance *c, const char *call);
CcStatus cc_impl_terminate(CcInstance *c, const char *call);
/* values: double[], int32_t[], int[] (booleans 0/1) or const char *[] by type; the references were checked */
CcStatus cc_impl_get(CcInstance *c, const char *call, int type, const CcRef vr[], size_t n, void *values);
CcStatus cc_impl_set(CcInstance *c, const char *call, int type, const CcRef vr[], size_t n, const void *values);
CcStatus cc_impl_do_step(CcInstance *c, const char *call, double t, double h);
/* FMU state: *data is the payload of a state being overwritten (or NULL for a new one) and the new payload */
CcStatus cc_impl_save(CcInstance *c, const char *call, void **data);
CcStatus cc_impl_restore(CcInstance *c, const char *call, const void *data);  /* checked as hostile */
void cc_impl_release(CcInstance *c, void *data);                            /* what a payload holds, and it */
/* the payload's bytes: their number, then (into out, of that size) the bytes */
CcStatus cc_impl_payload_size(CcInstance *c, const char *call, void *data, size_t *size);
CcStatus cc_impl_write_payload(CcInstance *c, const char *call, void *data, unsigned char *out, size_t size);
/* a payload from bytes that come from outside: checked whole (refused with a message naming the culprit) */
CcStatus cc_impl_read_payload(CcInstance *c, const char *call, uint32_t word, const unsigned char *bytes,
                              size_t size, void **data);
extern const uint32_t cc_blob_word;      /* the word after the magic (native: its number of variables) */

/* ==== the core: what a layer calls (cc_core.c) ================================================================= */
/* Messages of status warning and above always reach the sink, ST_OK ones with logging on. */
void cc_log(const CcInstance *c, CcStatus status, const char *fmt, ...) __attribute__((format(CC_PRINTF, 3, 4)));
/* The same under a category of the model's (the message catalogue's; NULL: the status's). */
void cc_logc(const CcInstance *c, CcStatus status, const char *category, const char *fmt, ...)
    __attribute__((format(CC_PRINTF, 4, 5)));
/* A message as it is, under its own category (NULL: the status's). */
void cc_emit(const CcInstance *c, CcStatus status, const char *category, const char *message);

/* A live instance of this library (on its list, with its tag), or NULL: nothing is read through another pointer. */
CcInstance *cc_instance(void *pointer);
/* The live instance when `call` is allowed in its state (mask), else NULL (and a message when it is live). */
CcInstance *cc_checked(void *pointer, const char *call, int mask);

/* A new instance (logging through sink), or NULL: the implementation refused (its message logged) or memory is
 * short. */
CcInstance *cc_instantiate(const char *call, const char *name, const CcDialect *dialect, CcSink sink,
                           void (*host_logger)(void), void *host_env, int logging_on, const char *token,
                           const char *resources, const char *resources_text, int visible);
void cc_free_instance(void *pointer);  /* nothing for NULL, a freed or a foreign pointer */

CcStatus cc_set_debug_logging(void *pointer, const char *call, int on);
CcStatus cc_setup(void *pointer, const char *call, int tolerance_defined, double tolerance, double start,
                  int stop_defined, double stop);
CcStatus cc_enter_initialization(void *pointer, const char *call);
CcStatus cc_exit_initialization(void *pointer, const char *call);
CcStatus cc_terminate(void *pointer, const char *call);
CcStatus cc_reset(void *pointer, const char *call);
/* checks the state, the arrays and each reference (known, of this type, settable now), then the implementation */
CcStatus cc_get(void *pointer, const char *call, int type, const CcRef vr[], size_t n, void *values);
CcStatus cc_set(void *pointer, const char *call, int type, const CcRef vr[], size_t n, const void *values);
/* checks the state and the step (finite, > 0, from the instance's time, not past a declared stopTime); the time
 * advances on ST_OK */
CcStatus cc_do_step(void *pointer, const char *call, double t, double h);
CcStatus cc_get_state(void *pointer, const char *call, void **state);
CcStatus cc_set_state(void *pointer, const char *call, void *state);
CcStatus cc_free_state(void *pointer, const char *call, void **state);
CcStatus cc_serialized_size(void *pointer, const char *call, void *state, size_t *size);
CcStatus cc_serialize(void *pointer, const char *call, void *state, unsigned char *out, size_t size);
CcStatus cc_deserialize(void *pointer, const char *call, const unsigned char *bytes, size_t size, void **state);
/* a call the FMU does not offer: ST_ERROR and "<call>: not supported (<why>)", for a live instance in any state
 * but fatal */
CcStatus cc_unsupported(void *pointer, const char *call, const char *why);
/* Refusals of the catalogue's that a layer or an implementation gives too: a variable of another type than the
 * call's (`is` and `wanted` in the layer's type names, `note` appended), and bytes that are no serialized state. */
void cc_refuse_type(const CcInstance *c, const char *call, CcRef vr, const char *name, const char *is,
                    const char *wanted, const char *note);
void cc_not_serialized(const CcInstance *c, const char *call, size_t size);
/* ... and a value reference no variable has, an array missing for n values, a call this FMU does not offer */
void cc_unknown_reference(const CcInstance *c, const char *call, CcRef vr);
void cc_null_array(const CcInstance *c, const char *call, size_t n);
void cc_not_supported(const CcInstance *c, const char *call, const char *why);
/* The category a message of `status` is logged under ("logStatusError", ...; "logAll" for ST_OK). */
const char *cc_category(CcStatus status);

#endif
