/*
 * FMI 2.0 call-sequence host in plain C: dlopens the binary of an unzipped FMU,
 * instantiates it once and makes the calls named on the command line, in order,
 * printing the status of each.  Used by tests/fmus/test_hosts.py to check the
 * native shim's call discipline (wrong calls -> fmi2Error, nothing after a
 * fatal error reaches pythonfmu, no crash), and by tests/fmus/test_memcheck.py and
 * test_sanitizers.py (normal use and misuse under valgrind and ASan).
 *
 * usage: fmi2_calls UNZIPPED_DIR MODEL_IDENTIFIER GUID CALL...
 *   setup:T0            fmi2SetupExperiment(startTime = T0, no tolerance, no stop time)
 *   enter | exit        fmi2Enter/ExitInitializationMode
 *   step:T:H            fmi2DoStep(t = T, h = H)
 *   terminate | reset   fmi2Terminate, fmi2Reset
 *   getreal:VR          fmi2GetReal, prints the value (%.17g)
 *   setreal:VR:V        fmi2SetReal
 *   getinteger:VR       fmi2GetInteger, prints the value
 *   setinteger:VR:V     fmi2SetInteger
 *   setstring:VR:S      fmi2SetString (S: the rest of the argument)
 *   getstate:K          fmi2GetFMUstate into slot K (0..15)
 *   setstate:K          fmi2SetFMUstate(slot K)
 *   freestate:K         fmi2FreeFMUstate(&slot K)
 *   freestate-keep:K    fmi2FreeFMUstate on a copy of slot K: the slot keeps the freed pointer
 *   statesize:K         fmi2SerializedFMUstateSize(slot K), prints the size
 *   roundtrip:K:J       serialize slot K (size, serialize), deserialize into slot J
 *   setstate-bogus      fmi2SetFMUstate with a pointer no FMUstate call made
 *   null-step           fmi2DoStep with a NULL component
 *   free                fmi2FreeInstance (later calls use the freed component)
 *   instantiate:1       a second instance, "calls1" (instance 0, "calls", is made at the start)
 *   use:K | use:foreign the component of the calls that follow: instance K (0, 1; freed ones
 *                       too), or the address of a zeroed local buffer (never an fmi2Component)
 * stdout: one line "CALL -> STATUS[ value]" per call, and every logger message as
 *         "log [STATUS][CATEGORY] INSTANCE: MESSAGE", in call order; "done" at the end.
 * exit:   0 after the last call, 1 usage, 2 dlopen/dlsym failed, 3 fmi2Instantiate
 *         returned NULL.
 *
 * Build: cc -O2 -o fmi2_calls fmi2_calls.c -I cosim/building/native/fmi2 -ldl
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"   /* the standard FMI 2.0 headers, cosim/building/native/fmi2 */

/* the calls this host makes, as pointers to the standard function types */
typedef fmi2InstantiateTYPE *fInstantiate;
typedef fmi2FreeInstanceTYPE *fFree;
typedef fmi2SetupExperimentTYPE *fSetup;
typedef fmi2EnterInitializationModeTYPE *fComp;
typedef fmi2DoStepTYPE *fDoStep;
typedef fmi2GetRealTYPE *fGetReal;
typedef fmi2SetRealTYPE *fSetReal;
typedef fmi2GetIntegerTYPE *fGetInt;
typedef fmi2SetIntegerTYPE *fSetInt;
typedef fmi2SetStringTYPE *fSetString;
typedef fmi2GetFMUstateTYPE *fGetState;
typedef fmi2SetFMUstateTYPE *fSetState;
typedef fmi2SerializedFMUstateSizeTYPE *fStateSize;
typedef fmi2SerializeFMUstateTYPE *fSerialize;
typedef fmi2DeSerializeFMUstateTYPE *fDeSerialize;

static const char *status_name(fmi2Status s)
{
    static const char *names[] = {"OK", "Warning", "Discard", "Error", "Fatal", "Pending"};
    return (s >= 0 && s <= fmi2Pending) ? names[s] : "?";
}

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    va_list ap;
    char text[8192];
    (void)env;
    va_start(ap, message);
    vsnprintf(text, sizeof text, message ? message : "", ap);
    va_end(ap);
    for (char *p = text; *p; p++)
        if (*p == '\n') *p = ' '; /* one line per message */
    printf("log [%s][%s] %s: %s\n", status_name(status), category ? category : "", instance ? instance : "",
           text);
    fflush(stdout);
}

static void *sym(void *lib, const char *name)
{
    void *p = dlsym(lib, name);
    if (!p) {
        fprintf(stderr, "fmi2_calls: missing symbol %s: %s\n", name, dlerror());
        exit(2);
    }
    return p;
}

static int slot(const char *s)
{
    int k = atoi(s);
    if (k < 0 || k > 15) {
        fprintf(stderr, "fmi2_calls: slot %d out of 0..15\n", k);
        exit(1);
    }
    return k;
}

int main(int argc, char **argv)
{
    if (argc < 4) {
        fprintf(stderr, "usage: %s DIR MODEL_IDENTIFIER GUID CALL...\n", argv[0]);
        return 1;
    }
    char path[4096], resources[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", argv[1], argv[2]);
    snprintf(resources, sizeof resources, "file://%s/resources", argv[1]);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "fmi2_calls: dlopen failed: %s\n", dlerror());
        return 2;
    }
    fInstantiate instantiate = (fInstantiate)sym(lib, "fmi2Instantiate");
    fFree freeInstance = (fFree)sym(lib, "fmi2FreeInstance");
    fSetup setup = (fSetup)sym(lib, "fmi2SetupExperiment");
    fComp enterInit = (fComp)sym(lib, "fmi2EnterInitializationMode");
    fComp exitInit = (fComp)sym(lib, "fmi2ExitInitializationMode");
    fComp terminate = (fComp)sym(lib, "fmi2Terminate");
    fComp reset = (fComp)sym(lib, "fmi2Reset");
    fDoStep doStep = (fDoStep)sym(lib, "fmi2DoStep");
    fGetReal getReal = (fGetReal)sym(lib, "fmi2GetReal");
    fSetReal setReal = (fSetReal)sym(lib, "fmi2SetReal");
    fGetInt getInteger = (fGetInt)sym(lib, "fmi2GetInteger");
    fSetInt setInteger = (fSetInt)sym(lib, "fmi2SetInteger");
    fSetString setString = (fSetString)sym(lib, "fmi2SetString");
    fGetState getState = (fGetState)sym(lib, "fmi2GetFMUstate");
    fSetState setState = (fSetState)sym(lib, "fmi2SetFMUstate");
    fGetState freeState = (fGetState)sym(lib, "fmi2FreeFMUstate");
    fStateSize stateSize = (fStateSize)sym(lib, "fmi2SerializedFMUstateSize");
    fSerialize serialize = (fSerialize)sym(lib, "fmi2SerializeFMUstate");
    fDeSerialize deserialize = (fDeSerialize)sym(lib, "fmi2DeSerializeFMUstate");

    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component comps[2] = {instantiate("calls", fmi2CoSimulation, argv[3], resources, &cb, 0, 0), NULL};
    fmi2Component c = comps[0];
    if (!c) {
        printf("instantiate -> NULL\n");
        return 3;
    }
    printf("instantiate -> OK\n");
    fflush(stdout);

    fmi2FMUstate states[16] = {0};
    int bogus_target = 0;
    _Alignas(16) char foreign[1024] = {0}; /* use:foreign: an address that was never a component */
    for (int i = 4; i < argc; i++) {
        char *call = argv[i], *arg = strchr(call, ':');
        char name[64];
        size_t n = arg ? (size_t)(arg - call) : strlen(call);
        if (n >= sizeof name) n = sizeof name - 1;
        memcpy(name, call, n);
        name[n] = '\0';
        if (arg) arg++;
        fmi2Status st;
        char extra[64] = "";
        if (!strcmp(name, "setup")) {
            st = setup(c, 0, 0.0, strtod(arg, NULL), 0, 0.0);
        } else if (!strcmp(name, "enter")) {
            st = enterInit(c);
        } else if (!strcmp(name, "exit")) {
            st = exitInit(c);
        } else if (!strcmp(name, "terminate")) {
            st = terminate(c);
        } else if (!strcmp(name, "reset")) {
            st = reset(c);
        } else if (!strcmp(name, "step")) {
            char *end;
            double t = strtod(arg, &end);
            st = doStep(c, t, strtod(end + 1, NULL), 1);
        } else if (!strcmp(name, "getreal")) {
            fmi2ValueReference vr = (fmi2ValueReference)strtoul(arg, NULL, 10);
            fmi2Real v = 0.0;
            st = getReal(c, &vr, 1, &v);
            snprintf(extra, sizeof extra, " %.17g", v);
        } else if (!strcmp(name, "setreal")) {
            char *end;
            fmi2ValueReference vr = (fmi2ValueReference)strtoul(arg, &end, 10);
            fmi2Real v = strtod(end + 1, NULL);
            st = setReal(c, &vr, 1, &v);
        } else if (!strcmp(name, "getinteger")) {
            fmi2ValueReference vr = (fmi2ValueReference)strtoul(arg, NULL, 10);
            fmi2Integer v = 0;
            st = getInteger(c, &vr, 1, &v);
            snprintf(extra, sizeof extra, " %d", (int)v);
        } else if (!strcmp(name, "setinteger")) {
            char *end;
            fmi2ValueReference vr = (fmi2ValueReference)strtoul(arg, &end, 10);
            fmi2Integer v = (fmi2Integer)strtol(end + 1, NULL, 10);
            st = setInteger(c, &vr, 1, &v);
        } else if (!strcmp(name, "setstring")) {
            char *end;
            fmi2ValueReference vr = (fmi2ValueReference)strtoul(arg, &end, 10);
            fmi2String v = end + 1;
            st = setString(c, &vr, 1, &v);
        } else if (!strcmp(name, "getstate")) {
            st = getState(c, &states[slot(arg)]);
        } else if (!strcmp(name, "setstate")) {
            st = setState(c, states[slot(arg)]);
        } else if (!strcmp(name, "freestate")) {
            st = freeState(c, &states[slot(arg)]);
        } else if (!strcmp(name, "freestate-keep")) {
            fmi2FMUstate copy = states[slot(arg)];
            st = freeState(c, &copy);
        } else if (!strcmp(name, "statesize")) {
            size_t size = 0;
            st = stateSize(c, states[slot(arg)], &size);
            snprintf(extra, sizeof extra, " %zu", size);
        } else if (!strcmp(name, "roundtrip")) {
            int k = slot(arg), j = slot(strchr(arg, ':') + 1);
            size_t size = 0;
            st = stateSize(c, states[k], &size);
            if (st == fmi2OK) {
                fmi2Byte *bytes = malloc(size);
                st = serialize(c, states[k], bytes, size);
                if (st == fmi2OK) st = deserialize(c, bytes, size, &states[j]);
                free(bytes);
            }
        } else if (!strcmp(name, "setstate-bogus")) {
            st = setState(c, (fmi2FMUstate)&bogus_target);
        } else if (!strcmp(name, "null-step")) {
            st = doStep(NULL, 0.0, 1e-3, 1);
        } else if (!strcmp(name, "free")) {
            freeInstance(c);
            printf("free -> done\n");
            fflush(stdout);
            continue;
        } else if (!strcmp(name, "instantiate") && arg && !strcmp(arg, "1")) {
            comps[1] = instantiate("calls1", fmi2CoSimulation, argv[3], resources, &cb, 0, 0);
            printf("%s -> %s\n", call, comps[1] ? "OK" : "NULL");
            fflush(stdout);
            continue;
        } else if (!strcmp(name, "use") && arg) {
            c = !strcmp(arg, "foreign") ? (fmi2Component)foreign : comps[atoi(arg) == 1];
            printf("%s -> %p\n", call, c);
            fflush(stdout);
            continue;
        } else {
            fprintf(stderr, "fmi2_calls: unknown call %s\n", call);
            return 1;
        }
        printf("%s -> %s%s\n", call, status_name(st), extra);
        fflush(stdout);
    }
    printf("done\n");
    fflush(stdout);
    return 0;
}
