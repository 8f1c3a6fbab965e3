/* carcosim's Python model implementation of the FMU contract (cc_contract.h): the binary of the pythonfmu flavour of
 * CarPlant.fmu and IsmcController.fmu, under either FMI layer (fmi2_layer.c: FMI 2.0, fmi3_layer.c: FMI 3.0).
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
 * - The state machine and the variability rules are the core's (cc_core.c), checked before any Python runs.
 * - A Python exception carrying an ``fmi2_status`` attribute (the slaves' refused values) returns that status and
 *   logs its message; any other exception is a defect and returns a fatal status with the traceback in the log.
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

#include "carcosim_messages.h" /* the message catalogue */
#include "cc_contract.h"       /* the contract; the state machine is the core's */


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
    "carcosim Python model runtime " CARCOSIM_RUNTIME_VERSION "; Python " PY_VERSION " at " CARCOSIM_PYTHON_HOME
    " (" CARCOSIM_PYTHON_LIBRARY ")";

const unsigned cc_instance_tag = 0x63617263u; /* "carc" */
const char cc_blob_magic[4] = {'C', 'C', 'S', '1'}; /* then 4 reserved bytes, the time, the slave's bytes */
const uint32_t cc_blob_word = 0;

/* T_*, C_* and V_*: pythonfmu's enumerations (pythonfmu/enums.py), the contract's */
static const char *TYPE_NAMES[] = {"Real", "Integer", "Boolean", "String", "other"}; /* pythonfmu's class names */

typedef struct {
    char *name;
    int type, causality, variability;
} Variable;

typedef struct {
    CcInstance *cc; /* the core's instance: name, logging */
    int visible;
    char *resources; /* a file system path */
    PyObject *cls, *slave, *log_queue, *strings;
    Variable *vars;
    size_t n_vars;
} Instance;

typedef struct {
    PyObject *py, *blob; /* the slave's state, and its serialization once asked for */
} Payload;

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

/* The interned names, once (with the interpreter's lock held): 0, or -1 and a message in err. */
static int prepare_names(char *err, size_t n) {
    if (intern_names() != 0) {
        PyErr_Clear();
        snprintf(err, n, "cannot prepare the Python interpreter");
        return -1;
    }
    names_ready = 1;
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
        rc = prepare_names(err, n);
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
        rc = prepare_names(err, n);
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
static Instance *py(const CcInstance *c) { return (Instance *)c->impl; }

/* The slave's log records, handed to the core's logger under their own categories (with the GIL held). */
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
        long st = status ? PyLong_AsLong(status) : ST_OK;
        const char *cat = (category && PyUnicode_Check(category)) ? PyUnicode_AsUTF8(category) : NULL;
        const char *text = msg_text ? PyUnicode_AsUTF8(msg_text) : NULL;
        if (st < ST_OK || st > ST_FATAL) st = ST_OK;
        PyErr_Clear();
        if (text != NULL) cc_emit(c->cc, (CcStatus)st, cat, text);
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


/* The pending Python exception of `call` as a status: its fmi2_status attribute, else fatal. */
static CcStatus python_failure(Instance *c, const char *call) {
    int interrupted = PyErr_ExceptionMatches(PyExc_KeyboardInterrupt);
    PyObject *value = NULL;
    /* peek at the status before formatting: a fatal error gets its traceback */
    PyObject *type, *val, *tb;
    PyErr_Fetch(&type, &val, &tb);
    PyErr_NormalizeException(&type, &val, &tb);
    long status = ST_FATAL;
    char category[64] = ""; /* a refusal's category of the message catalogue (SlaveError.category), if any */
    if (val != NULL && PyObject_HasAttr(val, s_fmi2_status)) {
        PyObject *st = PyObject_GetAttr(val, s_fmi2_status);
        if (st != NULL) status = PyLong_AsLong(st);
        Py_XDECREF(st);
        PyErr_Clear();
        if (status < ST_WARNING || status > ST_FATAL) status = ST_FATAL;
        PyObject *cat = PyObject_GetAttrString(val, "category");
        const char *text = cat != NULL && PyUnicode_Check(cat) ? PyUnicode_AsUTF8(cat) : NULL;
        if (text != NULL && strlen(text) < sizeof category) strcpy(category, text);
        Py_XDECREF(cat);
        PyErr_Clear();
    } else if (interrupted) {
        status = ST_ERROR;
    }
    PyErr_Restore(type, val, tb);
    char *text = exception_text(status == ST_FATAL, &value);
    Py_XDECREF(value);
    flush_log(c);
    if (interrupted)
        cc_log(c->cc, ST_ERROR, "%s: interrupted (KeyboardInterrupt); the call was abandoned", call);
    else if (status == ST_FATAL)
        cc_log(c->cc, ST_FATAL, "%s: unexpected error in the FMU's Python code; this instance can no longer be "
               "used:\n%s", call, text);
    else
        cc_logc(c->cc, (CcStatus)status, category[0] ? category : NULL, "%s: %s", call, text);
    free(text);
    if (interrupted) PyErr_SetInterrupt(); /* hand Ctrl-C back to a Python host */
    return (CcStatus)status;
}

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
    PyObject *kwargs = Py_BuildValue("{s:s,s:s,s:O}", "instance_name", c->cc->name, "resources", c->resources,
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


/* ---- the contract's hooks: instances -------------------------------------------------------------------------- */
const char *cc_impl_variable(const CcInstance *cc, CcRef vr, int *type, int *causality, int *variability) {
    const Instance *c = py(cc);
    if (vr >= c->n_vars || c->vars[vr].type < 0) return NULL; /* a gap in the numbering has type -1 */
    const Variable *v = &c->vars[vr];
    *type = v->type, *causality = v->causality, *variability = v->variability;
    return v->name;
}

CcRef cc_impl_variable_count(const CcInstance *c) { return (CcRef)py(c)->n_vars; }

static void free_instance(Instance *c) {
    free_variables(c);
    free(c->resources);
    free(c);
}

CcStatus cc_impl_instantiate(CcInstance *cc, const char *call, const char *token, const char *resources,
                             const char *resources_text, int visible) {
    char module[256];
    if (resources == NULL || read_module_name(resources, module, sizeof module) != 0) {
        cc_log(cc, ST_ERROR, "%s: %s %s is not the FMU's resources folder (no valid slavemodule.txt in it)", call,
               cc->dialect->resource_argument, resources_text ? resources_text : "(null)");
        return ST_ERROR;
    }
    char guid[64];
    if (read_guid(resources, guid, sizeof guid) != 0) {
        cc_log(cc, ST_ERROR, "%s: the FMU's resources folder %s has no valid guid.txt", call, resources);
        return ST_ERROR;
    }
    if (token == NULL || strcmp(token, guid) != 0) {
        cc_logc(cc, ST_ERROR, CC_MSG_WRONG_GUID_CATEGORY, CC_MSG_WRONG_GUID, call, token ? token : "(null)", guid);
        return ST_ERROR;
    }
    char err[8192];
    if (python_ready(err, sizeof err) != 0) {
        cc_log(cc, ST_ERROR, "%s: %s", call, err);
        return ST_ERROR;
    }
    Instance *c = calloc(1, sizeof *c);
    if (c == NULL || (c->resources = strdup(resources)) == NULL) {
        free(c);
        return ST_ERROR;
    }
    c->cc = cc;
    c->visible = visible ? 1 : 0;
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
    CcStatus st = ST_OK;
    if (!ok) {
        st = python_failure(c, call);
        if (st < ST_ERROR) st = ST_ERROR;
        Py_CLEAR(c->slave);
        Py_CLEAR(c->log_queue);
        Py_CLEAR(c->cls);
    } else {
        flush_log(c);
    }
    PyGILState_Release(g);
    if (!ok) {
        free_instance(c);
        return st;
    }
    cc->impl = c;
    return ST_OK;
}

void cc_impl_release(CcInstance *cc, void *data) {
    (void)cc;
    Payload *p = (Payload *)data;
    if (p == NULL) return;
    if (Py_IsInitialized()) {
        PyGILState_STATE g = PyGILState_Ensure();
        Py_CLEAR(p->py);
        Py_CLEAR(p->blob);
        PyGILState_Release(g);
    }
    free(p);
}

void cc_impl_free(CcInstance *cc) {
    Instance *c = py(cc);
    if (c == NULL) return;
    if (Py_IsInitialized()) {
        PyGILState_STATE g = PyGILState_Ensure();
        Py_CLEAR(c->slave);
        Py_CLEAR(c->log_queue);
        Py_CLEAR(c->strings);
        Py_CLEAR(c->cls);
        PyGILState_Release(g);
    }
    free_instance(c);
    cc->impl = NULL;
}

/* Call a method of the slave with the given arguments (a tuple built by the caller, stolen); result discarded. */
static CcStatus call_slave(Instance *c, const char *call, const char *method, PyObject *args) {
    PyGILState_STATE g = PyGILState_Ensure();
    CcStatus st = ST_OK;
    if (args == NULL) {
        st = python_failure(c, call);
    } else {
        PyObject *fn = PyObject_GetAttrString(c->slave, method);
        PyObject *r = fn ? PyObject_Call(fn, args, NULL) : NULL;
        Py_XDECREF(fn);
        Py_DECREF(args);
        if (r == NULL) {
            st = python_failure(c, call);
        } else {
            Py_DECREF(r);
            flush_log(c);
        }
    }
    PyGILState_Release(g);
    return st;
}

CcStatus cc_impl_setup(CcInstance *cc, const char *call, int tolerance_defined, double tolerance, double start,
                       int stop_defined, double stop) {
    Instance *c = py(cc);
    PyGILState_STATE g = PyGILState_Ensure();
    PyObject *stop_o = stop_defined ? PyFloat_FromDouble(stop) : (Py_INCREF(Py_None), Py_None);
    PyObject *tol = tolerance_defined ? PyFloat_FromDouble(tolerance) : (Py_INCREF(Py_None), Py_None);
    PyObject *args = (stop_o && tol) ? Py_BuildValue("(dOO)", start, stop_o, tol) : NULL;
    Py_XDECREF(stop_o);
    Py_XDECREF(tol);
    CcStatus st = call_slave(c, call, "setup_experiment", args);
    PyGILState_Release(g);
    return st;
}

static PyObject *no_arguments(void) {
    PyGILState_STATE g = PyGILState_Ensure();
    PyObject *args = PyTuple_New(0);
    PyGILState_Release(g);
    return args;
}

CcStatus cc_impl_enter_initialization(CcInstance *c, const char *call) {
    return call_slave(py(c), call, "enter_initialization_mode", no_arguments());
}

CcStatus cc_impl_exit_initialization(CcInstance *c, const char *call) {
    return call_slave(py(c), call, "exit_initialization_mode", no_arguments());
}

CcStatus cc_impl_terminate(CcInstance *c, const char *call) {
    return call_slave(py(c), call, "terminate", no_arguments());
}

CcStatus cc_impl_reset(CcInstance *cc, const char *call) {
    Instance *c = py(cc);
    PyGILState_STATE g = PyGILState_Ensure();
    CcStatus st = ST_OK;
    if (make_slave(c) != 0) st = python_failure(c, call);
    else flush_log(c);
    PyGILState_Release(g);
    return st;
}

/* ---- get and set -------------------------------------------------------------------------------------------- */
static PyObject *vr_list(const CcRef vr[], size_t nvr) {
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
    ((double *)values)[i] = x;
    return 0;
}

static int store_integer(Instance *c, PyObject *item, void *values, size_t i) {
    (void)c;
    long x = PyLong_AsLong(item);
    if (x == -1 && PyErr_Occurred()) return -1;
    if (x < INT32_MIN || x > INT32_MAX) {
        PyErr_Format(PyExc_OverflowError, "integer value %ld does not fit a 32-bit integer", x);
        return -1;
    }
    ((int32_t *)values)[i] = (int32_t)x;
    return 0;
}

static int store_boolean(Instance *c, PyObject *item, void *values, size_t i) {
    (void)c;
    int x = PyObject_IsTrue(item);
    if (x < 0) return -1;
    ((int *)values)[i] = x ? 1 : 0;
    return 0;
}

static int store_string(Instance *c, PyObject *item, void *values, size_t i) {
    PyObject *bytes = PyUnicode_AsUTF8String(item);
    if (bytes == NULL) return -1;
    int rc = PyList_Append(c->strings, bytes); /* the strings live until the next get of strings */
    ((const char **)values)[i] = PyBytes_AS_STRING(bytes);
    Py_DECREF(bytes);
    return rc;
}

CcStatus cc_impl_get(CcInstance *cc, const char *call, int type, const CcRef vr[], size_t nvr, void *values) {
    static PyObject **const METHODS[] = {&s_get_real, &s_get_integer, &s_get_boolean, &s_get_string};
    static const Store STORES[] = {store_real, store_integer, store_boolean, store_string};
    Instance *c = py(cc);
    PyGILState_STATE g = PyGILState_Ensure();
    CcStatus st = ST_OK;
    if (type == T_STRING) {
        Py_XDECREF(c->strings);
        c->strings = PyList_New(0);
        if (c->strings == NULL) {
            CcStatus failed = python_failure(c, call);
            PyGILState_Release(g);
            return failed;
        }
    }
    PyObject *list = vr_list(vr, nvr);
    PyObject *r = list ? PyObject_CallMethodOneArg(c->slave, *METHODS[type], list) : NULL;
    Py_XDECREF(list);
    PyObject *seq = r ? PySequence_Fast(r, "the slave's values are not a sequence") : NULL;
    if (seq == NULL) {
        st = python_failure(c, call);
    } else if ((size_t)PySequence_Fast_GET_SIZE(seq) != nvr) {
        cc_log(cc, ST_FATAL, "%s: the slave returned %zd values for %zu value references", call,
               PySequence_Fast_GET_SIZE(seq), nvr);
        st = ST_FATAL;
    } else {
        for (size_t i = 0; i < nvr && st == ST_OK; i++)
            if (STORES[type](c, PySequence_Fast_GET_ITEM(seq, (Py_ssize_t)i), values, i) != 0)
                st = python_failure(c, call);
        if (st == ST_OK) flush_log(c);
    }
    Py_XDECREF(seq);
    Py_XDECREF(r);
    PyGILState_Release(g);
    return st;
}

/* set_*: the caller's values as a Python list, made by `make` */
typedef PyObject *(*Make)(const void *values, size_t i);

static PyObject *make_real(const void *values, size_t i) { return PyFloat_FromDouble(((const double *)values)[i]); }
static PyObject *make_integer(const void *values, size_t i) { return PyLong_FromLong(((const int32_t *)values)[i]); }
static PyObject *make_boolean(const void *values, size_t i) { return PyBool_FromLong(((const int *)values)[i] != 0); }
static PyObject *make_string(const void *values, size_t i) {
    const char *s = ((const char *const *)values)[i];
    if (s == NULL) {
        PyErr_SetString(PyExc_ValueError, "a NULL string");
        return NULL;
    }
    return PyUnicode_FromString(s);
}

CcStatus cc_impl_set(CcInstance *cc, const char *call, int type, const CcRef vr[], size_t nvr, const void *values) {
    static PyObject **const METHODS[] = {&s_set_real, &s_set_integer, &s_set_boolean, &s_set_string};
    static const Make MAKES[] = {make_real, make_integer, make_boolean, make_string};
    Instance *c = py(cc);
    PyGILState_STATE g = PyGILState_Ensure();
    CcStatus st = ST_OK;
    PyObject *list = vr_list(vr, nvr);
    PyObject *vals = PyList_New((Py_ssize_t)nvr);
    for (size_t i = 0; list && vals && i < nvr; i++) {
        PyObject *x = MAKES[type](values, i);
        if (x == NULL) {
            Py_CLEAR(vals);
            break;
        }
        PyList_SET_ITEM(vals, (Py_ssize_t)i, x);
    }
    PyObject *r = (list && vals) ? PyObject_CallMethodObjArgs(c->slave, *METHODS[type], list, vals, NULL) : NULL;
    if (r == NULL) st = python_failure(c, call);
    else flush_log(c);
    Py_XDECREF(r);
    Py_XDECREF(list);
    Py_XDECREF(vals);
    PyGILState_Release(g);
    return st;
}

/* ---- stepping ------------------------------------------------------------------------------------------------ */
CcStatus cc_impl_do_step(CcInstance *cc, const char *call, double t, double h) {
    Instance *c = py(cc);
    PyGILState_STATE g = PyGILState_Ensure();
    CcStatus st;
    PyObject *ta = PyFloat_FromDouble(t), *ha = PyFloat_FromDouble(h);
    PyObject *r = (ta && ha) ? PyObject_CallMethodObjArgs(c->slave, s_do_step, ta, ha, NULL) : NULL;
    Py_XDECREF(ta);
    Py_XDECREF(ha);
    if (r == NULL) {
        st = python_failure(c, call);
    } else {
        int ok = PyObject_IsTrue(r);
        Py_DECREF(r);
        if (ok < 0) {
            st = python_failure(c, call);
        } else {
            flush_log(c);
            st = ok ? ST_OK : ST_DISCARD;
        }
    }
    PyGILState_Release(g);
    return st;
}

/* ---- FMU state: the slave's state object, and its bytes once asked for --------------------------------------- */
CcStatus cc_impl_save(CcInstance *cc, const char *call, void **data) {
    Instance *c = py(cc);
    PyGILState_STATE g = PyGILState_Ensure();
    CcStatus st = ST_OK;
    PyObject *state = PyObject_CallMethod(c->slave, "_get_fmu_state", NULL);
    Payload *p = state != NULL ? (*data != NULL ? (Payload *)*data : calloc(1, sizeof *p)) : NULL;
    if (state == NULL) {
        st = python_failure(c, call);
    } else if (p == NULL) {
        Py_DECREF(state);
        st = ST_ERROR;
    } else {
        Py_XDECREF(p->py);
        Py_CLEAR(p->blob);
        p->py = state;
        *data = p;
        flush_log(c);
    }
    PyGILState_Release(g);
    return st;
}

CcStatus cc_impl_restore(CcInstance *cc, const char *call, const void *data) {
    const Payload *p = (const Payload *)data;
    PyGILState_STATE g = PyGILState_Ensure();
    CcStatus st = call_slave(py(cc), call, "_set_fmu_state", Py_BuildValue("(O)", p->py));
    PyGILState_Release(g);
    return st;
}

/* The serialization of a state (made once, kept with it); NULL with a pending exception on failure. */
static PyObject *blob_of(Instance *c, Payload *p) {
    if (p->blob == NULL) p->blob = PyObject_CallMethod(c->cls, "_fmu_state_to_bytes", "(O)", p->py);
    if (p->blob != NULL && !PyBytes_Check(p->blob)) {
        Py_CLEAR(p->blob);
        PyErr_SetString(PyExc_TypeError, "_fmu_state_to_bytes did not return bytes");
    }
    return p->blob;
}

CcStatus cc_impl_payload_size(CcInstance *cc, const char *call, void *data, size_t *size) {
    Instance *c = py(cc);
    PyGILState_STATE g = PyGILState_Ensure();
    CcStatus st = ST_OK;
    PyObject *blob = blob_of(c, (Payload *)data);
    if (blob == NULL) st = python_failure(c, call);
    else *size = (size_t)PyBytes_GET_SIZE(blob);
    PyGILState_Release(g);
    return st;
}

CcStatus cc_impl_write_payload(CcInstance *cc, const char *call, void *data, unsigned char *out, size_t size) {
    Instance *c = py(cc);
    PyGILState_STATE g = PyGILState_Ensure();
    CcStatus st = ST_OK;
    PyObject *blob = blob_of(c, (Payload *)data);
    if (blob == NULL) st = python_failure(c, call);
    else memcpy(out, PyBytes_AS_STRING(blob), size);
    PyGILState_Release(g);
    return st;
}

CcStatus cc_impl_read_payload(CcInstance *cc, const char *call, uint32_t word, const unsigned char *bytes,
                              size_t size, void **data) {
    (void)word; /* reserved */
    Instance *c = py(cc);
    PyGILState_STATE g = PyGILState_Ensure();
    CcStatus st = ST_OK;
    PyObject *b = PyBytes_FromStringAndSize((const char *)bytes, (Py_ssize_t)size);
    PyObject *state = b ? PyObject_CallMethod(c->cls, "_fmu_state_from_bytes", "(O)", b) : NULL;
    Py_XDECREF(b);
    Payload *p = state ? calloc(1, sizeof *p) : NULL;
    if (p == NULL) {
        if (state == NULL && has_status_attribute()) {
            st = python_failure(c, call); /* the slave's refusal, naming the culprit */
        } else if (state == NULL && !PyErr_ExceptionMatches(PyExc_KeyboardInterrupt)) {
            PyErr_Clear(); /* bytes that are no state of this slave: bad input, not a defect of the FMU */
            cc_not_serialized(cc, call, CC_BLOB_HEADER + size);
            st = ST_ERROR;
        } else {
            st = state == NULL ? python_failure(c, call) : ST_ERROR;
        }
        Py_XDECREF(state);
    } else {
        p->py = state;
        *data = p;
        flush_log(c);
    }
    PyGILState_Release(g);
    return st;
}
