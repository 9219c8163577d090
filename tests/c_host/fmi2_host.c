/*
 * Minimal FMI 2.0 co-simulation host in plain C: dlopens the binary of an
 * unzipped FMU and steps it.  Used by tests/fmus/test_shim.py.
 *
 * usage: fmi2_host [--set VR[:i]=VALUE]... [--ramp VR=RATE]... [--t0 T0]
 *                  UNZIPPED_DIR MODEL_IDENTIFIER GUID STEP_SIZE N_STEPS OUT...
 *   --set sets a Real (VR=VALUE) or an Integer (VR:i=VALUE) in the initialization
 *   mode (inputs keep their value, parameters take it as start value), in the
 *   order given; --ramp sets the Real input VR to VALUE + RATE * t before the
 *   step from t (VALUE from its --set, else 0); --t0 is the start time (default 0).
 *   OUT is name=vr (a Real) or name=vr:i (an Integer).
 *   Step k goes from t0 + k*h (computed, not accumulated).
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

struct setting {
    fmi2ValueReference vr;
    int is_int;
    double value;
};
struct ramp {
    fmi2ValueReference vr;
    double base, rate;
};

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

static void *sym(void *lib, const char *name)
{
    void *p = dlsym(lib, name);
    if (!p) {
        fprintf(stderr, "fmi2_host: missing symbol %s: %s\n", name, dlerror());
        exit(2);
    }
    return p;
}

#define CHECK(call, what)                                                         \
    do {                                                                          \
        fmi2Status st_ = (call);                                                  \
        if (st_ > fmi2Warning) {                                                  \
            fprintf(stderr, "fmi2_host: %s returned %s\n", what, status_name(st_)); \
            return 4;                                                             \
        }                                                                         \
    } while (0)

int main(int argc, char **argv)
{
    const char *prog = argv[0];
    struct setting *settings = calloc(argc, sizeof *settings);
    struct ramp *ramps = calloc(argc, sizeof *ramps);
    int nset = 0, nramp = 0;
    double t0 = 0.0;
    while (argc > 2 && strncmp(argv[1], "--", 2) == 0) {
        if (strcmp(argv[1], "--set") == 0) {
            char *end;
            settings[nset].vr = (fmi2ValueReference)strtoul(argv[2], &end, 10);
            settings[nset].is_int = strncmp(end, ":i", 2) == 0;
            if (settings[nset].is_int) end += 2;
            if (end == argv[2] || *end != '=') {
                fprintf(stderr, "fmi2_host: bad --set %s (VR=VALUE or VR:i=VALUE)\n", argv[2]);
                return 1;
            }
            settings[nset++].value = strtod(end + 1, NULL);
        } else if (strcmp(argv[1], "--ramp") == 0) {
            char *end;
            ramps[nramp].vr = (fmi2ValueReference)strtoul(argv[2], &end, 10);
            if (end == argv[2] || *end != '=') {
                fprintf(stderr, "fmi2_host: bad --ramp %s (VR=RATE)\n", argv[2]);
                return 1;
            }
            ramps[nramp++].rate = strtod(end + 1, NULL);
        } else if (strcmp(argv[1], "--t0") == 0) {
            t0 = strtod(argv[2], NULL);
        } else {
            fprintf(stderr, "fmi2_host: unknown option %s\n", argv[1]);
            return 1;
        }
        argv += 2;
        argc -= 2;
    }
    if (argc < 6) {
        fprintf(stderr, "usage: %s [--set VR[:i]=VALUE]... [--t0 T0] DIR MODEL_IDENTIFIER GUID STEP N_STEPS "
                "[name=vr[:i]]...\n", prog);
        return 1;
    }
    const char *dir = argv[1], *mid = argv[2], *guid = argv[3];
    double h = strtod(argv[4], NULL);
    long n = strtol(argv[5], NULL, 10);
    int nout = argc - 6;
    fmi2ValueReference *vrs = calloc(nout ? nout : 1, sizeof *vrs);
    int *is_int = calloc(nout ? nout : 1, sizeof *is_int);
    char **names = calloc(nout ? nout : 1, sizeof *names);
    for (int i = 0; i < nout; i++) {
        char *spec = strdup(argv[6 + i]);
        char *eq = strchr(spec, '=');
        if (!eq) {
            fprintf(stderr, "fmi2_host: bad output spec %s\n", spec);
            return 1;
        }
        *eq = '\0';
        names[i] = spec;
        char *end;
        vrs[i] = (fmi2ValueReference)strtoul(eq + 1, &end, 10);
        is_int[i] = (strcmp(end, ":i") == 0);
    }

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
    for (int i = 0; i < nset; i++) {
        if (settings[i].is_int) {
            fmi2Integer v = (fmi2Integer)settings[i].value;
            CHECK(setInteger(c, &settings[i].vr, 1, &v), "fmi2SetInteger");
        } else {
            CHECK(setReal(c, &settings[i].vr, 1, &settings[i].value), "fmi2SetReal");
        }
    }
    CHECK(exitInit(c), "fmi2ExitInitializationMode");
    for (int j = 0; j < nramp; j++) /* the base value: the last --set of that VR */
        for (int i = 0; i < nset; i++)
            if (!settings[i].is_int && settings[i].vr == ramps[j].vr) ramps[j].base = settings[i].value;

    printf("# t");
    for (int i = 0; i < nout; i++) printf(" %s", names[i]);
    printf("\n");
    for (long k = 0; k < n; k++) {
        double t = t0 + (double)k * h;
        for (int j = 0; j < nramp; j++) {
            fmi2Real v = ramps[j].base + ramps[j].rate * t;
            CHECK(setReal(c, &ramps[j].vr, 1, &v), "fmi2SetReal");
        }
        CHECK(doStep(c, t, h, 1), "fmi2DoStep");
        printf("%.17g", t0 + (double)(k + 1) * h);
        for (int i = 0; i < nout; i++) {
            if (is_int[i]) {
                fmi2Integer v;
                CHECK(getInteger(c, &vrs[i], 1, &v), "fmi2GetInteger");
                printf(" %d", v);
            } else {
                fmi2Real v;
                CHECK(getReal(c, &vrs[i], 1, &v), "fmi2GetReal");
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
