/* FMI 2.0 co-simulation interface over a pythonfmu Fmi2Slave: this project's own FMI-to-Python
 * layer, in place of pythonfmu 0.7's binary (docs/interop.md, "The FMUs' native layer").
 *
 * Why not pythonfmu's: its library finalizes the interpreter in a static destructor that reads a
 * shared_ptr already destroyed at exit (an abort about one process in a hundred, in any host),
 * reports every Python exception as fmi2Fatal and then releases the instance's references twice,
 * releases a reference to the entry module's globals it never took at each instantiation, and
 * leaks the class's MRO strings; in a host that is not Python it cannot load at all.
 *
 * This library:
 *   - never initializes or finalizes Python behind a host's back: fmu_python_start starts the
 *     interpreter only if the process has none (a C host; the loader, fmi2_loader.c, has loaded
 *     libpython and read the recorded home and paths) and never finalizes it;
 *   - takes the GIL in every call (PyGILState_Ensure), so any host thread may call;
 *   - reports a Python exception as fmi2Error with its text in the log, an instance's refusal
 *     (its fmi_status >= 3 after initialization or a step) as fmi2Error, a False doStep as
 *     fmi2Discard;
 *   - forwards the slave's log queue to the host's logger with every '%' doubled (the message is
 *     passed as the format: hosts that format and hosts that do not show the same text).
 * It references the Python C API without linking libpython: the symbols come from the host
 * process (a Python host) or from the libpython the loader opened with RTLD_GLOBAL.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "percent_escape.h"

#define EXPORT __attribute__((visibility("default")))

/* The value references of the last call of each kind, as a Python list: hosts pass the same
 * arrays every step, so the list is made once. */
typedef struct {
    fmi2ValueReference *vr;
    size_t n;
    PyObject *list;
} Refs;

enum { GET_REAL, GET_INTEGER, GET_BOOLEAN, SET_REAL, SET_INTEGER, SET_BOOLEAN, REF_KINDS };

typedef struct {
    PyObject *slave;                   /* the Fmi2Slave instance */
    PyObject *log_queue;               /* its list of LogMsg (pythonfmu never replaces it) */
    PyObject *strings;                 /* keeps fmi2GetString's results alive until the next call */
    PyObject *cls, *kwargs;            /* the class and its arguments: fmi2Reset makes a new slave */
    fmi2Status last_step;              /* the last fmi2DoStep's status, for fmi2GetStatus */
    fmi2Real last_time;                /* the end of the last successful step (fmi2LastSuccessfulTime) */
    int debug_off;                     /* fmi2SetDebugLogging(false): only warnings and worse */
    char *categories;                  /* fmi2SetDebugLogging's categories as "|a|b|"; NULL: all */
    Refs refs[REF_KINDS];
    fmi2CallbackFunctions cb;
    char *name;
    /* The value store: each Real, Integer and Boolean variable's value by value reference, so that
     * fmi2Get* and fmi2Set* are C alone (no Python call, no GIL). The slave's attributes stay the
     * model's values: what the host set is handed to them before any call into the slave (pull),
     * and the store is refreshed from them after it (push; after a step, only what a step
     * changes). nvr == 0: the slave has no fmi_value_layout, every get and set calls it. */
    Py_ssize_t nvr;
    double *reals;
    int *ints;                         /* Integers and Booleans (fmi2Boolean is an int) */
    char *kinds;                       /* 'R', 'I', 'B', or '-' (a String: through the slave) */
    PyObject **names;                  /* the attribute of each value reference */
    Py_ssize_t *after_step, n_after_step;
    Py_ssize_t *dirty, n_dirty;        /* set by the host since the slave last saw them */
    char *is_dirty;
    Py_ssize_t status_vr;              /* fmi_status in the store, or -1 */
    /* The checked step: the Real inputs a step needs finite (the layout's fourth item). With them
     * fmi2DoStep tests the inputs, the step size and the step's values on the store's doubles and
     * calls the slave's step_values, which does no test of its own; what fails a test goes to the
     * slave's do_step or diverged for its refusal. NULL: do_step does the tests. */
    Py_ssize_t *checked, n_checked;
    /* FMI 2.0's co-simulation state machine (section 4.2.4): which call is allowed in which
     * state, which variable may be set in which; the rest is refused with fmi2Error and a
     * message, and changes nothing. settable: per value reference, bits 1 (instantiated), 2
     * (initialization mode), 4 (step mode), from the layout's fifth item; NULL: no such item. */
    int state;
    char *settable;
} Instance;

enum { INSTANTIATED, INITIALIZATION_MODE, STEP_COMPLETE, STEP_FAILED, TERMINATED };
static const char *state_names[] = {"instantiated", "initialization mode", "step mode", "step failed", "terminated"};
#define SET_BIT(state) ((state) == INSTANTIATED ? 1 : (state) == INITIALIZATION_MODE ? 2 : (state) == STEP_COMPLETE ? 4 : 0)

/* Method and attribute names, made once (interned: the lookups compare pointers). */
static PyObject *s_do_step, *s_get_real, *s_get_integer, *s_get_boolean, *s_set_real, *s_set_integer,
    *s_set_boolean, *s_fmi_status, *s_step_values, *s_diverged;

static int intern_names(void)
{
    if (s_do_step)
        return 0;
    s_do_step = PyUnicode_InternFromString("do_step");
    s_get_real = PyUnicode_InternFromString("get_real");
    s_get_integer = PyUnicode_InternFromString("get_integer");
    s_get_boolean = PyUnicode_InternFromString("get_boolean");
    s_set_real = PyUnicode_InternFromString("set_real");
    s_set_integer = PyUnicode_InternFromString("set_integer");
    s_set_boolean = PyUnicode_InternFromString("set_boolean");
    s_fmi_status = PyUnicode_InternFromString("fmi_status");
    s_step_values = PyUnicode_InternFromString("step_values");
    s_diverged = PyUnicode_InternFromString("diverged");
    return s_fmi_status && s_step_values && s_diverged ? 0 : -1;
}

/* --- the interpreter ---------------------------------------------------------------------------- */

static void prepend_paths(const char *paths)
{
    /* ':'-separated folders, ahead of the interpreter's own site-packages (after sys.path[0]). */
    PyObject *sys_path = PySys_GetObject("path"); /* borrowed */
    if (!sys_path || !paths)
        return;
    char *copy = strdup(paths), *save = NULL;
    Py_ssize_t at = PyList_Size(sys_path) > 0 ? 1 : 0;
    for (char *p = strtok_r(copy, ":", &save); p; p = strtok_r(NULL, ":", &save)) {
        if (!*p)
            continue;
        PyObject *s = PyUnicode_DecodeFSDefault(p);
        if (s && PySequence_Contains(sys_path, s) == 0)
            PyList_Insert(sys_path, at++, s);
        Py_XDECREF(s);
    }
    PyErr_Clear();
    free(copy);
}

/* ``folder`` as sys.path[0], moved there if it was elsewhere. */
static void put_first_on_path(const char *folder)
{
    PyObject *sys_path = PySys_GetObject("path"); /* borrowed */
    PyObject *f = PyUnicode_DecodeFSDefault(folder);
    if (sys_path && f) {
        Py_ssize_t at = PySequence_Contains(sys_path, f) == 1 ? PySequence_Index(sys_path, f) : -1;
        if (at != 0) {
            if (at > 0)
                PySequence_DelItem(sys_path, at);
            PyList_Insert(sys_path, 0, f);
        }
    }
    Py_XDECREF(f);
    PyErr_Clear();
}

/* In a Python host: the recorded package folders after the host's own sys.path (what the host lacks
 * is found there, what it has stays its own), unless it has imported one of the packages in
 * another version than the FMU was built with ("numpy=2.4.6 piqp=0.7.2"). 0, or -1 with why. */
EXPORT int fmu_python_host_paths(const char *paths, const char *versions, char *err, size_t n)
{
    PyGILState_STATE gil = PyGILState_Ensure();
    int failed = 0;
    char *copy = strdup(versions ? versions : ""), *save = NULL;
    PyObject *modules = PySys_GetObject("modules"); /* borrowed */
    for (char *item = copy ? strtok_r(copy, " ", &save) : NULL; item && !failed; item = strtok_r(NULL, " ", &save)) {
        char *eq = strchr(item, '=');
        if (!eq)
            continue;
        *eq = '\0';
        PyObject *module = modules ? PyDict_GetItemString(modules, item) : NULL; /* borrowed */
        PyObject *v = module ? PyObject_GetAttrString(module, "__version__") : NULL;
        const char *have = v && PyUnicode_Check(v) ? PyUnicode_AsUTF8(v) : NULL;
        if (have && strcmp(have, eq + 1) != 0) {
            snprintf(err, n, "the host process has imported %s %s, and this FMU was built with %s %s: two "
                     "versions of a compiled package cannot share one process. Run the FMU in a host with %s "
                     "%s, or rebuild the FMUs with the host's Python (python -m build_fmus)",
                     item, have, item, eq + 1, item, eq + 1);
            failed = 1;
        }
        Py_XDECREF(v);
        PyErr_Clear();
    }
    free(copy);
    PyObject *sys_path = PySys_GetObject("path"); /* borrowed */
    char *folders = failed ? NULL : strdup(paths ? paths : "");
    save = NULL;
    for (char *p = folders ? strtok_r(folders, ":", &save) : NULL; p && sys_path; p = strtok_r(NULL, ":", &save)) {
        PyObject *s = *p ? PyUnicode_DecodeFSDefault(p) : NULL;
        if (s && PySequence_Contains(sys_path, s) == 0)
            PyList_Append(sys_path, s);
        Py_XDECREF(s);
    }
    free(folders);
    PyErr_Clear();
    PyGILState_Release(gil);
    return failed ? -1 : 0;
}

/* Py_InitializeFromConfig with what both starts share: the host's signals stay the host's, and the
 * GIL is released at the end (every FMI call takes it). 0, or -1 with the reason in err. */
static int start_with(PyConfig *config, const char *home, char *err, size_t n)
{
    config->install_signal_handlers = 0;
    config->parse_argv = 0;
    config->buffered_stdio = 0;
    PyStatus status = PyStatus_Ok();
    if (home && *home)
        status = PyConfig_SetBytesString(config, &config->home, home);
    if (!PyStatus_Exception(status))
        status = Py_InitializeFromConfig(config);
    PyConfig_Clear(config);
    if (PyStatus_Exception(status)) {
        snprintf(err, n, "Python did not start with home '%s': %s%s%s", home ? home : "",
                 status.func ? status.func : "", status.func ? ": " : "",
                 status.err_msg ? status.err_msg : "unknown error");
        return -1;
    }
    return 0;
}

/* 0 when an interpreter runs (already, or started here); else -1 with the reason in err. */
EXPORT int fmu_python_start(const char *home, const char *paths, char *err, size_t n)
{
    if (Py_IsInitialized())
        return 0;
    PyConfig config;
    PyConfig_InitPythonConfig(&config);
    if (start_with(&config, home, err, n) != 0)
        return -1;
    prepend_paths(paths);
    PyEval_SaveThread(); /* release the GIL: every FMI call takes it */
    return 0;
}

/* A self-contained FMU's own runtime (resources/python, docs/interop.md "Self-contained FMUs"):
 * Python isolated from the machine. Its module search path is the bundle's folders alone
 * (search_paths, ':'-separated); PYTHONHOME, PYTHONPATH, the user site and site-packages are not
 * read; UTF-8 mode whatever the host's locale, which Python leaves as the host set it. */
EXPORT int fmu_python_start_isolated(const char *home, const char *search_paths, char *err, size_t n)
{
    if (Py_IsInitialized())
        return 0;
    PyPreConfig pre;
    PyPreConfig_InitIsolatedConfig(&pre);
    pre.utf8_mode = 1;
    PyStatus status = Py_PreInitialize(&pre);
    if (PyStatus_Exception(status)) {
        snprintf(err, n, "Python did not pre-initialize: %s", status.err_msg ? status.err_msg : "unknown error");
        return -1;
    }
    PyConfig config;
    PyConfig_InitIsolatedConfig(&config);
    config.site_import = 0;
    config.write_bytecode = 0; /* the bundle carries its bytecode; the host's folder stays as unpacked */
    config.module_search_paths_set = 1;
    char program[4096 + 32];
    snprintf(program, sizeof program, "%s/bin/python3", home); /* no such file: no pyvenv.cfg is looked up beside the host */
    status = PyConfig_SetBytesString(&config, &config.program_name, program);
    char *copy = strdup(search_paths ? search_paths : ""), *save = NULL;
    for (char *p = copy ? strtok_r(copy, ":", &save) : NULL; p && !PyStatus_Exception(status);
         p = strtok_r(NULL, ":", &save)) {
        wchar_t *wide = Py_DecodeLocale(p, NULL);
        status = wide ? PyWideStringList_Append(&config.module_search_paths, wide) : PyStatus_NoMemory();
        PyMem_RawFree(wide);
    }
    free(copy);
    if (PyStatus_Exception(status)) {
        PyConfig_Clear(&config);
        snprintf(err, n, "Python's configuration failed: %s", status.err_msg ? status.err_msg : "unknown error");
        return -1;
    }
    if (start_with(&config, home, err, n) != 0)
        return -1;
    PyEval_SaveThread();
    return 0;
}

/* --- messages ----------------------------------------------------------------------------------- */

static int withheld(Instance *inst, fmi2Status status, const char *category)
{
    if (status >= fmi2Warning)
        return 0;
    if (inst->debug_off)
        return 1;
    if (!inst->categories)
        return 0;
    char key[256];
    snprintf(key, sizeof key, "|%s|", category ? category : "");
    return strstr(inst->categories, key) == NULL;
}

static void host_log(Instance *inst, fmi2Status status, const char *category, const char *text)
{
    if (withheld(inst, status, category))
        return;
    if (!inst->cb.logger)
        return;
    char *escaped = percent_escaped(text);
    if (!escaped)
        return;
    inst->cb.logger(inst->cb.componentEnvironment, inst->name, status, category, escaped);
    free(escaped);
}

static const char *status_category(long status)
{
    static const char *names[] = {"logStatusOK", "logStatusWarning", "logStatusDiscard",
                                  "logStatusError", "logStatusFatal", "logStatusPending"};
    return status >= 0 && status <= 5 ? names[status] : "logAll";
}

/* The slave's queued log messages to the host; the queue is emptied. */
static void flush_log(Instance *inst)
{
    PyObject *queue = inst->log_queue;
    if (!queue || PyList_GET_SIZE(queue) == 0)
        return;
    /* The messages are taken out of the queue before the host sees any: a logger that calls the
     * FMU again finds the queue empty, and no borrowed item can go away under us. */
    Py_ssize_t n = PyList_Size(queue);
    PyObject *taken = PyList_GetSlice(queue, 0, n);
    if (!taken) {
        PyErr_Clear();
        return;
    }
    PyList_SetSlice(queue, 0, n, NULL);
    PyErr_Clear();
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *msg = PyList_GET_ITEM(taken, i); /* held by taken */
        PyObject *text = PyObject_GetAttrString(msg, "msg");
        PyObject *status = PyObject_GetAttrString(msg, "status");
        PyObject *category = PyObject_GetAttrString(msg, "category");
        const char *t = text ? PyUnicode_AsUTF8(text) : NULL;
        long s = status ? PyLong_AsLong(status) : 0;
        const char *c = category && PyUnicode_Check(category) ? PyUnicode_AsUTF8(category) : NULL;
        PyErr_Clear();
        host_log(inst, s >= 0 && s <= 5 ? (fmi2Status)s : fmi2OK, c ? c : status_category(s), t ? t : "");
        Py_XDECREF(text);
        Py_XDECREF(status);
        Py_XDECREF(category);
    }
    Py_DECREF(taken);
    PyErr_Clear();
}

/* The pending Python exception as a log message (type: value, and the last traceback line). */
static void log_exception(Instance *inst, const char *what)
{
    PyObject *type, *value, *tb;
    PyErr_Fetch(&type, &value, &tb);
    PyErr_NormalizeException(&type, &value, &tb);
    char text[4096];
    const char *tname = type ? ((PyTypeObject *)type)->tp_name : "error";
    PyObject *str = value ? PyObject_Str(value) : NULL;
    const char *v = str ? PyUnicode_AsUTF8(str) : NULL;
    long line = 0;
    const char *file = "";
    PyObject *fname = NULL;
    if (tb) {
        PyTracebackObject *last = (PyTracebackObject *)tb;
        while (last->tb_next)
            last = last->tb_next;
        PyObject *lineno = PyObject_GetAttrString((PyObject *)last, "tb_lineno"); /* computed lazily */
        line = lineno ? PyLong_AsLong(lineno) : 0;
        Py_XDECREF(lineno);
        fname = PyObject_GetAttrString((PyObject *)last->tb_frame, "f_code");
        if (fname) {
            PyObject *f = PyObject_GetAttrString(fname, "co_filename");
            Py_DECREF(fname);
            fname = f;
            file = f ? PyUnicode_AsUTF8(f) : "";
        }
    }
    PyErr_Clear();
    if (line)
        snprintf(text, sizeof text, "%s: %s raised %s: %s (%s, line %ld)", inst->name, what, tname,
                 v ? v : "", file ? file : "", line);
    else
        snprintf(text, sizeof text, "%s: %s raised %s: %s", inst->name, what, tname, v ? v : "");
    host_log(inst, fmi2Error, "logStatusError", text);
    Py_XDECREF(fname);
    Py_XDECREF(str);
    Py_XDECREF(type);
    Py_XDECREF(value);
    Py_XDECREF(tb);
}

/* fmi2Error when the instance refused (its fmi_status attribute is fmi2Error or worse). */
static fmi2Status with_refusal(Instance *inst, fmi2Status s)
{
    if (inst->status_vr >= 0) /* the store has it: pushed after every call into the slave */
        return inst->ints[inst->status_vr] >= fmi2Error && s < fmi2Error ? fmi2Error : s;
    PyObject *v = PyObject_GetAttr(inst->slave, s_fmi_status);
    if (!v) {
        PyErr_Clear();
        return s;
    }
    long code = PyLong_AsLong(v);
    Py_DECREF(v);
    PyErr_Clear();
    return code >= fmi2Error && s < fmi2Error ? fmi2Error : s;
}

/* --- the value store ------------------------------------------------------------------------ */

static void drop_store(Instance *inst)
{
    for (Py_ssize_t i = 0; inst->names && i < inst->nvr; i++)
        Py_XDECREF(inst->names[i]);
    free(inst->names);
    free(inst->reals);
    free(inst->ints);
    free(inst->kinds);
    free(inst->after_step);
    free(inst->dirty);
    free(inst->is_dirty);
    free(inst->checked);
    free(inst->settable);
    inst->settable = NULL;
    inst->checked = NULL;
    inst->n_checked = 0;
    inst->names = NULL;
    inst->reals = NULL;
    inst->ints = NULL;
    inst->kinds = inst->is_dirty = NULL;
    inst->after_step = inst->dirty = NULL;
    inst->nvr = inst->n_after_step = inst->n_dirty = 0;
    inst->status_vr = -1;
}

/* One Python value into the store slot of ``vr``, converted as pythonfmu's getters convert it
 * (float(), int(), truth); -1 with a Python exception. */
static int store_value(Instance *inst, Py_ssize_t vr, PyObject *v)
{
    if (inst->kinds[vr] == 'R') {
        double d = PyFloat_AsDouble(v);
        inst->reals[vr] = d;
        return d == -1.0 && PyErr_Occurred() ? -1 : 0;
    }
    if (inst->kinds[vr] == 'I') {
        PyObject *i = PyLong_CheckExact(v) ? (Py_INCREF(v), v) : PyNumber_Long(v);
        long l = i ? PyLong_AsLong(i) : -1;
        Py_XDECREF(i);
        inst->ints[vr] = (int)l;
        return !i || (l == -1 && PyErr_Occurred()) ? -1 : 0;
    }
    int b = PyObject_IsTrue(v);
    inst->ints[vr] = b == 1;
    return b < 0 ? -1 : 0;
}

/* One attribute into the store; -1 with a Python exception. */
static int push_one(Instance *inst, Py_ssize_t vr)
{
    PyObject *v = PyObject_GetAttr(inst->slave, inst->names[vr]);
    if (!v)
        return -1;
    int failed = store_value(inst, vr, v);
    Py_DECREF(v);
    return failed;
}

/* The slave's values into the store: all of them, or what a step changes. */
static fmi2Status push(Instance *inst, int after_step)
{
    if (!inst->nvr)
        return fmi2OK;
    Py_ssize_t n = after_step ? inst->n_after_step : inst->nvr;
    for (Py_ssize_t k = 0; k < n; k++) {
        Py_ssize_t vr = after_step ? inst->after_step[k] : k;
        if (inst->kinds[vr] != '-' && push_one(inst, vr) < 0) {
            char what[320];
            snprintf(what, sizeof what, "reading the value of '%s'", PyUnicode_AsUTF8(inst->names[vr]));
            log_exception(inst, what);
            return fmi2Error;
        }
    }
    return fmi2OK;
}

/* A step's values as the slave returned them (a tuple or list in the order of after_step): no
 * look-ups. */
static fmi2Status push_list(Instance *inst, PyObject *values)
{
    if (PySequence_Fast_GET_SIZE(values) != inst->n_after_step) {
        host_log(inst, fmi2Error, "logStatusError", "do_step returned values of the wrong number");
        return fmi2Error;
    }
    for (Py_ssize_t k = 0; k < inst->n_after_step; k++) {
        Py_ssize_t vr = inst->after_step[k];
        if (store_value(inst, vr, PySequence_Fast_GET_ITEM(values, k)) < 0) {
            char what[320];
            snprintf(what, sizeof what, "reading the value of '%s'", PyUnicode_AsUTF8(inst->names[vr]));
            log_exception(inst, what);
            return fmi2Error;
        }
    }
    return fmi2OK;
}

/* What the host set since the slave's last call, into the slave's attributes. */
static fmi2Status pull(Instance *inst)
{
    for (Py_ssize_t k = 0; k < inst->n_dirty; k++) {
        Py_ssize_t vr = inst->dirty[k];
        inst->is_dirty[vr] = 0;
        char kind = inst->kinds[vr];
        PyObject *v = kind == 'R' ? PyFloat_FromDouble(inst->reals[vr])
                    : kind == 'I' ? PyLong_FromLong(inst->ints[vr]) : PyBool_FromLong(inst->ints[vr]);
        int failed = !v || PyObject_SetAttr(inst->slave, inst->names[vr], v) < 0;
        Py_XDECREF(v);
        if (failed) {
            for (Py_ssize_t j = k + 1; j < inst->n_dirty; j++)
                inst->is_dirty[inst->dirty[j]] = 0;
            inst->n_dirty = 0;
            char what[320];
            snprintf(what, sizeof what, "setting '%s'", PyUnicode_AsUTF8(inst->names[vr]));
            log_exception(inst, what);
            return fmi2Error;
        }
    }
    inst->n_dirty = 0;
    return fmi2OK;
}

/* The store of a new slave from its fmi_value_layout() -> (names, kinds, changed by a step): the
 * attribute name (or None) and the kind (b'R', b'I', b'B', b'-') of each value reference 0..n-1,
 * and the value references a step may change. A slave without it keeps the calls. 0, or -1 logged. */
static int bind_store(Instance *inst)
{
    drop_store(inst);
    if (!PyObject_HasAttrString(inst->slave, "fmi_value_layout"))
        return 0;
    PyObject *layout = PyObject_CallMethod(inst->slave, "fmi_value_layout", NULL);
    PyObject *names = NULL, *kinds = NULL, *changed = NULL, *checked = NULL, *settable = NULL;
    if (!layout || !PyArg_ParseTuple(layout, "O!SO!|O!S", &PyTuple_Type, &names, &kinds, &PyTuple_Type, &changed,
                                     &PyTuple_Type, &checked, &settable)) {
        Py_XDECREF(layout);
        log_exception(inst, "fmi_value_layout");
        return -1;
    }
    Py_ssize_t n = PyTuple_GET_SIZE(names), m = PyTuple_GET_SIZE(changed);
    int bad = PyBytes_GET_SIZE(kinds) != n;
    inst->names = calloc(n ? n : 1, sizeof *inst->names);
    inst->reals = calloc(n ? n : 1, sizeof *inst->reals);
    inst->ints = calloc(n ? n : 1, sizeof *inst->ints);
    inst->kinds = malloc(n ? n : 1);
    inst->is_dirty = calloc(n ? n : 1, 1);
    inst->dirty = malloc((n ? n : 1) * sizeof *inst->dirty);
    inst->after_step = malloc((m ? m : 1) * sizeof *inst->after_step);
    if (!inst->names || !inst->reals || !inst->ints || !inst->kinds || !inst->is_dirty || !inst->dirty ||
        !inst->after_step)
        bad = 1;
    inst->nvr = bad ? 0 : n;
    for (Py_ssize_t i = 0; !bad && i < n; i++) {
        char kind = PyBytes_AS_STRING(kinds)[i];
        PyObject *name = PyTuple_GET_ITEM(names, i);
        inst->kinds[i] = kind == 'R' || kind == 'I' || kind == 'B' ? kind : '-';
        if (inst->kinds[i] != '-' && !PyUnicode_Check(name))
            bad = 1;
        else if (kind == 'I' && PyUnicode_Compare(name, s_fmi_status) == 0)
            inst->status_vr = i;
        Py_INCREF(name);
        inst->names[i] = name;
    }
    for (Py_ssize_t k = 0; !bad && k < m; k++) {
        Py_ssize_t vr = PyLong_AsSsize_t(PyTuple_GET_ITEM(changed, k));
        bad = vr < 0 || vr >= n;
        inst->after_step[k] = vr;
    }
    inst->n_after_step = m;
    if (!bad && checked && PyObject_HasAttr(inst->slave, s_step_values) && PyObject_HasAttr(inst->slave, s_diverged)) {
        Py_ssize_t c = PyTuple_GET_SIZE(checked);
        inst->checked = malloc((c ? c : 1) * sizeof *inst->checked);
        bad = !inst->checked;
        for (Py_ssize_t k = 0; !bad && k < c; k++) {
            Py_ssize_t vr = PyLong_AsSsize_t(PyTuple_GET_ITEM(checked, k));
            bad = vr < 0 || vr >= n || inst->kinds[vr] != 'R';
            inst->checked[k] = vr;
        }
        inst->n_checked = c;
    }
    if (!bad && settable) {
        bad = PyBytes_GET_SIZE(settable) != n || !(inst->settable = malloc(n ? n : 1));
        if (!bad)
            memcpy(inst->settable, PyBytes_AS_STRING(settable), n);
    }
    Py_DECREF(layout);
    if (bad) {
        PyErr_Clear();
        drop_store(inst);
        host_log(inst, fmi2Error, "logStatusError", "fmi_value_layout returned an inconsistent layout");
        return -1;
    }
    return push(inst, 0) == fmi2OK ? 0 : -1;
}

static const char *kind_name(char kind)
{
    return kind == 'R' ? "Real" : kind == 'I' ? "Integer" : kind == 'B' ? "Boolean" : "String";
}

/* Every value reference of the call is one of this kind, or the call fails, logged. */
static int references_are(Instance *inst, const char *fmi, char kind, const fmi2ValueReference vr[], size_t n)
{
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= (fmi2ValueReference)inst->nvr || inst->kinds[vr[i]] != kind) {
            char text[400];
            PyGILState_STATE gil = PyGILState_Ensure(); /* for the name; the values need no GIL */
            if (vr[i] >= (fmi2ValueReference)inst->nvr)
                snprintf(text, sizeof text, "%s: %s: value reference %u is not a variable of this FMU "
                         "(valid are 0 to %ld)", inst->name, fmi, vr[i], (long)inst->nvr - 1);
            else
                snprintf(text, sizeof text, "%s: %s: value reference %u is the %s variable '%s', not a %s one",
                         inst->name, fmi, vr[i], kind_name(inst->kinds[vr[i]]),
                         PyUnicode_Check(inst->names[vr[i]]) ? PyUnicode_AsUTF8(inst->names[vr[i]]) : "?",
                         kind_name(kind));
            PyGILState_Release(gil);
            host_log(inst, fmi2Error, "logStatusError", text);
            return 0;
        }
    }
    return 1;
}

static void mark_dirty(Instance *inst, fmi2ValueReference vr)
{
    if (!inst->is_dirty[vr]) {
        inst->is_dirty[vr] = 1;
        inst->dirty[inst->n_dirty++] = vr;
    }
}

#define BEGIN                                                   \
    Instance *inst = (Instance *)c;                             \
    if (!inst || !inst->slave)                                  \
        return fmi2Error;                                       \
    PyGILState_STATE gil = PyGILState_Ensure();                 \
    fmi2Status status = fmi2OK;
#define END                                                     \
    flush_log(inst);                                            \
    PyGILState_Release(gil);                                    \
    return status;

/* A NULL array with values to pass would crash the host: refuse it, with a message. */
#define ARRAYS(vr, v, what)                                                                      \
    if (n > 0 && (!(vr) || !(v))) {                                                              \
        host_log(inst, fmi2Error, "logStatusError",                                              \
                 what ": a NULL array of value references or values for n > 0 values");          \
        return fmi2Error;                                                                        \
    }

/* A call the state machine does not allow in the instance's state: refused, said, nothing done. */
static int allowed_in(Instance *inst, const char *fmi, unsigned states, const char *allowed_there)
{
    if (states & (1u << inst->state))
        return 1;
    char text[600];
    snprintf(text, sizeof text, "%s: %s is not allowed in the state '%s' (FMI 2.0 co-simulation); %s", inst->name,
             fmi, state_names[inst->state], allowed_there);
    host_log(inst, fmi2Error, "logStatusError", text);
    return 0;
}
#define IN(state) (1u << (state))
#define AFTER_STEP_STATES (IN(STEP_COMPLETE) | IN(STEP_FAILED))

/* Each variable of a set may be set in this state (the layout's settable bits), or the set is
 * refused naming the first that may not and when it may. */
static int settable_now(Instance *inst, const char *fmi, const fmi2ValueReference vr[], size_t n)
{
    if (inst->state == TERMINATED || inst->state == STEP_FAILED)
        return allowed_in(inst, fmi, IN(INSTANTIATED) | IN(INITIALIZATION_MODE) | IN(STEP_COMPLETE),
                          "fmi2Reset makes it settable again");
    if (!inst->settable)
        return 1;
    int bit = SET_BIT(inst->state);
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= (fmi2ValueReference)inst->nvr || (inst->settable[vr[i]] & bit))
            continue; /* out of range: the kind test words it */
        char bits = inst->settable[vr[i]], text[700];
        const char *when = !bits ? "it is never set by a host (an output, a local or a calculated parameter)"
                         : (bits & 4) ? "it may be set in every state but terminated"
                         : (bits & 2) ? "it may be set only before fmi2ExitInitializationMode (not a tunable parameter)"
                         : "it may be set only before fmi2EnterInitializationMode";
        PyGILState_STATE gil = PyGILState_Ensure();
        snprintf(text, sizeof text, "%s: %s: '%s' cannot be set in the state '%s': %s", inst->name, fmi,
                 inst->names && PyUnicode_Check(inst->names[vr[i]]) ? PyUnicode_AsUTF8(inst->names[vr[i]]) : "?",
                 state_names[inst->state], when);
        PyGILState_Release(gil);
        host_log(inst, fmi2Error, "logStatusError", text);
        return 0;
    }
    return 1;
}

/* Call a method; fmi2Error (logged) if it raised. The result is dropped unless wanted. */
static fmi2Status call(Instance *inst, const char *method, PyObject *args, PyObject **result)
{
    if (!args && PyErr_Occurred()) { /* building the arguments failed (no memory): say so, call nothing */
        log_exception(inst, method);
        return fmi2Error;
    }
    if (pull(inst) != fmi2OK) {
        Py_XDECREF(args);
        return fmi2Error;
    }
    PyObject *f = PyObject_GetAttrString(inst->slave, method);
    PyObject *r = f ? PyObject_CallObject(f, args) : NULL;
    Py_XDECREF(f);
    Py_XDECREF(args);
    if (!r) {
        log_exception(inst, method);
        push(inst, 0); /* what the slave did before it raised stays readable */
        PyErr_Clear();
        return fmi2Error;
    }
    if (result)
        *result = r;
    else
        Py_DECREF(r);
    return push(inst, 0);
}

static PyObject *refs(const fmi2ValueReference vr[], size_t n)
{
    PyObject *list = PyList_New((Py_ssize_t)n);
    for (size_t i = 0; list && i < n; i++)
        PyList_SET_ITEM(list, i, PyLong_FromUnsignedLong(vr[i]));
    return list;
}

/* A new reference to the list of ``vr``, made again only when the references change. The list is
 * handed to the slave, which must not keep or change it (pythonfmu's and ours only read it). */
static PyObject *cached_refs(Instance *inst, int kind, const fmi2ValueReference vr[], size_t n)
{
    Refs *r = &inst->refs[kind];
    if (r->list && r->n == n && memcmp(r->vr, vr, n * sizeof *vr) == 0) {
        Py_INCREF(r->list);
        return r->list;
    }
    PyObject *list = refs(vr, n);
    if (!list)
        return NULL;
    fmi2ValueReference *copy = realloc(r->vr, (n ? n : 1) * sizeof *vr);
    if (!copy)
        return list;
    memcpy(copy, vr, n * sizeof *vr);
    r->vr = copy;
    r->n = n;
    Py_XSETREF(r->list, list);
    Py_INCREF(list);
    return list;
}

/* slave.<name>(*args), n <= 3; the result, or NULL with the exception logged. Steals the args. */
static PyObject *call_n(Instance *inst, PyObject *name, const char *what, PyObject **args, size_t n)
{
    PyObject *stack[5] = {NULL, inst->slave}; /* [0]: the slot vectorcall may borrow */
    int built = 1;
    for (size_t i = 0; i < n; i++) {
        stack[2 + i] = args[i];
        built = built && args[i];
    }
    PyObject *r = built ? PyObject_VectorcallMethod(name, stack + 1, (n + 1) | PY_VECTORCALL_ARGUMENTS_OFFSET, NULL)
                        : NULL;
    for (size_t i = 0; i < n; i++)
        Py_XDECREF(args[i]);
    if (!r) {
        if (!PyErr_Occurred())
            PyErr_NoMemory();
        log_exception(inst, what);
        PyErr_Clear();
    }
    return r;
}

/* slave.<name>(a[, b]) after the host's values reached the slave, the store refreshed after it;
 * fmi2Error (logged) if it raised. Steals a, b. */
static fmi2Status call2(Instance *inst, PyObject *name, const char *what, PyObject *a, PyObject *b,
                        PyObject **result)
{
    PyObject *args[2] = {a, b};
    if (pull(inst) != fmi2OK) {
        Py_XDECREF(a);
        Py_XDECREF(b);
        return fmi2Error;
    }
    PyObject *r = call_n(inst, name, what, args, b ? 2 : 1);
    int after_step = name == s_do_step;
    if (!r) {
        push(inst, after_step);
        return fmi2Error;
    }
    if (result)
        *result = r;
    else
        Py_DECREF(r);
    fmi2Status pushed = after_step && (PyTuple_CheckExact(r) || PyList_CheckExact(r)) ? push_list(inst, r)
                                                                                      : push(inst, after_step);
    if (pushed != fmi2OK && result) {
        Py_DECREF(r);
        *result = NULL;
    }
    return pushed;
}

/* --- instances ---------------------------------------------------------------------------------- */

static char *read_text(const char *path)
{
    FILE *f = fopen(path, "rb");
    if (!f)
        return NULL;
    char buffer[1024];
    size_t n = fread(buffer, 1, sizeof buffer - 1, f);
    fclose(f);
    buffer[n] = '\0';
    while (n && (buffer[n - 1] == '\n' || buffer[n - 1] == '\r' || buffer[n - 1] == ' '))
        buffer[--n] = '\0';
    return strdup(buffer);
}

/* Called by the loader with the resources folder as a plain path (already decoded from its URI). */
EXPORT fmi2Component fmu_python_instantiate(fmi2String name, fmi2String resources, fmi2String class_name,
                                            const fmi2CallbackFunctions *functions, fmi2Boolean visible)
{
    Instance *inst = calloc(1, sizeof *inst);
    if (!inst)
        return NULL;
    inst->status_vr = -1;
    inst->cb = *functions;
    inst->name = strdup(name ? name : "");
    if (!inst->name) {
        free(inst);
        return NULL;
    }
    PyGILState_STATE gil = PyGILState_Ensure();
    intern_names();
    char path[4096];
    snprintf(path, sizeof path, "%s/slavemodule.txt", resources);
    char *module_name = read_text(path);
    PyObject *module = NULL, *cls = NULL, *kwargs = NULL, *empty = NULL;
    if (!module_name) {
        snprintf(path, sizeof path, "%s: cannot read %s/slavemodule.txt: the FMU's resources are incomplete",
                 inst->name, resources);
        host_log(inst, fmi2Error, "logStatusError", path);
        goto fail;
    }
    put_first_on_path(resources); /* the FMU's own modules win over others of the same name */
    module = PyImport_ImportModule(module_name);
    if (!module) {
        log_exception(inst, "importing the FMU's model");
        goto fail;
    }
    cls = PyObject_GetAttrString(module, class_name);
    if (!cls) {
        log_exception(inst, "finding the FMU's class");
        goto fail;
    }
    kwargs = Py_BuildValue("{s:s,s:O&,s:O}", "instance_name", inst->name, "resources",
                           PyUnicode_DecodeFSDefault, resources, "visible", visible ? Py_True : Py_False);
    empty = PyTuple_New(0);
    inst->slave = kwargs && empty ? PyObject_Call(cls, empty, kwargs) : NULL;
    if (!inst->slave) {
        log_exception(inst, "creating the instance");
        goto fail;
    }
    inst->log_queue = PyObject_GetAttrString(inst->slave, "log_queue");
    if (inst->log_queue && !PyList_Check(inst->log_queue))
        Py_CLEAR(inst->log_queue);
    PyErr_Clear();
    if (bind_store(inst) < 0) {
        flush_log(inst);
        Py_CLEAR(inst->log_queue);
        Py_CLEAR(inst->slave);
        goto fail;
    }
    flush_log(inst);
    Py_DECREF(module);
    inst->cls = cls;        /* kept for fmi2Reset */
    inst->kwargs = kwargs;
    Py_DECREF(empty);
    free(module_name);
    PyGILState_Release(gil);
    return inst;
fail:
    Py_XDECREF(module);
    Py_XDECREF(cls);
    Py_XDECREF(kwargs);
    Py_XDECREF(empty);
    free(module_name);
    PyErr_Clear();
    PyGILState_Release(gil);
    free(inst->name);
    free(inst);
    return NULL;
}

EXPORT void fmi2FreeInstance(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (!inst)
        return;
    PyGILState_STATE gil = PyGILState_Ensure();
    flush_log(inst);
    drop_store(inst);
    Py_XDECREF(inst->slave);
    Py_XDECREF(inst->log_queue);
    Py_XDECREF(inst->strings);
    Py_XDECREF(inst->cls);
    Py_XDECREF(inst->kwargs);
    free(inst->categories);
    for (int k = 0; k < REF_KINDS; k++) {
        Py_XDECREF(inst->refs[k].list);
        free(inst->refs[k].vr);
    }
    PyGILState_Release(gil);
    free(inst->name);
    free(inst);
}

EXPORT const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
EXPORT const char *fmi2GetVersion(void) { return fmi2Version; }

/* Debug logging off: only warnings and worse reach the host. On: every message, or with categories
 * given only those (and warnings and worse, which are never withheld). */
EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[])
{
    Instance *inst = (Instance *)c;
    if (!inst)
        return fmi2Error;
    if (n > 0 && !cat) {
        host_log(inst, fmi2Error, "logStatusError", "fmi2SetDebugLogging: a NULL array of categories for n > 0");
        return fmi2Error;
    }
    char *joined = NULL;
    if (on && n > 0) {
        size_t size = 2;
        for (size_t i = 0; i < n; i++)
            size += (cat[i] ? strlen(cat[i]) : 0) + 1;
        joined = malloc(size);
        if (!joined)
            return fmi2Error;
        strcpy(joined, "|");
        for (size_t i = 0; i < n; i++) {
            strcat(joined, cat[i] ? cat[i] : "");
            strcat(joined, "|");
        }
    }
    free(inst->categories);
    inst->categories = joined;     /* "|a|b|": the categories asked for; NULL: all */
    inst->debug_off = !on;
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0,
                                      fmi2Boolean stopDef, fmi2Real t1)
{
    BEGIN
    PyObject *tolerance = tolDef ? PyFloat_FromDouble(tol) : (Py_INCREF(Py_None), Py_None);
    PyObject *stop = stopDef ? PyFloat_FromDouble(t1) : (Py_INCREF(Py_None), Py_None);
    if (!allowed_in(inst, "fmi2SetupExperiment", IN(INSTANTIATED), "it comes before fmi2EnterInitializationMode")) {
        Py_DECREF(tolerance);
        Py_DECREF(stop);
        status = fmi2Error;
    } else {
        status = call(inst, "setup_experiment", Py_BuildValue("(dNN)", t0, stop, tolerance), NULL);
        inst->last_time = t0;
    }
    END
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    BEGIN
    if (!allowed_in(inst, "fmi2EnterInitializationMode", IN(INSTANTIATED), "it comes once, after fmi2Instantiate "
                    "or fmi2Reset")) {
        status = fmi2Error;
    } else {
        status = call(inst, "enter_initialization_mode", NULL, NULL);
        if (status <= fmi2Warning)
            inst->state = INITIALIZATION_MODE;
    }
    END
}

EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    BEGIN
    if (!allowed_in(inst, "fmi2ExitInitializationMode", IN(INITIALIZATION_MODE), "it follows "
                    "fmi2EnterInitializationMode")) {
        status = fmi2Error;
    } else {
        status = with_refusal(inst, call(inst, "exit_initialization_mode", NULL, NULL));
        if (status <= fmi2Warning)
            inst->state = STEP_COMPLETE;
    }
    END
}

EXPORT fmi2Status fmi2Terminate(fmi2Component c)
{
    BEGIN
    if (!allowed_in(inst, "fmi2Terminate", AFTER_STEP_STATES, "it ends step mode; fmi2FreeInstance and fmi2Reset "
                    "are allowed in every state")) {
        status = fmi2Error;
    } else {
        status = call(inst, "terminate", NULL, NULL);
        inst->state = TERMINATED;
    }
    END
}

/* Back to the state after fmi2Instantiate: a new slave of the same class with the same arguments
 * (every start value as the model description declares it), the old one released. */
EXPORT fmi2Status fmi2Reset(fmi2Component c)
{
    BEGIN
    PyObject *empty = PyTuple_New(0);
    PyObject *fresh = empty ? PyObject_Call(inst->cls, empty, inst->kwargs) : NULL;
    Py_XDECREF(empty);
    if (!fresh) {
        log_exception(inst, "fmi2Reset: creating the instance again");
        status = fmi2Error;
    } else {
        flush_log(inst);
        Py_XSETREF(inst->slave, fresh);
        Py_CLEAR(inst->log_queue);
        inst->log_queue = PyObject_GetAttrString(inst->slave, "log_queue");
        if (inst->log_queue && !PyList_Check(inst->log_queue))
            Py_CLEAR(inst->log_queue);
        PyErr_Clear();
        Py_CLEAR(inst->strings);
        if (bind_store(inst) < 0)
            status = fmi2Error;
        inst->state = INSTANTIATED;
        inst->last_time = 0.0;
    }
    END
}

/* do_step's first tests on the store: a step size > 0 and every checked input finite. */
static int step_may_go(const Instance *inst, double h)
{
    if (!(h > 0.0 && isfinite(h)))
        return 0;
    for (Py_ssize_t k = 0; k < inst->n_checked; k++)
        if (!isfinite(inst->reals[inst->checked[k]]))
            return 0;
    return 1;
}

/* do_step's last test on the values a step returned: the index of the first Real that is not
 * finite, or -1 (also when they cannot be read: push_list then says why). */
static Py_ssize_t first_not_finite(const Instance *inst, PyObject *values)
{
    if (PyTuple_GET_SIZE(values) != inst->n_after_step)
        return -1;
    for (Py_ssize_t k = 0; k < inst->n_after_step; k++) {
        if (inst->kinds[inst->after_step[k]] != 'R')
            continue;
        double d = PyFloat_AsDouble(PyTuple_GET_ITEM(values, k));
        if (d == -1.0 && PyErr_Occurred()) {
            PyErr_Clear();
            return -1;
        }
        if (!isfinite(d))
            return k;
    }
    return -1;
}

/* The store's values of what a step changes, as the slave's attributes held them (the last good). */
static PyObject *stored_step_values(const Instance *inst)
{
    PyObject *values = PyTuple_New(inst->n_after_step);
    for (Py_ssize_t k = 0; values && k < inst->n_after_step; k++) {
        Py_ssize_t vr = inst->after_step[k];
        char kind = inst->kinds[vr];
        PyObject *v = kind == 'R' ? PyFloat_FromDouble(inst->reals[vr])
                    : kind == 'I' ? PyLong_FromLong(inst->ints[vr]) : PyBool_FromLong(inst->ints[vr]);
        if (!v) {
            Py_CLEAR(values);
            break;
        }
        PyTuple_SET_ITEM(values, k, v);
    }
    return values;
}

/* A step whose first tests passed here (step_may_go): step_values, and its values tested before
 * any is stored; the first that is not finite goes to diverged(t, index, the last good values),
 * which refuses the step as do_step would. The status before with_refusal. */
static fmi2Status checked_step(Instance *inst, double t, double h)
{
    if (pull(inst) != fmi2OK)
        return fmi2Error;
    PyObject *args[3] = {PyFloat_FromDouble(t), PyFloat_FromDouble(h), NULL};
    PyObject *r = call_n(inst, s_step_values, "step_values", args, 2);
    if (r && PyTuple_CheckExact(r)) {
        Py_ssize_t bad = first_not_finite(inst, r);
        if (bad < 0) {
            fmi2Status stored = push_list(inst, r);
            Py_DECREF(r);
            return stored;
        }
        Py_DECREF(r);
        PyObject *refusal[3] = {PyFloat_FromDouble(t), PyLong_FromSsize_t(bad), stored_step_values(inst)};
        r = call_n(inst, s_diverged, "diverged", refusal, 3);
    }
    /* do_step's answer (the slave took its own path), diverged's, or an exception: the store
     * takes the attributes as they are now, as after do_step */
    fmi2Status stored = push(inst, 1);
    if (!r)
        return fmi2Error;
    int ok = PyObject_IsTrue(r);
    Py_DECREF(r);
    return stored != fmi2OK ? stored : ok == 0 ? fmi2Discard : fmi2OK;
}

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noPrior)
{
    (void)noPrior;
    BEGIN
    PyObject *r = NULL;
    if (!allowed_in(inst, "fmi2DoStep", IN(STEP_COMPLETE), inst->state == STEP_FAILED
                    ? "the last step was discarded: fmi2Terminate or fmi2Reset"
                    : "it steps between fmi2ExitInitializationMode and fmi2Terminate")) {
        status = fmi2Error;
        goto done;
    }
    double step = isfinite(h) && h > 0.0 ? h : 0.0;
    if (!(fabs(t - inst->last_time) <= 1e-12 * fmax(1.0, fabs(t)) + 1e-6 * step)) {
        char text[500];
        snprintf(text, sizeof text, "%s: fmi2DoStep: currentCommunicationPoint %.17g s is not where the last step "
                 "ended (%.17g s): this FMU cannot go back in time or skip ahead (canGetAndSetFMUstate is false)",
                 inst->name, t, inst->last_time);
        host_log(inst, fmi2Error, "logStatusError", text);
        status = fmi2Error;
        goto done;
    }
    if (inst->checked && step_may_go(inst, h))
        status = checked_step(inst, t, h);
    else
        status = call2(inst, s_do_step, "do_step", PyFloat_FromDouble(t), PyFloat_FromDouble(h), &r);
    if (r) {
        int ok = PyObject_IsTrue(r);
        Py_DECREF(r);
        if (ok == 0)
            status = fmi2Discard;
    }
    status = with_refusal(inst, status);
    inst->last_step = status;
    if (status == fmi2OK || status == fmi2Warning)
        inst->last_time = t + h;
    else if (status == fmi2Discard)
        inst->state = STEP_FAILED;
done:
    END
}

/* --- values ------------------------------------------------------------------------------------- */

#define GETTER(fmi, method, kind, name, ctype, convert, store_kind, store)                                           \
    EXPORT fmi2Status fmi(fmi2Component c, const fmi2ValueReference vr[], size_t n, ctype v[])    \
    {                                                                                              \
        if (!c || !((Instance *)c)->slave)                                                         \
            return fmi2Error;                                                                      \
        { Instance *inst = (Instance *)c; ARRAYS(vr, v, #fmi)                                      \
          if (!allowed_in(inst, #fmi, ~IN(INSTANTIATED), "values are read from "                  \
                          "fmi2EnterInitializationMode on"))                                       \
              return fmi2Error;                                                                    \
          if (inst->nvr) { /* from the store, no Python */                                         \
              if (!references_are(inst, #fmi, store_kind, vr, n))                                  \
                  return fmi2Error;                                                                \
              for (size_t i = 0; i < n; i++)                                                       \
                  v[i] = (ctype)inst->store[vr[i]];                                                \
              return fmi2OK;                                                                       \
          } }                                                                                      \
        BEGIN                                                                                      \
        PyObject *r = NULL;                                                                        \
        status = call2(inst, name, method, cached_refs(inst, kind, vr, n), NULL, &r);             \
        if (r) {                                                                                   \
            PyObject *seq = PySequence_Fast(r, "values");                                          \
            if (!seq || PySequence_Fast_GET_SIZE(seq) != (Py_ssize_t)n) {                          \
                host_log(inst, fmi2Error, "logStatusError", method " returned the wrong number of values"); \
                status = fmi2Error;                                                                \
            } else {                                                                               \
                for (size_t i = 0; i < n; i++) {                                                   \
                    PyObject *item = PySequence_Fast_GET_ITEM(seq, i);                             \
                    v[i] = convert;                                                                \
                }                                                                                  \
                if (PyErr_Occurred()) {                                                            \
                    log_exception(inst, method);                                                   \
                    status = fmi2Error;                                                            \
                }                                                                                  \
            }                                                                                      \
            Py_XDECREF(seq);                                                                       \
            Py_DECREF(r);                                                                          \
        }                                                                                          \
        END                                                                                        \
    }

GETTER(fmi2GetReal, "get_real", GET_REAL, s_get_real, fmi2Real, PyFloat_AsDouble(item), 'R', reals)
GETTER(fmi2GetInteger, "get_integer", GET_INTEGER, s_get_integer, fmi2Integer, (fmi2Integer)PyLong_AsLong(item),
       'I', ints)
GETTER(fmi2GetBoolean, "get_boolean", GET_BOOLEAN, s_get_boolean, fmi2Boolean,
       PyObject_IsTrue(item) == 1 ? fmi2True : fmi2False, 'B', ints)

EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{
    if (!c || !((Instance *)c)->slave)
        return fmi2Error;
    { Instance *inst = (Instance *)c; ARRAYS(vr, v, "fmi2GetString")
      if (!allowed_in(inst, "fmi2GetString", ~IN(INSTANTIATED), "values are read from fmi2EnterInitializationMode on"))
          return fmi2Error; }
    BEGIN
    PyObject *r = NULL;
    status = call(inst, "get_string", Py_BuildValue("(N)", refs(vr, n)), &r);
    if (r) {
        PyObject *seq = PySequence_Fast(r, "values");
        Py_DECREF(r);
        if (!seq || PySequence_Fast_GET_SIZE(seq) != (Py_ssize_t)n) {
            host_log(inst, fmi2Error, "logStatusError", "get_string returned the wrong number of values");
            Py_XDECREF(seq);
            status = fmi2Error;
        } else {
            for (size_t i = 0; i < n; i++) {
                v[i] = PyUnicode_AsUTF8(PySequence_Fast_GET_ITEM(seq, i));
                if (!v[i]) {
                    log_exception(inst, "get_string");
                    status = fmi2Error;
                    break;
                }
            }
            Py_XSETREF(inst->strings, seq); /* the texts live until the next fmi2GetString */
        }
    }
    END
}

#define SETTER(fmi, method, kind, name, ctype, convert, store_kind, store, store_value)                                           \
    EXPORT fmi2Status fmi(fmi2Component c, const fmi2ValueReference vr[], size_t n, const ctype v[]) \
    {                                                                                              \
        if (!c || !((Instance *)c)->slave)                                                         \
            return fmi2Error;                                                                      \
        { Instance *inst = (Instance *)c; ARRAYS(vr, v, #fmi)                                      \
          if (inst->nvr) { /* into the store; the slave gets them before its next call */          \
              if (!references_are(inst, #fmi, store_kind, vr, n) || !settable_now(inst, #fmi, vr, n)) \
                  return fmi2Error;                                                                \
              for (size_t i = 0; i < n; i++) {                                                     \
                  inst->store[vr[i]] = store_value;                                                \
                  mark_dirty(inst, vr[i]);                                                         \
              }                                                                                    \
              return fmi2OK;                                                                       \
          } }                                                                                      \
        BEGIN                                                                                      \
        PyObject *values = PyList_New((Py_ssize_t)n);                                              \
        for (size_t i = 0; values && i < n; i++)                                                   \
            PyList_SET_ITEM(values, i, convert);                                                   \
        if (PyErr_Occurred()) {                                                                    \
            log_exception(inst, method);                                                           \
            Py_XDECREF(values);                                                                    \
            status = fmi2Error;                                                                    \
        } else {                                                                                   \
            status = call2(inst, name, method, cached_refs(inst, kind, vr, n), values, NULL);      \
        }                                                                                          \
        END                                                                                        \
    }

SETTER(fmi2SetReal, "set_real", SET_REAL, s_set_real, fmi2Real, PyFloat_FromDouble(v[i]), 'R', reals, v[i])
SETTER(fmi2SetInteger, "set_integer", SET_INTEGER, s_set_integer, fmi2Integer, PyLong_FromLong(v[i]),
       'I', ints, v[i])
SETTER(fmi2SetBoolean, "set_boolean", SET_BOOLEAN, s_set_boolean, fmi2Boolean, PyBool_FromLong(v[i]),
       'B', ints, v[i] != fmi2False)

EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{
    if (!c || !((Instance *)c)->slave)
        return fmi2Error;
    { Instance *inst = (Instance *)c; ARRAYS(vr, v, "fmi2SetString")
      if (inst->nvr && !settable_now(inst, "fmi2SetString", vr, n))
          return fmi2Error; }
    BEGIN
    PyObject *values = PyList_New((Py_ssize_t)n);
    for (size_t i = 0; values && i < n; i++)
        PyList_SET_ITEM(values, i, PyUnicode_FromString(v[i] ? v[i] : ""));
    if (PyErr_Occurred()) {
        log_exception(inst, "set_string");
        Py_XDECREF(values);
        status = fmi2Error;
    } else {
        status = call(inst, "set_string", Py_BuildValue("(NN)", refs(vr, n), values), NULL);
    }
    END
}

/* --- what these FMUs do not offer (canGetAndSetFMUstate="false", no derivatives) --------------- */

static fmi2Status unsupported(fmi2Component c, const char *what)
{
    Instance *inst = (Instance *)c;
    if (!inst)
        return fmi2Error;
    char text[256];
    snprintf(text, sizeof text, "%s: %s is not supported by this FMU", inst->name, what);
    PyGILState_STATE gil = PyGILState_Ensure();
    host_log(inst, fmi2Error, "logStatusError", text);
    PyGILState_Release(gil);
    return fmi2Error;
}

EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; return unsupported(c, "fmi2GetFMUstate"); }
EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)s; return unsupported(c, "fmi2SetFMUstate"); }
EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; return unsupported(c, "fmi2FreeFMUstate"); }
EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n)
{ (void)s; (void)n; return unsupported(c, "fmi2SerializedFMUstateSize"); }
EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
{ (void)s; (void)b; (void)n; return unsupported(c, "fmi2SerializeFMUstate"); }
EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s)
{ (void)s; (void)b; (void)n; return unsupported(c, "fmi2DeSerializeFMUstate"); }
EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                               const fmi2ValueReference k[], size_t nk, const fmi2Real dk[],
                                               fmi2Real du[])
{ (void)u; (void)nu; (void)k; (void)nk; (void)dk; (void)du; return unsupported(c, "fmi2GetDirectionalDerivative"); }
EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                              const fmi2Integer order[], const fmi2Real v[])
{ (void)vr; (void)n; (void)order; (void)v; return unsupported(c, "fmi2SetRealInputDerivatives"); }
EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                               const fmi2Integer order[], fmi2Real v[])
{ (void)vr; (void)n; (void)order; (void)v; return unsupported(c, "fmi2GetRealOutputDerivatives"); }
EXPORT fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep"); }
/* The steps are synchronous (canRunAsynchronuously="false"): what these report is the last step. */
EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v)
{
    if (!c || !v)
        return fmi2Error;
    if (k != fmi2DoStepStatus)
        return fmi2Discard;
    *v = ((Instance *)c)->last_step;
    return fmi2OK;
}
EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v)
{
    if (!c || !v)
        return fmi2Error;
    if (k != fmi2LastSuccessfulTime)
        return fmi2Discard;
    *v = ((Instance *)c)->last_time;
    return fmi2OK;
}
EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v)
{ (void)k; return c && v ? fmi2Discard : fmi2Error; }
EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v)
{
    if (!c || !v)
        return fmi2Error;
    if (k != fmi2Terminated)
        return fmi2Discard;
    *v = fmi2False; /* these models never ask the master to end the simulation */
    return fmi2OK;
}
EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v)
{ (void)k; return c && v ? fmi2Discard : fmi2Error; }

/* The value store of an instance, for the model process of an FMU run out of process
 * (fmu_server.c): it copies the store to the host after every call, so that the host's fmi2Get*
 * read it there, with the state and the settable bits, so that the host's fmi2Set* and fmi2Get*
 * go to the model whenever the state machine would refuse them. 0 and *nvr = 0 for a slave
 * without a layout; *settable NULL without the layout's fifth item. */
EXPORT int fmu_python_store(fmi2Component c, size_t *nvr, const char **kinds, const double **reals,
                            const int **ints, const char **settable, const int **state)
{
    Instance *inst = (Instance *)c;
    if (!inst || !nvr)
        return -1;
    *nvr = (size_t)inst->nvr;
    *kinds = inst->kinds;
    *reals = inst->reals;
    *ints = inst->ints;
    *settable = inst->settable;
    *state = &inst->state;
    return 0;
}
