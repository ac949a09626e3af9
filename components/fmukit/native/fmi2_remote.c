/* The host's side of an FMU run out of process (docs/interop.md, "Out of process"): part of the
 * FMU's binary (fmi2_loader.c decides when). Each instance gets a model process of its own,
 * fmu_server beside this binary, which loads this same binary in a process without Python, so that
 * the model runs on the FMU's own runtime (or the recorded one) as in any C host; the FMI calls
 * cross over fmu_channel.h's shared memory.
 *
 * fmi2Set* write the channel's mirror of the value store and note the reference; fmi2Get* read the
 * mirror; every other call is one round trip, which hands the noted values over first. A call
 * whose references are not in the store (or a NULL array) is sent as it is, so that the model's own
 * layer answers and words the refusal. The model process ends with the instance, and by itself
 * when this process ends (it watches its parent). A model process that dies or does not answer
 * within FMU_CALL_TIMEOUT seconds (default 60) is fmi2Error with the cause, for this call and
 * every later one; a hung one is killed.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "fmi2Functions.h"
#include "fmi2_remote.h"
#include "fmu_channel.h"
#include "percent_escape.h"

extern char **environ;

#ifndef HOST_SPIN_US
#define HOST_SPIN_US 2000.0
#endif

typedef struct {
    Channel *ch;
    pid_t pid;
    fmi2CallbackFunctions cb;
    char *name;
    char *is_pending;                  /* per value reference: noted in ch->pending */
    char *strings;                     /* fmi2GetString's texts, until the next call */
    const char **string_list;
    int dead;                          /* the model process is gone: every call is fmi2Error */
    char why[600];
} Remote;

static void say(Remote *r, fmi2Status status, const char *text)
{
    if (!r->cb.logger)
        return;
    char *escaped = percent_escaped(text);
    if (escaped) {
        r->cb.logger(r->cb.componentEnvironment, r->name, status, status >= fmi2Error ? "logStatusError" : "logAll",
                     escaped);
        free(escaped);
    }
}

/* The model process's log messages of the last call, to the host's logger (already escaped). */
static void deliver_log(Remote *r)
{
    Channel *ch = r->ch;
    size_t at = 0, used = ch->log_used < CHANNEL_LOG ? (size_t)ch->log_used : CHANNEL_LOG;
    /* bounded by what was written: a model process that died while writing leaves no overrun */
    while (at + 4 < used) {
        int32_t status;
        memcpy(&status, ch->log + at, 4);
        const char *category = ch->log + at + 4;
        size_t nc = strnlen(category, used - at - 4);
        if (at + 4 + nc + 1 >= used)
            break;
        const char *message = category + nc + 1;
        size_t nm = strnlen(message, used - (size_t)(message - ch->log));
        if ((size_t)(message - ch->log) + nm >= used)
            break;
        if (r->cb.logger) /* as the model's layer sends it: escaped, as the format (hosts that format or not) */
            r->cb.logger(r->cb.componentEnvironment, r->name, (fmi2Status)status, category, message);
        at = (size_t)(message + nm + 1 - ch->log);
    }
    ch->log_used = 0;
}

static double seconds(void)
{
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    return now.tv_sec + now.tv_nsec * 1e-9;
}

static double call_timeout(void)
{
    const char *text = getenv("FMU_CALL_TIMEOUT");
    double value = text ? atof(text) : 0.0;
    return value > 0.0 ? value : 60.0;
}

static const char *call_name(int call)
{
    static const char *names[] = {"", "fmi2Instantiate", "fmi2FreeInstance", "fmi2SetDebugLogging",
        "fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate",
        "fmi2Reset", "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal",
        "fmi2SetInteger", "fmi2SetBoolean", "fmi2SetString", "fmi2DoStep", "fmi2CancelStep", "fmi2GetStatus",
        "fmi2GetRealStatus", "fmi2GetIntegerStatus", "fmi2GetBooleanStatus", "fmi2GetStringStatus",
        "an unsupported function", "quit"};
    return call > 0 && call <= CALL_QUIT ? names[call] : "?";
}

/* The model process has ended (reaped here, or by a host that reaps every child): why, or 0. */
static int ended(Remote *r, char *why, size_t n)
{
    int status = 0;
    pid_t got = waitpid(r->pid, &status, WNOHANG);
    if (got == 0)
        return 0;
    if (got == r->pid && WIFSIGNALED(status))
        snprintf(why, n, "was killed by signal %d (%s)", WTERMSIG(status), strsignal(WTERMSIG(status)));
    else if (got == r->pid && WIFEXITED(status))
        snprintf(why, n, "exited with status %d", WEXITSTATUS(status));
    else if (got < 0 && errno == ECHILD && kill(r->pid, 0) != 0)
        snprintf(why, n, "has ended");
    else
        return 0;
    r->pid = 0;
    return 1;
}

static fmi2Status dead(Remote *r, const char *what)
{
    char text[800];
    snprintf(text, sizeof text, "%s: %s refused: %s", r->name, what, r->why);
    say(r, fmi2Error, text);
    return fmi2Error;
}

/* One round trip; fmi2Error with the cause if the model process dies or does not answer. */
static fmi2Status roundtrip(Remote *r, int call)
{
    if (r->dead)
        return dead(r, call_name(call));
    Channel *ch = r->ch;
    ch->call = call;
    ch->status = fmi2Error;
    sem_post(&ch->request);
    double limit = call_timeout(), start = seconds();
    /* A step of these models takes tens of microseconds: wait for it awake first (the host has
     * nothing else to do meanwhile), then in slices that look after the model process. */
    if (channel_spin(&ch->reply, HOST_SPIN_US, 1))
        goto answered;
    for (;;) {
        struct timespec until = channel_deadline(50);
        if (sem_clockwait(&ch->reply, CLOCK_MONOTONIC, &until) == 0)
            break;
        if (errno == EINTR)
            continue;
        char why[300];
        if (ended(r, why, sizeof why)) {
            snprintf(r->why, sizeof r->why, "the FMU's model process %s during %s", why, call_name(call));
            r->dead = 1;
            deliver_log(r);
            return dead(r, call_name(call));
        }
        if (seconds() - start > limit) {
            kill(r->pid, SIGKILL);
            waitpid(r->pid, NULL, 0);
            r->pid = 0;
            snprintf(r->why, sizeof r->why, "the FMU's model process did not answer %s within %g s "
                     "(FMU_CALL_TIMEOUT) and was killed", call_name(call), limit);
            r->dead = 1;
            deliver_log(r);
            return dead(r, call_name(call));
        }
    }
answered:
    deliver_log(r);
    ch->n_pending = 0;
    if (r->is_pending)
        memset(r->is_pending, 0, ch->nvr);
    return (fmi2Status)ch->status;
}

/* --- the model process ---------------------------------------------------------------------------- */

static pid_t spawn(const char *folder, const char *binary, Channel **channel, char *why, size_t n)
{
    char server[4096 + 32], loader[4096 + 300];
    snprintf(server, sizeof server, "%s/fmu_server", folder);
    snprintf(loader, sizeof loader, "%s", binary);
    if (access(server, R_OK) != 0) {
        snprintf(why, n, "this FMU has no model process to run out of process (%s: %s); build it again",
                 server, strerror(errno));
        return -1;
    }
    int fd = memfd_create("fmu-channel", MFD_CLOEXEC);
    if (fd < 0 || ftruncate(fd, sizeof(Channel)) != 0) {
        snprintf(why, n, "cannot make the shared memory of the model process: %s", strerror(errno));
        if (fd >= 0)
            close(fd);
        return -1;
    }
    Channel *ch = mmap(NULL, sizeof(Channel), PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
    if (ch == MAP_FAILED) {
        snprintf(why, n, "cannot map the shared memory of the model process: %s", strerror(errno));
        close(fd);
        return -1;
    }
    sem_init(&ch->request, 1, 0);
    sem_init(&ch->reply, 1, 0);
    char parent[32];
    snprintf(parent, sizeof parent, "%d", (int)getpid());
    /* Hosts unpack FMUs with zip tools that drop the executable bit: give it back, or start the
     * program through the dynamic loader, which needs none. */
    if (access(server, X_OK) != 0)
        chmod(server, 0755);
    int direct = access(server, X_OK) == 0;
    char *argv_direct[] = {server, loader, parent, NULL};
    char *argv_loader[] = {"/lib64/ld-linux-x86-64.so.2", server, loader, parent, NULL};
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    if (fd == CHANNEL_FD) { /* dup2 onto itself would keep close-on-exec */
        int moved = fcntl(fd, F_DUPFD_CLOEXEC, 10);
        close(fd);
        fd = moved;
    }
    posix_spawn_file_actions_adddup2(&actions, fd, CHANNEL_FD);
    pid_t pid = 0;
    int failed = posix_spawn(&pid, direct ? argv_direct[0] : argv_loader[0], &actions, NULL,
                             direct ? argv_direct : argv_loader, environ);
    posix_spawn_file_actions_destroy(&actions);
    close(fd);
    if (failed) {
        snprintf(why, n, "cannot start the model process %s: %s", server, strerror(failed));
        munmap(ch, sizeof(Channel));
        return -1;
    }
    *channel = ch;
    return pid;
}

static void put_text(char **at, const char *text)
{
    size_t len = strlen(text ? text : "") + 1;
    memcpy(*at, text ? text : "", len);
    *at += len;
}

fmi2Component remote_instantiate(const char *folder, const char *binary, fmi2String name, fmi2String guid, fmi2String resources,
                                 const fmi2CallbackFunctions *functions, fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Remote *r = calloc(1, sizeof *r);
    if (!r)
        return NULL;
    r->cb = *functions;
    r->name = strdup(name ? name : "");
    char why[5000];
    r->pid = spawn(folder, binary, &r->ch, why, sizeof why);
    if (r->pid <= 0) {
        say(r, fmi2Error, why);
        free(r->name);
        free(r);
        return NULL;
    }
    char *at = r->ch->payload;
    put_text(&at, name);
    put_text(&at, guid);
    put_text(&at, resources);
    r->ch->flags[0] = visible;
    r->ch->flags[1] = loggingOn;
    if (roundtrip(r, CALL_INSTANTIATE) != fmi2OK) {
        r->dead = 1; /* the model process ends by itself after a refused instantiation */
        remote_fmi2FreeInstance(r);
        return NULL;
    }
    if (r->ch->nvr)
        r->is_pending = calloc(r->ch->nvr, 1);
    return r;
}

void remote_fmi2FreeInstance(fmi2Component c)
{
    Remote *r = (Remote *)c;
    if (!r)
        return;
    if (!r->dead && r->pid > 0) {
        r->ch->flags[0] = 0;
        roundtrip(r, CALL_FREE); /* the model process frees its instance and ends */
    }
    if (r->pid > 0) {
        double start = seconds();
        char why[300];
        while (!ended(r, why, sizeof why) && seconds() - start < 5.0)
            usleep(1000);
        if (r->pid > 0) {
            kill(r->pid, SIGKILL);
            waitpid(r->pid, NULL, 0);
        }
    }
    munmap(r->ch, sizeof(Channel));
    free(r->is_pending);
    free(r->strings);
    free(r->string_list);
    free(r->name);
    free(r);
}

/* --- values --------------------------------------------------------------------------------------- */

/* fmi2_python.c's states, and the settable bit of each (fmu_channel.h). */
enum { INSTANTIATED, INITIALIZATION_MODE, STEP_COMPLETE, STEP_FAILED, TERMINATED };

/* All of vr[] are mirrored variables of this kind, and the model's state machine allows the get
 * (or the set, ``setting``) here; else the call goes over as it is, for the model to answer. */
static int mirrored(Remote *r, char kind, const fmi2ValueReference vr[], size_t n, const void *v, int setting)
{
    Channel *ch = r->ch;
    if (!ch->nvr || r->dead || (n > 0 && (!vr || !v)))
        return 0;
    int bit = ch->state == INSTANTIATED ? 1 : ch->state == INITIALIZATION_MODE ? 2 : ch->state == STEP_COMPLETE ? 4 : 0;
    if (setting ? bit == 0 : ch->state == INSTANTIATED)
        return 0;
    for (size_t i = 0; i < n; i++)
        if (vr[i] >= ch->nvr || ch->kinds[vr[i]] != kind || (setting && ch->has_settable && !(ch->settable[vr[i]] & bit)))
            return 0;
    return 1;
}

static int fits(size_t n, size_t each)
{
    return n <= CHANNEL_PAYLOAD / (each + sizeof(fmi2ValueReference));
}

static void note(Remote *r, fmi2ValueReference vr)
{
    if (!r->is_pending[vr]) {
        r->is_pending[vr] = 1;
        r->ch->pending[r->ch->n_pending++] = vr;
    }
}

/* A get or a set sent as it is: references and values in the payload. */
static fmi2Status send_values(Remote *r, int call, const fmi2ValueReference vr[], size_t n, const void *v,
                              size_t each)
{
    if (!fits(n, each)) {
        say(r, fmi2Error, "too many values for one call to a model process");
        return fmi2Error;
    }
    Channel *ch = r->ch;
    ch->n = n;
    ch->flags[2] = vr == NULL || (n > 0 && v == NULL); /* the model's layer refuses NULL arrays itself */
    if (vr)
        memcpy(ch->payload, vr, n * sizeof *vr);
    if (v && (call == CALL_SET_REAL || call == CALL_SET_INTEGER || call == CALL_SET_BOOLEAN))
        memcpy(ch->payload + n * sizeof *vr, v, n * each);
    return roundtrip(r, call);
}

#define GETTER(fn, call, kind, ctype, from)                                                            \
    fmi2Status remote_##fn(fmi2Component c, const fmi2ValueReference vr[], size_t n, ctype v[])       \
    {                                                                                                  \
        Remote *r = (Remote *)c;                                                                       \
        if (r->dead)                                                                                   \
            return dead(r, #fn);                                                                       \
        if (mirrored(r, kind, vr, n, v, 0)) {                                                          \
            for (size_t i = 0; i < n; i++)                                                             \
                v[i] = (ctype)r->ch->from[vr[i]];                                                      \
            return fmi2OK;                                                                             \
        }                                                                                              \
        fmi2Status s = send_values(r, call, vr, n, v, sizeof(ctype));                                  \
        if (v && vr && n && s <= fmi2Warning)                                                          \
            memcpy(v, r->ch->payload + n * sizeof *vr, n * sizeof(ctype));                             \
        return s;                                                                                      \
    }

GETTER(fmi2GetReal, CALL_GET_REAL, 'R', fmi2Real, reals)
GETTER(fmi2GetInteger, CALL_GET_INTEGER, 'I', fmi2Integer, ints)
GETTER(fmi2GetBoolean, CALL_GET_BOOLEAN, 'B', fmi2Boolean, ints)

#define SETTER(fn, call, kind, ctype, to, value)                                                       \
    fmi2Status remote_##fn(fmi2Component c, const fmi2ValueReference vr[], size_t n, const ctype v[]) \
    {                                                                                                  \
        Remote *r = (Remote *)c;                                                                       \
        if (r->dead)                                                                                   \
            return dead(r, #fn);                                                                       \
        if (mirrored(r, kind, vr, n, v, 1)) {                                                          \
            for (size_t i = 0; i < n; i++) {                                                           \
                r->ch->to[vr[i]] = value;                                                              \
                note(r, vr[i]);                                                                        \
            }                                                                                          \
            return fmi2OK;                                                                             \
        }                                                                                              \
        return send_values(r, call, vr, n, v, sizeof(ctype));                                          \
    }

SETTER(fmi2SetReal, CALL_SET_REAL, 'R', fmi2Real, reals, v[i])
SETTER(fmi2SetInteger, CALL_SET_INTEGER, 'I', fmi2Integer, ints, v[i])
SETTER(fmi2SetBoolean, CALL_SET_BOOLEAN, 'B', fmi2Boolean, ints, v[i] != fmi2False)

fmi2Status remote_fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{
    Remote *r = (Remote *)c;
    fmi2Status s = send_values(r, CALL_GET_STRING, vr, n, v, 8);
    if (s > fmi2Warning || !v || !vr)
        return s;
    /* the texts follow the references, each ended by \0: kept here until the next call */
    const char *at = r->ch->payload + n * sizeof *vr;
    size_t total = 0;
    for (size_t i = 0; i < n; i++)
        total += strlen(at + total) + 1;
    free(r->strings);
    free(r->string_list);
    r->strings = malloc(total ? total : 1);
    r->string_list = malloc((n ? n : 1) * sizeof *r->string_list);
    if (!r->strings || !r->string_list)
        return fmi2Error;
    memcpy(r->strings, at, total);
    size_t offset = 0;
    for (size_t i = 0; i < n; i++) {
        v[i] = r->strings + offset;
        offset += strlen(r->strings + offset) + 1;
    }
    return s;
}

fmi2Status remote_fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{
    Remote *r = (Remote *)c;
    if (r->dead)
        return dead(r, "fmi2SetString");
    Channel *ch = r->ch;
    ch->n = n;
    ch->flags[2] = vr == NULL || (n > 0 && v == NULL);
    char *at = ch->payload, *end = ch->payload + CHANNEL_PAYLOAD;
    if (vr) {
        memcpy(at, vr, n * sizeof *vr);
        at += n * sizeof *vr;
    }
    for (size_t i = 0; v && i < n; i++) {
        size_t len = strlen(v[i] ? v[i] : "") + 1;
        if (at + len > end) {
            say(r, fmi2Error, "fmi2SetString: the texts are too long for one call to a model process");
            return fmi2Error;
        }
        memcpy(at, v[i] ? v[i] : "", len);
        at += len;
    }
    return roundtrip(r, CALL_SET_STRING);
}

/* --- the other calls ------------------------------------------------------------------------------ */

fmi2Status remote_fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[])
{
    Remote *r = (Remote *)c;
    if (r->dead)
        return dead(r, "fmi2SetDebugLogging");
    char *at = r->ch->payload;
    for (size_t i = 0; cat && i < n; i++) {
        if (at + strlen(cat[i] ? cat[i] : "") + 1 > r->ch->payload + CHANNEL_PAYLOAD)
            return fmi2Error;
        put_text(&at, cat[i]);
    }
    r->ch->n = cat ? n : 0;
    r->ch->flags[0] = on;
    r->ch->flags[2] = n > 0 && !cat;
    return roundtrip(r, CALL_SET_DEBUG_LOGGING);
}

fmi2Status remote_fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0,
                                      fmi2Boolean stopDef, fmi2Real t1)
{
    Remote *r = (Remote *)c;
    r->ch->flags[0] = tolDef;
    r->ch->flags[1] = stopDef;
    r->ch->tolerance = tol;
    r->ch->t = t0;
    r->ch->stop = t1;
    return roundtrip(r, CALL_SETUP_EXPERIMENT);
}

fmi2Status remote_fmi2EnterInitializationMode(fmi2Component c) { return roundtrip(c, CALL_ENTER_INITIALIZATION); }
fmi2Status remote_fmi2ExitInitializationMode(fmi2Component c) { return roundtrip(c, CALL_EXIT_INITIALIZATION); }
fmi2Status remote_fmi2Terminate(fmi2Component c) { return roundtrip(c, CALL_TERMINATE); }
fmi2Status remote_fmi2CancelStep(fmi2Component c) { return roundtrip(c, CALL_CANCEL_STEP); }

fmi2Status remote_fmi2Reset(fmi2Component c)
{
    fmi2Status s = roundtrip(c, CALL_RESET);
    Remote *r = (Remote *)c;
    if (!r->dead && r->ch->nvr && !r->is_pending)
        r->is_pending = calloc(r->ch->nvr, 1);
    return s;
}

fmi2Status remote_fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noPrior)
{
    Remote *r = (Remote *)c;
    r->ch->t = t;
    r->ch->h = h;
    r->ch->flags[0] = noPrior;
    return roundtrip(r, CALL_DO_STEP);
}

#define STATUS_QUERY(fn, call, ctype, field)                                                           \
    fmi2Status remote_##fn(fmi2Component c, const fmi2StatusKind k, ctype *v)                          \
    {                                                                                                  \
        Remote *r = (Remote *)c;                                                                       \
        r->ch->kind = (int32_t)k;                                                                      \
        r->ch->flags[2] = v == NULL;                                                                   \
        fmi2Status s = roundtrip(r, call);                                                             \
        if (v && s == fmi2OK)                                                                          \
            *v = (ctype)r->ch->field;                                                                  \
        return s;                                                                                      \
    }

STATUS_QUERY(fmi2GetStatus, CALL_GET_STATUS, fmi2Status, int_result)
STATUS_QUERY(fmi2GetRealStatus, CALL_GET_REAL_STATUS, fmi2Real, real_result)
STATUS_QUERY(fmi2GetIntegerStatus, CALL_GET_INTEGER_STATUS, fmi2Integer, int_result)
STATUS_QUERY(fmi2GetBooleanStatus, CALL_GET_BOOLEAN_STATUS, fmi2Boolean, int_result)

fmi2Status remote_fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v)
{
    Remote *r = (Remote *)c;
    r->ch->kind = (int32_t)k;
    r->ch->flags[2] = v == NULL;
    fmi2Status s = roundtrip(r, CALL_GET_STRING_STATUS);
    if (v && s == fmi2OK) {
        free(r->strings);
        r->strings = strdup(r->ch->payload);
        *v = r->strings;
    }
    return s;
}

/* The functions these FMUs do not offer: the model's layer says so, in its words. */
fmi2Status remote_unsupported(fmi2Component c, int which)
{
    Remote *r = (Remote *)c;
    r->ch->kind = which;
    return roundtrip(r, CALL_UNSUPPORTED);
}
