/*
 * Minimal FMI 3.0 co-simulation host in plain C: dlopens the binary of an unzipped FMI
 * 3.0 FMU and steps it, printing what fmi2_host.c prints for an FMI 2.0 FMU. Used by
 * tests/fmus/test_fmi3.py.
 *
 * usage: fmi3_host [--set VR[:i]=VALUE]... [--ramp VR=RATE]... [--t0 T0]
 *                  UNZIPPED_DIR MODEL_IDENTIFIER TOKEN STEP_SIZE N_STEPS OUT...
 *   (host_common.h; TOKEN: the instantiationToken; ":i" values are Int32)
 * stdout: a header line "# t name...", then one line "t v1 v2 ..." per step
 *         (after the step; %.17g for every number).
 * stderr: every message of the FMU's logger.
 * exit:   0 ok, 1 usage, 2 dlopen/dlsym failed, 3 fmi3InstantiateCoSimulation
 *         returned NULL, 4 another FMI call failed.
 *
 * Build: cc -O2 -ffp-contract=off -o fmi3_host fmi3_host.c -I cosim/building/native/fmi3 -ldl
 */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3FunctionTypes.h"   /* the standard FMI 3.0 headers, cosim/building/native/fmi3 */
#define HOST_NAME "fmi3_host"
#include "host_common.h"

static const char *status_name(fmi3Status s)
{
    static const char *names[] = {"OK", "Warning", "Discard", "Error", "Fatal"};
    return (s >= 0 && s <= fmi3Fatal) ? names[s] : "?";
}

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    (void)env;
    fprintf(stderr, "[%s][%s] %s\n", status_name(status), category ? category : "", message ? message : "");
    fflush(stderr);
}

int main(int argc, char **argv)
{
    struct host_args a;
    if (host_args_parse(argc, argv, &a) != 0) return 1;
    char path[4096], resources[4096];
    snprintf(path, sizeof path, "%s/binaries/x86_64-linux/%s.so", a.dir, a.mid);
    snprintf(resources, sizeof resources, "%s/resources/", a.dir); /* a path, not a URI */

    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "fmi3_host: dlopen failed: %s\n", dlerror());
        return 2;
    }
    fmi3GetVersionTYPE *getVersion = (fmi3GetVersionTYPE *)sym(lib, "fmi3GetVersion");
    fmi3InstantiateCoSimulationTYPE *instantiate =
        (fmi3InstantiateCoSimulationTYPE *)sym(lib, "fmi3InstantiateCoSimulation");
    fmi3FreeInstanceTYPE *freeInstance = (fmi3FreeInstanceTYPE *)sym(lib, "fmi3FreeInstance");
    fmi3EnterInitializationModeTYPE *enterInit =
        (fmi3EnterInitializationModeTYPE *)sym(lib, "fmi3EnterInitializationMode");
    fmi3ExitInitializationModeTYPE *exitInit =
        (fmi3ExitInitializationModeTYPE *)sym(lib, "fmi3ExitInitializationMode");
    fmi3TerminateTYPE *terminate = (fmi3TerminateTYPE *)sym(lib, "fmi3Terminate");
    fmi3DoStepTYPE *doStep = (fmi3DoStepTYPE *)sym(lib, "fmi3DoStep");
    fmi3GetFloat64TYPE *getFloat64 = (fmi3GetFloat64TYPE *)sym(lib, "fmi3GetFloat64");
    fmi3GetInt32TYPE *getInt32 = (fmi3GetInt32TYPE *)sym(lib, "fmi3GetInt32");
    fmi3SetFloat64TYPE *setFloat64 = (fmi3SetFloat64TYPE *)sym(lib, "fmi3SetFloat64");
    fmi3SetInt32TYPE *setInt32 = (fmi3SetInt32TYPE *)sym(lib, "fmi3SetInt32");

    fprintf(stderr, "fmi3_host: version %s\n", getVersion());
    fmi3Instance c = instantiate("instance", a.guid, resources, fmi3False, fmi3True, fmi3False, fmi3False, NULL, 0,
                                 NULL, logger, NULL);
    if (!c) {
        fprintf(stderr, "fmi3_host: fmi3InstantiateCoSimulation returned NULL\n");
        return 3;
    }
    CHECK(enterInit(c, fmi3False, 0.0, a.t0, fmi3False, 0.0), "fmi3EnterInitializationMode");
    for (int i = 0; i < a.nset; i++) {
        if (a.settings[i].is_int) {
            fmi3Int32 v = (fmi3Int32)a.settings[i].value;
            CHECK(setInt32(c, &a.settings[i].vr, 1, &v, 1), "fmi3SetInt32");
        } else {
            CHECK(setFloat64(c, &a.settings[i].vr, 1, &a.settings[i].value, 1), "fmi3SetFloat64");
        }
    }
    CHECK(exitInit(c), "fmi3ExitInitializationMode");

    printf("# t");
    for (int i = 0; i < a.nout; i++) printf(" %s", a.names[i]);
    printf("\n");
    for (long k = 0; k < a.n; k++) {
        double t = a.t0 + (double)k * a.h;
        for (int j = 0; j < a.nramp; j++) {
            fmi3Float64 v = a.ramps[j].base + a.ramps[j].rate * t;
            CHECK(setFloat64(c, &a.ramps[j].vr, 1, &v, 1), "fmi3SetFloat64");
        }
        fmi3Boolean event = fmi3True, terminate_now = fmi3True, early = fmi3True;
        fmi3Float64 reached = -1.0;
        CHECK(doStep(c, t, a.h, fmi3True, &event, &terminate_now, &early, &reached), "fmi3DoStep");
        if (event || terminate_now || early || reached != t + a.h) {
            fprintf(stderr, "fmi3_host: fmi3DoStep's outputs: event %d, terminate %d, early %d, reached %.17g\n",
                    event, terminate_now, early, reached);
            return 4;
        }
        printf("%.17g", a.t0 + (double)(k + 1) * a.h);
        for (int i = 0; i < a.nout; i++) {
            if (a.is_int[i]) {
                fmi3Int32 v;
                CHECK(getInt32(c, &a.vrs[i], 1, &v, 1), "fmi3GetInt32");
                printf(" %d", v);
            } else {
                fmi3Float64 v;
                CHECK(getFloat64(c, &a.vrs[i], 1, &v, 1), "fmi3GetFloat64");
                printf(" %.17g", v);
            }
        }
        printf("\n");
    }
    fflush(stdout);
    CHECK(terminate(c), "fmi3Terminate");
    freeInstance(c);
    dlclose(lib);
    fprintf(stderr, "fmi3_host: done\n");
    return 0;
}
