/* carcosim's FMI 2.0 co-simulation runtime for Python slaves (the binary of CarPlant.fmu and IsmcController.fmu).
 *
 * It takes the place of pythonfmu's C++ wrapper and drives the same Python slave protocol (a subclass of
 * pythonfmu's Fmi2Slave, found in resources/ through slavemodule.txt), with what that wrapper lacked:
 *
 * - No exit handler, no global C++ object, no Py_Finalize: a process that loaded the FMU exits cleanly whatever
 *   the order of its exit handlers (pythonfmu 0.7.0 reset a freed std::shared_ptr from a destructor at exit and
 *   corrupted the heap). The library is linked with -z nodelete, so objects the interpreter holds stay mapped.
 * - The binary links the libpython it was built with (DT_NEEDED plus a RUNPATH to its folder), and when the
 *   host has no interpreter running it starts that Python from the home compiled in (CARCOSIM_PYTHON_HOME),
 *   isolated from the environment and from whatever python3 is first on PATH, without site-packages and without
 *   taking over the host's signal handlers. The interpreter is never finalized (FMUs of one process share it).
 * - The FMI 2.0 co-simulation state machine and the variability rules, checked before any Python runs: a call in
 *   the wrong state, an unknown value reference, a variable of the wrong type, a fixed parameter set after
 *   initialization, a doStep whose time is not the FMU's time, a non-positive step: fmi2Error with a message
 *   naming the call, and the instance stays as it was.
 * - A Python exception carrying an ``fmi2_status`` attribute (the slaves' refused values) returns that status and
 *   logs its message; any other exception is a defect and returns fmi2Fatal with the traceback in the log.
 * - Messages of status warning and above always reach the logger; fmi2OK messages only with logging on.
 *
 * Compile-time definitions (set by carcosim's build): CARCOSIM_PYTHON_HOME (sys.base_prefix of the building
 * Python), CARCOSIM_PYTHON_LIBRARY (its libpython, for messages), CARCOSIM_RUNTIME_VERSION.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <dlfcn.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "fmi2Functions.h"

#define FMI2_COMMON_IMPLEMENTATION
#define INSTANCE_MAGIC 0x63617263u /* "carc" */
#define STATE_MAGIC 0x73746174u /* "stat" */
#include "fmi2_common.h" /* the state machine, logging and the calls shared with the native FMUs */

#ifndef CARCOSIM_PYTHON_HOME
#error "define CARCOSIM_PYTHON_HOME: the prefix of the Python this FMU runs on"
#endif
#ifndef CARCOSIM_PYTHON_LIBRARY
#define CARCOSIM_PYTHON_LIBRARY "libpython" PY_VERSION
#endif
#ifndef CARCOSIM_RUNTIME_VERSION
#define CARCOSIM_RUNTIME_VERSION "unknown"
#endif

#define STRINGIFY_(x) #x
#define STRINGIFY(x) STRINGIFY_(x)
#define PY_MINOR_PREFIX STRINGIFY(PY_MAJOR_VERSION) "." STRINGIFY(PY_MINOR_VERSION) "."

/* the version of this runtime, readable in the binary (strings, or dlsym from a host) */
__attribute__((visibility("default"))) const char carcosim_runtime_info[] =
    "carcosim FMI 2.0 Python runtime " CARCOSIM_RUNTIME_VERSION "; Python " PY_VERSION " at " CARCOSIM_PYTHON_HOME
    " (" CARCOSIM_PYTHON_LIBRARY ")";

/* T_*, C_* and V_* and their names: pythonfmu's enumerations (pythonfmu/enums.py), in fmi2_common.h */

typedef struct {
    char *name;
    int type, causality, variability;
} Variable;

#define BLOB_MAGIC "CCS1"          /* serialized FMU state: magic, 4 reserved bytes, time, the slave's bytes */
#define BLOB_HEADER 16

typedef struct {
    FMI2_COMMON_FIELDS /* magic, name, logger, env, logging_on, state, time: fmi2_common.h */
    int visible;
    char *resources; /* a file system path */
    PyObject *cls, *slave, *log_queue, *strings;
    Variable *vars;
    size_t n_vars;
} Instance;

typedef struct {
    unsigned magic;
    PyObject *py, *blob; /* the slave's state, and its serialization once asked for */
    double time;
} SavedState;

/* interned method names, created under the lock once the interpreter runs */
static PyObject *s_get_real, *s_get_integer, *s_get_boolean, *s_get_string, *s_set_real, *s_set_integer,
    *s_set_boolean, *s_set_string, *s_do_step, *s_fmi2_status;

/* ---- the interpreter --------------------------------------------------------------------------------------- */
static pthread_mutex_t python_lock = PTHREAD_MUTEX_INITIALIZER;
static int names_ready = 0;

static int intern_names(void) {
#define INTERN(var, text) if ((var = PyUnicode_InternFromString(text)) == NULL) return -1
    INTERN(s_get_real, "get_real");
    INTERN(s_get_integer, "get_integer");
    INTERN(s_get_boolean, "get_boolean");
    INTERN(s_get_string, "get_string");
    INTERN(s_set_real, "set_real");
    INTERN(s_set_integer, "set_integer");
    INTERN(s_set_boolean, "set_boolean");
    INTERN(s_set_string, "set_string");
    INTERN(s_do_step, "do_step");
    INTERN(s_fmi2_status, "fmi2_status");
#undef INTERN
    return 0;
}

/* Make sure an interpreter of the right version runs in this process; 0 on success, else a message in err. */
static int python_ready(char *err, size_t n) {
    int rc = 0;
    pthread_mutex_lock(&python_lock);
    if (!Py_IsInitialized()) {
        char probe[4096];
        snprintf(probe, sizeof probe, "%s/lib/python%d.%d/os.py", CARCOSIM_PYTHON_HOME, PY_MAJOR_VERSION,
                 PY_MINOR_VERSION);
        if (access(probe, R_OK) != 0) {
            snprintf(err, n, "this FMU runs on Python %s installed at %s, whose standard library is missing (%s "
                     "not found); install that Python, or rebuild the FMU with carcosim on this machine",
                     PY_VERSION, CARCOSIM_PYTHON_HOME, probe);
            rc = -1;
            goto done;
        }
        /* a host that loaded this library with RTLD_LOCAL left libpython out of the global scope, where the
         * interpreter's extension modules (math, _struct, ...) look for its symbols: promote it */
        Dl_info info;
        if (dladdr((void *)&Py_InitializeFromConfig, &info) == 0 || info.dli_fname == NULL ||
            dlopen(info.dli_fname, RTLD_NOW | RTLD_GLOBAL | RTLD_NOLOAD) == NULL) {
            snprintf(err, n, "cannot make %s visible to Python's extension modules: %s", CARCOSIM_PYTHON_LIBRARY,
                     dlerror());
            rc = -1;
            goto done;
        }
        PyConfig config;
        PyConfig_InitIsolatedConfig(&config);
        config.install_signal_handlers = 0; /* Ctrl-C stays the host's */
        config.site_import = 0;             /* the FMUs need the standard library only */
        config.write_bytecode = 0;          /* never write into the FMU's resources */
        config.parse_argv = 0;
        PyStatus status = PyConfig_SetBytesString(&config, &config.home, CARCOSIM_PYTHON_HOME);
        if (!PyStatus_Exception(status))
            status = PyConfig_SetBytesString(&config, &config.program_name, CARCOSIM_PYTHON_HOME "/bin/python3");
        if (!PyStatus_Exception(status)) status = Py_InitializeFromConfig(&config);
        PyConfig_Clear(&config);
        if (PyStatus_Exception(status)) {
            snprintf(err, n, "cannot start Python %s from %s: %s", PY_VERSION, CARCOSIM_PYTHON_HOME,
                     status.err_msg ? status.err_msg : "unknown error");
            rc = -1;
            goto done;
        }
        if (intern_names() != 0) {
            PyErr_Clear();
            snprintf(err, n, "cannot prepare the Python interpreter");
            rc = -1;
        } else {
            names_ready = 1;
        }
        PyEval_SaveThread(); /* let any thread take the interpreter; it is never finalized */
        goto done;
    }
    if (strncmp(Py_GetVersion(), PY_MINOR_PREFIX, strlen(PY_MINOR_PREFIX)) != 0) {
        snprintf(err, n, "this FMU runs on Python %s (%s), but the host process runs Python %.20s", PY_VERSION,
                 CARCOSIM_PYTHON_HOME, Py_GetVersion());
        rc = -1;
        goto done;
    }
    if (!names_ready) {
        PyGILState_STATE g = PyGILState_Ensure();
        if (intern_names() != 0) {
            PyErr_Clear();
            snprintf(err, n, "cannot prepare the Python interpreter");
            rc = -1;
        } else {
            names_ready = 1;
        }
        PyGILState_Release(g);
    }
done:
    pthread_mutex_unlock(&python_lock);
    return rc;
}

/* The message of the pending Python exception (cleared); with the traceback when full is set. New memory. */
static char *exception_text(int full, PyObject **value_out) {
    PyObject *type, *value, *tb;
    PyErr_Fetch(&type, &value, &tb);
    PyErr_NormalizeException(&type, &value, &tb);
    if (tb != NULL && value != NULL) PyException_SetTraceback(value, tb);
    PyObject *text = NULL;
    if (full) {
        PyObject *mod = PyImport_ImportModule("traceback");
        if (mod != NULL) {
            PyObject *lines = PyObject_CallMethod(mod, "format_exception", "OOO", type ? type : Py_None,
                                                  value ? value : Py_None, tb ? tb : Py_None);
            if (lines != NULL) {
                PyObject *sep = PyUnicode_FromString("");
                if (sep != NULL) text = PyUnicode_Join(sep, lines);
                Py_XDECREF(sep);
                Py_DECREF(lines);
            }
            Py_DECREF(mod);
        }
        PyErr_Clear();
    }
    if (text == NULL && value != NULL) { /* a refusal: its message says it all */
        text = PyObject_Str(value);
        PyErr_Clear();
    }
    const char *utf8 = text ? PyUnicode_AsUTF8(text) : NULL;
    char *out = strdup(utf8 ? utf8 : "unknown Python error");
    PyErr_Clear();
    Py_XDECREF(text);
    Py_XDECREF(type);
    Py_XDECREF(tb);
    if (value_out) *value_out = value;
    else Py_XDECREF(value);
    return out;
}

/* ---- instances --------------------------------------------------------------------------------------------- */
static void flush_log(Instance *c) {
    if (c->log_queue == NULL || !PyList_Check(c->log_queue)) return;
    Py_ssize_t n = PyList_GET_SIZE(c->log_queue);
    if (n == 0) return;
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *item = PyList_GET_ITEM(c->log_queue, i);
        PyObject *status = PyObject_GetAttrString(item, "status");
        PyObject *category = PyObject_GetAttrString(item, "category");
        PyObject *msg = PyObject_GetAttrString(item, "msg");
        PyObject *msg_text = msg ? PyObject_Str(msg) : NULL;
        long st = status ? PyLong_AsLong(status) : fmi2OK;
        const char *cat = (category && PyUnicode_Check(category)) ? PyUnicode_AsUTF8(category) : NULL;
        const char *text = msg_text ? PyUnicode_AsUTF8(msg_text) : NULL;
        if (st < fmi2OK || st > fmi2Pending) st = fmi2OK;
        PyErr_Clear();
        if (text != NULL) emit(c->logger, c->env, c->name, c->logging_on, (fmi2Status)st, cat, text);
        Py_XDECREF(status);
        Py_XDECREF(category);
        Py_XDECREF(msg);
        Py_XDECREF(msg_text);
    }
    PyList_SetSlice(c->log_queue, 0, n, NULL);
    PyErr_Clear();
}

/* Whether the pending Python exception carries an fmi2_status (a refusal of the slave's, not a defect). */
static int has_status_attribute(void) {
    PyObject *type, *val, *tb;
    PyErr_Fetch(&type, &val, &tb);
    PyErr_NormalizeException(&type, &val, &tb);
    int has = val != NULL && PyObject_HasAttr(val, s_fmi2_status);
    PyErr_Restore(type, val, tb);
    return has;
}

/* The pending Python exception of `call` as an FMI status: its fmi2_status attribute, else fmi2Fatal. */
static fmi2Status python_failure(Instance *c, const char *call) {
    int interrupted = PyErr_ExceptionMatches(PyExc_KeyboardInterrupt);
    PyObject *value = NULL;
    /* peek at the status before formatting: a fatal error gets its traceback */
    PyObject *type, *val, *tb;
    PyErr_Fetch(&type, &val, &tb);
    PyErr_NormalizeException(&type, &val, &tb);
    long status = fmi2Fatal;
    if (val != NULL && PyObject_HasAttr(val, s_fmi2_status)) {
        PyObject *st = PyObject_GetAttr(val, s_fmi2_status);
        if (st != NULL) status = PyLong_AsLong(st);
        Py_XDECREF(st);
        PyErr_Clear();
        if (status < fmi2Warning || status > fmi2Fatal) status = fmi2Fatal;
    } else if (interrupted) {
        status = fmi2Error;
    }
    PyErr_Restore(type, val, tb);
    char *text = exception_text(status == fmi2Fatal, &value);
    Py_XDECREF(value);
    flush_log(c);
    if (interrupted)
        logf_(c, fmi2Error, "%s: interrupted (KeyboardInterrupt); the call was abandoned", call);
    else if (status == fmi2Fatal)
        logf_(c, fmi2Fatal, "%s: unexpected error in the FMU's Python code; this instance can no longer be used:\n%s",
              call, text);
    else
        logf_(c, (fmi2Status)status, "%s: %s", call, text);
    free(text);
    if (interrupted) PyErr_SetInterrupt(); /* hand Ctrl-C back to a Python host */
    if (status == fmi2Fatal) c->state = S_FATAL;
    return (fmi2Status)status;
}

#define checked(comp, call, mask) ((Instance *)fmi2_checked(comp, call, mask))

static int read_variables(Instance *c) {
    PyObject *vars = PyObject_GetAttrString(c->slave, "vars");
    if (vars == NULL) return -1;
    PyObject *items = PyMapping_Items(vars);
    Py_DECREF(vars);
    if (items == NULL) return -1;
    Py_ssize_t n = PyList_GET_SIZE(items);
    size_t size = 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        long vr = PyLong_AsLong(PyTuple_GET_ITEM(PyList_GET_ITEM(items, i), 0));
        if (vr < 0 || PyErr_Occurred()) {
            Py_DECREF(items);
            if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "negative value reference");
            return -1;
        }
        if ((size_t)vr + 1 > size) size = (size_t)vr + 1;
    }
    c->vars = calloc(size ? size : 1, sizeof(Variable));
    c->n_vars = size;
    for (size_t i = 0; i < size; i++) c->vars[i].type = -1; /* a hole: no such value reference */
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *pair = PyList_GET_ITEM(items, i);
        long vr = PyLong_AsLong(PyTuple_GET_ITEM(pair, 0));
        PyObject *var = PyTuple_GET_ITEM(pair, 1);
        Variable *v = &c->vars[vr];
        const char *tname = Py_TYPE(var)->tp_name;
        v->type = T_OTHER;
        for (int t = T_REAL; t < T_OTHER; t++)
            if (strcmp(tname, TYPE_NAMES[t]) == 0) v->type = t;
        int *fields[] = {&v->causality, &v->variability};
        const char *attrs[] = {"causality", "variability"};
        int defaults[] = {C_LOCAL, V_CONTINUOUS};
        for (int k = 0; k < 2; k++) {
            *fields[k] = defaults[k];
            PyObject *e = PyObject_GetAttrString(var, attrs[k]);
            if (e != NULL && e != Py_None) {
                PyObject *value = PyObject_GetAttrString(e, "value");
                if (value != NULL) *fields[k] = (int)PyLong_AsLong(value);
                Py_XDECREF(value);
            }
            Py_XDECREF(e);
            PyErr_Clear();
        }
        if (v->causality < C_PARAMETER || v->causality > C_LOCAL) v->causality = C_LOCAL;
        if (v->variability < V_CONSTANT || v->variability > V_CONTINUOUS) v->variability = V_CONTINUOUS;
        PyObject *name = PyObject_GetAttrString(var, "name");
        const char *s = (name && PyUnicode_Check(name)) ? PyUnicode_AsUTF8(name) : NULL;
        v->name = strdup(s ? s : "?");
        Py_XDECREF(name);
        PyErr_Clear();
    }
    Py_DECREF(items);
    return 0;
}

static void free_variables(Instance *c) {
    for (size_t i = 0; i < c->n_vars; i++) free(c->vars[i].name);
    free(c->vars);
    c->vars = NULL;
    c->n_vars = 0;
}

/* A new Python slave for c (at instantiation and reset); 0 on success, else the exception is pending. */
static int make_slave(Instance *c) {
    PyObject *kwargs = Py_BuildValue("{s:s,s:s,s:O}", "instance_name", c->name, "resources", c->resources,
                                     "visible", c->visible ? Py_True : Py_False);
    if (kwargs == NULL) return -1;
    PyObject *args = PyTuple_New(0);
    PyObject *slave = args ? PyObject_Call(c->cls, args, kwargs) : NULL;
    Py_XDECREF(args);
    Py_DECREF(kwargs);
    if (slave == NULL) return -1;
    PyObject *queue = PyObject_CallMethod(slave, "_get_log_queue", NULL);
    if (queue == NULL) {
        Py_DECREF(slave);
        return -1;
    }
    Py_XDECREF(c->slave);
    Py_XDECREF(c->log_queue);
    c->slave = slave;
    c->log_queue = queue;
    free_variables(c);
    return read_variables(c);
}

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

/* The first line of the resource `file`, without its line end and trailing blanks; 0 when read, -1 when not. */
static int read_resource_line(const char *resources, const char *file, char *line, size_t n) {
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", resources, file);
    FILE *f = fopen(path, "r");
    if (f == NULL) return -1;
    int ok = fgets(line, (int)n, f) != NULL;
    fclose(f);
    if (!ok) return -1;
    line[strcspn(line, "\r\n \t")] = '\0';
    return 0;
}

static int read_module_name(const char *resources, char *name, size_t n) {
    if (read_resource_line(resources, "slavemodule.txt", name, n) != 0) return -1;
    for (const char *s = name; *s; s++)
        if (!(*s == '_' || (*s >= '0' && *s <= '9') || (*s >= 'a' && *s <= 'z') || (*s >= 'A' && *s <= 'Z')))
            return -1;
    return name[0] ? 0 : -1;
}

/* The FMU's GUID as carcosim's build wrote it beside the slave (resources/guid.txt, not part of the digest that
 * makes the GUID); 0 when read, -1 when missing or malformed. */
static int read_guid(const char *resources, char *guid, size_t n) {
    return read_resource_line(resources, "guid.txt", guid, n) == 0 && guid[0] == '{' ? 0 : -1;
}

/* resources first on sys.path: the slave, its core and the copy of pythonfmu that pythonfmu's build bundles */
static int extend_sys_path(const char *resources) {
    PyObject *path = PySys_GetObject("path"); /* borrowed */
    if (path == NULL || !PyList_Check(path)) {
        PyErr_SetString(PyExc_RuntimeError, "sys.path is not a list");
        return -1;
    }
    PyObject *entry = PyUnicode_DecodeFSDefault(resources);
    if (entry == NULL) return -1;
    int present = PySequence_Contains(path, entry);
    int rc = present ? 0 : PyList_Insert(path, 0, entry);
    Py_DECREF(entry);
    return (present < 0 || rc != 0) ? -1 : 0;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    const char *name = instanceName ? instanceName : "";
    if (fmuType != fmi2CoSimulation) {
        log_raw(functions, name, fmi2Error, "fmi2Instantiate: this FMU supports co-simulation only");
        return NULL;
    }
    char *resources = uri_to_path(fmuResourceLocation);
    char module[256];
    if (resources == NULL || read_module_name(resources, module, sizeof module) != 0) {
        log_raw(functions, name, fmi2Error, "fmi2Instantiate: fmuResourceLocation %s is not the FMU's resources "
                "folder (no valid slavemodule.txt in it)", fmuResourceLocation ? fmuResourceLocation : "(null)");
        free(resources);
        return NULL;
    }
    char guid[64];
    if (read_guid(resources, guid, sizeof guid) != 0) {
        log_raw(functions, name, fmi2Error, "fmi2Instantiate: the FMU's resources folder %s has no valid guid.txt",
                resources);
        free(resources);
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, guid) != 0) {
        log_raw(functions, name, fmi2Error, "fmi2Instantiate: the GUID %s is not this FMU's (%s): the model "
                "description and the binary belong to different FMUs", fmuGUID ? fmuGUID : "(null)", guid);
        free(resources);
        return NULL;
    }
    char err[8192];
    if (python_ready(err, sizeof err) != 0) {
        log_raw(functions, name, fmi2Error, "fmi2Instantiate: %s", err);
        free(resources);
        return NULL;
    }
    Instance *c = calloc(1, sizeof *c);
    if (c == NULL || fmi2_register_instance(c) != 0) {
        free(c);
        free(resources);
        return NULL;
    }
    c->magic = INSTANCE_MAGIC;
    c->name = strdup(name);
    c->logger = functions ? functions->logger : NULL;
    c->env = functions ? functions->componentEnvironment : NULL;
    c->logging_on = loggingOn ? 1 : 0;
    c->visible = visible ? 1 : 0;
    c->state = S_INSTANTIATED;
    c->resources = resources;

    PyGILState_STATE g = PyGILState_Ensure();
    int ok = 0;
    if (extend_sys_path(resources) == 0) {
        PyObject *mod = PyImport_ImportModule(module);
        if (mod != NULL) {
            c->cls = PyObject_GetAttrString(mod, module);
            Py_DECREF(mod);
            if (c->cls != NULL && make_slave(c) == 0) ok = 1;
        }
    }
    if (!ok) {
        python_failure(c, "fmi2Instantiate");
        Py_CLEAR(c->slave);
        Py_CLEAR(c->log_queue);
        Py_CLEAR(c->cls);
    } else {
        flush_log(c);
    }
    PyGILState_Release(g);
    if (!ok) {
        fmi2_unregister_instance(c);
        free_variables(c);
        free(c->name);
        free(c->resources);
        fmi2_clear_tag(&c->magic);
        free(c);
        return NULL;
    }
    return c;
}

/* What a saved state holds (its Python objects), released before the state is freed; with the GIL held. */
static void release_state(void *s) {
    SavedState *state = (SavedState *)s;
    Py_CLEAR(state->py);
    Py_CLEAR(state->blob);
}

void fmi2FreeInstance(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!fmi2_unregister_instance(c)) return; /* NULL, freed already, or not an instance of this FMU */
    fmi2_clear_tag(&c->magic);
    if (Py_IsInitialized()) {
        PyGILState_STATE g = PyGILState_Ensure();
        fmi2_free_all_states(c, release_state); /* the states it still holds go with it */
        Py_CLEAR(c->slave);
        Py_CLEAR(c->log_queue);
        Py_CLEAR(c->strings);
        Py_CLEAR(c->cls);
        PyGILState_Release(g);
    } else {
        fmi2_free_all_states(c, NULL);
    }
    free_variables(c);
    free(c->name);
    free(c->resources);
    free(c);
}

/* Call a method of the slave with the given arguments (a tuple built by the caller, stolen); result discarded. */
static fmi2Status call_slave(Instance *c, const char *call, const char *method, PyObject *args) {
    if (args == NULL) return python_failure(c, call);
    PyObject *fn = PyObject_GetAttrString(c->slave, method);
    PyObject *r = fn ? PyObject_Call(fn, args, NULL) : NULL;
    Py_XDECREF(fn);
    Py_DECREF(args);
    if (r == NULL) return python_failure(c, call);
    Py_DECREF(r);
    flush_log(c);
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *c = checked(comp, "fmi2SetupExperiment", M_SETUP_EXPERIMENT);
    if (c == NULL) return fmi2Error;
    if (fmi2_check_setup((Fmi2Common *)c, startTime, stopTimeDefined, stopTime) != 0) return fmi2Error;
    PyGILState_STATE g = PyGILState_Ensure();
    PyObject *stop = stopTimeDefined ? PyFloat_FromDouble(stopTime) : (Py_INCREF(Py_None), Py_None);
    PyObject *tol = toleranceDefined ? PyFloat_FromDouble(tolerance) : (Py_INCREF(Py_None), Py_None);
    PyObject *args = (stop && tol) ? Py_BuildValue("(dOO)", startTime, stop, tol) : NULL;
    Py_XDECREF(stop);
    Py_XDECREF(tol);
    fmi2Status st = call_slave(c, "fmi2SetupExperiment", "setup_experiment", args);
    PyGILState_Release(g);
    if (st == fmi2OK) c->time = startTime;
    return st;
}

static fmi2Status transition(fmi2Component comp, const char *call, int mask, const char *method, int next) {
    Instance *c = checked(comp, call, mask);
    if (c == NULL) return fmi2Error;
    PyGILState_STATE g = PyGILState_Ensure();
    fmi2Status st = call_slave(c, call, method, PyTuple_New(0));
    PyGILState_Release(g);
    if (st <= fmi2Warning) c->state = next;
    return st;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    return transition(c, "fmi2EnterInitializationMode", M_ENTER_INITIALIZATION, "enter_initialization_mode",
                      S_INITIALIZATION);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    return transition(c, "fmi2ExitInitializationMode", M_EXIT_INITIALIZATION, "exit_initialization_mode",
                      S_STEP_COMPLETE);
}

fmi2Status fmi2Terminate(fmi2Component c) {
    return transition(c, "fmi2Terminate", M_TERMINATE, "terminate", S_TERMINATED);
}

fmi2Status fmi2Reset(fmi2Component comp) {
    Instance *c = checked(comp, "fmi2Reset", M_RESET);
    if (c == NULL) return fmi2Error;
    PyGILState_STATE g = PyGILState_Ensure();
    fmi2Status st = fmi2OK;
    if (make_slave(c) != 0) st = python_failure(c, "fmi2Reset");
    else flush_log(c);
    PyGILState_Release(g);
    if (st <= fmi2Warning) {
        c->state = S_INSTANTIATED;
        c->time = 0.0;
    }
    return st;
}

/* ---- get and set ------------------------------------------------------------------------------------------- */
/* fmi2_check_refs's view of the slave's variables (by value reference; a gap in the numbering has type -1) */
static const char *lookup(void *instance, fmi2ValueReference vr, int *type, int *causality, int *variability) {
    Instance *c = (Instance *)instance;
    if (vr >= c->n_vars || c->vars[vr].type < 0) return NULL;
    const Variable *v = &c->vars[vr];
    *type = v->type, *causality = v->causality, *variability = v->variability;
    return v->name;
}

static PyObject *vr_list(const fmi2ValueReference vr[], size_t nvr) {
    PyObject *list = PyList_New((Py_ssize_t)nvr);
    if (list == NULL) return NULL;
    for (size_t i = 0; i < nvr; i++) {
        PyObject *x = PyLong_FromUnsignedLong(vr[i]);
        if (x == NULL) {
            Py_DECREF(list);
            return NULL;
        }
        PyList_SET_ITEM(list, (Py_ssize_t)i, x);
    }
    return list;
}

/* get_*: the slave's values for vr, converted by `store` into the caller's array */
typedef int (*Store)(Instance *c, PyObject *item, void *values, size_t i);

static int store_real(Instance *c, PyObject *item, void *values, size_t i) {
    (void)c;
    double x = PyFloat_AsDouble(item);
    if (x == -1.0 && PyErr_Occurred()) return -1;
    ((fmi2Real *)values)[i] = x;
    return 0;
}

static int store_integer(Instance *c, PyObject *item, void *values, size_t i) {
    (void)c;
    long x = PyLong_AsLong(item);
    if (x == -1 && PyErr_Occurred()) return -1;
    if (x < INT32_MIN || x > INT32_MAX) {
        PyErr_Format(PyExc_OverflowError, "integer value %ld does not fit fmi2Integer", x);
        return -1;
    }
    ((fmi2Integer *)values)[i] = (fmi2Integer)x;
    return 0;
}

static int store_boolean(Instance *c, PyObject *item, void *values, size_t i) {
    (void)c;
    int x = PyObject_IsTrue(item);
    if (x < 0) return -1;
    ((fmi2Boolean *)values)[i] = x ? fmi2True : fmi2False;
    return 0;
}

static int store_string(Instance *c, PyObject *item, void *values, size_t i) {
    PyObject *bytes = PyUnicode_AsUTF8String(item);
    if (bytes == NULL) return -1;
    int rc = PyList_Append(c->strings, bytes); /* the strings live until the next fmi2GetString */
    ((fmi2String *)values)[i] = PyBytes_AS_STRING(bytes);
    Py_DECREF(bytes);
    return rc;
}

static fmi2Status get_values(fmi2Component comp, const char *call, PyObject *method, int type,
                             const fmi2ValueReference vr[], size_t nvr, void *values, Store store) {
    Instance *c = checked(comp, call, M_GET);
    if (c == NULL) return fmi2Error;
    if (fmi2_check_refs(c, call, vr, nvr, values, type, 0, lookup) != 0) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    PyGILState_STATE g = PyGILState_Ensure();
    fmi2Status st = fmi2OK;
    if (type == T_STRING) {
        Py_XDECREF(c->strings);
        c->strings = PyList_New(0);
        if (c->strings == NULL) {
            fmi2Status failed = python_failure(c, call);
            PyGILState_Release(g);
            return failed;
        }
    }
    PyObject *list = vr_list(vr, nvr);
    PyObject *r = list ? PyObject_CallMethodOneArg(c->slave, method, list) : NULL;
    Py_XDECREF(list);
    PyObject *seq = r ? PySequence_Fast(r, "the slave's values are not a sequence") : NULL;
    if (seq == NULL) {
        st = python_failure(c, call);
    } else if ((size_t)PySequence_Fast_GET_SIZE(seq) != nvr) {
        logf_(c, fmi2Fatal, "%s: the slave returned %zd values for %zu value references", call,
              PySequence_Fast_GET_SIZE(seq), nvr);
        c->state = S_FATAL;
        st = fmi2Fatal;
    } else {
        for (size_t i = 0; i < nvr && st == fmi2OK; i++)
            if (store(c, PySequence_Fast_GET_ITEM(seq, (Py_ssize_t)i), values, i) != 0)
                st = python_failure(c, call);
        if (st == fmi2OK) flush_log(c);
    }
    Py_XDECREF(seq);
    Py_XDECREF(r);
    PyGILState_Release(g);
    return st;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    return get_values(c, "fmi2GetReal", s_get_real, T_REAL, vr, nvr, value, store_real);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    return get_values(c, "fmi2GetInteger", s_get_integer, T_INTEGER, vr, nvr, value, store_integer);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    return get_values(c, "fmi2GetBoolean", s_get_boolean, T_BOOLEAN, vr, nvr, value, store_boolean);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    return get_values(c, "fmi2GetString", s_get_string, T_STRING, vr, nvr, value, store_string);
}

/* set_*: the caller's values as a Python list, made by `make` */
typedef PyObject *(*Make)(const void *values, size_t i);

static PyObject *make_real(const void *values, size_t i) { return PyFloat_FromDouble(((const fmi2Real *)values)[i]); }
static PyObject *make_integer(const void *values, size_t i) {
    return PyLong_FromLong(((const fmi2Integer *)values)[i]);
}
static PyObject *make_boolean(const void *values, size_t i) {
    return PyBool_FromLong(((const fmi2Boolean *)values)[i] != fmi2False);
}
static PyObject *make_string(const void *values, size_t i) {
    const char *s = ((const fmi2String *)values)[i];
    if (s == NULL) {
        PyErr_SetString(PyExc_ValueError, "a NULL string");
        return NULL;
    }
    return PyUnicode_FromString(s);
}

static fmi2Status set_values(fmi2Component comp, const char *call, PyObject *method, int type,
                             const fmi2ValueReference vr[], size_t nvr, const void *values, Make make) {
    Instance *c = checked(comp, call, M_SET);
    if (c == NULL) return fmi2Error;
    if (fmi2_check_refs(c, call, vr, nvr, values, type, 1, lookup) != 0) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    PyGILState_STATE g = PyGILState_Ensure();
    fmi2Status st = fmi2OK;
    PyObject *list = vr_list(vr, nvr);
    PyObject *vals = PyList_New((Py_ssize_t)nvr);
    for (size_t i = 0; list && vals && i < nvr; i++) {
        PyObject *x = make(values, i);
        if (x == NULL) {
            Py_CLEAR(vals);
            break;
        }
        PyList_SET_ITEM(vals, (Py_ssize_t)i, x);
    }
    PyObject *r = (list && vals) ? PyObject_CallMethodObjArgs(c->slave, method, list, vals, NULL) : NULL;
    if (r == NULL) st = python_failure(c, call);
    else flush_log(c);
    Py_XDECREF(r);
    Py_XDECREF(list);
    Py_XDECREF(vals);
    PyGILState_Release(g);
    return st;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    return set_values(c, "fmi2SetReal", s_set_real, T_REAL, vr, nvr, value, make_real);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    return set_values(c, "fmi2SetInteger", s_set_integer, T_INTEGER, vr, nvr, value, make_integer);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    return set_values(c, "fmi2SetBoolean", s_set_boolean, T_BOOLEAN, vr, nvr, value, make_boolean);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    return set_values(c, "fmi2SetString", s_set_string, T_STRING, vr, nvr, value, make_string);
}

/* ---- stepping ---------------------------------------------------------------------------------------------- */
fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    Instance *c = checked(comp, "fmi2DoStep", M_DO_STEP);
    if (c == NULL) return fmi2Error;
    double t = currentCommunicationPoint, h = communicationStepSize;
    if (fmi2_check_step((Fmi2Common *)c, t, h) != 0) return fmi2Error;
    PyGILState_STATE g = PyGILState_Ensure();
    fmi2Status st;
    PyObject *ta = PyFloat_FromDouble(t), *ha = PyFloat_FromDouble(h);
    PyObject *r = (ta && ha) ? PyObject_CallMethodObjArgs(c->slave, s_do_step, ta, ha, NULL) : NULL;
    Py_XDECREF(ta);
    Py_XDECREF(ha);
    if (r == NULL) {
        st = python_failure(c, "fmi2DoStep");
    } else {
        int ok = PyObject_IsTrue(r);
        Py_DECREF(r);
        if (ok < 0) {
            st = python_failure(c, "fmi2DoStep");
        } else {
            flush_log(c);
            st = ok ? fmi2OK : fmi2Discard;
        }
    }
    PyGILState_Release(g);
    if (st == fmi2OK) c->time = t + h;
    else if (st == fmi2Discard) c->state = S_STEP_FAILED;
    return st;
}

/* ---- FMU state --------------------------------------------------------------------------------------------- */
#define saved(c, call, s) ((SavedState *)fmi2_saved(c, call, s))

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    Instance *c = checked(comp, "fmi2GetFMUstate", M_FMU_STATE);
    if (c == NULL) return fmi2Error;
    SavedState *state = fmi2_state_to_fill(c, FMUstate, sizeof *state);
    if (state == NULL) return fmi2Error;
    PyGILState_STATE g = PyGILState_Ensure();
    fmi2Status st = fmi2OK;
    PyObject *py = PyObject_CallMethod(c->slave, "_get_fmu_state", NULL);
    if (py == NULL) {
        st = python_failure(c, "fmi2GetFMUstate");
        if (*FMUstate == NULL) fmi2_discard_state(c, state);
    } else {
        Py_XDECREF(state->py);
        Py_CLEAR(state->blob);
        state->py = py;
        state->time = c->time;
        state->magic = STATE_MAGIC;
        *FMUstate = state;
        flush_log(c);
    }
    PyGILState_Release(g);
    return st;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate) {
    Instance *c = checked(comp, "fmi2SetFMUstate", M_FMU_STATE);
    if (c == NULL) return fmi2Error;
    SavedState *state = saved(c, "fmi2SetFMUstate", FMUstate);
    if (state == NULL) return fmi2Error;
    PyGILState_STATE g = PyGILState_Ensure();
    fmi2Status st = call_slave(c, "fmi2SetFMUstate", "_set_fmu_state", Py_BuildValue("(O)", state->py));
    PyGILState_Release(g);
    if (st <= fmi2Warning) {
        c->time = state->time;
        if (c->state == S_STEP_FAILED) c->state = S_STEP_COMPLETE;
    }
    return st;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    Instance *c = checked(comp, "fmi2FreeFMUstate", M_FMU_STATE);
    if (c == NULL) return fmi2Error;
    if (FMUstate == NULL || *FMUstate == NULL) return fmi2OK;
    SavedState *state = saved(c, "fmi2FreeFMUstate", *FMUstate);
    if (state == NULL) return fmi2Error;
    PyGILState_STATE g = PyGILState_Ensure();
    release_state(state);
    PyGILState_Release(g);
    return fmi2_free_state(c, state, FMUstate);
}

/* The serialization of a state (made once, kept with it); NULL with a pending exception on failure. */
static PyObject *blob_of(Instance *c, SavedState *state) {
    if (state->blob == NULL) state->blob = PyObject_CallMethod(c->cls, "_fmu_state_to_bytes", "(O)", state->py);
    if (state->blob != NULL && !PyBytes_Check(state->blob)) {
        Py_CLEAR(state->blob);
        PyErr_SetString(PyExc_TypeError, "_fmu_state_to_bytes did not return bytes");
    }
    return state->blob;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate, size_t *size) {
    Instance *c = checked(comp, "fmi2SerializedFMUstateSize", M_FMU_STATE);
    if (c == NULL) return fmi2Error;
    SavedState *state = saved(c, "fmi2SerializedFMUstateSize", FMUstate);
    if (state == NULL || size == NULL) return fmi2Error;
    PyGILState_STATE g = PyGILState_Ensure();
    fmi2Status st = fmi2OK;
    PyObject *blob = blob_of(c, state);
    if (blob == NULL) st = python_failure(c, "fmi2SerializedFMUstateSize");
    else *size = BLOB_HEADER + (size_t)PyBytes_GET_SIZE(blob);
    PyGILState_Release(g);
    return st;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    Instance *c = checked(comp, "fmi2SerializeFMUstate", M_FMU_STATE);
    if (c == NULL) return fmi2Error;
    SavedState *state = saved(c, "fmi2SerializeFMUstate", FMUstate);
    if (state == NULL || serializedState == NULL) return fmi2Error;
    PyGILState_STATE g = PyGILState_Ensure();
    fmi2Status st = fmi2OK;
    PyObject *blob = blob_of(c, state);
    if (blob == NULL) {
        st = python_failure(c, "fmi2SerializeFMUstate");
    } else if (size != BLOB_HEADER + (size_t)PyBytes_GET_SIZE(blob)) {
        logf_(c, fmi2Error, "fmi2SerializeFMUstate: size %zu is not the one fmi2SerializedFMUstateSize gave (%zu)",
              size, BLOB_HEADER + (size_t)PyBytes_GET_SIZE(blob));
        st = fmi2Error;
    } else {
        memset(serializedState, 0, BLOB_HEADER);
        memcpy(serializedState, BLOB_MAGIC, 4);
        memcpy(serializedState + 8, &state->time, sizeof(double));
        memcpy(serializedState + BLOB_HEADER, PyBytes_AS_STRING(blob), (size_t)PyBytes_GET_SIZE(blob));
    }
    PyGILState_Release(g);
    return st;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    Instance *c = checked(comp, "fmi2DeSerializeFMUstate", M_FMU_STATE);
    if (c == NULL) return fmi2Error;
    if (serializedState == NULL || FMUstate == NULL || size < BLOB_HEADER ||
        memcmp(serializedState, BLOB_MAGIC, 4) != 0) {
        logf_(c, fmi2Error, "fmi2DeSerializeFMUstate: not a serialized state of this FMU (%zu bytes)", size);
        return fmi2Error;
    }
    double time;
    memcpy(&time, serializedState + 8, sizeof(double));
    if (!isfinite(time)) {
        logf_(c, fmi2Error, "fmi2DeSerializeFMUstate: the serialized state has a non-finite time");
        return fmi2Error;
    }
    PyGILState_STATE g = PyGILState_Ensure();
    fmi2Status st = fmi2OK;
    PyObject *bytes = PyBytes_FromStringAndSize(serializedState + BLOB_HEADER, (Py_ssize_t)(size - BLOB_HEADER));
    PyObject *py = bytes ? PyObject_CallMethod(c->cls, "_fmu_state_from_bytes", "(O)", bytes) : NULL;
    Py_XDECREF(bytes);
    SavedState *state = py ? fmi2_new_state(c, sizeof *state) : NULL;
    if (state == NULL) {
        if (py == NULL && has_status_attribute()) {
            st = python_failure(c, "fmi2DeSerializeFMUstate"); /* the slave's refusal, naming the culprit */
        } else if (py == NULL && !PyErr_ExceptionMatches(PyExc_KeyboardInterrupt)) {
            PyErr_Clear(); /* bytes that are no state of this slave: bad input, not a defect of the FMU */
            logf_(c, fmi2Error, "fmi2DeSerializeFMUstate: not a serialized state of this FMU (%zu bytes)", size);
            st = fmi2Error;
        } else {
            st = py == NULL ? python_failure(c, "fmi2DeSerializeFMUstate") : fmi2Error;
        }
        Py_XDECREF(py);
    } else {
        state->magic = STATE_MAGIC;
        state->py = py;
        state->time = time;
        *FMUstate = state;
        flush_log(c);
    }
    PyGILState_Release(g);
    return st;
}
