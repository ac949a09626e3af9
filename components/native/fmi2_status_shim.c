/* FMI 2.0 status shim around pythonfmu's binary.
 *
 * pythonfmu 0.7 cannot return fmi2Error: a Python exception becomes fmi2Fatal ("all instances
 * irreparably corrupted", and pythonfmu then releases the instance's references twice), and a
 * False doStep becomes fmi2Discard. A refused parameter or a NaN input is neither: the instance is
 * intact and only it cannot go on, which FMI 2.0 calls fmi2Error.
 *
 * So the Python side never raises for a refusal: it logs the reason and sets the Integer variable
 * fmi_status (value reference STATUS_VR) to 3. This library is the FMU's binary; it loads
 * pythonfmu's library from the same folder, forwards every call, reports fmi2Error after an
 * initialization or a step that set fmi_status, and reports fmi2Fatal as fmi2Error (return codes
 * and log messages alike). build_fmus.py compiles it where the build machine has a C compiler.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#ifndef REAL_LIBRARY
#define REAL_LIBRARY "pythonfmu-export.so"
#endif
#ifndef STATUS_VR
#define STATUS_VR 0
#endif

typedef struct {
    fmi2Component real;
    fmi2CallbackFunctions callbacks;   /* what pythonfmu sees */
    fmi2CallbackFunctions host;        /* what the host gave */
} Instance;

static void *library;

static void *symbol(const char *name)
{
    if (!library) {
        Dl_info info;
        char path[4096];
        if (!dladdr((void *)&symbol, &info) || strlen(info.dli_fname) + sizeof REAL_LIBRARY >= sizeof path)
            return NULL;
        strcpy(path, info.dli_fname);
        char *slash = strrchr(path, '/');
        strcpy(slash ? slash + 1 : path, REAL_LIBRARY);
        library = dlopen(path, RTLD_NOW | RTLD_LOCAL);
        if (!library)
            return NULL;
    }
    return dlsym(library, name);
}

static fmi2Status demote(fmi2Status s) { return s == fmi2Fatal ? fmi2Error : s; }

static void log_demoted(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                        fmi2String category, fmi2String message, ...)
{
    Instance *inst = (Instance *)env;
    char text[8192], escaped[2 * sizeof text];
    va_list args;
    va_start(args, message);
    vsnprintf(text, sizeof text, message, args);
    va_end(args);
    /* The host may or may not format the message (fmpy does not): pass it as a format with
     * every '%' doubled, so that both kinds of host show the same text. */
    char *out = escaped;
    for (const char *in = text; *in; in++) {
        if (*in == '%')
            *out++ = '%';
        *out++ = *in;
    }
    *out = '\0';
    if (inst->host.logger)
        inst->host.logger(inst->host.componentEnvironment, name, demote(status), category, escaped);
}

#define REAL(fn) ((fn##TYPE *)symbol(#fn))
#define UNWRAP(c) (((Instance *)(c))->real)
#define FORWARD(fn, params, args)                                   \
    fmi2Status fn params                                            \
    {                                                               \
        fn##TYPE *f = REAL(fn);                                     \
        return f ? demote(f args) : fmi2Error;                      \
    }

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    fmi2InstantiateTYPE *f = REAL(fmi2Instantiate);
    if (!f || !functions) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, name, fmi2Error, "logStatusError",
                              "cannot load %s beside this FMU's binary: %s", REAL_LIBRARY, dlerror());
        return NULL;
    }
    Instance *inst = calloc(1, sizeof *inst);
    if (!inst)
        return NULL;
    inst->host = *functions;
    inst->callbacks = *functions;
    inst->callbacks.logger = log_demoted;
    inst->callbacks.componentEnvironment = inst;
    inst->real = f(name, type, guid, resources, &inst->callbacks, visible, loggingOn);
    if (!inst->real) {
        free(inst);
        return NULL;
    }
    return inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    fmi2FreeInstanceTYPE *f = REAL(fmi2FreeInstance);
    if (!c)
        return;
    if (f)
        f(UNWRAP(c));
    free(c);
}

FORWARD(fmi2SetDebugLogging, (fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]),
        (UNWRAP(c), on, n, cat))
FORWARD(fmi2SetupExperiment, (fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0,
                              fmi2Boolean stopDef, fmi2Real t1), (UNWRAP(c), tolDef, tol, t0, stopDef, t1))
FORWARD(fmi2EnterInitializationMode, (fmi2Component c), (UNWRAP(c)))
FORWARD(fmi2Terminate, (fmi2Component c), (UNWRAP(c)))
FORWARD(fmi2Reset, (fmi2Component c), (UNWRAP(c)))
FORWARD(fmi2GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]), (UNWRAP(c), vr, n, v))
FORWARD(fmi2GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]), (UNWRAP(c), vr, n, v))
FORWARD(fmi2GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]), (UNWRAP(c), vr, n, v))
FORWARD(fmi2GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]), (UNWRAP(c), vr, n, v))
FORWARD(fmi2SetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]), (UNWRAP(c), vr, n, v))
FORWARD(fmi2SetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]), (UNWRAP(c), vr, n, v))
FORWARD(fmi2SetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]), (UNWRAP(c), vr, n, v))
FORWARD(fmi2SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]), (UNWRAP(c), vr, n, v))
FORWARD(fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate *s), (UNWRAP(c), s))
FORWARD(fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate s), (UNWRAP(c), s))
FORWARD(fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate *s), (UNWRAP(c), s))
FORWARD(fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate s, size_t *n), (UNWRAP(c), s, n))
FORWARD(fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n), (UNWRAP(c), s, b, n))
FORWARD(fmi2DeSerializeFMUstate, (fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s), (UNWRAP(c), b, n, s))
FORWARD(fmi2GetDirectionalDerivative, (fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                       const fmi2ValueReference k[], size_t nk, const fmi2Real dk[],
                                       fmi2Real du[]), (UNWRAP(c), u, nu, k, nk, dk, du))
FORWARD(fmi2SetRealInputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                      const fmi2Integer order[], const fmi2Real v[]), (UNWRAP(c), vr, n, order, v))
FORWARD(fmi2GetRealOutputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], fmi2Real v[]), (UNWRAP(c), vr, n, order, v))
/* The worse of the call's own status and the instance's fmi_status (a refused doStep returns
 * False, which pythonfmu reports as fmi2Discard: with fmi_status set it is an fmi2Error). */
static fmi2Status with_instance_status(fmi2Component c, fmi2Status s)
{
    fmi2GetIntegerTYPE *get = REAL(fmi2GetInteger);
    const fmi2ValueReference vr = STATUS_VR;
    fmi2Integer value = 0;
    if (s < fmi2Error && get && get(UNWRAP(c), &vr, 1, &value) == fmi2OK && value >= fmi2Error)
        return fmi2Error;
    return s;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    fmi2ExitInitializationModeTYPE *f = REAL(fmi2ExitInitializationMode);
    return f ? with_instance_status(c, demote(f(UNWRAP(c)))) : fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noPrior)
{
    fmi2DoStepTYPE *f = REAL(fmi2DoStep);
    return f ? with_instance_status(c, demote(f(UNWRAP(c), t, h, noPrior))) : fmi2Error;
}
FORWARD(fmi2CancelStep, (fmi2Component c), (UNWRAP(c)))
FORWARD(fmi2GetStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Status *v), (UNWRAP(c), k, v))
FORWARD(fmi2GetRealStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Real *v), (UNWRAP(c), k, v))
FORWARD(fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Integer *v), (UNWRAP(c), k, v))
FORWARD(fmi2GetBooleanStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v), (UNWRAP(c), k, v))
FORWARD(fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind k, fmi2String *v), (UNWRAP(c), k, v))
