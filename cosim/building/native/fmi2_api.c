/*
 * fmi2_api.c -- the exported FMI 2.0 co-simulation functions.
 *
 * The fmi2Component a host sees is an instance's handle (registry.c): a stale or foreign
 * one is refused with fmi2Error (fmi2FreeInstance ignores it), with a message on
 * stderr, and nothing is read through it. Every instance follows the FMI 2.0
 * co-simulation state machine of cosim.master.fmi_rules (fmi_rules.h); refusals and
 * the fatal state: messages.c. After fmi2Fatal, fmi2FreeInstance releases the slave
 * (its objects are intact: nothing else of it is called).
 * The operations themselves (arguments, the slave, the state and the FMU's time) are
 * calls.c's and states.c's, shared with FMI 3.0. fmi2GetRealStatus(
 * fmi2LastSuccessfulTime) answers the FMU's time.
 */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "shim.h"


/* The FMI 2.0 logger sees a printf format: '%' is escaped. */
static void escape(char *buf, size_t len, const char *msg)
{
    size_t j = 0;
    for (const char *p = msg; *p && j + 2 < len; p++) {
        if (*p == '%') buf[j++] = '%';
        buf[j++] = *p;
    }
    buf[j] = '\0';
}

/* A message before there is an instance: through the host's logger if it gave one. */
static void report(const fmi2CallbackFunctions *functions, fmi2String instanceName, const char *msg)
{
    char buf[8192];
    escape(buf, sizeof buf, msg);
    if (functions && functions->logger)
        functions->logger(functions->componentEnvironment, instanceName ? instanceName : "", fmi2Error,
                          "logStatusError", buf);
    else
        fprintf(stderr, "%s: %s\n", instanceName ? instanceName : SHIM_MODEL_ID, msg);
}

static void fmi2_emit(shim_instance *s, fmi2Status status, const char *category, const char *msg)
{
    char buf[8192];
    escape(buf, sizeof buf, msg);
    s->logger(s->env, s->name, status, category, buf);
}

#define INSTANCE(func)                             \
    shim_instance *s = instance_of(c, #func);      \
    if (!s) return fmi2Error;                      \
    fmi2Status refused_;                           \
    if (check_state(s, #func, ALLOWED_##func, &refused_)) return refused_

/* ---------------------------------------------------------------- lifecycle */
FMI2_Export const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

FMI2_Export const char *fmi2GetVersion(void) { return fmi2Version; }

FMI2_Export fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                          fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn)
{
    char err[4600] = "";
    if (!functions || !functions->logger || !instanceName || !fmuResourceLocation) {
        report(functions, instanceName, "fmi2Instantiate refused: instanceName, fmuResourceLocation and the "
               "logger callback must not be NULL");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        report(functions, instanceName,
               "fmi2Instantiate refused: " SHIM_MODEL_ID " is a co-simulation FMU (fmuType fmi2CoSimulation)");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, SHIM_GUID) != 0) {
        snprintf(err, sizeof err, "fmi2Instantiate refused: GUID '%.200s' does not match the model description's "
                 "'%s' of " SHIM_MODEL_ID, fmuGUID ? fmuGUID : "(null)", SHIM_GUID);
        report(functions, instanceName, err);
        return NULL;
    }
    char *folder = resource_folder(fmuResourceLocation);
    shim_instance *s = folder ? call_new(instanceName, folder, visible, loggingOn, err, sizeof err) : NULL;
    if (!folder) snprintf(err, sizeof err, "out of memory");
    free(folder);
    if (s) {
        s->logger = functions->logger;
        s->env = functions->componentEnvironment;
        s->emit = fmi2_emit;
    }
    if (!s || call_create(s, "fmi2Instantiate", err, sizeof err) != 0) {
        report(functions, instanceName, err);
        return NULL;
    }
    return s->handle;
}

FMI2_Export void fmi2FreeInstance(fmi2Component c)
{
    if (!c) return; /* FMI 2.0: a NULL component is ignored */
    shim_instance *s = registry_find(c);
    if (!s) {
        fprintf(stderr, SHIM_MODEL_ID ": fmi2FreeInstance called with an unknown or freed component %p: "
                "ignored\n", c);
        return;
    }
    instance_free(s);
}

FMI2_Export fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[])
{
    INSTANCE(fmi2SetDebugLogging);
    return call_set_logging(s, "fmi2SetDebugLogging", on, n, cat);
}

FMI2_Export fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0,
                                           fmi2Boolean stopDef, fmi2Real t1)
{
    INSTANCE(fmi2SetupExperiment);
    return call_setup(s, "fmi2SetupExperiment", tolDef, tol, t0, stopDef, t1);
}

FMI2_Export fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    INSTANCE(fmi2EnterInitializationMode);
    return call_enter_initialization(s, "fmi2EnterInitializationMode");
}

FMI2_Export fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    INSTANCE(fmi2ExitInitializationMode);
    return call_exit_initialization(s, "fmi2ExitInitializationMode");
}

FMI2_Export fmi2Status fmi2Terminate(fmi2Component c)
{
    shim_instance *s = instance_of(c, "fmi2Terminate");
    if (!s) return fmi2Error;
    if (s->mode == S_TERMINATED) return refuse(s, "fmi2Terminate", "the instance is already terminated");
    fmi2Status refused_;
    if (check_state(s, "fmi2Terminate", ALLOWED_fmi2Terminate, &refused_)) return refused_;
    return call_terminate(s, "fmi2Terminate");
}

FMI2_Export fmi2Status fmi2Reset(fmi2Component c)
{
    INSTANCE(fmi2Reset);
    return call_reset(s, "fmi2Reset");
}

FMI2_Export fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    shim_instance *s = instance_of(c, "fmi2DoStep");
    if (!s) return fmi2Error;
    const char *f = "fmi2DoStep";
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
    return call_do_step(s, f, t, h);
}

/* ---------------------------------------------------------------- values */
#define GET_FN(name, type, method)                                                                        \
    FMI2_Export fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t n, type v[])       \
    {                                                                                                     \
        INSTANCE(name);                                                                                   \
        return call_get(s, #name, method, vr, n, v);                                                      \
    }
#define SET_FN(name, type, method)                                                                        \
    FMI2_Export fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t n, const type v[]) \
    {                                                                                                     \
        INSTANCE(name);                                                                                   \
        return call_set(s, #name, method, vr, n, v);                                                      \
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
FMI2_Export fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    INSTANCE(fmi2GetFMUstate);
    return call_get_state(s, "fmi2GetFMUstate", state);
}

FMI2_Export fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    INSTANCE(fmi2SetFMUstate);
    return call_set_state(s, "fmi2SetFMUstate", state);
}

FMI2_Export fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    INSTANCE(fmi2FreeFMUstate);
    return call_free_state(s, "fmi2FreeFMUstate", state);
}

FMI2_Export fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    INSTANCE(fmi2SerializedFMUstateSize);
    return call_state_size(s, "fmi2SerializedFMUstateSize", state, size);
}

FMI2_Export fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size)
{
    INSTANCE(fmi2SerializeFMUstate);
    return call_serialize(s, "fmi2SerializeFMUstate", state, bytes, size);
}

FMI2_Export fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                               fmi2FMUstate *state)
{
    INSTANCE(fmi2DeSerializeFMUstate);
    return call_deserialize(s, "fmi2DeSerializeFMUstate", bytes, size, state);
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
