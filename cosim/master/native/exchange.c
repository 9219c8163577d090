/*
 * exchange.c -- the stepping loop of cosim.master, in C: one call runs many steps.
 *
 * A plan is the list of FMI calls of one communication step, in order (built by
 * cosim/master/stepping.py from the algorithm: Jacobi = every set, every doStep, every
 * get; Gauss-Seidel = set, doStep, get per FMU in the order):
 *   EXCHANGE_SET   gather the inputs from the output array (optionally
 *                  factor * y + offset, Real only), then fmi2SetReal/Integer/Boolean;
 *   EXCHANGE_STEP  fmi2DoStep(t0 + n*h, h, fmi2True);
 *   EXCHANGE_GET   fmi2GetReal/Integer/Boolean straight into the output array.
 * exchange_run repeats the plan for steps n_from .. n_to-1 and stops at the first
 * call answering worse than fmi2Warning, or after the first step that leaves a
 * non-finite value among the `ncheck` doubles at `check`.  After every completed
 * step it copies the `ntap` doubles check[tap_index[i]] into row n - n_from of
 * `tap_out` (the every-step observers' block: metrics see each step, whatever is
 * recorded).  Its results are those of
 * cosim.master.stepping.run_python bit for bit (same operations in the same order; built
 * with -ffp-contract=off, so factor * y + offset is rounded twice, as numpy does).
 *
 * cc -shared -fPIC -O2 -ffp-contract=off exchange.c -o exchange.so
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>

typedef int (*do_step_fn)(void *, double, double, int);
typedef int (*values_fn)(void *, const uint32_t *, size_t, void *);

enum { EXCHANGE_SET = 0, EXCHANGE_STEP = 1, EXCHANGE_GET = 2 };
enum { EXCHANGE_DONE = 0, EXCHANGE_FAILED = 1, EXCHANGE_NONFINITE = 2 };

typedef struct {
    int32_t kind;           /* EXCHANGE_* */
    int32_t real;           /* values are doubles (1) or fmi2Integer/fmi2Boolean int32 (0) */
    void *fn;               /* the FMI function */
    void *component;
    const uint32_t *vr;
    size_t n;
    void *values;           /* SET: the values passed; GET: where they go */
    const void *source;     /* SET: gather from this output array, or NULL (values is a view) */
    const intptr_t *index;  /* SET: values[i] = source[index[i]] */
    const double *factor;   /* SET, Real: values[i] = values[i] * factor[i] + offset[i], or NULL */
    const double *offset;
} exchange_op;

static void gather(const exchange_op *op)
{
    if (op->real) {
        double *v = op->values;
        const double *y = op->source;
        for (size_t i = 0; i < op->n; i++) v[i] = y[op->index[i]];
        if (op->factor)
            for (size_t i = 0; i < op->n; i++) {
                double scaled = v[i] * op->factor[i];
                v[i] = scaled + op->offset[i];
            }
    } else {
        int32_t *v = op->values;
        const int32_t *y = op->source;
        for (size_t i = 0; i < op->n; i++) v[i] = y[op->index[i]];
    }
}

/* Returns EXCHANGE_*; *done = steps completed (a step that failed or left a non-finite
 * value is not); on EXCHANGE_FAILED *failed = the op and *status its answer. */
__attribute__((visibility("default"))) int exchange_run(const exchange_op *ops, size_t nops, double t0,
                                                        double h, int64_t n_from, int64_t n_to,
                                                        const double *check, size_t ncheck,
                                                        const intptr_t *tap_index, size_t ntap,
                                                        double *tap_out, int64_t *done,
                                                        int64_t *failed, int32_t *status)
{
    for (int64_t n = n_from; n < n_to; n++) {
        double t = t0 + (double)n * h;
        *done = n - n_from;
        for (size_t k = 0; k < nops; k++) {
            const exchange_op *op = &ops[k];
            int st;
            if (op->kind == EXCHANGE_STEP) {
                st = ((do_step_fn)op->fn)(op->component, t, h, 1);
            } else {
                if (op->kind == EXCHANGE_SET && op->source) gather(op);
                st = ((values_fn)op->fn)(op->component, op->vr, op->n, op->values);
            }
            if (st > 1) { /* worse than fmi2Warning */
                *failed = (int64_t)k;
                *status = st;
                return EXCHANGE_FAILED;
            }
        }
        for (size_t i = 0; i < ncheck; i++)
            if (!isfinite(check[i])) return EXCHANGE_NONFINITE; /* step n not counted */
        double *row = tap_out + (size_t)(n - n_from) * ntap;
        for (size_t i = 0; i < ntap; i++) row[i] = check[tap_index[i]];
    }
    *done = n_to - n_from;
    return EXCHANGE_DONE;
}
