/*
 * fmi2_api.c -- the exported FMI 2.0 co-simulation functions.
 *
 * Every instance (the fmi2Component a host sees is a shim_instance) follows the FMI 2.0
 * co-simulation state machine of cosim.master.fmi_rules (fmi_rules.h): a call the rules
 * forbid in the current state, or with bad arguments, is answered with fmi2Error (the
 * instance enters the error state) and a message through the instance's logger naming
 * the function, the instance and the values; it never reaches the slave. A Python
 * exception in the slave answers fmi2Fatal; from then on every call but
 * fmi2FreeInstance is refused with fmi2Fatal, and fmi2FreeInstance releases the slave
 * (its objects are intact: nothing else of it is called).
 *
 * The layer keeps the FMU's time t: set by fmi2SetupExperiment (0 if the host skips
 * it), t + h after a successful fmi2DoStep(t, h), saved with every FMUstate (and in its
 * serialized bytes) and restored by fmi2SetFMUstate, cleared by fmi2Reset.
 * fmi2DoStep(t, h) needs t == the FMU's time (within FMI_TIME_TOLERANCE relative) and
 * a positive finite h. fmi2GetRealStatus(fmi2LastSuccessfulTime) answers that time.
 */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "shim.h"

#define SHIM_MAGIC 0x50554d41u /* "PUMA" */
#define NOT_FATAL (S_BIT(S_INSTANTIATED) | S_BIT(S_INITIALIZATION) | S_BIT(S_INITIALIZED) | \
                   S_BIT(S_TERMINATED) | S_BIT(S_ERROR))

/* Serialized FMUstate: this header, then the slave's bytes. */
#define STATE_HEADER_SIZE 32
static const char state_magic[8] = {'P', 'C', 'S', 'H', 'I', 'M', '0', '1'};

/* ---------------------------------------------------------------- messages */
static void escape(char *buf, size_t len, const char *msg)
{
    size_t j = 0;
    for (const char *p = msg; *p && j + 2 < len; p++) { /* the host sees a printf format */
        if (*p == '%') buf[j++] = '%';
        buf[j++] = *p;
    }
    buf[j] = '\0';
}

static void report(const fmi2CallbackFunctions *functions, fmi2String instanceName, fmi2Status status,
                   const char *category, const char *msg)
{
    char buf[8192];
    escape(buf, sizeof buf, msg);
    if (functions && functions->logger)
        functions->logger(functions->componentEnvironment, instanceName ? instanceName : "", status, category,
                          buf);
    else
        fprintf(stderr, "%s: %s\n", instanceName ? instanceName : SHIM_MODEL_ID, msg);
}

void shim_emit(shim_instance *s, fmi2Status status, const char *category, const char *msg)
{
    char buf[8192];
    escape(buf, sizeof buf, msg);
    if (s && s->logger)
        s->logger(s->env, s->name, status, category, buf);
    else
        fprintf(stderr, "%s: %s\n", s && s->name ? s->name : SHIM_MODEL_ID, msg);
}

static void shim_vlog(shim_instance *s, fmi2Status status, const char *fmt, va_list ap)
{
    char msg[4096];
    const char *category = status == fmi2Fatal ? "logStatusFatal"
                           : status == fmi2Error ? "logStatusError"
                           : status == fmi2Warning ? "logStatusWarning" : "logAll";
    vsnprintf(msg, sizeof msg, fmt, ap);
    shim_emit(s, status, category, msg);
}

void shim_log(shim_instance *s, fmi2Status status, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    shim_vlog(s, status, fmt, ap);
    va_end(ap);
}

/* Answers a call that must not reach the slave: fmi2Error (and the error state), or
 * fmi2Fatal if the instance is already in the fatal state. */
static fmi2Status refuse(shim_instance *s, const char *func, const char *fmt, ...)
{
    char reason[3072];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(reason, sizeof reason, fmt, ap);
    va_end(ap);
    if (s->mode == S_FATAL) {
        shim_log(s, fmi2Fatal, "%s refused for instance '%s' (" SHIM_MODEL_ID "): %s", func, s->name, reason);
        return fmi2Fatal;
    }
    s->mode = S_ERROR;
    shim_log(s, fmi2Error, "%s refused with fmi2Error for instance '%s' (" SHIM_MODEL_ID "): %s; the instance "
             "is now in the error state (possible: fmi2SetFMUstate, fmi2Reset, fmi2FreeInstance)", func, s->name,
             reason);
    return fmi2Error;
}

/* The answer of a call that reached the slave: fmi2Fatal (a Python exception) sets the
 * fatal state with a message; fmi2Error the error state. */
static fmi2Status answered(shim_instance *s, const char *func, fmi2Status st, const char *why)
{
    if (st == fmi2Fatal) {
        s->mode = S_FATAL;
        shim_log(s, fmi2Fatal, "%s (raised by the Python slave in %s: fmi2Fatal for instance '%s' ("
                 SHIM_MODEL_ID "), only fmi2FreeInstance may be called now)", why, func, s->name);
    } else if (st == fmi2Error && s->mode != S_FATAL) {
        s->mode = S_ERROR;
    }
    return st;
}

/* The instance behind `c`, or NULL (message on stderr: there is no logger to use). */
static shim_instance *instance_of(fmi2Component c, const char *func)
{
    shim_instance *s = (shim_instance *)c;
    if (!s || s->magic != SHIM_MAGIC) {
        fprintf(stderr, SHIM_MODEL_ID ": %s called with %s component %p: refused with fmi2Error\n", func,
                s ? "an unknown or freed" : "a NULL", c);
        return NULL;
    }
    return s;
}

/* 0 if `func` may be called in the current state (fmi_rules.h), else the refusal. */
static int check_state(shim_instance *s, const char *func, unsigned allowed, fmi2Status *out)
{
    if (allowed & S_BIT(s->mode)) return 0;
    if (s->mode == S_FATAL)
        *out = refuse(s, func, "the instance is in the fatal state (an earlier call failed with fmi2Fatal); "
                      "only fmi2FreeInstance may be called");
    else
        *out = refuse(s, func, "not allowed in the %s state", fmi_state_names[s->mode]);
    return 1;
}

#define INSTANCE(func)                             \
    shim_instance *s = instance_of(c, #func);      \
    if (!s) return fmi2Error;                      \
    char why[2048] = "";                           \
    fmi2Status refused_;                           \
    (void)why;                                     \
    if (check_state(s, #func, ALLOWED_##func, &refused_)) return refused_

/* ---------------------------------------------------------------- states */
static saved_state *find_state(shim_instance *s, fmi2FMUstate st)
{
    for (size_t k = 0; st && k < s->nstates; k++)
        if (s->states[k].state == st) return &s->states[k];
    return NULL;
}

static int remember_state(shim_instance *s, fmi2FMUstate st, double time, int time_known, int mode)
{
    saved_state *old = find_state(s, st);
    if (!old) {
        if (s->nstates == s->capacity) {
            size_t cap = s->capacity ? 2 * s->capacity : 8;
            saved_state *grown = realloc(s->states, cap * sizeof *grown);
            if (!grown) return -1;
            s->states = grown;
            s->capacity = cap;
        }
        old = &s->states[s->nstates++];
    }
    old->state = st;
    old->time = time;
    old->time_known = time_known;
    old->mode = mode;
    return 0;
}

static void forget_state(shim_instance *s, saved_state *rec)
{
    s->ops->free_state(s, rec->state);
    *rec = s->states[--s->nstates];
}

/* The state a host hands back as `*target` (to overwrite), if it is one of ours. */
static void replace_state(shim_instance *s, fmi2FMUstate *target, fmi2FMUstate fresh, double time,
                          int known, int mode)
{
    saved_state *old = find_state(s, *target);
    if (old) forget_state(s, old);
    remember_state(s, fresh, time, known, mode);
    *target = fresh;
}

/* Mirrors the debug-logging switch (for the slave's messages). */
static void remember_logging(shim_instance *s, int on, size_t n, const fmi2String cat[])
{
    for (size_t k = 0; k < s->ncategories; k++) free(s->categories[k]);
    free(s->categories);
    s->categories = NULL;
    s->ncategories = 0;
    s->log_on = on != 0;
    if (n == 0) return;
    s->categories = calloc(n, sizeof *s->categories);
    for (size_t k = 0; s->categories && k < n; k++)
        if (cat[k] && (s->categories[s->ncategories] = strdup(cat[k]))) s->ncategories++;
}

/* The folder of a resource location (a file URI: "file://" [host] path, %XX decoded). */
static char *resource_folder(const char *location)
{
    const char *p = location;
    if (strncmp(p, "file://", 7) == 0) {
        p += 7;
        if (strncmp(p, "localhost/", 10) == 0) p += 9;
    } else if (strncmp(p, "file:", 5) == 0) {
        p += 5;
    }
    char *out = malloc(strlen(p) + 1), *q = out;
    for (; out && *p; p++) {
        unsigned v;
        if (p[0] == '%' && p[1] && p[2] && sscanf(p + 1, "%2x", &v) == 1) {
            *q++ = (char)v;
            p += 2;
        } else {
            *q++ = *p;
        }
    }
    if (q) *q = '\0';
    size_t n = out ? strlen(out) : 0;
    while (n > 1 && out[n - 1] == '/') out[--n] = '\0';
    return out;
}

/* ---------------------------------------------------------------- lifecycle */
FMI2_Export const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

FMI2_Export const char *fmi2GetVersion(void) { return fmi2Version; }

FMI2_Export fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                          fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn)
{
    char err[4096] = "";
    if (!functions || !functions->logger || !instanceName || !fmuResourceLocation) {
        report(functions, instanceName, fmi2Error, "logStatusError",
               "fmi2Instantiate refused: instanceName, fmuResourceLocation and the logger callback must not "
               "be NULL");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        report(functions, instanceName, fmi2Error, "logStatusError",
               "fmi2Instantiate refused: " SHIM_MODEL_ID " is a co-simulation FMU (fmuType fmi2CoSimulation)");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, SHIM_GUID) != 0) {
        snprintf(err, sizeof err, "fmi2Instantiate refused: GUID '%.200s' does not match the model description's "
                 "'%s' of " SHIM_MODEL_ID, fmuGUID ? fmuGUID : "(null)", SHIM_GUID);
        report(functions, instanceName, fmi2Error, "logStatusError", err);
        return NULL;
    }
    int place = python_start(shim_binaries(), err, sizeof err);
    if (place == RUN_FAILED) {
        report(functions, instanceName, fmi2Error, "logStatusError", err);
        return NULL;
    }
    shim_instance *s = calloc(1, sizeof *s);
    if (s) {
        s->name = strdup(instanceName);
        s->resources = resource_folder(fmuResourceLocation);
    }
    if (!s || !s->name || !s->resources) {
        if (s) {
            free(s->name);
            free(s->resources);
        }
        free(s);
        report(functions, instanceName, fmi2Error, "logStatusError", "fmi2Instantiate: out of memory");
        return NULL;
    }
    s->magic = SHIM_MAGIC;
    s->ops = place == RUN_IN_CHILD ? &child_slave : &local_slave;
    s->visible = visible != 0;
    s->logger = functions->logger;
    s->env = functions->componentEnvironment;
    s->mode = S_INSTANTIATED;
    remember_logging(s, loggingOn, 0, NULL);
    if (s->ops->create(s, err, sizeof err) != 0) {
        char msg[4600];
        snprintf(msg, sizeof msg, "fmi2Instantiate: the Python slave of " SHIM_MODEL_ID " could not be made "
                 "from '%s': %s", s->resources, err);
        report(functions, instanceName, fmi2Error, "logStatusError", msg);
        s->magic = 0;
        remember_logging(s, 0, 0, NULL);
        free(s->name);
        free(s->resources);
        free(s);
        return NULL;
    }
    return s;
}

FMI2_Export void fmi2FreeInstance(fmi2Component c)
{
    shim_instance *s = (shim_instance *)c;
    if (!s) return; /* FMI 2.0: a NULL component is ignored */
    if (s->magic != SHIM_MAGIC) {
        fprintf(stderr, SHIM_MODEL_ID ": fmi2FreeInstance called with an unknown or freed component %p: "
                "ignored\n", c);
        return;
    }
    while (s->nstates) forget_state(s, &s->states[s->nstates - 1]);
    s->ops->release(s);
    s->magic = 0;
    remember_logging(s, 0, 0, NULL);
    free(s->states);
    free(s->name);
    free(s->resources);
    free(s);
}

FMI2_Export fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[])
{
    INSTANCE(fmi2SetDebugLogging);
    if (n > 0 && !cat) return refuse(s, "fmi2SetDebugLogging", "nCategories = %zu with categories = NULL", n);
    remember_logging(s, on, n, cat);
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0,
                                           fmi2Boolean stopDef, fmi2Real t1)
{
    INSTANCE(fmi2SetupExperiment);
    if (!isfinite(t0)) return refuse(s, "fmi2SetupExperiment", "startTime = %.17g is not finite", t0);
    if (stopDef && !(t1 >= t0))
        return refuse(s, "fmi2SetupExperiment", "stopTime = %.17g is before startTime = %.17g", t1, t0);
    fmi2Status st = answered(s, "fmi2SetupExperiment",
                             s->ops->setup(s, t0, stopDef, t1, tolDef, tol, why, sizeof why), why);
    if (st <= fmi2Warning) {
        s->time = t0;
        s->time_known = 1;
    }
    return st;
}

FMI2_Export fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    INSTANCE(fmi2EnterInitializationMode);
    fmi2Status st = answered(s, "fmi2EnterInitializationMode",
                             s->ops->lifecycle(s, M_ENTER, why, sizeof why), why);
    if (st <= fmi2Warning) {
        s->mode = S_INITIALIZATION;
        if (!s->time_known) { /* fmi2SetupExperiment skipped: start at 0 */
            s->time = 0.0;
            s->time_known = 1;
        }
    }
    return st;
}

FMI2_Export fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    INSTANCE(fmi2ExitInitializationMode);
    fmi2Status st = answered(s, "fmi2ExitInitializationMode", s->ops->lifecycle(s, M_EXIT, why, sizeof why), why);
    if (st <= fmi2Warning) s->mode = S_INITIALIZED;
    return st;
}

FMI2_Export fmi2Status fmi2Terminate(fmi2Component c)
{
    shim_instance *s = instance_of(c, "fmi2Terminate");
    if (!s) return fmi2Error;
    if (s->mode == S_TERMINATED) return refuse(s, "fmi2Terminate", "the instance is already terminated");
    char why[2048] = "";
    fmi2Status refused_;
    if (check_state(s, "fmi2Terminate", ALLOWED_fmi2Terminate, &refused_)) return refused_;
    fmi2Status st = answered(s, "fmi2Terminate", s->ops->lifecycle(s, M_TERMINATE, why, sizeof why), why);
    if (st <= fmi2Warning) s->mode = S_TERMINATED;
    return st;
}

FMI2_Export fmi2Status fmi2Reset(fmi2Component c)
{
    INSTANCE(fmi2Reset);
    if (s->ops->create(s, why, sizeof why) != 0) /* a new slave object, as pythonfmu makes */
        return answered(s, "fmi2Reset", fmi2Fatal, why);
    while (s->nstates) forget_state(s, &s->states[s->nstates - 1]);
    s->mode = S_INSTANTIATED;
    s->time = 0.0;
    s->time_known = 0;
    s->dirty = 0;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    shim_instance *s = instance_of(c, "fmi2DoStep");
    if (!s) return fmi2Error;
    const char *f = "fmi2DoStep";
    char why[2048] = "";
    fmi2Status refused_;
    (void)noSetPrior;
    switch (s->mode) {
    case S_INITIALIZED: break;
    case S_INSTANTIATED:
    case S_INITIALIZATION:
        return refuse(s, f, "fmi2DoStep(t = %.17g, h = %.17g) called before the initialization mode was left "
                      "(state: %s)", t, h, fmi_state_names[s->mode]);
    case S_TERMINATED:
        return refuse(s, f, "fmi2DoStep(t = %.17g, h = %.17g) called after fmi2Terminate", t, h);
    default:
        if (check_state(s, f, ALLOWED_fmi2DoStep, &refused_)) return refused_;
    }
    if (!(isfinite(h) && h > 0.0))
        return refuse(s, f, "step size h = %.17g must be positive and finite (t = %.17g)", h, t);
    if (!isfinite(t) || (s->time_known && fabs(t - s->time) > FMI_TIME_TOLERANCE * fmax(1.0, fabs(s->time))))
        return refuse(s, f, "communication point t = %.17g differs from the FMU's own time %.17g (h = %.17g)",
                      t, s->time, h);
    fmi2Status st = s->ops->do_step(s, t, h, why, sizeof why);
    if (st == fmi2Fatal) {
        char call[128];
        snprintf(call, sizeof call, "fmi2DoStep(t = %.17g, h = %.17g)", t, h);
        return answered(s, call, st, why);
    }
    if (st <= fmi2Warning) {
        s->time = t + h;
        s->time_known = 1;
    }
    return st; /* fmi2Discard: the slave kept its state and time */
}

/* ---------------------------------------------------------------- values */
#define GET_FN(name, type, method)                                                                        \
    FMI2_Export fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t n, type v[])       \
    {                                                                                                     \
        INSTANCE(name);                                                                                   \
        if (n == 0) return fmi2OK;                                                                        \
        if (!vr || !v) return refuse(s, #name, "nvr = %zu with a NULL vr or value array", n);             \
        return answered(s, #name, s->ops->get(s, method, vr, n, v, why, sizeof why), why);                \
    }
#define SET_FN(name, type, method)                                                                        \
    FMI2_Export fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t n, const type v[]) \
    {                                                                                                     \
        INSTANCE(name);                                                                                   \
        if (n == 0) return fmi2OK;                                                                        \
        if (!vr || !v) return refuse(s, #name, "nvr = %zu with a NULL vr or value array", n);             \
        return answered(s, #name, s->ops->set(s, method, vr, n, v, why, sizeof why), why);                \
    }
GET_FN(fmi2GetReal, fmi2Real, M_GET_REAL)
GET_FN(fmi2GetInteger, fmi2Integer, M_GET_INTEGER)
GET_FN(fmi2GetBoolean, fmi2Boolean, M_GET_BOOLEAN)
GET_FN(fmi2GetString, fmi2String, M_GET_STRING)
SET_FN(fmi2SetReal, fmi2Real, M_SET_REAL)
SET_FN(fmi2SetInteger, fmi2Integer, M_SET_INTEGER)
SET_FN(fmi2SetBoolean, fmi2Boolean, M_SET_BOOLEAN)
SET_FN(fmi2SetString, fmi2String, M_SET_STRING)
#undef GET_FN
#undef SET_FN

/* ---------------------------------------------------------------- FMU states */
#define UNKNOWN_STATE "unknown FMUstate %p (not made by fmi2GetFMUstate or fmi2DeSerializeFMUstate of this " \
                      "instance, or already freed)"

FMI2_Export fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    INSTANCE(fmi2GetFMUstate);
    if (!state) return refuse(s, "fmi2GetFMUstate", "FMUstate = NULL");
    fmi2FMUstate fresh = NULL;
    fmi2Status st = answered(s, "fmi2GetFMUstate", s->ops->get_state(s, &fresh, why, sizeof why), why);
    if (st > fmi2Warning) return st;
    replace_state(s, state, fresh, s->time, s->time_known, s->mode);
    return st;
}

FMI2_Export fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    INSTANCE(fmi2SetFMUstate);
    saved_state *rec = find_state(s, state);
    if (!rec) return refuse(s, "fmi2SetFMUstate", UNKNOWN_STATE, state);
    saved_state saved = *rec;
    fmi2Status st = answered(s, "fmi2SetFMUstate", s->ops->set_state(s, state, why, sizeof why), why);
    if (st <= fmi2Warning) {
        s->mode = saved.mode;
        s->time = saved.time;
        s->time_known = saved.time_known;
    }
    return st;
}

FMI2_Export fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    INSTANCE(fmi2FreeFMUstate);
    if (!state || !*state) return fmi2OK; /* FMI 2.0: a NULL state is ignored */
    saved_state *rec = find_state(s, *state);
    if (!rec) return refuse(s, "fmi2FreeFMUstate", UNKNOWN_STATE, *state);
    forget_state(s, rec);
    *state = NULL;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    INSTANCE(fmi2SerializedFMUstateSize);
    if (!find_state(s, state)) return refuse(s, "fmi2SerializedFMUstateSize", UNKNOWN_STATE, state);
    if (!size) return refuse(s, "fmi2SerializedFMUstateSize", "size = NULL");
    char *data = NULL;
    size_t n = 0;
    fmi2Status st = answered(s, "fmi2SerializedFMUstateSize",
                             s->ops->state_bytes(s, state, &data, &n, why, sizeof why), why);
    free(data);
    if (st <= fmi2Warning) *size = n + STATE_HEADER_SIZE;
    return st;
}

FMI2_Export fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size)
{
    INSTANCE(fmi2SerializeFMUstate);
    saved_state *rec = find_state(s, state);
    if (!rec) return refuse(s, "fmi2SerializeFMUstate", UNKNOWN_STATE, state);
    char *data = NULL;
    size_t n = 0;
    fmi2Status st = answered(s, "fmi2SerializeFMUstate",
                             s->ops->state_bytes(s, state, &data, &n, why, sizeof why), why);
    if (st > fmi2Warning) return st;
    if (!bytes || size != n + STATE_HEADER_SIZE) {
        free(data);
        return refuse(s, "fmi2SerializeFMUstate", "size = %zu, but fmi2SerializedFMUstateSize gives %zu", size,
                      n + STATE_HEADER_SIZE);
    }
    int32_t mode = rec->mode, known = rec->time_known, zero = 0;
    memcpy(bytes, state_magic, 8);
    memcpy(bytes + 8, &mode, 4);
    memcpy(bytes + 12, &known, 4);
    memcpy(bytes + 16, &rec->time, 8);
    memcpy(bytes + 24, &zero, 4);
    memcpy(bytes + 28, &zero, 4);
    memcpy(bytes + STATE_HEADER_SIZE, data, n);
    free(data);
    return st;
}

FMI2_Export fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                               fmi2FMUstate *state)
{
    INSTANCE(fmi2DeSerializeFMUstate);
    if (!bytes || !state) return refuse(s, "fmi2DeSerializeFMUstate", "serializedState or FMUstate is NULL");
    int32_t mode = S_INITIALIZED, known = 0;
    double time = 0.0;
    size_t skip = 0;
    if (size >= STATE_HEADER_SIZE && memcmp(bytes, state_magic, 8) == 0) {
        memcpy(&mode, bytes + 8, 4);
        memcpy(&known, bytes + 12, 4);
        memcpy(&time, bytes + 16, 8);
        skip = STATE_HEADER_SIZE;
        if (mode < S_INSTANTIATED || mode > S_TERMINATED || !isfinite(time))
            return refuse(s, "fmi2DeSerializeFMUstate", "corrupt state header (state %d, time %.17g)", (int)mode,
                          time);
    } /* else: bytes of another FMI layer; the time comes with the next fmi2DoStep */
    fmi2FMUstate fresh = NULL;
    fmi2Status st = answered(s, "fmi2DeSerializeFMUstate",
                             s->ops->state_from_bytes(s, bytes + skip, size - skip, &fresh, why, sizeof why), why);
    if (st > fmi2Warning) return st;
    replace_state(s, state, fresh, time, known, mode);
    return st;
}

/* ---------------------------------------------------------------- not supported */
/* The capability flags say false (and no step is ever pending): refused with fmi2Error. */
#define UNSUPPORTED(name, params)                                                              \
    FMI2_Export fmi2Status name params                                                         \
    {                                                                                          \
        shim_instance *s = instance_of(c, #name);                                              \
        if (!s) return fmi2Error;                                                              \
        fmi2Status refused_;                                                                   \
        if (check_state(s, #name, ALLOWED_##name, &refused_)) return refused_;                 \
        return refuse(s, #name, "not supported by this FMU");                                  \
    }
UNSUPPORTED(fmi2GetDirectionalDerivative,
            (fmi2Component c, const fmi2ValueReference vu[], size_t nu, const fmi2ValueReference vk[], size_t nk,
             const fmi2Real dvk[], fmi2Real dvu[]))
UNSUPPORTED(fmi2SetRealInputDerivatives,
            (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[],
             const fmi2Real v[]))
UNSUPPORTED(fmi2GetRealOutputDerivatives,
            (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[], fmi2Real v[]))
UNSUPPORTED(fmi2CancelStep, (fmi2Component c))
#undef UNSUPPORTED

/* A status this FMU cannot give: fmi2Discard, the state unchanged ("fmi2Discard is
 * returned also if the slave is not able to return the required status information",
 * FMI 2.0.5 section 2.1.3). Nothing is ever pending: only the two statuses below exist. */
static fmi2Status no_status(shim_instance *s, const char *func, int kind)
{
    shim_log(s, fmi2Discard, "%s: status kind %d is not available from this FMU (it answers "
             "fmi2GetRealStatus(fmi2LastSuccessfulTime) and fmi2GetBooleanStatus(fmi2Terminated))",
             func, kind);
    return fmi2Discard;
}

#define NO_STATUS(name, type)                                                                  \
    FMI2_Export fmi2Status name(fmi2Component c, const fmi2StatusKind k, type *v)             \
    {                                                                                          \
        INSTANCE(name);                                                                        \
        (void)v;                                                                               \
        return no_status(s, #name, (int)k);                                                    \
    }
NO_STATUS(fmi2GetStatus, fmi2Status)
NO_STATUS(fmi2GetIntegerStatus, fmi2Integer)
NO_STATUS(fmi2GetStringStatus, fmi2String)
#undef NO_STATUS

/* fmi2Terminated: never (the FMU does not end a simulation by itself). */
FMI2_Export fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v)
{
    INSTANCE(fmi2GetBooleanStatus);
    if (k == fmi2Terminated && v) {
        *v = fmi2False;
        return fmi2OK;
    }
    return no_status(s, "fmi2GetBooleanStatus", (int)k);
}

/* fmi2LastSuccessfulTime: the FMU's own time. */
FMI2_Export fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v)
{
    INSTANCE(fmi2GetRealStatus);
    if (k == fmi2LastSuccessfulTime && v) {
        *v = s->time;
        return fmi2OK;
    }
    return no_status(s, "fmi2GetRealStatus", (int)k);
}
