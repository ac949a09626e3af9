/* The channel between a host and the model process of an FMU run out of process: one shared
 * memory region per instance (a memfd the host makes and the model process maps), two
 * process-shared semaphores, and the instance's value store mirrored in it (docs/interop.md,
 * "Out of process").
 *
 * A call is one round trip: the host writes the call and its arguments and posts `request`; the
 * model process first hands the values the host set since the last call to its instance (the
 * `pending` list, their values in the mirror), makes the call, copies its value store into the
 * mirror and posts `reply`. The host's fmi2Get* read the mirror and its fmi2Set* write it, with no
 * round trip: a communication step costs one. */
#ifndef FMU_CHANNEL_H
#define FMU_CHANNEL_H

#include <semaphore.h>
#include <stdint.h>

#define CHANNEL_MAX_VR 65536u          /* a larger store is not mirrored: every get and set is a call */
#define CHANNEL_LOG 65536u             /* the log messages of one call */
#define CHANNEL_PAYLOAD (2u << 20)     /* a call's arrays (value references, values, texts) */
#define CHANNEL_FD 3                   /* the memfd's number in the model process */

#include <sched.h>
#include <time.h>

/* CLOCK_MONOTONIC now + ms milliseconds, for sem_clockwait. */
static inline struct timespec channel_deadline(long ms)
{
    struct timespec until;
    clock_gettime(CLOCK_MONOTONIC, &until);
    until.tv_nsec += ms * 1000L * 1000L;
    until.tv_sec += until.tv_nsec / 1000000000L;
    until.tv_nsec %= 1000000000L;
    return until;
}

/* Wait for `sem` awake for up to `spin_us` microseconds before sleeping on it: waking a sleeping
 * process costs tens of microseconds on these machines, more than a step of the models. 1 if it
 * was taken while awake. */
static inline int channel_spin(sem_t *sem, double spin_us, int yield)
{
    struct timespec start, now;
    clock_gettime(CLOCK_MONOTONIC, &start);
    for (unsigned k = 0;; k++) {
        if (sem_trywait(sem) == 0)
            return 1;
        if (yield)
            sched_yield(); /* the model processes of one host take turns: give the cores to the one needed */
        else
            __builtin_ia32_pause();
        if (yield || (k & 63) == 63) {
            clock_gettime(CLOCK_MONOTONIC, &now);
            if ((now.tv_sec - start.tv_sec) * 1e6 + (now.tv_nsec - start.tv_nsec) * 1e-3 > spin_us)
                return 0;
        }
    }
}

enum {
    CALL_INSTANTIATE = 1, CALL_FREE, CALL_SET_DEBUG_LOGGING, CALL_SETUP_EXPERIMENT, CALL_ENTER_INITIALIZATION,
    CALL_EXIT_INITIALIZATION, CALL_TERMINATE, CALL_RESET, CALL_GET_REAL, CALL_GET_INTEGER, CALL_GET_BOOLEAN,
    CALL_GET_STRING, CALL_SET_REAL, CALL_SET_INTEGER, CALL_SET_BOOLEAN, CALL_SET_STRING, CALL_DO_STEP,
    CALL_CANCEL_STEP, CALL_GET_STATUS, CALL_GET_REAL_STATUS, CALL_GET_INTEGER_STATUS, CALL_GET_BOOLEAN_STATUS,
    CALL_GET_STRING_STATUS, CALL_UNSUPPORTED, CALL_QUIT
};

typedef struct {
    sem_t request, reply;
    int32_t call, status;              /* the call, and the fmi2Status it returned */
    double t, h, tolerance, stop;      /* fmi2DoStep, fmi2SetupExperiment */
    int32_t flags[3];                  /* their Booleans; fmi2Instantiate's visible, loggingOn */
    int32_t kind;                      /* a status query's kind; CALL_UNSUPPORTED: which function */
    uint64_t n;                        /* the count of the call's array */
    double real_result;                /* a status query's result */
    int32_t int_result;
    /* the mirror of the value store (written by the model process after each call) */
    uint64_t nvr;                      /* 0: not mirrored */
    int32_t state;                     /* the instance's state (fmi2_python.c's enum), after the call */
    int32_t has_settable;              /* settable[] holds the layout's bits (else no set is refused) */
    char settable[CHANNEL_MAX_VR];     /* per value reference: 1 instantiated, 2 initialization, 4 step mode */
    uint64_t n_pending;                /* value references the host set since the last call */
    uint32_t pending[CHANNEL_MAX_VR];
    char kinds[CHANNEL_MAX_VR];        /* 'R', 'I', 'B', '-' */
    double reals[CHANNEL_MAX_VR];
    int32_t ints[CHANNEL_MAX_VR];
    /* the log messages of the call: [int32 status][category\0][message\0] ... */
    uint64_t log_used;
    char log[CHANNEL_LOG];
    char payload[CHANNEL_PAYLOAD];
} Channel;

#endif
