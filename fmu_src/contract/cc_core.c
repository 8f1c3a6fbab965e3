/* carcosim's FMU core (see cc_contract.h): the co-simulation state machine under both FMI layers, written once.
 *
 * - A call in the wrong state, an unknown value reference, a variable of the wrong type, a fixed parameter set
 *   after initialization, a step whose time is not the instance's, a non-positive step: ST_ERROR with a message
 *   naming the call (in the layer's words); the instance stays as it was, and the implementation is never called
 *   in a state the standard forbids.
 * - Pointers from the importer are checked before anything is read through them: the library keeps the list of the
 *   instances it created and not yet freed (its one global, behind a lock), and each instance the list of the FMU
 *   states it made. A freed or foreign instance (another FMU's, another library's) and a freed or foreign state are
 *   refused without being dereferenced; the states an instance still holds are freed with it.
 * - A serialized FMU state is the implementation's magic (4 bytes), its word (4 bytes), the instance's time (a
 *   double), then the implementation's payload.
 * Nothing but libc and libm.
 */
#include "cc_contract.h"
#include "carcosim_messages.h" /* the message catalogue (carcosim's core/messages.py): each refusal's category, format */

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define BLOB_HEADER CC_BLOB_HEADER

/* The importer's handle of an FMU state, on its instance's list. */
typedef struct {
    unsigned magic; /* STATE_TAG */
    void *data;     /* the implementation's payload */
    double time;
} Saved;

#define STATE_TAG (cc_instance_tag ^ 0x20202020u) /* the instances' letters, the other case */

/* ---- what this library handed out: its live instances, and each instance's FMU states ------------------------ */
static int ptr_list_add(CcPtrList *l, void *p) {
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

static int ptr_list_has(const CcPtrList *l, const void *p) {
    for (size_t i = 0; i < l->n; i++)
        if (l->items[i] == p) return 1;
    return 0;
}

static int ptr_list_remove(CcPtrList *l, const void *p) {
    for (size_t i = 0; i < l->n; i++)
        if (l->items[i] == p) {
            l->items[i] = l->items[--l->n];
            return 1;
        }
    return 0;
}

static CcPtrList live_instances;
static char live_instances_lock;

static void registry_lock(void) {
    while (__atomic_test_and_set(&live_instances_lock, __ATOMIC_ACQUIRE)) { }
}

static void registry_unlock(void) { __atomic_clear(&live_instances_lock, __ATOMIC_RELEASE); }

static int register_instance(CcInstance *c) {
    registry_lock();
    int rc = ptr_list_add(&live_instances, c);
    registry_unlock();
    return rc;
}

/* 1 when c was a live instance (now off the list: the caller frees it), else 0 and c must not be touched */
static int unregister_instance(const void *c) {
    if (c == NULL) return 0;
    registry_lock();
    int had = ptr_list_remove(&live_instances, c);
    if (live_instances.n == 0) { /* the last one gone: nothing left for a leak checker to report */
        free(live_instances.items);
        live_instances.items = NULL;
        live_instances.cap = 0;
    }
    registry_unlock();
    return had;
}

CcInstance *cc_instance(void *pointer) {
    if (pointer == NULL) return NULL;
    registry_lock();
    int live = ptr_list_has(&live_instances, pointer);
    registry_unlock();
    CcInstance *c = (CcInstance *)pointer;
    return live && c->magic == cc_instance_tag ? c : NULL;
}

/* A tag cleared before the memory is freed: a dangling pointer reads as nothing of ours. */
static void clear_tag(unsigned *tag) {
    volatile unsigned *t = tag;
    *t = 0;
}

/* ---- logging ------------------------------------------------------------------------------------------------ */
const char *cc_category(CcStatus status) {
    switch (status) {
    case ST_WARNING: return "logStatusWarning";
    case ST_DISCARD: return "logStatusDiscard";
    case ST_ERROR: return "logStatusError";
    case ST_FATAL: return "logStatusFatal";
    default: return "logAll";
    }
}

void cc_emit(const CcInstance *c, CcStatus status, const char *category, const char *message) {
    if (c->sink == NULL || (status == ST_OK && !c->logging_on)) return;
    c->sink(c, status, category ? category : cc_category(status), message);
}

static void vlog(const CcInstance *c, CcStatus status, const char *category, const char *fmt, va_list ap) {
    if (c->sink == NULL || (status == ST_OK && !c->logging_on)) return;
    if (category == NULL) category = cc_category(status);
    char small[512];
    va_list copy;
    va_copy(copy, ap);
    int n = vsnprintf(small, sizeof small, fmt, copy);
    va_end(copy);
    if (n < 0) return;
    if ((size_t)n < sizeof small) {
        c->sink(c, status, category, small);
        return;
    }
    char *big = malloc((size_t)n + 1);
    if (big == NULL) return;
    vsnprintf(big, (size_t)n + 1, fmt, ap);
    c->sink(c, status, category, big);
    free(big);
}

void cc_log(const CcInstance *c, CcStatus status, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(c, status, NULL, fmt, ap);
    va_end(ap);
}

void cc_logc(const CcInstance *c, CcStatus status, const char *category, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(c, status, category, fmt, ap);
    va_end(ap);
}

/* ---- the state machine -------------------------------------------------------------------------------------- */
static const char *state_name(const CcInstance *c, int s) {
    for (int i = 0; i < CC_N_STATES; i++)
        if (s == 1 << i) return c->dialect->state_names[i];
    return "unknown";
}

static char *mask_text(const CcInstance *c, int mask, char *buf, size_t n) {
    buf[0] = '\0';
    for (int bit = S_INSTANTIATED; bit <= S_FATAL; bit <<= 1) {
        if (!(mask & bit)) continue;
        if (buf[0]) strncat(buf, ", ", n - strlen(buf) - 1);
        strncat(buf, state_name(c, bit), n - strlen(buf) - 1);
    }
    return buf;
}

CcInstance *cc_checked(void *pointer, const char *call, int mask) {
    CcInstance *c = cc_instance(pointer);
    if (c == NULL) return NULL; /* never read through a pointer we did not hand out */
    if (!(c->state & mask)) {
        char allowed[256];
        if (c->state == S_FATAL)
            cc_logc(c, ST_ERROR, CC_MSG_AFTER_FATAL_CATEGORY, CC_MSG_AFTER_FATAL, call, c->dialect->fatal_status,
                    c->dialect->free_instance);
        else
            cc_logc(c, ST_ERROR, CC_MSG_NOT_ALLOWED_CATEGORY, CC_MSG_NOT_ALLOWED, call, state_name(c, c->state),
                    c->dialect->standard, mask_text(c, mask, allowed, sizeof allowed));
        return NULL;
    }
    return c;
}

/* An implementation's status: a fatal one makes the instance unusable. */
static CcStatus settle(CcInstance *c, CcStatus st) {
    if (st == ST_FATAL) c->state = S_FATAL;
    return st;
}

/* ---- instances ----------------------------------------------------------------------------------------------- */
CcInstance *cc_instantiate(const char *call, const char *name, const CcDialect *dialect, CcSink sink,
                           void (*host_logger)(void), void *host_env, int logging_on, const char *token,
                           const char *resources, const char *resources_text, int visible) {
    CcInstance *c = calloc(1, sizeof *c);
    if (c == NULL) return NULL;
    c->name = malloc(strlen(name) + 1);
    if (c->name == NULL) {
        free(c);
        return NULL;
    }
    strcpy(c->name, name);
    c->dialect = dialect;
    c->sink = sink;
    c->host_logger = host_logger;
    c->host_env = host_env;
    c->logging_on = logging_on ? 1 : 0;
    c->state = S_INSTANTIATED;
    if (cc_impl_instantiate(c, call, token, resources, resources_text, visible) > ST_WARNING) {
        free(c->name);
        free(c);
        return NULL;
    }
    if (register_instance(c) != 0) {
        cc_impl_free(c);
        free(c->name);
        free(c);
        return NULL;
    }
    c->magic = cc_instance_tag;
    return c;
}

void cc_free_instance(void *pointer) {
    CcInstance *c = cc_instance(pointer);
    if (c == NULL || !unregister_instance(c)) return; /* NULL, freed already, or not an instance of this FMU */
    clear_tag(&c->magic);
    for (size_t i = 0; i < c->states.n; i++) { /* the states it still holds go with it */
        Saved *s = (Saved *)c->states.items[i];
        cc_impl_release(c, s->data);
        clear_tag(&s->magic);
        free(s);
    }
    free(c->states.items);
    cc_impl_free(c);
    free(c->name);
    free(c);
}

CcStatus cc_set_debug_logging(void *pointer, const char *call, int on) {
    CcInstance *c = cc_checked(pointer, call, M_SET_DEBUG_LOGGING);
    if (c == NULL) return ST_ERROR;
    c->logging_on = on ? 1 : 0;
    return ST_OK;
}

CcStatus cc_setup(void *pointer, const char *call, int tolerance_defined, double tolerance, double start,
                  int stop_defined, double stop) {
    CcInstance *c = cc_checked(pointer, call, M_SETUP_EXPERIMENT);
    if (c == NULL) return ST_ERROR;
    if (!isfinite(start) || (stop_defined && !(stop >= start))) {
        cc_logc(c, ST_ERROR, CC_MSG_BAD_EXPERIMENT_CATEGORY, CC_MSG_BAD_EXPERIMENT, call, start, stop);
        return ST_ERROR;
    }
    CcStatus st = settle(c, cc_impl_setup(c, call, tolerance_defined, tolerance, start, stop_defined, stop));
    if (st <= ST_WARNING) {
        c->time = start;
        c->stop_defined = stop_defined ? 1 : 0;
        c->stop = stop_defined ? stop : 0.0;
    }
    return st;
}

static CcStatus transition(void *pointer, const char *call, int mask, int next,
                           CcStatus (*hook)(CcInstance *, const char *)) {
    CcInstance *c = cc_checked(pointer, call, mask);
    if (c == NULL) return ST_ERROR;
    CcStatus st = settle(c, hook(c, call));
    if (st <= ST_WARNING) c->state = next;
    return st;
}

CcStatus cc_enter_initialization(void *pointer, const char *call) {
    return transition(pointer, call, M_ENTER_INITIALIZATION, S_INITIALIZATION, cc_impl_enter_initialization);
}

CcStatus cc_exit_initialization(void *pointer, const char *call) {
    return transition(pointer, call, M_EXIT_INITIALIZATION, S_STEP_COMPLETE, cc_impl_exit_initialization);
}

CcStatus cc_terminate(void *pointer, const char *call) {
    return transition(pointer, call, M_TERMINATE, S_TERMINATED, cc_impl_terminate);
}

CcStatus cc_reset(void *pointer, const char *call) {
    CcInstance *c = cc_checked(pointer, call, M_RESET);
    if (c == NULL) return ST_ERROR;
    CcStatus st = settle(c, cc_impl_reset(c, call));
    if (st <= ST_WARNING) {
        c->state = S_INSTANTIATED;
        c->time = 0.0;
        c->stop_defined = 0;
    }
    return st;
}

/* ---- get and set --------------------------------------------------------------------------------------------- */
static const char *CAUSALITY_NAMES[] = {"parameter", "calculated parameter", "input", "output", "local"};
static const char *VARIABILITY_NAMES[] = {"constant", "fixed", "tunable", "discrete", "continuous"};

/* Whether a variable may be set in state: inputs always, parameters until initialization ends (tunable ones after
 * it too), nothing else. */
static int settable(int causality, int variability, int state) {
    if (causality == C_INPUT) return 1;
    if (causality == C_PARAMETER)
        return variability != V_CONSTANT && (state != S_STEP_COMPLETE || variability == V_TUNABLE);
    return 0;
}

/* The value references of a get (setting 0) or set (1) call of variables of `type`: 0 when all are usable, else
 * -1 and the message naming the first that is not (none has it, another type, not settable in this state). */
static int check_refs(CcInstance *c, const char *call, const CcRef vr[], size_t n, const void *values, int type,
                      int setting) {
    if (n > 0 && (vr == NULL || values == NULL)) {
        cc_null_array(c, call, n);
        return -1;
    }
    for (size_t i = 0; i < n; i++) {
        int t = T_OTHER, causality = C_LOCAL, variability = V_CONTINUOUS;
        const char *name = cc_impl_variable(c, vr[i], &t, &causality, &variability);
        if (name == NULL) {
            cc_unknown_reference(c, call, vr[i]);
            return -1;
        }
        if (t != type) {
            cc_refuse_type(c, call, vr[i], name, c->dialect->type_names[t], c->dialect->type_names[type], "");
            return -1;
        }
        if (setting && !settable(causality, variability, c->state)) {
            cc_logc(c, ST_ERROR, CC_MSG_NOT_SETTABLE_CATEGORY, CC_MSG_NOT_SETTABLE, call, name,
                    (unsigned long long)vr[i], VARIABILITY_NAMES[variability], CAUSALITY_NAMES[causality],
                    state_name(c, c->state), c->dialect->standard);
            return -1;
        }
    }
    return 0;
}

CcStatus cc_get(void *pointer, const char *call, int type, const CcRef vr[], size_t n, void *values) {
    CcInstance *c = cc_checked(pointer, call, M_GET);
    if (c == NULL) return ST_ERROR;
    if (check_refs(c, call, vr, n, values, type, 0) != 0) return ST_ERROR;
    if (n == 0) return ST_OK;
    return settle(c, cc_impl_get(c, call, type, vr, n, values));
}

CcStatus cc_set(void *pointer, const char *call, int type, const CcRef vr[], size_t n, const void *values) {
    CcInstance *c = cc_checked(pointer, call, M_SET);
    if (c == NULL) return ST_ERROR;
    if (check_refs(c, call, vr, n, values, type, 1) != 0) return ST_ERROR;
    if (n == 0) return ST_OK;
    return settle(c, cc_impl_set(c, call, type, vr, n, values));
}

/* ---- stepping ------------------------------------------------------------------------------------------------ */
CcStatus cc_do_step(void *pointer, const char *call, double t, double h) {
    CcInstance *c = cc_checked(pointer, call, M_DO_STEP);
    if (c == NULL) return ST_ERROR;
    if (!(h > 0.0) || !isfinite(h) || !isfinite(t)) {
        cc_logc(c, ST_ERROR, CC_MSG_BAD_STEP_SIZE_CATEGORY, CC_MSG_BAD_STEP_SIZE, call, h, t);
        return ST_ERROR;
    }
    double tolerance = 1e-9 * fmax(1.0, fabs(c->time));
    if (fabs(t - c->time) > tolerance) {
        cc_logc(c, ST_ERROR, CC_MSG_STEP_NOT_FROM_HERE_CATEGORY, CC_MSG_STEP_NOT_FROM_HERE, call, t, c->time);
        return ST_ERROR;
    }
    /* the same tolerance for the end: a master's t0 + n h and the FMU's sum of steps differ in the last bits */
    if (c->stop_defined && t + h > c->stop + 1e-9 * fmax(1.0, fabs(c->stop))) {
        cc_logc(c, ST_ERROR, CC_MSG_PAST_STOP_CATEGORY, CC_MSG_PAST_STOP, call, t + h, c->stop);
        return ST_ERROR;
    }
    CcStatus st = settle(c, cc_impl_do_step(c, call, t, h));
    if (st == ST_OK) c->time = t + h;
    else if (st == ST_DISCARD) c->state = S_STEP_FAILED;
    return st;
}

/* ---- FMU state ----------------------------------------------------------------------------------------------- */
/* An FMU state handed back by the importer, or NULL and a message when it is none of this instance's: NULL,
 * already freed, or another instance's or FMU's (checked against the instance's list before it is read). */
static Saved *saved(CcInstance *c, const char *call, void *s) {
    if (s == NULL || !ptr_list_has(&c->states, s) || *(const unsigned *)s != STATE_TAG) {
        cc_logc(c, ST_ERROR, CC_MSG_NOT_A_STATE_CATEGORY, CC_MSG_NOT_A_STATE, call);
        return NULL;
    }
    return (Saved *)s;
}

static Saved *new_saved(CcInstance *c) {
    Saved *s = calloc(1, sizeof *s);
    if (s != NULL && ptr_list_add(&c->states, s) != 0) {
        free(s);
        s = NULL;
    }
    if (s != NULL) s->magic = STATE_TAG;
    return s;
}

static void drop_saved(CcInstance *c, Saved *s) {
    ptr_list_remove(&c->states, s);
    clear_tag(&s->magic);
    free(s);
}

CcStatus cc_get_state(void *pointer, const char *call, void **state) {
    CcInstance *c = cc_checked(pointer, call, M_FMU_STATE);
    if (c == NULL) return ST_ERROR;
    if (state == NULL) {
        cc_logc(c, ST_ERROR, CC_MSG_NULL_STATE_POINTER_CATEGORY, CC_MSG_NULL_STATE_POINTER, call);
        return ST_ERROR;
    }
    Saved *s = *state ? saved(c, call, *state) : new_saved(c);
    if (s == NULL) return ST_ERROR;
    CcStatus st = settle(c, cc_impl_save(c, call, &s->data));
    if (st > ST_WARNING) {
        if (*state == NULL) drop_saved(c, s);
        return st;
    }
    s->time = c->time;
    *state = s;
    return st;
}

CcStatus cc_set_state(void *pointer, const char *call, void *state) {
    CcInstance *c = cc_checked(pointer, call, M_FMU_STATE);
    if (c == NULL) return ST_ERROR;
    Saved *s = saved(c, call, state);
    if (s == NULL) return ST_ERROR;
    CcStatus st = settle(c, cc_impl_restore(c, call, s->data));
    if (st <= ST_WARNING) {
        c->time = s->time;
        if (c->state == S_STEP_FAILED) c->state = S_STEP_COMPLETE;
    }
    return st;
}

CcStatus cc_free_state(void *pointer, const char *call, void **state) {
    CcInstance *c = cc_checked(pointer, call, M_FMU_STATE);
    if (c == NULL) return ST_ERROR;
    if (state == NULL || *state == NULL) return ST_OK;
    Saved *s = saved(c, call, *state);
    if (s == NULL) return ST_ERROR;
    cc_impl_release(c, s->data);
    drop_saved(c, s); /* a second free of it is refused by saved() */
    *state = NULL;
    return ST_OK;
}

CcStatus cc_serialized_size(void *pointer, const char *call, void *state, size_t *size) {
    CcInstance *c = cc_checked(pointer, call, M_FMU_STATE);
    if (c == NULL) return ST_ERROR;
    Saved *s = saved(c, call, state);
    if (s == NULL || size == NULL) return ST_ERROR;
    size_t payload = 0;
    CcStatus st = settle(c, cc_impl_payload_size(c, call, s->data, &payload));
    if (st <= ST_WARNING) *size = BLOB_HEADER + payload;
    return st;
}

CcStatus cc_serialize(void *pointer, const char *call, void *state, unsigned char *out, size_t size) {
    CcInstance *c = cc_checked(pointer, call, M_FMU_STATE);
    if (c == NULL) return ST_ERROR;
    Saved *s = saved(c, call, state);
    if (s == NULL || out == NULL) return ST_ERROR;
    size_t payload = 0;
    CcStatus st = settle(c, cc_impl_payload_size(c, call, s->data, &payload));
    if (st > ST_WARNING) return st;
    if (size != BLOB_HEADER + payload) {
        cc_logc(c, ST_ERROR, CC_MSG_WRONG_SIZE_CATEGORY, CC_MSG_WRONG_SIZE, call, (unsigned long long)size,
                c->dialect->state_size_call, (unsigned long long)(BLOB_HEADER + payload));
        return ST_ERROR;
    }
    memcpy(out, cc_blob_magic, 4);
    memcpy(out + 4, &cc_blob_word, 4);
    memcpy(out + 8, &s->time, sizeof(double));
    return settle(c, cc_impl_write_payload(c, call, s->data, out + BLOB_HEADER, payload));
}

CcStatus cc_deserialize(void *pointer, const char *call, const unsigned char *bytes, size_t size, void **state) {
    CcInstance *c = cc_checked(pointer, call, M_FMU_STATE);
    if (c == NULL) return ST_ERROR;
    if (bytes == NULL || state == NULL || size < BLOB_HEADER || memcmp(bytes, cc_blob_magic, 4) != 0) {
        cc_not_serialized(c, call, size);
        return ST_ERROR;
    }
    uint32_t word;
    double time;
    memcpy(&word, bytes + 4, 4);
    memcpy(&time, bytes + 8, sizeof(double));
    if (!isfinite(time)) {
        cc_logc(c, ST_ERROR, CC_MSG_NON_FINITE_TIME_CATEGORY, CC_MSG_NON_FINITE_TIME, call);
        return ST_ERROR;
    }
    void *data = NULL;
    CcStatus st = settle(c, cc_impl_read_payload(c, call, word, bytes + BLOB_HEADER, size - BLOB_HEADER, &data));
    if (st > ST_WARNING) return st;
    Saved *s = new_saved(c);
    if (s == NULL) {
        cc_impl_release(c, data);
        return ST_ERROR;
    }
    s->data = data;
    s->time = time;
    *state = s;
    return st;
}

CcStatus cc_unsupported(void *pointer, const char *call, const char *why) {
    CcInstance *c = cc_instance(pointer);
    if (c != NULL) cc_not_supported(c, call, why);
    return ST_ERROR;
}

void cc_refuse_type(const CcInstance *c, const char *call, CcRef vr, const char *name, const char *is,
                    const char *wanted, const char *note) {
    cc_logc(c, ST_ERROR, CC_MSG_WRONG_TYPE_CATEGORY, CC_MSG_WRONG_TYPE, call, name, (unsigned long long)vr, is,
            strchr("AEIOU", wanted[0]) ? "an" : "a", wanted, note);
}

void cc_unknown_reference(const CcInstance *c, const char *call, CcRef vr) {
    cc_logc(c, ST_ERROR, CC_MSG_UNKNOWN_REFERENCE_CATEGORY, CC_MSG_UNKNOWN_REFERENCE, call, (unsigned long long)vr);
}

void cc_null_array(const CcInstance *c, const char *call, size_t n) {
    cc_logc(c, ST_ERROR, CC_MSG_NULL_ARRAY_CATEGORY, CC_MSG_NULL_ARRAY, call, (unsigned long long)n);
}

void cc_not_supported(const CcInstance *c, const char *call, const char *why) {
    cc_logc(c, ST_ERROR, CC_MSG_NOT_SUPPORTED_CATEGORY, CC_MSG_NOT_SUPPORTED, call, why);
}

void cc_not_serialized(const CcInstance *c, const char *call, size_t size) {
    cc_logc(c, ST_ERROR, CC_MSG_NOT_SERIALIZED_CATEGORY, CC_MSG_NOT_SERIALIZED, call, (unsigned long long)size);
}
