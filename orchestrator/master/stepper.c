/* One communication step of the master in C: the same calls, in the same order, on the same
 * arrays as the Python loop of algorithm.py (ComponentStep.feed, advance and read), so that a step
 * costs one call from Python instead of one per FMI function. Built at first use by stepper.py
 * with the C compiler; without one the Python loop runs, with identical results.
 *
 * It knows nothing of FMI beyond the signatures of fmi2SetReal, fmi2DoStep and fmi2Get*: the
 * master passes the FMU's own loaded functions, its component and its value arrays. */
#include <stddef.h>

typedef int (*SetRealFn)(void *component, const unsigned vr[], size_t n, const double values[]);
typedef int (*DoStepFn)(void *component, double t, double h, int no_prior);
typedef int (*GetFn)(void *component, const unsigned vr[], size_t n, void *values);

enum { MAX_READS = 3, WARNING = 1 };

/* One component's part of a step; mirrored by stepper.Part (ctypes). */
typedef struct Part_ {
    void *component;
    SetRealFn set_real;
    DoStepFn do_step;
    size_t n_inputs;
    const unsigned *input_refs;
    double *input_values;
    const double *const *sources;     /* where each input's value is taken from */
    size_t n_reads;
    GetFn get[MAX_READS];
    const unsigned *read_refs[MAX_READS];
    void *read_values[MAX_READS];
    size_t read_counts[MAX_READS];
} Part;

/* One step's arguments and, if it failed, what failed: the part's index and the call (0
 * fmi2SetReal, 1 fmi2DoStep, 2 + r the r-th read). One pointer from Python: each ctypes argument
 * costs a conversion, and six of them cost as much as a small FMU's step. */
typedef struct {
    const struct Part_ *parts;
    size_t n;
    int jacobi;
    double t, h;
    size_t failed_part;
    int failed_call;
} Step;

static int feed(const Part *p)
{
    for (size_t j = 0; j < p->n_inputs; j++)
        p->input_values[j] = *p->sources[j];
    return p->n_inputs ? p->set_real(p->component, p->input_refs, p->n_inputs, p->input_values) : 0;
}

static int read_outputs(const Part *p, int *call)
{
    for (size_t r = 0; r < p->n_reads; r++) {
        int s = p->get[r](p->component, p->read_refs[r], p->read_counts[r], p->read_values[r]);
        if (s > WARNING) {
            *call = 2 + (int)r;
            return s;
        }
    }
    return 0;
}

#define CHECK(status, index, which)     \
    do {                                \
        int s_ = (status);              \
        if (s_ > WARNING) {             \
            step->failed_part = (index); \
            step->failed_call = (which); \
            return s_;                  \
        }                               \
    } while (0)

/* Gauss-Seidel (jacobi == 0): each part fed, stepped and read in turn. Jacobi: all fed, all
 * stepped, all read. 0, or the failed call's status (> fmi2Warning) with failed_* set. */
__attribute__((visibility("default")))
int orchestrator_step(Step *step)
{
    const Part *parts = step->parts;
    size_t n = step->n;
    double t = step->t, h = step->h;
    int call = 0;
    if (!step->jacobi) {
        for (size_t i = 0; i < n; i++) {
            CHECK(feed(&parts[i]), i, 0);
            CHECK(parts[i].do_step(parts[i].component, t, h, 1), i, 1);
            int s = read_outputs(&parts[i], &call);
            CHECK(s, i, call);
        }
        return 0;
    }
    for (size_t i = 0; i < n; i++)
        CHECK(feed(&parts[i]), i, 0);
    for (size_t i = 0; i < n; i++)
        CHECK(parts[i].do_step(parts[i].component, t, h, 1), i, 1);
    for (size_t i = 0; i < n; i++) {
        int s = read_outputs(&parts[i], &call);
        CHECK(s, i, call);
    }
    return 0;
}
