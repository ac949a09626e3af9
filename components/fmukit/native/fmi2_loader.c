/* The FMU's binary (binaries/linux64/<modelIdentifier>.so): finds the Python runtime, then hands
 * every FMI call to fmi2_python.so beside it (docs/interop.md, "The FMUs' native layer").
 *
 * It uses no Python symbol itself, so that any host can load it. At the first fmi2Instantiate:
 *   1. If the process has no Python (a C or C++ host: no Py_IsInitialized symbol), it reads
 *      resources/python-runtime.txt, written by build_fmus.py (the libpython, the interpreter's
 *      home, the folders holding the packages the model imports), and opens that libpython with
 *      RTLD_GLOBAL. FMU_PYTHON_LIBRARY, FMU_PYTHON_HOME and FMU_PYTHON_PATH override the record.
 *   2. It opens fmi2_python.so, whose Python C API references then resolve against that libpython
 *      (or the Python host's own), and asks it to start the interpreter if none runs.
 * When something is missing, fmi2Instantiate returns NULL after a log message that says what this
 * machine needs and which variable points elsewhere: never a crash, never Python's fatal error.
 * Resource URIs are decoded in full (%XX), so any character a file system allows may be in them.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmi2_remote.h"
#include "percent_escape.h"

#ifndef IMPLEMENTATION
#define IMPLEMENTATION "fmi2_python.so"
#endif
#define RUNTIME_FILE "python-runtime.txt"

typedef int start_fn(const char *home, const char *paths, char *err, size_t n);
typedef fmi2Component instantiate_fn(fmi2String, fmi2String, fmi2String, const fmi2CallbackFunctions *,
                                     fmi2Boolean);

static void *implementation;
/* 1: every instance of this FMU in this process runs out of process (fmi2_remote.c): the host's
 * Python cannot run the model (another minor version, or another version of a package the model
 * needs already imported), or FMU_OUT_OF_PROCESS=1 asks for it. */
static int remote_mode;
static char mode[1200] = "not loaded yet";

/* --- helpers -------------------------------------------------------------------------------------- */

static void report(const fmi2CallbackFunctions *f, fmi2String name, const char *text)
{
    if (!f || !f->logger)
        return;
    char *escaped = percent_escaped(text);
    if (!escaped)
        return;
    f->logger(f->componentEnvironment, name, fmi2Error, "logStatusError", escaped);
    free(escaped);
}

static int hex(char c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* file:///a/b%20c, file:/a/b, file://localhost/a/b or a plain path -> /a/b c (malloc'ed) */
static char *uri_to_path(const char *uri)
{
    const char *p = uri;
    if (strncmp(p, "file:", 5) == 0) {
        p += 5;
        if (strncmp(p, "//", 2) == 0) {
            p += 2;
            if (strncmp(p, "localhost", 9) == 0)
                p += 9;
        }
    }
    char *out = malloc(strlen(p) + 1), *o = out;
    if (!out)
        return NULL;
    for (; *p; p++) {
        if (*p == '%' && hex(p[1]) >= 0 && hex(p[2]) >= 0) {
            *o++ = (char)(hex(p[1]) * 16 + hex(p[2]));
            p += 2;
        } else {
            *o++ = *p;
        }
    }
    *o = '\0';
    size_t n = strlen(out);
    while (n > 1 && out[n - 1] == '/')
        out[--n] = '\0';
    return out;
}

/* This library's folder and file stem (the model identifier). */
static int whoami(char *folder, size_t nf, char *stem, size_t ns)
{
    Dl_info info;
    if (!dladdr((void *)&whoami, &info) || !info.dli_fname)
        return -1;
    const char *slash = strrchr(info.dli_fname, '/');
    const char *base = slash ? slash + 1 : info.dli_fname;
    snprintf(folder, nf, "%.*s", slash ? (int)(slash - info.dli_fname) : 1, slash ? info.dli_fname : ".");
    snprintf(stem, ns, "%s", base);
    char *dot = strrchr(stem, '.');
    if (dot)
        *dot = '\0';
    return 0;
}

typedef struct {
    char version[32], library[8192], home[4096], paths[16384], packages[1024], versions[1024];
    /* A self-contained FMU's runtime (bundle=<folder under resources>): its libpython, the
     * libraries to load before it, and its module search path, each relative to the bundle. */
    char bundle[4096], bundle_library[1024], preloads[8192], bundle_paths[8192];
} Runtime;
typedef int host_paths_fn(const char *paths, const char *versions, char *err, size_t n);

static void read_runtime(const char *resources, Runtime *rt)
{
    char path[4096 + 32];
    snprintf(path, sizeof path, "%s/%s", resources, RUNTIME_FILE);
    FILE *f = fopen(path, "r");
    if (f) {
        char line[16384];
        while (fgets(line, sizeof line, f)) {
            line[strcspn(line, "\r\n")] = '\0';
            char *eq = strchr(line, '=');
            if (line[0] == '#' || !eq)
                continue;
            *eq = '\0';
            const char *key = line, *value = eq + 1;
            if (!strcmp(key, "version")) snprintf(rt->version, sizeof rt->version, "%s", value);
            else if (!strcmp(key, "library")) snprintf(rt->library, sizeof rt->library, "%s", value);
            else if (!strcmp(key, "home")) snprintf(rt->home, sizeof rt->home, "%s", value);
            else if (!strcmp(key, "packages")) snprintf(rt->packages, sizeof rt->packages, "%s", value);
            else if (!strcmp(key, "package_version")) {
                size_t used = strlen(rt->versions);
                snprintf(rt->versions + used, sizeof rt->versions - used, "%s%s", used ? " " : "", value);
            }
            else if (!strcmp(key, "bundle")) snprintf(rt->bundle, sizeof rt->bundle, "%s/%s", resources, value);
            else if (!strcmp(key, "bundle_library")) snprintf(rt->bundle_library, sizeof rt->bundle_library, "%s", value);
            else if (!strcmp(key, "preload") || !strcmp(key, "bundle_path")) {
                char *list = key[0] == 'p' ? rt->preloads : rt->bundle_paths;
                size_t size = key[0] == 'p' ? sizeof rt->preloads : sizeof rt->bundle_paths;
                size_t used = strlen(list);
                snprintf(list + used, size - used, "%s%s", used ? ":" : "", value);
            }
            else if (!strcmp(key, "path")) {
                size_t used = strlen(rt->paths);
                snprintf(rt->paths + used, sizeof rt->paths - used, "%s%s", used ? ":" : "", value);
            }
        }
        fclose(f);
    }
    if (rt->bundle[0]) {
        /* The bundle's search path, absolute: where the model's packages are in any host. */
        char relative[sizeof rt->bundle_paths], *save = NULL;
        snprintf(relative, sizeof relative, "%s", rt->bundle_paths);
        rt->bundle_paths[0] = '\0';
        for (char *p = strtok_r(relative, ":", &save); p; p = strtok_r(NULL, ":", &save)) {
            size_t used = strlen(rt->bundle_paths);
            snprintf(rt->bundle_paths + used, sizeof rt->bundle_paths - used, "%s%s/%s", used ? ":" : "",
                     rt->bundle, p);
        }
        snprintf(rt->paths, sizeof rt->paths, "%s", rt->bundle_paths);
    }
    const char *v;
    if ((v = getenv("FMU_PYTHON_LIBRARY")) && *v) snprintf(rt->library, sizeof rt->library, "%s", v);
    if ((v = getenv("FMU_PYTHON_HOME")) && *v) snprintf(rt->home, sizeof rt->home, "%s", v);
    if ((v = getenv("FMU_PYTHON_PATH")) && *v) {
        char joined[sizeof rt->paths];
        snprintf(joined, sizeof joined, "%s%s%s", v, rt->paths[0] ? ":" : "", rt->paths);
        snprintf(rt->paths, sizeof rt->paths, "%s", joined);
    }
}

/* "3.11" of "3.11.7 (main, ...)": the major.minor of a version text. */
static void minor_version(const char *text, char *out, size_t n)
{
    size_t k = 0;
    int dots = 0;
    while (text[k] && k + 1 < n && (text[k] == '.' ? ++dots < 2 : text[k] >= '0' && text[k] <= '9')) {
        out[k] = text[k];
        k++;
    }
    out[k] = '\0';
}

/* Load the Python runtime and the implementation; NULL on success, else why (static text). */
static const char *load(const char *resources, const char *folder, Runtime *rt, char *why, size_t n)
{
    read_runtime(resources, rt);
    int hosted = dlsym(RTLD_DEFAULT, "Py_IsInitialized") != NULL;
    if (hosted) {
        /* The layer uses Python's full C API of the version it was built with: a host of another
         * minor version would crash in it, so it is refused, naming both. */
        const char *(*host_version)(void) = (const char *(*)(void))dlsym(RTLD_DEFAULT, "Py_GetVersion");
        char mine[32], theirs[32];
        minor_version(rt->version, mine, sizeof mine);
        minor_version(host_version ? host_version() : "", theirs, sizeof theirs);
        if (mine[0] && strcmp(mine, theirs) != 0) {
            snprintf(mode, sizeof mode, "out of process: the host runs Python %s, and this FMU's model runs in "
                     "Python %s", theirs[0] ? theirs : "of an unknown version", mine);
            remote_mode = 1;
            return NULL;
        }
    }
    const char *asked = getenv("FMU_OUT_OF_PROCESS");
    if (asked && !strcmp(asked, "1")) {
        snprintf(mode, sizeof mode, "out of process: asked for (FMU_OUT_OF_PROCESS=1)");
        remote_mode = 1;
        return NULL;
    }
    /* A self-contained FMU in a process without Python starts its own runtime, unless the user
     * named another libpython (FMU_PYTHON_LIBRARY). */
    const char *named = getenv("FMU_PYTHON_LIBRARY");
    int bundled = !hosted && rt->bundle[0] && !(named && *named);
    if (bundled) {
        char file[4096 + 1024 + 2], list[sizeof rt->preloads], *save = NULL;
        snprintf(list, sizeof list, "%s", rt->preloads);
        for (char *p = strtok_r(list, ":", &save); p; p = strtok_r(NULL, ":", &save)) {
            snprintf(file, sizeof file, "%s/%s", rt->bundle, p);
            if (!dlopen(file, RTLD_NOW | RTLD_GLOBAL)) {
                snprintf(why, n, "this FMU's own Python runtime is incomplete: cannot load %s (%s); "
                         "build the FMU again (build_fmus.py --self-contained)", p, dlerror());
                return why;
            }
        }
        snprintf(rt->library, sizeof rt->library, "%s/%s", rt->bundle, rt->bundle_library);
        snprintf(rt->home, sizeof rt->home, "%s", rt->bundle);
    }
    if (!hosted) {
        if (!rt->library[0]) {
            snprintf(why, n, "this FMU runs its model in Python %s inside the host process, and neither "
                     "resources/%s nor FMU_PYTHON_LIBRARY names a libpython", rt->version, RUNTIME_FILE);
            return why;
        }
        if (!dlopen(rt->library, RTLD_NOW | RTLD_GLOBAL)) {
            snprintf(why, n, "this FMU runs its model in Python %s inside the host process and cannot load "
                     "libpython (%s). This machine needs Python %s with its shared library and the packages "
                     "%s; set FMU_PYTHON_LIBRARY to that libpython%s.so, FMU_PYTHON_HOME to its prefix "
                     "(sys.base_prefix) and FMU_PYTHON_PATH to the site-packages that hold the packages",
                     rt->version, dlerror(), rt->version, rt->packages[0] ? rt->packages : "it imports",
                     rt->version);
            return why;
        }
    }
    char path[4096 + 64];
    snprintf(path, sizeof path, "%s/%s", folder, IMPLEMENTATION);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        snprintf(why, n, "cannot load %s beside this FMU's binary: %s", IMPLEMENTATION, dlerror());
        return why;
    }
    const char *starter = bundled ? "fmu_python_start_isolated" : "fmu_python_start";
    start_fn *start = (start_fn *)dlsym(lib, starter);
    char err[2048] = "";
    if (!start || start(rt->home, hosted ? NULL : rt->paths, err, sizeof err) != 0) {
        if (bundled) {
            snprintf(why, n, "this FMU's own Python runtime (%s) did not start: %s; build the FMU again "
                     "(build_fmus.py --self-contained)", rt->bundle, start ? err : starter);
            return why;
        }
        snprintf(why, n, "%s. This machine needs Python %s (home %s) with the packages %s; "
                 "FMU_PYTHON_HOME and FMU_PYTHON_PATH point elsewhere", start ? err : starter,
                 rt->version, rt->home, rt->packages[0] ? rt->packages : "it imports");
        return why;
    }
    if (hosted) {
        /* A Python host: the packages it lacks come from the recorded folders, after its own path;
         * one it has imported in another version is refused (two versions cannot share a process). */
        host_paths_fn *extend = (host_paths_fn *)dlsym(lib, "fmu_python_host_paths");
        if (!extend) {
            snprintf(why, n, "fmu_python_host_paths missing in %s", IMPLEMENTATION);
            return why;
        }
        if (extend(rt->paths, rt->versions, err, sizeof err) != 0) {
            snprintf(mode, sizeof mode, "out of process: %s", err);
            remote_mode = 1;
            return NULL;
        }
        snprintf(mode, sizeof mode, "in process, in the host's Python %s", rt->version);
    } else if (bundled) {
        snprintf(mode, sizeof mode, "in process, on the FMU's own Python %s runtime (resources/python)", rt->version);
    } else {
        snprintf(mode, sizeof mode, "in process, on Python %s from %.1000s", rt->version, rt->library);
    }
    implementation = lib;
    return NULL;
}

/* --- FMI ------------------------------------------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

/* The guid="..." of the FMU's modelDescription.xml, beside resources/; "" if it cannot be read. */
static void model_guid(const char *resources, char *out, size_t n)
{
    char path[4096 + 64];
    snprintf(path, sizeof path, "%s/../modelDescription.xml", resources);
    out[0] = '\0';
    FILE *f = fopen(path, "r");
    if (!f)
        return;
    static char text[65536]; /* the attribute is in the root element, at the top; under the lock */
    size_t got = fread(text, 1, sizeof text - 1, f);
    fclose(f);
    text[got] = '\0';
    const char *at = strstr(text, "guid=\"");
    if (!at)
        return;
    at += 6;
    size_t k = 0;
    while (at[k] && at[k] != '"' && k + 1 < n) {
        out[k] = at[k];
        k++;
    }
    out[k] = '\0';
}

static pthread_mutex_t first_load = PTHREAD_MUTEX_INITIALIZER;

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible, fmi2Boolean loggingOn)
{
    if (!functions)
        return NULL;
    if (type != fmi2CoSimulation) {
        report(functions, name, "this FMU is for co-simulation only (fmi2CoSimulation)");
        return NULL;
    }
    char folder[4096], stem[256];
    if (whoami(folder, sizeof folder, stem, sizeof stem) != 0) {
        report(functions, name, "cannot find this FMU's binary (dladdr failed)");
        return NULL;
    }
    char *resources = uri_to_path(resourceLocation ? resourceLocation : "");
    if (!resources)
        return NULL;
    /* One thread at a time loads the runtime (two host threads must not start Python twice); the
     * large buffers are static under the lock, not on the host thread's stack. */
    pthread_mutex_lock(&first_load);
    static char expected[256], why[8192], text[8192 + 512];
    model_guid(resources, expected, sizeof expected);
    if (expected[0] && (!guid || strcmp(guid, expected) != 0)) {
        snprintf(text, sizeof text, "%s: the host passes the GUID %s, and this FMU's is %s: the host read the "
                 "model description of another FMU or of another build of it", stem, guid ? guid : "(none)", expected);
        pthread_mutex_unlock(&first_load);
        report(functions, name, text);
        free(resources);
        return NULL;
    }
    if (!implementation && !remote_mode) {
        static Runtime rt;
        memset(&rt, 0, sizeof rt);
        const char *failed = load(resources, folder, &rt, why, sizeof why);
        if (failed) {
            snprintf(text, sizeof text, "%s: %s", stem, failed);
            pthread_mutex_unlock(&first_load);
            report(functions, name, text);
            free(resources);
            return NULL;
        }
    }
    pthread_mutex_unlock(&first_load);
    if (remote_mode) {
        if (loggingOn && functions->logger) {
            char text[1500];
            snprintf(text, sizeof text, "%s runs %s", stem, mode);
            char *said = percent_escaped(text); /* the text as the format: hosts that format and that do not agree */
            if (said)
                functions->logger(functions->componentEnvironment, name, fmi2OK, "logAll", said);
            free(said);
        }
        char binary[4096 + 300];
        snprintf(binary, sizeof binary, "%s/%s.so", folder, stem);
        fmi2Component c = remote_instantiate(folder, binary, name, guid, resourceLocation, functions, visible,
                                             loggingOn);
        free(resources);
        return c;
    }
    instantiate_fn *make = (instantiate_fn *)dlsym(implementation, "fmu_python_instantiate");
    fmi2Component c = make ? make(name, resources, stem, functions, visible) : NULL;
    free(resources);
    return c;
}

#define REAL(fn) ((fn##TYPE *)(implementation ? dlsym(implementation, #fn) : NULL))
#define FORWARD(fn, params, args)                                    \
    fmi2Status fn params                                             \
    {                                                                \
        if (remote_mode)                                             \
            return c ? remote_##fn args : fmi2Error;                 \
        static fn##TYPE *f;                                          \
        if (!f)                                                      \
            f = REAL(fn);                                            \
        return f && c ? f args : fmi2Error;                          \
    }
/* What these FMUs do not offer: out of process, the model's layer says so in its own words. */
#define UNOFFERED(fn, which, params, args)                           \
    fmi2Status fn params                                             \
    {                                                                \
        if (remote_mode)                                             \
            return c ? remote_unsupported(c, which) : fmi2Error;     \
        static fn##TYPE *f;                                          \
        if (!f)                                                      \
            f = REAL(fn);                                            \
        return f && c ? f args : fmi2Error;                          \
    }

void fmi2FreeInstance(fmi2Component c)
{
    if (remote_mode) {
        remote_fmi2FreeInstance(c);
        return;
    }
    fmi2FreeInstanceTYPE *f = REAL(fmi2FreeInstance);
    if (f && c)
        f(c);
}

/* How this FMU's instances run in this process, in words (build_fmus.py --check-runtime). */
__attribute__((visibility("default"))) const char *fmu_runtime_mode(void) { return mode; }

/* The value store of an in-process instance, for the model process of an FMU run out of process. */
__attribute__((visibility("default"))) int fmu_loader_store(fmi2Component c, size_t *nvr, const char **kinds,
                                                            const double **reals, const int **ints,
                                                            const char **settable, const int **state)
{
    typedef int store_fn(fmi2Component, size_t *, const char **, const double **, const int **, const char **,
                         const int **);
    store_fn *f = implementation ? (store_fn *)dlsym(implementation, "fmu_python_store") : NULL;
    return f && !remote_mode ? f(c, nvr, kinds, reals, ints, settable, state) : -1;
}

FORWARD(fmi2SetDebugLogging, (fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]), (c, on, n, cat))
FORWARD(fmi2SetupExperiment, (fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0,
                              fmi2Boolean stopDef, fmi2Real t1), (c, tolDef, tol, t0, stopDef, t1))
FORWARD(fmi2EnterInitializationMode, (fmi2Component c), (c))
FORWARD(fmi2ExitInitializationMode, (fmi2Component c), (c))
FORWARD(fmi2Terminate, (fmi2Component c), (c))
FORWARD(fmi2Reset, (fmi2Component c), (c))
FORWARD(fmi2GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]), (c, vr, n, v))
FORWARD(fmi2GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]), (c, vr, n, v))
FORWARD(fmi2GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]), (c, vr, n, v))
FORWARD(fmi2GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]), (c, vr, n, v))
FORWARD(fmi2SetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]), (c, vr, n, v))
FORWARD(fmi2SetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]), (c, vr, n, v))
FORWARD(fmi2SetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]), (c, vr, n, v))
FORWARD(fmi2SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]), (c, vr, n, v))
UNOFFERED(fmi2GetFMUstate, 0, (fmi2Component c, fmi2FMUstate *s), (c, s))
UNOFFERED(fmi2SetFMUstate, 1, (fmi2Component c, fmi2FMUstate s), (c, s))
UNOFFERED(fmi2FreeFMUstate, 2, (fmi2Component c, fmi2FMUstate *s), (c, s))
UNOFFERED(fmi2SerializedFMUstateSize, 3, (fmi2Component c, fmi2FMUstate s, size_t *n), (c, s, n))
UNOFFERED(fmi2SerializeFMUstate, 4, (fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n), (c, s, b, n))
UNOFFERED(fmi2DeSerializeFMUstate, 5, (fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s), (c, b, n, s))
UNOFFERED(fmi2GetDirectionalDerivative, 6, (fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                            const fmi2ValueReference k[], size_t nk, const fmi2Real dk[],
                                            fmi2Real du[]), (c, u, nu, k, nk, dk, du))
UNOFFERED(fmi2SetRealInputDerivatives, 7, (fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                           const fmi2Integer order[], const fmi2Real v[]), (c, vr, n, order, v))
UNOFFERED(fmi2GetRealOutputDerivatives, 8, (fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                            const fmi2Integer order[], fmi2Real v[]), (c, vr, n, order, v))
FORWARD(fmi2DoStep, (fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noPrior), (c, t, h, noPrior))
FORWARD(fmi2CancelStep, (fmi2Component c), (c))
FORWARD(fmi2GetStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Status *v), (c, k, v))
FORWARD(fmi2GetRealStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Real *v), (c, k, v))
FORWARD(fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Integer *v), (c, k, v))
FORWARD(fmi2GetBooleanStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v), (c, k, v))
FORWARD(fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind k, fmi2String *v), (c, k, v))
