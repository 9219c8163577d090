/*
 * fmi3_api.c -- the exported FMI 3.0 functions: Co-Simulation without event mode and
 * intermediate update, over the same slave operations as fmi2_api.c.
 *
 * The fmi3Instance a host sees is a handle (registry.c), checked as in FMI 2.0. The
 * state machine is FMI 2.0's table (cosim.master.fmi_rules, fmi_rules.h) under FMI 3.0's
 * names: Instantiated, Initialization Mode, Step Mode (S_INITIALIZED), Terminated; an
 * fmi3Error leaves the instance terminated (FMI 3.0.2 2.3.1). Every FMI 3.0 function is
 * exported; what this FMU does not do (Event Mode, clocks, configuration mode,
 * derivatives, variable dependencies, Model Exchange, Scheduled Execution) is refused
 * with fmi3Error and a message (Instantiate*: NULL), never an abort.
 *
 * Variables: Float64, Int32, Boolean and String map to the slave's Real, Integer,
 * Boolean and String (fmi3Boolean is one byte, the slave's four); the FMU has none of
 * the other types. All are scalars, so nValues must equal nValueReferences. The
 * independent variable `time` (SHIM_TIME_VR) is the layer's own time.
 */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "shim.h"

static void fmi3_emit(shim_instance *s, fmi2Status status, const char *category, const char *msg)
{
    fmi3LogMessageCallback log = (fmi3LogMessageCallback)s->logger3;
    if (log)
        log(s->env, (fmi3Status)status, category, msg); /* plain text: FMI 3.0 messages are not formats */
    else if (status >= fmi2Warning)
        fprintf(stderr, "%s: %s\n", s->name, msg);
}

static void report(fmi3InstanceEnvironment env, fmi3LogMessageCallback log, fmi3String name, const char *msg)
{
    if (log) log(env, fmi3Error, "logStatusError", msg);
    else fprintf(stderr, "%s: %s\n", name ? name : SHIM_MODEL_ID, msg);
}

#define INSTANCE(func)                               \
    shim_instance *s = instance_of(instance, #func); \
    if (!s) return fmi3Error;                        \
    fmi2Status refused_;                             \
    if (check_state(s, #func, ALLOWED_##func, &refused_)) return (fmi3Status)refused_

/* ---------------------------------------------------------------- lifecycle */
FMI3_Export const char *fmi3GetVersion(void) { return fmi3Version; }

FMI3_Export fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath, fmi3Boolean visible,
    fmi3Boolean loggingOn, fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
    const fmi3ValueReference requiredIntermediateVariables[], size_t nRequiredIntermediateVariables,
    fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage,
    fmi3IntermediateUpdateCallback intermediateUpdate)
{
    char err[4600] = "";
    (void)earlyReturnAllowed, (void)requiredIntermediateVariables, (void)intermediateUpdate;
    const char *refusal = !instanceName || !resourcePath
                              ? "fmi3InstantiateCoSimulation refused: instanceName and resourcePath must not be NULL"
                          : eventModeUsed ? "fmi3InstantiateCoSimulation refused: eventModeUsed = true, but "
                                            SHIM_MODEL_ID " has no event mode (hasEventMode = false)"
                          : nRequiredIntermediateVariables ? "fmi3InstantiateCoSimulation refused: " SHIM_MODEL_ID
                                                             " provides no intermediate update"
                                                           : NULL;
    if (refusal) {
        report(instanceEnvironment, logMessage, instanceName, refusal);
        return NULL;
    }
    if (!instantiationToken || strcmp(instantiationToken, SHIM_GUID) != 0) {
        snprintf(err, sizeof err, "fmi3InstantiateCoSimulation refused: instantiationToken '%.200s' does not "
                 "match the model description's '%s' of " SHIM_MODEL_ID,
                 instantiationToken ? instantiationToken : "(null)", SHIM_GUID);
        report(instanceEnvironment, logMessage, instanceName, err);
        return NULL;
    }
    char *folder = strdup(resourcePath); /* a path (FMI 3.0), not a URI */
    size_t n = folder ? strlen(folder) : 0;
    while (n > 1 && folder[n - 1] == '/') folder[--n] = '\0';
    shim_instance *s = folder ? call_new(instanceName, folder, visible, loggingOn, err, sizeof err) : NULL;
    if (!folder) snprintf(err, sizeof err, "out of memory");
    free(folder);
    if (s) {
        s->fmi3 = 1;
        s->logger3 = (void (*)(void))logMessage;
        s->env = instanceEnvironment;
        s->emit = fmi3_emit;
    }
    if (!s || call_create(s, "fmi3InstantiateCoSimulation", err, sizeof err) != 0) {
        report(instanceEnvironment, logMessage, instanceName, err);
        return NULL;
    }
    return s->handle;
}

FMI3_Export fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                                      fmi3String resourcePath, fmi3Boolean visible,
                                                      fmi3Boolean loggingOn, fmi3InstanceEnvironment env,
                                                      fmi3LogMessageCallback logMessage)
{
    (void)instantiationToken, (void)resourcePath, (void)visible, (void)loggingOn;
    report(env, logMessage, instanceName, "fmi3InstantiateModelExchange refused: " SHIM_MODEL_ID
           " is a Co-Simulation FMU only");
    return NULL;
}

FMI3_Export fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath, fmi3Boolean visible,
    fmi3Boolean loggingOn, fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage,
    fmi3ClockUpdateCallback clockUpdate, fmi3LockPreemptionCallback lock, fmi3UnlockPreemptionCallback unlock)
{
    (void)instantiationToken, (void)resourcePath, (void)visible, (void)loggingOn, (void)clockUpdate, (void)lock;
    (void)unlock;
    report(env, logMessage, instanceName, "fmi3InstantiateScheduledExecution refused: " SHIM_MODEL_ID
           " is a Co-Simulation FMU only");
    return NULL;
}

FMI3_Export void fmi3FreeInstance(fmi3Instance instance)
{
    if (!instance) return; /* a NULL instance is ignored */
    shim_instance *s = registry_find(instance);
    if (!s) {
        fprintf(stderr, SHIM_MODEL_ID ": fmi3FreeInstance called with an unknown or freed instance %p: "
                "ignored\n", instance);
        return;
    }
    instance_free(s);
}

FMI3_Export fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                                           const fmi3String categories[])
{
    INSTANCE(fmi3SetDebugLogging);
    return (fmi3Status)call_set_logging(s, "fmi3SetDebugLogging", loggingOn, nCategories, categories);
}

/* fmi2SetupExperiment and fmi2EnterInitializationMode in one call. */
FMI3_Export fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                                   fmi3Float64 tolerance, fmi3Float64 startTime,
                                                   fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    INSTANCE(fmi3EnterInitializationMode);
    const char *f = "fmi3EnterInitializationMode";
    fmi2Status st = call_setup(s, f, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime);
    if (st > fmi2Warning) return (fmi3Status)st;
    fmi2Status entered = call_enter_initialization(s, f);
    return (fmi3Status)(entered > st ? entered : st);
}

FMI3_Export fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    INSTANCE(fmi3ExitInitializationMode);
    return (fmi3Status)call_exit_initialization(s, "fmi3ExitInitializationMode"); /* Step Mode: no event mode */
}

FMI3_Export fmi3Status fmi3Terminate(fmi3Instance instance)
{
    INSTANCE(fmi3Terminate);
    return (fmi3Status)call_terminate(s, "fmi3Terminate");
}

FMI3_Export fmi3Status fmi3Reset(fmi3Instance instance)
{
    INSTANCE(fmi3Reset);
    return (fmi3Status)call_reset(s, "fmi3Reset");
}

FMI3_Export fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h,
                                  fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                                  fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                                  fmi3Float64 *lastSuccessfulTime)
{
    INSTANCE(fmi3DoStep);
    const char *f = "fmi3DoStep";
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
        return (fmi3Status)refuse(s, f, "an output argument (eventHandlingNeeded, terminateSimulation, "
                                  "earlyReturn, lastSuccessfulTime) is NULL");
    *eventHandlingNeeded = *terminateSimulation = *earlyReturn = fmi3False;
    fmi2Status st = call_do_step(s, f, t, h); /* an error leaves the instance terminated */
    *lastSuccessfulTime = s->time;
    return (fmi3Status)st; /* fmi3Discard: the slave kept its state and time; the step may be retried */
}

/* ---------------------------------------------------------------- values */
/* 0 if the call's counts fit (scalars only: nValues == nValueReferences), else the refusal. */
static int counts(shim_instance *s, const char *func, const fmi3ValueReference vr[], size_t nvr, const void *v,
                  size_t nv, fmi2Status *out)
{
    if (nv != nvr)
        *out = refuse(s, func, "nValues = %zu, but the %zu value references are scalars (nValues must be %zu)", nv,
                      nvr, nvr);
    else if (nvr && (!vr || !v))
        *out = refuse(s, func, "nValueReferences = %zu with a NULL valueReferences or values array", nvr);
    else
        return 0;
    return 1;
}

/* The slave's get of `kind` into `out` (n values of `size` bytes), `time` answered here. */
static fmi2Status get_values(shim_instance *s, const char *func, enum slave_method m, const fmi3ValueReference vr[],
                             size_t n, void *out, size_t size)
{
    size_t times = 0;
    for (size_t i = 0; i < n; i++) times += vr[i] == SHIM_TIME_VR;
    if (times == 0) return call_get(s, func, m, vr, n, out);
    if (m != M_GET_REAL) return refuse(s, func, "value reference %u (time) is a Float64", SHIM_TIME_VR);
    fmi3ValueReference *rest = malloc(sizeof *rest * (n - times + 1));
    double *got = malloc(size * (n - times + 1));
    fmi2Status st = rest && got ? fmi2OK : refuse(s, func, "out of memory");
    size_t k = 0;
    for (size_t i = 0; rest && got && i < n; i++)
        if (vr[i] != SHIM_TIME_VR) rest[k++] = vr[i];
    if (st == fmi2OK) st = call_get(s, func, m, rest, k, got);
    for (size_t i = 0, j = 0; st <= fmi2Warning && i < n; i++)
        ((double *)out)[i] = vr[i] == SHIM_TIME_VR ? s->time : got[j++];
    free(rest);
    free(got);
    return st;
}

static fmi2Status set_values(shim_instance *s, const char *func, enum slave_method m, const fmi3ValueReference vr[],
                             size_t n, const void *v)
{
    for (size_t i = 0; i < n; i++)
        if (vr[i] == SHIM_TIME_VR) return refuse(s, func, "value reference %u is the independent variable time, "
                                                 "which cannot be set", SHIM_TIME_VR);
    return call_set(s, func, m, vr, n, v);
}

#define GET_FN(type, ctype, method)                                                                          \
    FMI3_Export fmi3Status fmi3Get##type(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,    \
                                         ctype values[], size_t nValues)                                      \
    {                                                                                                         \
        INSTANCE(fmi3Get##type);                                                                              \
        if (counts(s, "fmi3Get" #type, vr, nvr, values, nValues, &refused_)) return (fmi3Status)refused_;     \
        if (nvr == 0) return fmi3OK;                                                                          \
        return (fmi3Status)get_values(s, "fmi3Get" #type, method, vr, nvr, values, sizeof(ctype));           \
    }
#define SET_FN(type, ctype, method)                                                                          \
    FMI3_Export fmi3Status fmi3Set##type(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,    \
                                         const ctype values[], size_t nValues)                                \
    {                                                                                                         \
        INSTANCE(fmi3Set##type);                                                                              \
        if (counts(s, "fmi3Set" #type, vr, nvr, values, nValues, &refused_)) return (fmi3Status)refused_;     \
        if (nvr == 0) return fmi3OK;                                                                          \
        return (fmi3Status)set_values(s, "fmi3Set" #type, method, vr, nvr, values);                          \
    }
GET_FN(Float64, fmi3Float64, M_GET_REAL)
GET_FN(Int32, fmi3Int32, M_GET_INTEGER)
GET_FN(String, fmi3String, M_GET_STRING)
SET_FN(Float64, fmi3Float64, M_SET_REAL)
SET_FN(Int32, fmi3Int32, M_SET_INTEGER)
SET_FN(String, fmi3String, M_SET_STRING)
#undef GET_FN
#undef SET_FN

/* Booleans: one byte here, fmi2Boolean (an int) for the slave. */
FMI3_Export fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                      fmi3Boolean values[], size_t nValues)
{
    INSTANCE(fmi3GetBoolean);
    if (counts(s, "fmi3GetBoolean", vr, nvr, values, nValues, &refused_)) return (fmi3Status)refused_;
    if (nvr == 0) return fmi3OK;
    fmi2Boolean *wide = malloc(sizeof *wide * nvr);
    if (!wide) return (fmi3Status)refuse(s, "fmi3GetBoolean", "out of memory");
    fmi2Status st = get_values(s, "fmi3GetBoolean", M_GET_BOOLEAN, vr, nvr, wide, sizeof *wide);
    for (size_t i = 0; st <= fmi2Warning && i < nvr; i++) values[i] = wide[i] != 0;
    free(wide);
    return (fmi3Status)st;
}

FMI3_Export fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                      const fmi3Boolean values[], size_t nValues)
{
    INSTANCE(fmi3SetBoolean);
    if (counts(s, "fmi3SetBoolean", vr, nvr, values, nValues, &refused_)) return (fmi3Status)refused_;
    if (nvr == 0) return fmi3OK;
    fmi2Boolean *wide = malloc(sizeof *wide * nvr);
    if (!wide) return (fmi3Status)refuse(s, "fmi3SetBoolean", "out of memory");
    for (size_t i = 0; i < nvr; i++) wide[i] = values[i] ? fmi2True : fmi2False;
    fmi2Status st = set_values(s, "fmi3SetBoolean", M_SET_BOOLEAN, vr, nvr, wide);
    free(wide);
    return (fmi3Status)st;
}

/* The types this FMU has no variable of: any value reference is unknown. */
#define NO_TYPE_FN(op, type, ctype)                                                                           \
    FMI3_Export fmi3Status fmi3##op##type(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,    \
                                          ctype values[], size_t nValues)                                      \
    {                                                                                                          \
        INSTANCE(fmi3##op##type);                                                                              \
        if (counts(s, "fmi3" #op #type, vr, nvr, values, nValues, &refused_)) return (fmi3Status)refused_;     \
        if (nvr == 0) return fmi3OK;                                                                           \
        return (fmi3Status)refuse(s, "fmi3" #op #type, "value reference %u is not a " #type " variable of "     \
                                  SHIM_MODEL_ID " (it has none)", vr[0]);                                      \
    }
#define NO_TYPE(type, ctype) NO_TYPE_FN(Get, type, ctype) NO_TYPE_FN(Set, type, const ctype)
NO_TYPE(Float32, fmi3Float32)
NO_TYPE(Int8, fmi3Int8)
NO_TYPE(UInt8, fmi3UInt8)
NO_TYPE(Int16, fmi3Int16)
NO_TYPE(UInt16, fmi3UInt16)
NO_TYPE(UInt32, fmi3UInt32)
NO_TYPE(Int64, fmi3Int64)
NO_TYPE(UInt64, fmi3UInt64)
#undef NO_TYPE
#undef NO_TYPE_FN

FMI3_Export fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                     size_t valueSizes[], fmi3Binary values[], size_t nValues)
{
    INSTANCE(fmi3GetBinary);
    if (counts(s, "fmi3GetBinary", vr, nvr, values, nValues, &refused_)) return (fmi3Status)refused_;
    (void)valueSizes;
    if (nvr == 0) return fmi3OK;
    return (fmi3Status)refuse(s, "fmi3GetBinary", "value reference %u is not a Binary variable of " SHIM_MODEL_ID
                              " (it has none)", vr[0]);
}

FMI3_Export fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                     const size_t valueSizes[], const fmi3Binary values[], size_t nValues)
{
    INSTANCE(fmi3SetBinary);
    if (counts(s, "fmi3SetBinary", vr, nvr, values, nValues, &refused_)) return (fmi3Status)refused_;
    (void)valueSizes;
    if (nvr == 0) return fmi3OK;
    return (fmi3Status)refuse(s, "fmi3SetBinary", "value reference %u is not a Binary variable of " SHIM_MODEL_ID
                              " (it has none)", vr[0]);
}

/* ---------------------------------------------------------------- FMU states */
FMI3_Export fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *state)
{
    INSTANCE(fmi3GetFMUState);
    return (fmi3Status)call_get_state(s, "fmi3GetFMUState", state);
}

FMI3_Export fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState state)
{
    INSTANCE(fmi3SetFMUState);
    return (fmi3Status)call_set_state(s, "fmi3SetFMUState", state);
}

FMI3_Export fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *state)
{
    INSTANCE(fmi3FreeFMUState);
    return (fmi3Status)call_free_state(s, "fmi3FreeFMUState", state);
}

FMI3_Export fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState state, size_t *size)
{
    INSTANCE(fmi3SerializedFMUStateSize);
    return (fmi3Status)call_state_size(s, "fmi3SerializedFMUStateSize", state, size);
}

FMI3_Export fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState state, fmi3Byte bytes[],
                                             size_t size)
{
    INSTANCE(fmi3SerializeFMUState);
    return (fmi3Status)call_serialize(s, "fmi3SerializeFMUState", state, (fmi2Byte *)bytes, size);
}

FMI3_Export fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte bytes[], size_t size,
                                               fmi3FMUState *state)
{
    INSTANCE(fmi3DeserializeFMUState);
    return (fmi3Status)call_deserialize(s, "fmi3DeserializeFMUState", (const fmi2Byte *)bytes, size, state);
}

/* ---------------------------------------------------------------- not done by this FMU */
/* Allowed by the state machine in some state, or in none (fmi_rules.FMI3_NOWHERE), but
 * not done by this FMU (its model description's flags say so): refused in every state
 * with fmi3Error (fmi3Fatal after a fatal error) and why. */
#define UNSUPPORTED(name, why_not, params)                                                     \
    FMI3_Export fmi3Status name params                                                         \
    {                                                                                          \
        shim_instance *s = instance_of(instance, #name);                                       \
        return s ? (fmi3Status)refuse(s, #name, "%s", why_not) : fmi3Error;                    \
    }
#define NO_EVENTS "not available: " SHIM_MODEL_ID " has no event mode (hasEventMode = false) and no clocks"
#define NO_ME "not available in Co-Simulation (" SHIM_MODEL_ID " is a Co-Simulation FMU only)"
UNSUPPORTED(fmi3EnterEventMode, NO_EVENTS, (fmi3Instance instance))
UNSUPPORTED(fmi3EnterStepMode, NO_EVENTS, (fmi3Instance instance))
UNSUPPORTED(fmi3EnterConfigurationMode, "not available: " SHIM_MODEL_ID " has no structural parameters",
            (fmi3Instance instance))
UNSUPPORTED(fmi3ExitConfigurationMode, "not available: " SHIM_MODEL_ID " has no structural parameters",
            (fmi3Instance instance))
UNSUPPORTED(fmi3GetClock, NO_EVENTS, (fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                       fmi3Clock v[]))
UNSUPPORTED(fmi3SetClock, NO_EVENTS, (fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                       const fmi3Clock v[]))
UNSUPPORTED(fmi3GetIntervalDecimal, NO_EVENTS, (fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                                 fmi3Float64 v[], fmi3IntervalQualifier q[]))
UNSUPPORTED(fmi3GetIntervalFraction, NO_EVENTS, (fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                                  fmi3UInt64 c[], fmi3UInt64 r[], fmi3IntervalQualifier q[]))
UNSUPPORTED(fmi3GetShiftDecimal, NO_EVENTS, (fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                              fmi3Float64 v[]))
UNSUPPORTED(fmi3GetShiftFraction, NO_EVENTS, (fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                               fmi3UInt64 c[], fmi3UInt64 r[]))
UNSUPPORTED(fmi3SetIntervalDecimal, NO_EVENTS, (fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                                 const fmi3Float64 v[]))
UNSUPPORTED(fmi3SetIntervalFraction, NO_EVENTS, (fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                                  const fmi3UInt64 c[], const fmi3UInt64 r[]))
UNSUPPORTED(fmi3SetShiftDecimal, NO_EVENTS, (fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                              const fmi3Float64 v[]))
UNSUPPORTED(fmi3SetShiftFraction, NO_EVENTS, (fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                               const fmi3UInt64 c[], const fmi3UInt64 r[]))
UNSUPPORTED(fmi3EvaluateDiscreteStates, NO_EVENTS, (fmi3Instance instance))
UNSUPPORTED(fmi3UpdateDiscreteStates, NO_EVENTS, (fmi3Instance instance, fmi3Boolean *a, fmi3Boolean *b,
                                                   fmi3Boolean *c, fmi3Boolean *d, fmi3Boolean *e, fmi3Float64 *f))
UNSUPPORTED(fmi3GetDirectionalDerivative, "not supported (providesDirectionalDerivatives = false)",
            (fmi3Instance instance, const fmi3ValueReference u[], size_t nu, const fmi3ValueReference k[],
             size_t nk, const fmi3Float64 seed[], size_t ns, fmi3Float64 sens[], size_t nsens))
UNSUPPORTED(fmi3GetAdjointDerivative, "not supported (providesAdjointDerivatives = false)",
            (fmi3Instance instance, const fmi3ValueReference u[], size_t nu, const fmi3ValueReference k[],
             size_t nk, const fmi3Float64 seed[], size_t ns, fmi3Float64 sens[], size_t nsens))
UNSUPPORTED(fmi3GetOutputDerivatives, "not supported (maxOutputDerivativeOrder = 0)",
            (fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const fmi3Int32 o[], fmi3Float64 v[],
             size_t nv))
UNSUPPORTED(fmi3GetNumberOfVariableDependencies, "not supported (providesPerElementDependencies = false)",
            (fmi3Instance instance, fmi3ValueReference vr, size_t *n))
UNSUPPORTED(fmi3GetVariableDependencies, "not supported (providesPerElementDependencies = false)",
            (fmi3Instance instance, fmi3ValueReference d, size_t ed[], fmi3ValueReference i[], size_t ei[],
             fmi3DependencyKind k[], size_t n))
UNSUPPORTED(fmi3EnterContinuousTimeMode, NO_ME, (fmi3Instance instance))
UNSUPPORTED(fmi3CompletedIntegratorStep, NO_ME, (fmi3Instance instance, fmi3Boolean no, fmi3Boolean *e,
                                                  fmi3Boolean *t))
UNSUPPORTED(fmi3SetTime, NO_ME, (fmi3Instance instance, fmi3Float64 t))
UNSUPPORTED(fmi3SetContinuousStates, NO_ME, (fmi3Instance instance, const fmi3Float64 x[], size_t n))
UNSUPPORTED(fmi3GetContinuousStateDerivatives, NO_ME, (fmi3Instance instance, fmi3Float64 dx[], size_t n))
UNSUPPORTED(fmi3GetEventIndicators, NO_ME, (fmi3Instance instance, fmi3Float64 z[], size_t n))
UNSUPPORTED(fmi3GetContinuousStates, NO_ME, (fmi3Instance instance, fmi3Float64 x[], size_t n))
UNSUPPORTED(fmi3GetNominalsOfContinuousStates, NO_ME, (fmi3Instance instance, fmi3Float64 x[], size_t n))
UNSUPPORTED(fmi3GetNumberOfEventIndicators, NO_ME, (fmi3Instance instance, size_t *n))
UNSUPPORTED(fmi3GetNumberOfContinuousStates, NO_ME, (fmi3Instance instance, size_t *n))
UNSUPPORTED(fmi3ActivateModelPartition, "not available: " SHIM_MODEL_ID " is a Co-Simulation FMU only",
            (fmi3Instance instance, fmi3ValueReference clock, fmi3Float64 t))
#undef UNSUPPORTED
