/*
 * status_fmu.c -- a minimal FMI 2.0 co-simulation FMU that fails on demand with a chosen
 * status, and records every FMI call it receives, for tests/master/test_fmi_statuses.py.
 *
 * Variables (value references):
 *   0 u           Real input
 *   1 y           Real output, y = u + 1 after each doStep
 *   2 fail_at     Real parameter: the first fmi2DoStep from t >= fail_at fails [s]
 *   3 fail_status Integer parameter: the status of the failure, 2 Discard, 3 Error, 4 Fatal
 *   4 fail_in     Integer parameter: 0 fails in fmi2DoStep, 1 in fmi2ExitInitializationMode
 *   5 call_log    String parameter: file to which every call's name is appended
 *   6 end_at      Real parameter: the first fmi2DoStep from t >= end_at asks to end the
 *                 simulation: fmi2Discard, then fmi2GetBooleanStatus(fmi2Terminated) true
 *   7 end_point   Enumeration parameter (EndPoint): where that step ends, fmi2LastSuccessfulTime
 *                 1 "step end" (t + h, y updated), 2 "inside the step" (t + h/2, y kept)
 *   8 limit       Real constant (causality local), 1
 *
 * Before failing it logs "status_fmu: <function> fails on purpose at t=<t>" through the
 * logger callback with the failure status, and writes "<function> FAILED" to the call log.
 *
 * gcc -shared -fPIC -I cosim/building/native/fmi2 -o StatusFmu.so status_fmu.c
 */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"   /* the standard FMI 2.0 headers, cosim/building/native/fmi2 */

#define EXPORT FMI2_Export

typedef struct {
    char name[256];
    const fmi2CallbackFunctions *cb;
    double u, y, fail_at, end_at, time;
    int fail_status, fail_in, end_point, terminated;
    char call_log[4096];
} Instance;

static void note(Instance *inst, const char *text) {
    if (!inst || !inst->call_log[0]) return;
    FILE *f = fopen(inst->call_log, "a");
    if (!f) return;
    fprintf(f, "%s\n", text);
    fclose(f);
}

static fmi2Status fail(Instance *inst, const char *function) {
    char line[512];
    snprintf(line, sizeof line, "%s FAILED", function);
    note(inst, line);
    if (inst->cb && inst->cb->logger)
        inst->cb->logger(inst->cb->componentEnvironment, inst->name,
                         (fmi2Status)inst->fail_status, "logStatusError",
                         "status_fmu: %s fails on purpose at t=%g", function, inst->time);
    return (fmi2Status)inst->fail_status;
}

#define CALLED(name) note((Instance *)c, name)

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n,
                                      const fmi2String cats[]) {
    CALLED("fmi2SetDebugLogging");
    return fmi2OK;
}

EXPORT fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                                     fmi2String resources, const fmi2CallbackFunctions *cb,
                                     fmi2Boolean visible, fmi2Boolean logging) {
    Instance *inst = calloc(1, sizeof(Instance));
    if (!inst) return NULL;
    snprintf(inst->name, sizeof inst->name, "%s", name ? name : "?");
    inst->cb = cb;
    inst->fail_at = inst->end_at = 1e300;
    inst->fail_status = fmi2Error;
    inst->end_point = 1;
    return inst;
}

EXPORT void fmi2FreeInstance(fmi2Component c) {
    CALLED("fmi2FreeInstance");
    free(c);
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol,
                                      fmi2Real start, fmi2Boolean stopDefined, fmi2Real stop) {
    CALLED("fmi2SetupExperiment");
    ((Instance *)c)->time = start;
    return fmi2OK;
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    CALLED("fmi2EnterInitializationMode");
    return fmi2OK;
}

EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (inst->fail_in == 1) return fail(inst, "fmi2ExitInitializationMode");
    CALLED("fmi2ExitInitializationMode");
    return fmi2OK;
}

EXPORT fmi2Status fmi2Terminate(fmi2Component c) { CALLED("fmi2Terminate"); return fmi2OK; }
EXPORT fmi2Status fmi2Reset(fmi2Component c) { CALLED("fmi2Reset"); return fmi2OK; }

EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                              fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    CALLED("fmi2GetReal");
    for (size_t i = 0; i < n; i++) {
        switch (vr[i]) {
        case 0: value[i] = inst->u; break;
        case 1: value[i] = inst->y; break;
        case 2: value[i] = inst->fail_at; break;
        case 6: value[i] = inst->end_at; break;
        case 8: value[i] = 1.0; break;
        default: return fmi2Error;
        }
    }
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                              const fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    CALLED("fmi2SetReal");
    for (size_t i = 0; i < n; i++) {
        switch (vr[i]) {
        case 0: inst->u = value[i]; break;
        case 2: inst->fail_at = value[i]; break;
        case 6: inst->end_at = value[i]; break;
        default: return fmi2Error;
        }
    }
    return fmi2OK;
}

EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                 fmi2Integer value[]) {
    Instance *inst = (Instance *)c;
    CALLED("fmi2GetInteger");
    for (size_t i = 0; i < n; i++)
        value[i] = vr[i] == 3 ? inst->fail_status : vr[i] == 7 ? inst->end_point : inst->fail_in;
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                 const fmi2Integer value[]) {
    Instance *inst = (Instance *)c;
    CALLED("fmi2SetInteger");
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == 3) inst->fail_status = value[i];
        else if (vr[i] == 4) inst->fail_in = value[i];
        else if (vr[i] == 7 && (value[i] == 1 || value[i] == 2)) inst->end_point = value[i];
        else return fmi2Error;
    }
    return fmi2OK;
}

EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                 fmi2Boolean value[]) {
    CALLED("fmi2GetBoolean");
    return n ? fmi2Error : fmi2OK;
}

EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                 const fmi2Boolean value[]) {
    CALLED("fmi2SetBoolean");
    return n ? fmi2Error : fmi2OK;
}

EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                fmi2String value[]) {
    Instance *inst = (Instance *)c;
    CALLED("fmi2GetString");
    for (size_t i = 0; i < n; i++) value[i] = inst->call_log;
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                const fmi2String value[]) {
    Instance *inst = (Instance *)c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != 5) return fmi2Error;
        snprintf(inst->call_log, sizeof inst->call_log, "%s", value[i] ? value[i] : "");
    }
    CALLED("fmi2SetString");
    return fmi2OK;
}

EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) {
    CALLED("fmi2GetFMUstate"); return fmi2Error;
}
EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) {
    CALLED("fmi2SetFMUstate"); return fmi2Error;
}
EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) {
    CALLED("fmi2FreeFMUstate"); return fmi2Error;
}
EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *size) {
    CALLED("fmi2SerializedFMUstateSize"); return fmi2Error;
}
EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[],
                                        size_t size) {
    CALLED("fmi2SerializeFMUstate"); return fmi2Error;
}
EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t size,
                                          fmi2FMUstate *s) {
    CALLED("fmi2DeSerializeFMUstate"); return fmi2Error;
}
EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[],
                                               size_t nu, const fmi2ValueReference k[],
                                               size_t nk, const fmi2Real dk[], fmi2Real du[]) {
    CALLED("fmi2GetDirectionalDerivative"); return fmi2Error;
}
EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                              size_t n, const fmi2Integer order[],
                                              const fmi2Real value[]) {
    CALLED("fmi2SetRealInputDerivatives"); return fmi2Error;
}
EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                               size_t n, const fmi2Integer order[],
                                               fmi2Real value[]) {
    CALLED("fmi2GetRealOutputDerivatives"); return fmi2Error;
}

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noPrior) {
    Instance *inst = (Instance *)c;
    inst->time = t;
    if (inst->fail_in == 0 && t >= inst->fail_at) return fail(inst, "fmi2DoStep");
    if (t >= inst->end_at) {
        CALLED("fmi2DoStep ENDS");
        inst->terminated = 1;
        if (inst->end_point == 2) {
            inst->time = t + 0.5 * h;
            return fmi2Discard;
        }
        inst->y = inst->u + 1.0;
        inst->time = t + h;
        return fmi2Discard;
    }
    CALLED("fmi2DoStep");
    inst->y = inst->u + 1.0;
    inst->time = t + h;
    return fmi2OK;
}

EXPORT fmi2Status fmi2CancelStep(fmi2Component c) { CALLED("fmi2CancelStep"); return fmi2Error; }

EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    CALLED("fmi2GetStatus"); return fmi2Discard;
}
EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Instance *inst = (Instance *)c;
    CALLED("fmi2GetRealStatus");
    *value = inst->time;
    return s == fmi2LastSuccessfulTime ? fmi2OK : fmi2Discard;
}
EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s,
                                       fmi2Integer *value) {
    CALLED("fmi2GetIntegerStatus"); return fmi2Discard;
}
EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s,
                                       fmi2Boolean *value) {
    CALLED("fmi2GetBooleanStatus");
    if (s != fmi2Terminated) return fmi2Discard;
    *value = ((Instance *)c)->terminated ? fmi2True : fmi2False;
    return fmi2OK;
}
EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s,
                                      fmi2String *value) {
    CALLED("fmi2GetStringStatus"); return fmi2Discard;
}
