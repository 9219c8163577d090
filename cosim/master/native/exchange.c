/*
 * exchange.c -- the stepping loop of cosim.master, in C: one call runs many steps.
 *
 * A plan is the list of FMI calls of one communication step, in order (built by
 * cosim/master/stepping.py from the algorithm: Jacobi = every set, every doStep, every
 * get; Gauss-Seidel = set, doStep, get per FMU in the order):
 *   EXCHANGE_SET   gather the inputs from an output array (optionally
 *                  factor * y + offset, doubles only, or converted to the input's type),
 *                  then fmi2SetReal/Integer/Boolean;
 *   EXCHANGE_STEP  fmi2DoStep(t0 + n*h, h, fmi2True);
 *   EXCHANGE_GET   fmi2GetReal/Integer/Boolean straight into the output array;
 *   EXCHANGE_SET3, EXCHANGE_STEP3, EXCHANGE_GET3: the same in FMI 3.0, fmi3Set<Type>,
 *                  fmi3DoStep(t0 + n*h, h, fmi3True, ...) with its four outputs into the
 *                  op's step3_outputs, fmi3Get<Type>.
 * FMI 3.0's calls pass nValues (the values, array elements counted) after the values;
 * fmi3Boolean is a one-byte bool. FMI 2.0's ops take the path they took before FMI 3.0
 * was added (one comparison more for a set or get).  exchange_run repeats the plan for steps
 * n_from .. n_to-1 and stops at the first call answering worse than fmi2Warning, at an
 * fmi3DoStep that set eventHandlingNeeded, terminateSimulation or earlyReturn (the
 * caller reads which from its outputs), or after the first step that leaves a
 * non-finite value among the `ncheck` doubles at `check` or the `ncheck32` floats at
 * `check32`.  After every completed step it copies the `ntap` doubles
 * check[tap_index[i]] into row n - n_from of `tap_out` (the every-step observers'
 * block: metrics see each step, whatever is recorded).  Its results are those of
 * cosim.master.stepping.run_python bit for bit (same operations in the same order; built
 * with -ffp-contract=off, so factor * y + offset is rounded twice, as numpy does; a
 * conversion between two types is exact, as the master connects only types that hold
 * each other's values, and equals numpy's cast).
 *
 * cc -shared -fPIC -O2 -ffp-contract=off exchange.c -o exchange.so
 */
#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

typedef struct {                 /* fmi3DoStep's outputs (cosim.master.fmi3.StepOutputs) */
    bool event_handling_needed;
    bool terminate_simulation;
    bool early_return;
    double last_successful_time;
} step3_outputs;

typedef int (*do_step_fn)(void *, double, double, int);
typedef int (*do_step3_fn)(void *, double, double, bool, bool *, bool *, bool *, double *);
typedef int (*values_fn)(void *, const uint32_t *, size_t, void *);
typedef int (*values3_fn)(void *, const uint32_t *, size_t, void *, size_t);

enum { EXCHANGE_SET = 0, EXCHANGE_STEP = 1, EXCHANGE_GET = 2,          /* FMI 2.0 */
       EXCHANGE_SET3 = 3, EXCHANGE_STEP3 = 4, EXCHANGE_GET3 = 5 };     /* FMI 3.0 */
enum { GATHER_DOUBLES = 0, GATHER_INT32 = 1, GATHER_CONVERTING = 2 };
enum { EXCHANGE_DONE = 0, EXCHANGE_FAILED = 1, EXCHANGE_NONFINITE = 2 };
/* storage types, as cosim.master.kinds.STORAGE_CODES */
enum { F64, F32, I8, U8, I16, U16, I32, U32, I64, U64, BOOL };

typedef struct {
    int32_t kind;           /* EXCHANGE_*: the call and its FMI version's signature */
    int32_t gather;         /* SET with source: GATHER_* (the same type, or converting) */
    void *fn;               /* the FMI function */
    void *component;
    const uint32_t *vr;
    size_t nvr;             /* value references */
    size_t n;               /* values (array elements counted) */
    void *values;           /* SET: the values passed; GET: where they go */
    int32_t type;           /* storage type of values */
    int32_t source_type;    /* SET with source: storage type of the output array */
    const void *source;     /* SET: gather from this output array, or NULL (values is a view) */
    const intptr_t *index;  /* SET: values[i] = source[index[i]] */
    const double *factor;   /* SET, doubles: values[i] = values[i] * factor[i] + offset[i], or NULL */
    const double *offset;
    step3_outputs *outputs; /* STEP, FMI 3.0: where fmi3DoStep writes its outputs */
} exchange_op;

static int is_float(int32_t type) { return type == F64 || type == F32; }

static double load_double(const void *p, int32_t type, intptr_t i)
{
    return type == F64 ? ((const double *)p)[i] : (double)((const float *)p)[i];
}

static int64_t load_integer(const void *p, int32_t type, intptr_t i)
{
    switch (type) {
    case I8: return ((const int8_t *)p)[i];
    case U8: return ((const uint8_t *)p)[i];
    case I16: return ((const int16_t *)p)[i];
    case U16: return ((const uint16_t *)p)[i];
    case I32: return ((const int32_t *)p)[i];
    case U32: return ((const uint32_t *)p)[i];
    case BOOL: return ((const bool *)p)[i];
    default: return ((const int64_t *)p)[i];   /* I64, U64 (only to U64: bits kept) */
    }
}

static void store(void *p, int32_t type, size_t i, const void *source, int32_t source_type,
                  intptr_t j)
{
    if (is_float(type)) {
        double x = load_double(source, source_type, j);
        if (type == F64) ((double *)p)[i] = x; else ((float *)p)[i] = (float)x;
        return;
    }
    int64_t x = load_integer(source, source_type, j);
    switch (type) {
    case I8: ((int8_t *)p)[i] = (int8_t)x; break;
    case U8: ((uint8_t *)p)[i] = (uint8_t)x; break;
    case I16: ((int16_t *)p)[i] = (int16_t)x; break;
    case U16: ((uint16_t *)p)[i] = (uint16_t)x; break;
    case I32: ((int32_t *)p)[i] = (int32_t)x; break;
    case U32: ((uint32_t *)p)[i] = (uint32_t)x; break;
    case BOOL: ((bool *)p)[i] = x != 0; break;
    default: ((int64_t *)p)[i] = x; break;
    }
}

static void gather(const exchange_op *op)
{
    if (op->gather == GATHER_DOUBLES) {
        double *v = op->values;
        const double *y = op->source;
        for (size_t i = 0; i < op->n; i++) v[i] = y[op->index[i]];
        if (op->factor)
            for (size_t i = 0; i < op->n; i++) {
                double scaled = v[i] * op->factor[i];
                v[i] = scaled + op->offset[i];
            }
    } else if (op->gather == GATHER_INT32) {
        int32_t *v = op->values;
        const int32_t *y = op->source;
        for (size_t i = 0; i < op->n; i++) v[i] = y[op->index[i]];
    } else {
        for (size_t i = 0; i < op->n; i++)
            store(op->values, op->type, i, op->source, op->source_type, op->index[i]);
    }
}

/* One FMI 3.0 call of the step from t; its status, *stops set if an fmi3DoStep raised
 * one of its flags. */
static int fmi3_call(const exchange_op *op, double t, double h, int *stops)
{
    if (op->kind == EXCHANGE_STEP3) {
        step3_outputs *o = op->outputs;
        int st = ((do_step3_fn)op->fn)(op->component, t, h, true, &o->event_handling_needed,
                                       &o->terminate_simulation, &o->early_return,
                                       &o->last_successful_time);
        *stops = st <= 1 && (o->event_handling_needed || o->terminate_simulation
                             || o->early_return);
        return st;
    }
    if (op->kind == EXCHANGE_SET3 && op->source) gather(op);
    return ((values3_fn)op->fn)(op->component, op->vr, op->nvr, op->values, op->n);
}

/* Returns EXCHANGE_*; *done = steps completed (a step that failed or left a non-finite
 * value is not); on EXCHANGE_FAILED *failed = the op and *status its answer. */
__attribute__((visibility("default"))) int exchange_run(const exchange_op *ops, size_t nops, double t0,
                                                        double h, int64_t n_from, int64_t n_to,
                                                        const double *check, size_t ncheck,
                                                        const float *check32, size_t ncheck32,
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
            } else if (op->kind <= EXCHANGE_GET) {
                if (op->kind == EXCHANGE_SET && op->source) gather(op);
                st = ((values_fn)op->fn)(op->component, op->vr, op->n, op->values);
            } else {
                int stops = 0;
                st = fmi3_call(op, t, h, &stops);
                if (stops) {         /* an fmi3DoStep's flag; the caller reads which */
                    *failed = (int64_t)k;
                    *status = st;
                    return EXCHANGE_FAILED;
                }
            }
            if (st > 1) { /* worse than fmi2Warning */
                *failed = (int64_t)k;
                *status = st;
                return EXCHANGE_FAILED;
            }
        }
        for (size_t i = 0; i < ncheck; i++)
            if (!isfinite(check[i])) return EXCHANGE_NONFINITE; /* step n not counted */
        for (size_t i = 0; i < ncheck32; i++)
            if (!isfinite(check32[i])) return EXCHANGE_NONFINITE;
        double *row = tap_out + (size_t)(n - n_from) * ntap;
        for (size_t i = 0; i < ntap; i++) row[i] = check[tap_index[i]];
    }
    *done = n_to - n_from;
    return EXCHANGE_DONE;
}
