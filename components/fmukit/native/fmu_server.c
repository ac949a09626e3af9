/* The model process of an FMU run out of process (docs/interop.md, "Out of process"):
 *
 *     fmu_server BINARY PARENT_PID       (the channel's memfd as descriptor 3)
 *
 * started by fmi2_remote.c for one instance. It is a C host of the FMU's own binary (BINARY, the
 * loader, which in this process without Python starts the FMU's own runtime or the recorded one),
 * serving the calls that arrive on the channel (fmu_channel.h) until the instance is freed, and
 * ending by itself when its parent does.
 */
#define _GNU_SOURCE
#include <dirent.h>
#include <dlfcn.h>
#include <errno.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <time.h>
#include <unistd.h>

#include "fmi2Functions.h"
#include "fmu_channel.h"

typedef int store_fn(fmi2Component, size_t *, const char **, const double **, const int **, const char **,
                     const int **);

static Channel *ch;

#ifndef SERVER_SPIN_US
#define SERVER_SPIN_US 500.0
#endif

/* The model's log messages go into the channel; the host hands them to its logger. */
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    (void)env;
    (void)name;
    size_t nc = strlen(category ? category : "") + 1, nm = strlen(message ? message : "") + 1;
    if (ch->log_used + 4 + nc + nm > CHANNEL_LOG)
        return; /* a call's messages beyond 64 kB are dropped */
    int32_t s = (int32_t)status;
    memcpy(ch->log + ch->log_used, &s, 4);
    memcpy(ch->log + ch->log_used + 4, category ? category : "", nc);
    memcpy(ch->log + ch->log_used + 4 + nc, message ? message : "", nm);
    ch->log_used += 4 + nc + nm;
}

static void *lib;
#define FN(name) static name##TYPE *name##_;
FN(fmi2Instantiate) FN(fmi2FreeInstance) FN(fmi2SetDebugLogging) FN(fmi2SetupExperiment)
FN(fmi2EnterInitializationMode) FN(fmi2ExitInitializationMode) FN(fmi2Terminate) FN(fmi2Reset)
FN(fmi2GetReal) FN(fmi2GetInteger) FN(fmi2GetBoolean) FN(fmi2GetString) FN(fmi2SetReal) FN(fmi2SetInteger)
FN(fmi2SetBoolean) FN(fmi2SetString) FN(fmi2DoStep) FN(fmi2CancelStep) FN(fmi2GetStatus) FN(fmi2GetRealStatus)
FN(fmi2GetIntegerStatus) FN(fmi2GetBooleanStatus) FN(fmi2GetStringStatus) FN(fmi2GetFMUstate)
FN(fmi2SetFMUstate) FN(fmi2FreeFMUstate) FN(fmi2SerializedFMUstateSize) FN(fmi2SerializeFMUstate)
FN(fmi2DeSerializeFMUstate) FN(fmi2GetDirectionalDerivative) FN(fmi2SetRealInputDerivatives)
FN(fmi2GetRealOutputDerivatives)
static store_fn *store_;

static int resolve(void)
{
#define GET(name) if (!(name##_ = (name##TYPE *)dlsym(lib, #name))) return -1;
    GET(fmi2Instantiate) GET(fmi2FreeInstance) GET(fmi2SetDebugLogging) GET(fmi2SetupExperiment)
    GET(fmi2EnterInitializationMode) GET(fmi2ExitInitializationMode) GET(fmi2Terminate) GET(fmi2Reset)
    GET(fmi2GetReal) GET(fmi2GetInteger) GET(fmi2GetBoolean) GET(fmi2GetString) GET(fmi2SetReal)
    GET(fmi2SetInteger) GET(fmi2SetBoolean) GET(fmi2SetString) GET(fmi2DoStep) GET(fmi2CancelStep)
    GET(fmi2GetStatus) GET(fmi2GetRealStatus) GET(fmi2GetIntegerStatus) GET(fmi2GetBooleanStatus)
    GET(fmi2GetStringStatus) GET(fmi2GetFMUstate) GET(fmi2SetFMUstate) GET(fmi2FreeFMUstate)
    GET(fmi2SerializedFMUstateSize) GET(fmi2SerializeFMUstate) GET(fmi2DeSerializeFMUstate)
    GET(fmi2GetDirectionalDerivative) GET(fmi2SetRealInputDerivatives) GET(fmi2GetRealOutputDerivatives)
    store_ = (store_fn *)dlsym(lib, "fmu_loader_store");
    return 0;
}

static fmi2Component component;
static size_t store_n;
static const char *store_kinds;
static const double *store_reals;
static const int *store_ints;

static const char *store_settable;
static const int *store_state;

static void bind_store(void)
{
    store_n = 0;
    store_settable = NULL;
    store_state = NULL;
    if (store_ && component && store_(component, &store_n, &store_kinds, &store_reals, &store_ints, &store_settable,
                                      &store_state) != 0)
        store_n = 0;
    if (store_n > CHANNEL_MAX_VR || !store_state)
        store_n = 0; /* too large to mirror (or no state to mirror with it): every get and set is a call */
    ch->nvr = store_n;
    ch->has_settable = store_n && store_settable;
    if (store_n)
        memcpy(ch->kinds, store_kinds, store_n);
    if (ch->has_settable)
        memcpy(ch->settable, store_settable, store_n);
}

/* The values the host set since the last call, to the instance. */
static void hand_over_pending(void)
{
    for (uint64_t i = 0; i < ch->n_pending && i < CHANNEL_MAX_VR; i++) {
        fmi2ValueReference vr = ch->pending[i];
        if (vr >= store_n)
            continue;
        if (ch->kinds[vr] == 'R')
            fmi2SetReal_(component, &vr, 1, &ch->reals[vr]);
        else if (ch->kinds[vr] == 'I')
            fmi2SetInteger_(component, &vr, 1, &ch->ints[vr]);
        else if (ch->kinds[vr] == 'B') {
            fmi2Boolean b = ch->ints[vr];
            fmi2SetBoolean_(component, &vr, 1, &b);
        }
    }
}

static void mirror_store(void)
{
    if (!store_n)
        return;
    ch->state = *store_state;
    memcpy(ch->reals, store_reals, store_n * sizeof(double));
    for (size_t i = 0; i < store_n; i++)
        ch->ints[i] = store_ints[i];
}

static const char *next_text(const char **at)
{
    const char *text = *at;
    *at += strlen(text) + 1;
    return text;
}

static fmi2Status serve(int call)
{
    size_t n = (size_t)ch->n;
    const fmi2ValueReference *vr = ch->flags[2] ? NULL : (const fmi2ValueReference *)ch->payload;
    char *values = ch->payload + n * sizeof(fmi2ValueReference);
    switch (call) {
    case CALL_INSTANTIATE: {
        static fmi2CallbackFunctions cb;
        cb.logger = logger;
        cb.allocateMemory = calloc;
        cb.freeMemory = free;
        const char *at = ch->payload;
        static char name[4096], guid[512];
        snprintf(name, sizeof name, "%.4000s", next_text(&at));
        snprintf(guid, sizeof guid, "%.500s", next_text(&at));
        const char *resources = next_text(&at);
        component = fmi2Instantiate_(name, fmi2CoSimulation, guid, resources, &cb, ch->flags[0], ch->flags[1]);
        bind_store();
        return component ? fmi2OK : fmi2Error;
    }
    case CALL_FREE:
        fmi2FreeInstance_(component);
        component = NULL;
        return fmi2OK;
    case CALL_SET_DEBUG_LOGGING: {
        const char *at = ch->payload;
        const char *categories[1024];
        size_t k = 0;
        for (; k < n && k < 1024; k++)
            categories[k] = next_text(&at);
        return fmi2SetDebugLogging_(component, ch->flags[0], k, ch->flags[2] ? NULL : categories);
    }
    case CALL_SETUP_EXPERIMENT:
        return fmi2SetupExperiment_(component, ch->flags[0], ch->tolerance, ch->t, ch->flags[1], ch->stop);
    case CALL_ENTER_INITIALIZATION: return fmi2EnterInitializationMode_(component);
    case CALL_EXIT_INITIALIZATION: return fmi2ExitInitializationMode_(component);
    case CALL_TERMINATE: return fmi2Terminate_(component);
    case CALL_RESET: {
        fmi2Status s = fmi2Reset_(component);
        bind_store(); /* a new slave: its store may have moved */
        return s;
    }
    case CALL_CANCEL_STEP: return fmi2CancelStep_(component);
    case CALL_DO_STEP: return fmi2DoStep_(component, ch->t, ch->h, ch->flags[0]);
    case CALL_GET_REAL: return fmi2GetReal_(component, vr, n, n ? (fmi2Real *)values : NULL);
    case CALL_GET_INTEGER: return fmi2GetInteger_(component, vr, n, n ? (fmi2Integer *)values : NULL);
    case CALL_GET_BOOLEAN: return fmi2GetBoolean_(component, vr, n, n ? (fmi2Boolean *)values : NULL);
    case CALL_SET_REAL: return fmi2SetReal_(component, vr, n, n && vr ? (const fmi2Real *)values : NULL);
    case CALL_SET_INTEGER: return fmi2SetInteger_(component, vr, n, n && vr ? (const fmi2Integer *)values : NULL);
    case CALL_SET_BOOLEAN: return fmi2SetBoolean_(component, vr, n, n && vr ? (const fmi2Boolean *)values : NULL);
    case CALL_GET_STRING: {
        static fmi2String texts[CHANNEL_PAYLOAD / 16];
        if (n > sizeof texts / sizeof *texts)
            return fmi2Error;
        fmi2Status s = fmi2GetString_(component, vr, n, vr ? texts : NULL);
        if (s <= fmi2Warning && vr) {
            char *at = values, *end = ch->payload + CHANNEL_PAYLOAD;
            for (size_t i = 0; i < n; i++) {
                size_t len = strlen(texts[i] ? texts[i] : "") + 1;
                if (at + len > end)
                    return fmi2Error;
                memcpy(at, texts[i] ? texts[i] : "", len);
                at += len;
            }
        }
        return s;
    }
    case CALL_SET_STRING: {
        static fmi2String texts[CHANNEL_PAYLOAD / 16];
        if (n > sizeof texts / sizeof *texts)
            return fmi2Error;
        const char *at = values;
        for (size_t i = 0; vr && i < n; i++)
            texts[i] = next_text(&at);
        return fmi2SetString_(component, vr, n, vr ? texts : NULL);
    }
    case CALL_GET_STATUS: {
        fmi2Status v = fmi2OK;
        fmi2Status s = fmi2GetStatus_(component, (fmi2StatusKind)ch->kind, ch->flags[2] ? NULL : &v);
        ch->int_result = v;
        return s;
    }
    case CALL_GET_REAL_STATUS:
        return fmi2GetRealStatus_(component, (fmi2StatusKind)ch->kind, ch->flags[2] ? NULL : &ch->real_result);
    case CALL_GET_INTEGER_STATUS:
        return fmi2GetIntegerStatus_(component, (fmi2StatusKind)ch->kind, ch->flags[2] ? NULL : &ch->int_result);
    case CALL_GET_BOOLEAN_STATUS:
        return fmi2GetBooleanStatus_(component, (fmi2StatusKind)ch->kind, ch->flags[2] ? NULL : &ch->int_result);
    case CALL_GET_STRING_STATUS: {
        fmi2String v = NULL;
        fmi2Status s = fmi2GetStringStatus_(component, (fmi2StatusKind)ch->kind, ch->flags[2] ? NULL : &v);
        snprintf(ch->payload, 4096, "%s", v ? v : "");
        return s;
    }
    case CALL_UNSUPPORTED: {
        fmi2FMUstate state = NULL;
        size_t size = 0;
        fmi2Real real = 0;
        fmi2Integer order = 0;
        fmi2ValueReference ref = 0;
        switch (ch->kind) {
        case 0: return fmi2GetFMUstate_(component, &state);
        case 1: return fmi2SetFMUstate_(component, state);
        case 2: return fmi2FreeFMUstate_(component, &state);
        case 3: return fmi2SerializedFMUstateSize_(component, state, &size);
        case 4: return fmi2SerializeFMUstate_(component, state, (fmi2Byte *)ch->payload, 0);
        case 5: return fmi2DeSerializeFMUstate_(component, (const fmi2Byte *)ch->payload, 0, &state);
        case 6: return fmi2GetDirectionalDerivative_(component, &ref, 0, &ref, 0, &real, &real);
        case 7: return fmi2SetRealInputDerivatives_(component, &ref, 0, &order, &real);
        case 8: return fmi2GetRealOutputDerivatives_(component, &ref, 0, &order, &real);
        }
        return fmi2Error;
    }
    }
    return fmi2Error;
}

int main(int argc, char **argv)
{
    if (argc < 3) {
        fprintf(stderr, "usage: fmu_server BINARY PARENT_PID (the channel as descriptor %d)\n", CHANNEL_FD);
        return 2;
    }
    pid_t parent = (pid_t)atol(argv[2]);
    /* This process runs the model on the FMU's own runtime or the recorded one, never out of
     * process again, and the host's Python variables are the host's. */
    unsetenv("FMU_OUT_OF_PROCESS");
    unsetenv("PYTHONHOME");
    unsetenv("PYTHONPATH");
    unsetenv("PYTHONSTARTUP");
    unsetenv("PYTHONEXECUTABLE");
    signal(SIGINT, SIG_IGN); /* a Ctrl-C at the host's terminal is the host's to handle */
    ch = mmap(NULL, sizeof(Channel), PROT_READ | PROT_WRITE, MAP_SHARED, CHANNEL_FD, 0);
    if (ch == MAP_FAILED) {
        fprintf(stderr, "fmu_server: cannot map the channel: %s\n", strerror(errno));
        return 2;
    }
    close(CHANNEL_FD);
    /* Nothing else of the host's: a pipe it left inheritable must see its end when the host ends. */
    DIR *fds = opendir("/proc/self/fd");
    if (fds) {
        int own = dirfd(fds);
        for (struct dirent *e; (e = readdir(fds));) {
            int fd = atoi(e->d_name);
            if (fd > 2 && fd != own && e->d_name[0] != '.')
                close(fd);
        }
        closedir(fds);
    }
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib || resolve() != 0) {
        fprintf(stderr, "fmu_server: cannot load %s: %s\n", argv[1], dlerror());
        return 2;
    }
    for (;;) {
        struct timespec until = channel_deadline(200);
        int got = channel_spin(&ch->request, SERVER_SPIN_US, 1);
        if (!got && sem_clockwait(&ch->request, CLOCK_MONOTONIC, &until) != 0) {
            if (getppid() != parent) /* the host is gone: so is its instance */
                return 0;
            continue;
        }
        int call = ch->call;
        ch->log_used = 0;
        if (component)
            hand_over_pending();
        ch->status = serve(call);
        mirror_store();
        sem_post(&ch->reply);
        if (call == CALL_FREE || call == CALL_QUIT || (call == CALL_INSTANTIATE && !component))
            return 0;
    }
}
