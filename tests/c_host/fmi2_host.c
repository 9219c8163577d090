/*
 * Minimal FMI 2.0 co-simulation host in plain C: dlopens the binary of an
 * unzipped FMU and steps it.  Used by tests/fmus/test_shim.py.
 *
 * usage: fmi2_host [--set VR[:i]=VALUE]... [--ramp VR=RATE]... [--t0 T0]
 *                  UNZIPPED_DIR MODEL_IDENTIFIER GUID STEP_SIZE N_STEPS OUT...
 *   (host_common.h)
 * stdout: a header line "# t name...", then one line "t v1 v2 ..." per step
 *         (after the step; %.17g for every number).
 * stderr: every message of the FMU's logger.
 * exit:   0 ok, 1 usage, 2 dlopen/dlsym failed, 3 fmi2Instantiate returned
 *         NULL, 4 another FMI call failed.
 *
 * Build: cc -O2 -ffp-contract=off -o fmi2_host fmi2_host.c -I cosim/building/native/fmi2 -ldl   [-DFMI2_HOST_NO_DLCLOSE]
 * (no fused multiply-add, so the ramp matches Python's arithmetic bit for bit)
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"   /* the standard FMI 2.0 headers, cosim/building/native/fmi2 */
#define HOST_NAME "fmi2_host"
#include "host_common.h"

/* the calls this host makes, as pointers to the standard function types */
typedef fmi2GetTypesPlatformTYPE *fGetStr;
typedef fmi2InstantiateTYPE *fInstantiate;
typedef fmi2FreeInstanceTYPE *fFree;
typedef fmi2SetupExperimentTYPE *fSetup;
typedef fmi2EnterInitializationModeTYPE *fComp;
typedef fmi2DoStepTYPE *fDoStep;
typedef fmi2GetRealTYPE *fGetReal;
typedef fmi2GetIntegerTYPE *fGetInt;
typedef fmi2SetRealTYPE *fSetReal;
typedef fmi2SetIntegerTYPE *fSetInt;

static const char *status_name(fmi2Status s)
{
    static const char *names[] = {"OK", "Warning", "Discard", "Error", "Fatal", "Pending"};
    return (s >= 0 && s <= fmi2Pending) ? names[s] : "?";
}

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    va_list ap;
    (void)env;
    fprintf(stderr, "[%s][%s] %s: ", status_name(status), category ? category : "",
            instance ? instance : "");
    va_start(ap, message);
    vfprintf(stderr, message ? message : "", ap);
    va_end(ap);
    fputc('\n', stderr);
    fflush(stderr);
}

int main(int argc, char **argv)
{
    struct host_args a;
    if (host_args_parse(argc, argv, &a) != 0) return 1;
    const char *dir = a.dir, *mid = a.mid, *guid = a.guid;
    double h = a.h, t0 = a.t0;
    long n = a.n;
    int nout = a.nout;

    char path[4096], resources[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, mid);
    snprintf(resources, sizeof resources, "file://%s/resources", dir);

    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "fmi2_host: dlopen failed: %s\n", dlerror());
        return 2;
    }
    fGetStr getVersion = (fGetStr)sym(lib, "fmi2GetVersion");
    fGetStr getPlatform = (fGetStr)sym(lib, "fmi2GetTypesPlatform");
    fInstantiate instantiate = (fInstantiate)sym(lib, "fmi2Instantiate");
    fFree freeInstance = (fFree)sym(lib, "fmi2FreeInstance");
    fSetup setup = (fSetup)sym(lib, "fmi2SetupExperiment");
    fComp enterInit = (fComp)sym(lib, "fmi2EnterInitializationMode");
    fComp exitInit = (fComp)sym(lib, "fmi2ExitInitializationMode");
    fComp terminate = (fComp)sym(lib, "fmi2Terminate");
    fDoStep doStep = (fDoStep)sym(lib, "fmi2DoStep");
    fGetReal getReal = (fGetReal)sym(lib, "fmi2GetReal");
    fGetInt getInteger = (fGetInt)sym(lib, "fmi2GetInteger");
    fSetReal setReal = (fSetReal)sym(lib, "fmi2SetReal");
    fSetInt setInteger = (fSetInt)sym(lib, "fmi2SetInteger");

    fprintf(stderr, "fmi2_host: version %s, types platform %s\n", getVersion(), getPlatform());

    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = instantiate("instance", fmi2CoSimulation, guid, resources, &cb, 0, 1);
    if (!c) {
        fprintf(stderr, "fmi2_host: fmi2Instantiate returned NULL\n");
        return 3;
    }
    CHECK(setup(c, 0, 0.0, t0, 0, 0.0), "fmi2SetupExperiment");
    CHECK(enterInit(c), "fmi2EnterInitializationMode");
    for (int i = 0; i < a.nset; i++) {
        if (a.settings[i].is_int) {
            fmi2Integer v = (fmi2Integer)a.settings[i].value;
            CHECK(setInteger(c, &a.settings[i].vr, 1, &v), "fmi2SetInteger");
        } else {
            CHECK(setReal(c, &a.settings[i].vr, 1, &a.settings[i].value), "fmi2SetReal");
        }
    }
    CHECK(exitInit(c), "fmi2ExitInitializationMode");

    printf("# t");
    for (int i = 0; i < nout; i++) printf(" %s", a.names[i]);
    printf("\n");
    for (long k = 0; k < n; k++) {
        double t = t0 + (double)k * h;
        for (int j = 0; j < a.nramp; j++) {
            fmi2Real v = a.ramps[j].base + a.ramps[j].rate * t;
            CHECK(setReal(c, &a.ramps[j].vr, 1, &v), "fmi2SetReal");
        }
        CHECK(doStep(c, t, h, 1), "fmi2DoStep");
        printf("%.17g", t0 + (double)(k + 1) * h);
        for (int i = 0; i < nout; i++) {
            if (a.is_int[i]) {
                fmi2Integer v;
                CHECK(getInteger(c, &a.vrs[i], 1, &v), "fmi2GetInteger");
                printf(" %d", v);
            } else {
                fmi2Real v;
                CHECK(getReal(c, &a.vrs[i], 1, &v), "fmi2GetReal");
                printf(" %.17g", v);
            }
        }
        printf("\n");
    }
    fflush(stdout);
    CHECK(terminate(c), "fmi2Terminate");
    freeInstance(c);
#ifndef FMI2_HOST_NO_DLCLOSE /* -DFMI2_HOST_NO_DLCLOSE: leave unloading to exit() */
    dlclose(lib);
#endif
    fprintf(stderr, "fmi2_host: done\n");
    return 0;
}
