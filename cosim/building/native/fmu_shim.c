/*
 * fmu_shim.c -- FMI 2.0 co-simulation shim for pythonfmu-built FMUs on Linux.
 *
 * pythonfmu's binary (kept in the FMU as binaries/linux64/<id>_pythonfmu.so)
 * has undefined references to the Python C API and relies on the host process
 * to provide them.  This shim is installed as binaries/linux64/<id>.so.  At the
 * first fmi2Instantiate it
 *   1. looks for the Python C API in the process (dlsym(RTLD_DEFAULT,
 *      "Py_IsInitialized")); if absent it dlopens the libpython the FMU was
 *      built against (RTLD_NOW | RTLD_GLOBAL);
 *   2. checks that the Python in the process has the build-time major.minor;
 *   3. dlopens the real pythonfmu binary (RTLD_NOW | RTLD_LOCAL) next to
 *      itself and resolves all its FMI functions;
 *   4. if no interpreter is running, initialises one itself (PyConfig, isolated,
 *      prefix = build env prefix, base prefix = build-time base prefix, module
 *      search path = build-time stdlib paths, no signal handlers), adds the
 *      build environment's site dirs with site.addsitedir (so .pth files are
 *      honoured) and releases the GIL; the interpreter is never finalised.  If an interpreter is already running
 *      (Python host: fmpy, libcosimpy, ...), its configuration is left alone:
 *      only build-time site dirs that are missing from sys.path are appended at
 *      the end (host packages win).
 * and then forwards the FMI calls to the real binary.  Failures are reported
 * through the logger passed to fmi2Instantiate (fmi2Error, "logStatusError")
 * and fmi2Instantiate returns NULL.
 *
 * Every instance is wrapped: the shim enforces the FMI 2.0 co-simulation
 * calling sequence and the FMU's time (doStep before initialization, after
 * termination, with h <= 0 or at the wrong communication point: fmi2Error),
 * keeps the time with each FMUstate, and never forwards a call that would
 * crash pythonfmu (anything after a fatal Python exception).  See
 * "per-instance discipline" below.
 *
 * Build-time facts come as -D defines (string literals), see native_shim.py:
 *   SHIM_REAL_BINARY    file name of pythonfmu's binary, same directory
 *   SHIM_MODEL_ID       modelIdentifier (messages only)
 *   SHIM_LIBPYTHON      absolute path of libpython
 *   SHIM_PY_VERSION     "3.11"
 *   SHIM_PY_HOME        sys.base_prefix
 *   SHIM_PY_EXECUTABLE  sys.executable of the build environment
 *   SHIM_BUILD_PREFIX   sys.prefix of the build environment
 *   SHIM_PY_STDLIB      ':'-separated stdlib directories (module search path)
 *   SHIM_PY_SITE_DIRS   Python list literal of the build env's site dirs
 *   SHIM_GUID           (optional) the model description's guid, checked at fmi2Instantiate
 *   SHIM_FAST_MODULE    (optional) the FMU's vendored slave_support module: serve the
 *                       stepping calls without pythonfmu (see "served by the shim" below)
 * Compiled with Python.h on the include path (for PyConfig's layout only; no
 * Python symbol is linked: everything is resolved with dlsym).  With
 * -DSHIM_NO_PYTHON_H the shim instead sets PYTHONHOME for the duration of
 * Py_InitializeEx(0) and restores the environment afterwards.
 *
 * cc -shared -fPIC -O2 -fvisibility=hidden -I<python include> -D... fmu_shim.c -ldl -lpthread -lm
 */
#ifndef SHIM_NO_PYTHON_H
#define PY_SSIZE_T_CLEAN
#include <Python.h> /* types and struct layouts only */
#endif

#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <dlfcn.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <wchar.h>

#ifndef SHIM_REAL_BINARY
#error "SHIM_REAL_BINARY must be defined"
#endif
#ifndef SHIM_MODEL_ID
#define SHIM_MODEL_ID "?"
#endif
#ifndef SHIM_LIBPYTHON
#error "SHIM_LIBPYTHON must be defined"
#endif
#ifndef SHIM_PY_VERSION
#error "SHIM_PY_VERSION must be defined"
#endif
#ifndef SHIM_PY_HOME
#error "SHIM_PY_HOME must be defined"
#endif
#ifndef SHIM_PY_EXECUTABLE
#define SHIM_PY_EXECUTABLE ""
#endif
#ifndef SHIM_BUILD_PREFIX
#define SHIM_BUILD_PREFIX SHIM_PY_HOME
#endif
#ifndef SHIM_PY_STDLIB
#define SHIM_PY_STDLIB ""
#endif
#ifndef SHIM_PY_SITE_DIRS
#define SHIM_PY_SITE_DIRS "[]"
#endif

/* ---------------------------------------------------------------- FMI 2.0 types */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;

typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;

typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef void *(*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void *);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);
typedef struct {
    const fmi2CallbackLogger logger;
    const fmi2CallbackAllocateMemory allocateMemory;
    const fmi2CallbackFreeMemory freeMemory;
    const fmi2StepFinished stepFinished;
    const fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

#define FMI2_EXPORT __attribute__((visibility("default")))

/* ------------------------------------------------- table of the real functions */
/* X(name, return type, parameter list, argument list, value if not loaded) */
#define FMI2_FUNCTIONS(X)                                                                                   \
    X(fmi2SetDebugLogging, fmi2Status, (fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]), \
      (c, on, n, cat), fmi2Error)                                                                           \
    X(fmi2SetupExperiment, fmi2Status,                                                                      \
      (fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0, fmi2Boolean stopDef, fmi2Real t1),   \
      (c, tolDef, tol, t0, stopDef, t1), fmi2Error)                                                         \
    X(fmi2EnterInitializationMode, fmi2Status, (fmi2Component c), (c), fmi2Error)                           \
    X(fmi2ExitInitializationMode, fmi2Status, (fmi2Component c), (c), fmi2Error)                            \
    X(fmi2Terminate, fmi2Status, (fmi2Component c), (c), fmi2Error)                                         \
    X(fmi2Reset, fmi2Status, (fmi2Component c), (c), fmi2Error)                                             \
    X(fmi2GetReal, fmi2Status, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]),    \
      (c, vr, n, v), fmi2Error)                                                                             \
    X(fmi2GetInteger, fmi2Status,                                                                           \
      (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]), (c, vr, n, v), fmi2Error) \
    X(fmi2GetBoolean, fmi2Status,                                                                           \
      (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]), (c, vr, n, v), fmi2Error) \
    X(fmi2GetString, fmi2Status, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]), \
      (c, vr, n, v), fmi2Error)                                                                             \
    X(fmi2SetReal, fmi2Status,                                                                              \
      (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]), (c, vr, n, v), fmi2Error) \
    X(fmi2SetInteger, fmi2Status,                                                                           \
      (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]), (c, vr, n, v),     \
      fmi2Error)                                                                                            \
    X(fmi2SetBoolean, fmi2Status,                                                                           \
      (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]), (c, vr, n, v),     \
      fmi2Error)                                                                                            \
    X(fmi2SetString, fmi2Status,                                                                            \
      (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]), (c, vr, n, v),      \
      fmi2Error)                                                                                            \
    X(fmi2GetFMUstate, fmi2Status, (fmi2Component c, fmi2FMUstate * s), (c, s), fmi2Error)                  \
    X(fmi2SetFMUstate, fmi2Status, (fmi2Component c, fmi2FMUstate s), (c, s), fmi2Error)                    \
    X(fmi2FreeFMUstate, fmi2Status, (fmi2Component c, fmi2FMUstate * s), (c, s), fmi2Error)                 \
    X(fmi2SerializedFMUstateSize, fmi2Status, (fmi2Component c, fmi2FMUstate s, size_t * size),             \
      (c, s, size), fmi2Error)                                                                              \
    X(fmi2SerializeFMUstate, fmi2Status, (fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t size),      \
      (c, s, b, size), fmi2Error)                                                                           \
    X(fmi2DeSerializeFMUstate, fmi2Status,                                                                  \
      (fmi2Component c, const fmi2Byte b[], size_t size, fmi2FMUstate * s), (c, b, size, s), fmi2Error)     \
    X(fmi2GetDirectionalDerivative, fmi2Status,                                                             \
      (fmi2Component c, const fmi2ValueReference vu[], size_t nu, const fmi2ValueReference vk[], size_t nk, \
       const fmi2Real dvk[], fmi2Real dvu[]),                                                               \
      (c, vu, nu, vk, nk, dvk, dvu), fmi2Error)                                                             \
    X(fmi2SetRealInputDerivatives, fmi2Status,                                                              \
      (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[],                 \
       const fmi2Real v[]),                                                                                 \
      (c, vr, n, order, v), fmi2Error)                                                                      \
    X(fmi2GetRealOutputDerivatives, fmi2Status,                                                             \
      (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[], fmi2Real v[]),  \
      (c, vr, n, order, v), fmi2Error)                                                                      \
    X(fmi2DoStep, fmi2Status, (fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior),            \
      (c, t, h, noSetPrior), fmi2Error)                                                                     \
    X(fmi2CancelStep, fmi2Status, (fmi2Component c), (c), fmi2Error)                                       \
    X(fmi2GetStatus, fmi2Status, (fmi2Component c, const fmi2StatusKind k, fmi2Status * v), (c, k, v),      \
      fmi2Error)                                                                                            \
    X(fmi2GetRealStatus, fmi2Status, (fmi2Component c, const fmi2StatusKind k, fmi2Real * v), (c, k, v),    \
      fmi2Error)                                                                                            \
    X(fmi2GetIntegerStatus, fmi2Status, (fmi2Component c, const fmi2StatusKind k, fmi2Integer * v),         \
      (c, k, v), fmi2Error)                                                                                 \
    X(fmi2GetBooleanStatus, fmi2Status, (fmi2Component c, const fmi2StatusKind k, fmi2Boolean * v),         \
      (c, k, v), fmi2Error)                                                                                 \
    X(fmi2GetStringStatus, fmi2Status, (fmi2Component c, const fmi2StatusKind k, fmi2String * v),           \
      (c, k, v), fmi2Error)

typedef const char *(*fn_GetStr)(void);
typedef fmi2Component (*fn_Instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                        const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
typedef void (*fn_FreeInstance)(fmi2Component);

static struct {
    fn_GetStr fmi2GetTypesPlatform;
    fn_GetStr fmi2GetVersion;
    fn_Instantiate fmi2Instantiate;
    fn_FreeInstance fmi2FreeInstance;
#define X_FIELD(name, ret, params, args, dflt) ret(*name) params;
    FMI2_FUNCTIONS(X_FIELD)
#undef X_FIELD
} real;

/* pythonfmu's finalizePythonInterpreter(): resets its static PyState pointer. */
static void (*real_finalize)(void);

/* pythonfmu 0.7 resets that (static) pointer from a destructor function that, at
 * exit(), runs after the static object itself was destroyed by the exit handlers:
 * a double free.  Resetting it from an exit handler registered after the real
 * binary was loaded (so it runs before that destructor) makes the late reset a
 * no-op.  Also runs when this shim is dlclosed, which is equally fine. */
static void reset_pythonfmu_state(void)
{
    if (real_finalize) real_finalize();
}

static pthread_mutex_t load_lock = PTHREAD_MUTEX_INITIALIZER;
static int loaded; /* set (release) once `real` is complete */
#define LOADED() __atomic_load_n(&loaded, __ATOMIC_ACQUIRE)

/* ---------------------------------------------------------- Python C API access */
typedef int (*fn_int_void)(void);
typedef const char *(*fn_cstr_void)(void);
typedef int (*fn_RunString)(const char *, void *);
typedef int (*fn_GILEnsure)(void);
typedef void (*fn_GILRelease)(int);
typedef void *(*fn_SaveThread)(void);

static void *pysym(const char *name) { return dlsym(RTLD_DEFAULT, name); }

#define BUILT_AGAINST                                                                              \
    "this FMU (" SHIM_MODEL_ID ") was built against Python " SHIM_PY_VERSION " at prefix " SHIM_PY_HOME \
    " (libpython " SHIM_LIBPYTHON ", build environment " SHIM_BUILD_PREFIX ")"

/* Runs Python source `code` with the GIL held by the caller; 0 on success. */
static int run_python(const char *code)
{
    fn_RunString run = (fn_RunString)pysym("PyRun_SimpleStringFlags");
    return run ? run(code, NULL) : -1;
}

/* Own interpreter: site.addsitedir (honours .pth files) every recorded dir that
 * exists, then fail (-> warning) if one is missing.  Binds no name in __main__. */
static const char own_site_code[] =
    "(lambda site, os, D: ([site.addsitedir(d) for d in D if os.path.isdir(d)], [os.stat(d) for d in D]))"
    "(__import__('site'), __import__('os'), " SHIM_PY_SITE_DIRS ")\n";
static const char host_site_code[] =
    "(lambda sys: [sys.path.append(d) for d in " SHIM_PY_SITE_DIRS " if d not in sys.path])"
    "(__import__('sys'))\n";

#ifndef SHIM_NO_PYTHON_H
/* Isolated PyConfig: nothing from the host's environment (PYTHONPATH, ...). */
static int init_interpreter(char *err, size_t errlen)
{
    typedef void (*fn_PreInit)(PyPreConfig *);
    typedef PyStatus (*fn_PreInitialize)(const PyPreConfig *);
    typedef void (*fn_ConfigInit)(PyConfig *);
    typedef PyStatus (*fn_SetBytes)(PyConfig *, wchar_t **, const char *);
    typedef PyStatus (*fn_Append)(PyWideStringList *, const wchar_t *);
    typedef wchar_t *(*fn_Decode)(const char *, size_t *);
    typedef void (*fn_RawFree)(void *);
    typedef PyStatus (*fn_InitFromConfig)(const PyConfig *);
    typedef void (*fn_Clear)(PyConfig *);
    typedef int (*fn_Exception)(PyStatus);

    fn_PreInit preinit_isolated = (fn_PreInit)pysym("PyPreConfig_InitIsolatedConfig");
    fn_PreInitialize preinitialize = (fn_PreInitialize)pysym("Py_PreInitialize");
    fn_ConfigInit config_isolated = (fn_ConfigInit)pysym("PyConfig_InitIsolatedConfig");
    fn_SetBytes set_bytes = (fn_SetBytes)pysym("PyConfig_SetBytesString");
    fn_Append append = (fn_Append)pysym("PyWideStringList_Append");
    fn_Decode decode = (fn_Decode)pysym("Py_DecodeLocale");
    fn_RawFree raw_free = (fn_RawFree)pysym("PyMem_RawFree");
    fn_InitFromConfig init_from_config = (fn_InitFromConfig)pysym("Py_InitializeFromConfig");
    fn_Clear clear = (fn_Clear)pysym("PyConfig_Clear");
    fn_Exception is_exc = (fn_Exception)pysym("PyStatus_Exception");
    if (!preinit_isolated || !preinitialize || !config_isolated || !set_bytes || !append || !decode ||
        !raw_free || !init_from_config || !clear || !is_exc) {
        snprintf(err, errlen, "the Python in this process lacks the PyConfig API; %s", BUILT_AGAINST);
        return -1;
    }

    PyStatus st;
    PyPreConfig pre;
    preinit_isolated(&pre);
    pre.utf8_mode = 1; /* UTF-8 paths; does not touch the host's locale */
    st = preinitialize(&pre);
    if (is_exc(st)) goto fail;

    PyConfig config;
    config_isolated(&config);
    config.install_signal_handlers = 0; /* leave SIGINT & co. to the host */
    config.site_import = 0;             /* site dirs added below, as recorded */
    config.user_site_directory = 0;
    /* As in the build environment: sys.prefix = its prefix (a venv), base = home. */
    wchar_t **fields[] = {&config.base_prefix, &config.base_exec_prefix, &config.prefix,
                          &config.exec_prefix};
    const char *values[] = {SHIM_PY_HOME, SHIM_PY_HOME, SHIM_BUILD_PREFIX, SHIM_BUILD_PREFIX};
    for (size_t i = 0; i < sizeof fields / sizeof fields[0]; i++) {
        st = set_bytes(&config, fields[i], values[i]);
        if (is_exc(st)) goto fail_clear;
    }
    if (!SHIM_PY_STDLIB[0]) { /* no recorded stdlib dirs: let Python derive them from home */
        st = set_bytes(&config, &config.home, SHIM_PY_HOME);
        if (is_exc(st)) goto fail_clear;
    }
    if (SHIM_PY_EXECUTABLE[0]) {
        st = set_bytes(&config, &config.program_name, SHIM_PY_EXECUTABLE);
        if (is_exc(st)) goto fail_clear;
        st = set_bytes(&config, &config.executable, SHIM_PY_EXECUTABLE);
        if (is_exc(st)) goto fail_clear;
    }
    if (SHIM_PY_STDLIB[0]) {
        char *paths = strdup(SHIM_PY_STDLIB), *save = NULL;
        config.module_search_paths_set = 1;
        for (char *p = strtok_r(paths, ":", &save); p; p = strtok_r(NULL, ":", &save)) {
            wchar_t *w = decode(p, NULL);
            if (!w) continue;
            st = append(&config.module_search_paths, w);
            raw_free(w);
            if (is_exc(st)) {
                free(paths);
                goto fail_clear;
            }
        }
        free(paths);
    }
    st = init_from_config(&config);
    clear(&config);
    if (is_exc(st)) goto fail;
    return 0;

fail_clear:
    clear(&config);
fail:
    snprintf(err, errlen, "Python initialisation failed in %s: %s; %s", st.func ? st.func : "?",
             st.err_msg ? st.err_msg : "?", BUILT_AGAINST);
    return -1;
}
#else
/* Fallback without Python.h: PYTHONHOME during Py_InitializeEx(0) only. */
static int init_interpreter(char *err, size_t errlen)
{
    typedef void (*fn_InitEx)(int);
    fn_InitEx init_ex = (fn_InitEx)pysym("Py_InitializeEx");
    fn_int_void is_init = (fn_int_void)pysym("Py_IsInitialized");
    static const char *vars[] = {"PYTHONHOME", "PYTHONPATH", "PYTHONNOUSERSITE", "PYTHONSTARTUP"};
    char *saved[4];
    if (!init_ex) {
        snprintf(err, errlen, "Py_InitializeEx not found; %s", BUILT_AGAINST);
        return -1;
    }
    for (int i = 0; i < 4; i++) {
        const char *v = getenv(vars[i]);
        saved[i] = v ? strdup(v) : NULL;
    }
    setenv("PYTHONHOME", SHIM_PY_HOME, 1);
    unsetenv("PYTHONPATH");
    setenv("PYTHONNOUSERSITE", "1", 1);
    unsetenv("PYTHONSTARTUP");
    init_ex(0); /* 0: no signal handlers */
    for (int i = 0; i < 4; i++) {
        if (saved[i]) setenv(vars[i], saved[i], 1); else unsetenv(vars[i]);
        free(saved[i]);
    }
    if (!is_init()) {
        snprintf(err, errlen, "Python initialisation failed; %s", BUILT_AGAINST);
        return -1;
    }
    return 0;
}
#endif

/* Directory of this shared object, with a trailing '/'. */
static int own_dir(char *buf, size_t len)
{
    Dl_info info;
    if (!dladdr((void *)&own_dir, &info) || !info.dli_fname) return -1;
    const char *slash = strrchr(info.dli_fname, '/');
    size_t n = slash ? (size_t)(slash - info.dli_fname + 1) : 0;
    if (n + 1 > len) return -1;
    memcpy(buf, info.dli_fname, n);
    buf[n] = '\0';
    return 0;
}

/* Checks "X.Y" of Py_GetVersion() against SHIM_PY_VERSION. */
static int version_matches(const char *v)
{
    size_t n = strlen(SHIM_PY_VERSION);
    return v && strncmp(v, SHIM_PY_VERSION, n) == 0 && (v[n] < '0' || v[n] > '9');
}

/* Loads Python (if needed), the real binary and resolves it; 0 on success. */
static int ensure_loaded(char *err, size_t errlen, int *warned)
{
    char path[4096];
    void *lib;
    int rc = -1;

    if (LOADED()) return 0;
    pthread_mutex_lock(&load_lock);
    if (loaded) {
        rc = 0;
        goto out;
    }

    /* 1. The Python C API in the process, else the recorded libpython. */
    if (!pysym("Py_IsInitialized")) {
        if (!dlopen(SHIM_LIBPYTHON, RTLD_NOW | RTLD_GLOBAL)) {
            const char *why = dlerror();
            snprintf(err, errlen, "cannot load libpython '%s' (%s); %s. Install Python " SHIM_PY_VERSION
                     " at that prefix (with the build environment's packages) or rebuild the FMU here.",
                     SHIM_LIBPYTHON, why ? why : "?", BUILT_AGAINST);
            goto out;
        }
    }
    fn_int_void is_initialized = (fn_int_void)pysym("Py_IsInitialized");
    fn_cstr_void get_version = (fn_cstr_void)pysym("Py_GetVersion");
    if (!is_initialized || !get_version) {
        snprintf(err, errlen, "the Python C API is not visible after loading '%s'; %s", SHIM_LIBPYTHON,
                 BUILT_AGAINST);
        goto out;
    }

    /* 2. Version of the Python now in the process. */
    const char *version = get_version();
    if (!version_matches(version)) {
        snprintf(err, errlen, "Python version mismatch: the process has Python %.20s; %s", version ? version : "?",
                 BUILT_AGAINST);
        goto out;
    }

    /* 3. The real pythonfmu binary, next to this file. */
    if (own_dir(path, sizeof path) != 0 ||
        strlen(path) + strlen(SHIM_REAL_BINARY) + 1 > sizeof path) {
        snprintf(err, errlen, "cannot locate the shim's own directory");
        goto out;
    }
    strcat(path, SHIM_REAL_BINARY);
    lib = dlopen(path, RTLD_NOW | RTLD_LOCAL); /* never closed: pythonfmu keeps Python state */
    if (!lib) {
        const char *why = dlerror();
        snprintf(err, errlen, "cannot load the pythonfmu binary '%s' (%s); %s", path, why ? why : "?",
                 BUILT_AGAINST);
        goto out;
    }
#define RESOLVE(name)                                                                                   \
    do {                                                                                                \
        *(void **)(&real.name) = dlsym(lib, #name);                                                     \
        if (!real.name) {                                                                               \
            snprintf(err, errlen, "the pythonfmu binary '%s' does not export %s", path, #name);         \
            goto out;                                                                                   \
        }                                                                                               \
    } while (0);
    RESOLVE(fmi2GetTypesPlatform)
    RESOLVE(fmi2GetVersion)
    RESOLVE(fmi2Instantiate)
    RESOLVE(fmi2FreeInstance)
#define X_RESOLVE(name, ret, params, args, dflt) RESOLVE(name)
    FMI2_FUNCTIONS(X_RESOLVE)
#undef X_RESOLVE
#undef RESOLVE
    *(void **)(&real_finalize) = dlsym(lib, "finalizePythonInterpreter");
    if (real_finalize) atexit(reset_pythonfmu_state);

    /* 4. The interpreter: our own (configured as recorded) or the host's. */
    if (!is_initialized()) {
        if (init_interpreter(err, errlen) != 0) goto out;
        if (run_python(own_site_code) != 0) *warned = 1;
        ((fn_SaveThread)pysym("PyEval_SaveThread"))(); /* release the GIL for pythonfmu's threads */
    } else {
        fn_GILEnsure ensure = (fn_GILEnsure)pysym("PyGILState_Ensure");
        fn_GILRelease release = (fn_GILRelease)pysym("PyGILState_Release");
        if (ensure && release) {
            int g = ensure();
            if (run_python(host_site_code) != 0) *warned = 1;
            release(g);
        }
    }
    __atomic_store_n(&loaded, 1, __ATOMIC_RELEASE);
    rc = 0;
out:
    pthread_mutex_unlock(&load_lock);
    return rc;
}

static void report(const fmi2CallbackFunctions *functions, fmi2String instanceName, fmi2Status status,
                   const char *category, const char *msg)
{
    char buf[8192];
    size_t j = 0;
    /* The message is a printf format for the host: escape '%'. */
    for (const char *p = msg; *p && j + 2 < sizeof buf; p++) {
        if (*p == '%') buf[j++] = '%';
        buf[j++] = *p;
    }
    buf[j] = '\0';
    if (functions && functions->logger)
        functions->logger(functions->componentEnvironment, instanceName ? instanceName : "", status, category,
                          buf);
    else
        fprintf(stderr, "%s: %s\n", instanceName ? instanceName : SHIM_MODEL_ID, msg);
}

/* ------------------------------------------- one module cache, many extractions */
/*
 * pythonfmu imports the slave module named in resources/slavemodule.txt after
 * putting this instance's resources/ first on sys.path; the module cache is
 * shared by the whole process.  When the same FMU is extracted twice (fmpy's
 * simulate_fmu extracts to a new temporary folder each time and deletes it
 * afterwards), the second instance would get the modules of the first
 * extraction, whose files may be gone (data files read lazily then fail).
 * Before each fmi2Instantiate the shim therefore drops from sys.modules every
 * module loaded from another extraction's resources/ folder whose slave module
 * has this FMU's name: the new instance imports its own copy; instances of the
 * other extraction keep the module objects they hold.
 */
static const char purge_source[] =
    "'''\n"
    "import os, sys\n"
    "res = os.path.realpath(RES)\n"
    "try:\n"
    "    with open(os.path.join(res, 'slavemodule.txt')) as f:\n"
    "        name = f.readline().strip()\n"
    "except OSError:\n"
    "    name = ''\n"
    "old = getattr(sys.modules.get(name), '__file__', None) if name else None\n"
    "if isinstance(old, str):\n"
    "    old = os.path.dirname(os.path.realpath(old))\n"
    "    if old != res:\n"
    "        for n, m in list(sys.modules.items()):\n"
    "            try:\n"
    "                f = getattr(m, '__file__', None)\n"
    "            except Exception:\n"
    "                continue\n"
    "            if isinstance(f, str) and os.path.realpath(f).startswith(old + os.sep):\n"
    "                del sys.modules[n]\n"
    "'''";

/* Runs purge_source for the resources folder pythonfmu derives from `location`
 * (first "file://" removed, "%20" -> " ", as pythonfmu does). */
static void purge_other_extractions(const char *location)
{
    fn_GILEnsure ensure = (fn_GILEnsure)pysym("PyGILState_Ensure");
    fn_GILRelease release = (fn_GILRelease)pysym("PyGILState_Release");
    size_t n = strlen(location);
    char *code = malloc(sizeof purge_source + 2 * n + 256);
    if (!ensure || !release || !code) {
        free(code);
        return;
    }
    char *p = code;
    p += sprintf(p, "exec(%s, {'RES': bytes.fromhex('", purge_source);
    for (size_t i = 0; i < n; i++) p += sprintf(p, "%02x", (unsigned char)location[i]);
    sprintf(p, "').decode('utf-8', 'surrogateescape').replace('file://', '', 1).replace('%%20', ' ')})\n");
    int g = ensure();
    run_python(code); /* a failure prints a traceback and changes nothing */
    release(g);
    free(code);
}

/* ------------------------------------------------------ per-instance discipline */
/*
 * pythonfmu checks no FMI calling sequence and can only answer fmi2OK,
 * fmi2Discard or fmi2Fatal.  The shim wraps every instance (the fmi2Component
 * the host sees is a `struct shim_instance`) and enforces the FMI 2.0
 * co-simulation state machine before anything reaches pythonfmu:
 *
 *   instantiated --SetupExperiment/EnterInitializationMode--> initialization mode
 *   initialization mode --ExitInitializationMode--> initialized (stepping)
 *   initialized --Terminate--> terminated;   any --Reset--> instantiated
 *   a call answered with fmi2Error --> error; with fmi2Fatal --> fatal
 *
 * A wrong call is answered with fmi2Error (the instance enters the error state)
 * and a message through the instance's logger naming the function, the
 * instance and the values.  In the error state only fmi2GetXXX, fmi2SetFMUstate,
 * fmi2FreeFMUstate, (de)serialization, fmi2SetDebugLogging, fmi2Reset and
 * fmi2FreeInstance are possible.  In the fatal state (a Python exception inside
 * pythonfmu, after which pythonfmu's objects are released and any further call
 * into it would crash) every call is answered with fmi2Fatal without reaching
 * pythonfmu, and fmi2FreeInstance releases only the shim's own record.
 *
 * The shim keeps the FMU's time t: set by fmi2SetupExperiment (0 if the host
 * skips it), t + h after a successful fmi2DoStep(t, h), saved with every
 * FMUstate (and in its serialized bytes) and restored by fmi2SetFMUstate,
 * cleared by fmi2Reset.  fmi2DoStep(t, h) needs t == the FMU's time (up to
 * 1e-9 max(1, |time|), the tolerance of the Python-side check) and a positive
 * finite h.
 */
enum { M_INSTANTIATED, M_INIT, M_INITIALIZED, M_TERMINATED, M_ERROR, M_FATAL };
static const char *const mode_names[] = {"instantiated", "initialization mode", "initialized",
                                         "terminated", "error", "fatal"};
#define BIT(m) (1u << (m))
#define ANY_BUT_FATAL (BIT(M_INSTANTIATED) | BIT(M_INIT) | BIT(M_INITIALIZED) | BIT(M_TERMINATED) | BIT(M_ERROR))
#define SHIM_MAGIC 0x50554d41u /* "PUMA" */

typedef struct {
    fmi2FMUstate state;
    double time;
    int time_known;
    int mode;
} saved_state;

typedef struct { /* one Real of the slave: element `index` of the Python list `list` */
    void *list;
    long index;
    int settable; /* an input without an on_set hook */
} fast_slot;

struct shim_instance {
    unsigned magic;
    fmi2Component real; /* pythonfmu's component */
    char *name;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    int mode;
    double time;
    int time_known;
    saved_state *states;
    size_t nstates, capacity;
    /* served by the shim (SHIM_FAST_MODULE); all NULL/0 when not */
    void *do_step, *log_queue, *drain_log; /* the slave's bound do_step, pythonfmu's log list, drain */
    fast_slot *slots;                       /* indexed by value reference */
    size_t nslots;
    int dirty;         /* a value was set through pythonfmu since the last served doStep */
    int fatal_served;  /* the fatal exception came from a served doStep: pythonfmu is intact */
    int log_on;        /* pythonfmu's debug-logging switch and categories, mirrored */
    char **categories;
    size_t ncategories;
};
typedef struct shim_instance shim_instance;

/* Serialized FMUstate: this header, then pythonfmu's bytes. */
#define STATE_HEADER_SIZE 32
static const char state_magic[8] = {'P', 'C', 'S', 'H', 'I', 'M', '0', '1'};

/* Passes `msg` to the host's logger (or stderr without one), '%' escaped: the host sees a format. */
static void emit(shim_instance *s, fmi2Status status, const char *category, const char *msg)
{
    char buf[8192];
    size_t j = 0;
    for (const char *p = msg; *p && j + 2 < sizeof buf; p++) {
        if (*p == '%') buf[j++] = '%';
        buf[j++] = *p;
    }
    buf[j] = '\0';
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
    emit(s, status, category, msg);
}

static void shim_log(shim_instance *s, fmi2Status status, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    shim_vlog(s, status, fmt, ap);
    va_end(ap);
}

/* Answers a call that must not reach pythonfmu: fmi2Error (and the error state),
 * or fmi2Fatal if the instance is already in the fatal state. */
static fmi2Status refuse(shim_instance *s, const char *func, const char *fmt, ...)
{
    char reason[3072];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(reason, sizeof reason, fmt, ap);
    va_end(ap);
    if (s->mode == M_FATAL) {
        shim_log(s, fmi2Fatal, "%s refused for instance '%s' (" SHIM_MODEL_ID "): %s", func, s->name, reason);
        return fmi2Fatal;
    }
    s->mode = M_ERROR;
    shim_log(s, fmi2Error, "%s refused with fmi2Error for instance '%s' (" SHIM_MODEL_ID "): %s; the instance "
             "is now in the error state (possible: fmi2SetFMUstate, fmi2Reset, fmi2FreeInstance)", func, s->name,
             reason);
    return fmi2Error;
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

/* 0 if the call may proceed in the current mode, else the refusal's status. */
static int check_mode(shim_instance *s, const char *func, unsigned allowed, fmi2Status *out)
{
    if (allowed & BIT(s->mode)) return 0;
    if (s->mode == M_FATAL)
        *out = refuse(s, func, "the instance is in the fatal state (an earlier call failed with fmi2Fatal); "
                      "only fmi2FreeInstance may be called");
    else
        *out = refuse(s, func, "not allowed in the %s state", mode_names[s->mode]);
    return 1;
}

/* The mode after the forwarded call `func` answered `st`. */
static fmi2Status track(shim_instance *s, const char *func, fmi2Status st)
{
    if (st == fmi2Fatal) {
        s->mode = M_FATAL;
        shim_log(s, fmi2Fatal, "%s failed with fmi2Fatal for instance '%s' (" SHIM_MODEL_ID "): the Python slave "
                 "raised an exception (pythonfmu logs its text when logging is on: loggingOn in fmi2Instantiate or "
                 "fmi2SetDebugLogging); the instance is unusable, only fmi2FreeInstance may be called", func,
                 s->name);
    } else if (st == fmi2Error && s->mode != M_FATAL) {
        s->mode = M_ERROR;
    }
    return st;
}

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
    *rec = s->states[--s->nstates];
}

/* -------------------------------------------------------------- served by the shim
 * With SHIM_FAST_MODULE (an FMU whose slave is built on fmu_src/slave_support.py),
 * the calls of the stepping loop of an initialized instance do not go through
 * pythonfmu, whose C++ layer builds Python lists of value references and values
 * and calls a Python method for every fmi2GetReal/fmi2SetReal:
 *   fmi2GetReal   reads the floats straight from the slave's declared lists;
 *   fmi2SetReal   of inputs (without on_set hook) writes them there;
 *   fmi2DoStep    calls the slave's do_step(t, h) and forwards its log messages as
 *                 pythonfmu does (only with debug logging on, filtered by category);
 *                 True gives fmi2OK, False fmi2Discard, an exception fmi2Fatal.
 * Right after pythonfmu instantiated (or reset) the slave, the shim asks
 * slave_support.shim_interface(instance name) for its do_step, log queue and lists.
 * Everything else, any value reference outside the lists, every call outside the
 * initialized state, and every get after a value was set through pythonfmu (until
 * the next doStep: a slave may derive data lazily after a set) goes to pythonfmu.
 * Results are those of pythonfmu's path bit for bit (tests/test_native_fast.py). */
#ifdef SHIM_FAST_MODULE
typedef void PyObj;
static struct {
    int (*GILEnsure)(void);
    void (*GILRelease)(int);
    PyObj *(*ImportModule)(const char *);
    PyObj *(*GetAttrString)(PyObj *, const char *);
    PyObj *(*CallNoArgs)(PyObj *);
    PyObj *(*CallFunctionObjArgs)(PyObj *, ...);
    PyObj *(*FloatFromDouble)(double);
    double (*FloatAsDouble)(PyObj *);
    ptrdiff_t (*ListSize)(PyObj *);
    PyObj *(*ListGetItem)(PyObj *, ptrdiff_t);
    int (*ListSetItem)(PyObj *, ptrdiff_t, PyObj *);
    ptrdiff_t (*TupleSize)(PyObj *);
    PyObj *(*TupleGetItem)(PyObj *, ptrdiff_t);
    long (*LongAsLong)(PyObj *);
    int (*IsTrue)(PyObj *);
    const char *(*UnicodeAsUTF8)(PyObj *);
    PyObj *(*UnicodeFromString)(const char *);
    PyObj *(*Str)(PyObj *);
    PyObj *(*ErrOccurred)(void);
    void (*ErrFetch)(PyObj **, PyObj **, PyObj **);
    void (*ErrNormalize)(PyObj **, PyObj **, PyObj **);
    void (*ErrClear)(void);
    void (*IncRef)(PyObj *);
    void (*DecRef)(PyObj *);
    PyObj *None;
    int ok;
} py;
static pthread_once_t py_once = PTHREAD_ONCE_INIT;

static void resolve_py(void)
{
#define PY(field, symbol) *(void **)(&py.field) = pysym(symbol); if (!py.field) return;
    PY(GILEnsure, "PyGILState_Ensure") PY(GILRelease, "PyGILState_Release")
    PY(ImportModule, "PyImport_ImportModule") PY(GetAttrString, "PyObject_GetAttrString")
    PY(CallNoArgs, "PyObject_CallNoArgs") PY(CallFunctionObjArgs, "PyObject_CallFunctionObjArgs")
    PY(FloatFromDouble, "PyFloat_FromDouble") PY(FloatAsDouble, "PyFloat_AsDouble")
    PY(ListSize, "PyList_Size") PY(ListGetItem, "PyList_GetItem") PY(ListSetItem, "PyList_SetItem")
    PY(TupleSize, "PyTuple_Size") PY(TupleGetItem, "PyTuple_GetItem") PY(LongAsLong, "PyLong_AsLong")
    PY(IsTrue, "PyObject_IsTrue") PY(UnicodeAsUTF8, "PyUnicode_AsUTF8")
    PY(UnicodeFromString, "PyUnicode_FromString") PY(Str, "PyObject_Str")
    PY(ErrOccurred, "PyErr_Occurred") PY(ErrFetch, "PyErr_Fetch") PY(ErrNormalize, "PyErr_NormalizeException")
    PY(ErrClear, "PyErr_Clear") PY(IncRef, "Py_IncRef") PY(DecRef, "Py_DecRef") PY(None, "_Py_NoneStruct")
#undef PY
    py.ok = 1;
}

/* Drops what the shim holds of the slave (GIL held by the caller). */
static void fast_drop(shim_instance *s)
{
    for (size_t k = 0; k < s->nslots; k++)
        if (s->slots[k].list) py.DecRef(s->slots[k].list);
    free(s->slots);
    s->slots = NULL;
    s->nslots = 0;
    if (s->do_step) py.DecRef(s->do_step);
    if (s->log_queue) py.DecRef(s->log_queue);
    if (s->drain_log) py.DecRef(s->drain_log);
    s->do_step = s->log_queue = s->drain_log = NULL;
}

/* The slave's lists, from shim_interface(name) = (do_step, log_queue, drain_log, ((vr, list, index, settable), ...)). */
static int fast_take(shim_instance *s, PyObj *iface)
{
    PyObj *table = py.TupleGetItem(iface, 3);
    ptrdiff_t n = table ? py.TupleSize(table) : -1;
    size_t top = 0;
    if (n < 0) return -1;
    for (ptrdiff_t k = 0; k < n; k++) {
        long vr = py.LongAsLong(py.TupleGetItem(py.TupleGetItem(table, k), 0));
        if (vr < 0 || vr > 1000000) return -1;
        if ((size_t)vr + 1 > top) top = (size_t)vr + 1;
    }
    s->slots = calloc(top ? top : 1, sizeof *s->slots);
    if (!s->slots) return -1;
    s->nslots = top;
    for (ptrdiff_t k = 0; k < n; k++) {
        PyObj *row = py.TupleGetItem(table, k);
        fast_slot *slot = &s->slots[py.LongAsLong(py.TupleGetItem(row, 0))];
        if (slot->list) py.DecRef(slot->list);
        slot->list = py.TupleGetItem(row, 1);
        py.IncRef(slot->list);
        slot->index = py.LongAsLong(py.TupleGetItem(row, 2));
        slot->settable = py.IsTrue(py.TupleGetItem(row, 3)) == 1;
    }
    s->do_step = py.TupleGetItem(iface, 0);
    s->log_queue = py.TupleGetItem(iface, 1);
    s->drain_log = py.TupleGetItem(iface, 2);
    py.IncRef(s->do_step);
    py.IncRef(s->log_queue);
    py.IncRef(s->drain_log);
    return py.ErrOccurred() ? -1 : 0;
}

/* After pythonfmu made a new slave object (fmi2Instantiate, fmi2Reset): take its lists. */
static void fast_claim(shim_instance *s)
{
    pthread_once(&py_once, resolve_py);
    if (!py.ok) return;
    int g = py.GILEnsure();
    fast_drop(s);
    PyObj *module = py.ImportModule(SHIM_FAST_MODULE);
    PyObj *fn = module ? py.GetAttrString(module, "shim_interface") : NULL;
    PyObj *name = fn ? py.UnicodeFromString(s->name) : NULL;
    PyObj *iface = name ? py.CallFunctionObjArgs(fn, name, NULL) : NULL;
    if (!iface || iface == py.None || py.TupleSize(iface) != 4 || fast_take(s, iface) != 0) {
        if (py.ErrOccurred()) py.ErrClear();
        fast_drop(s);
        shim_log(s, fmi2Warning, "instance '%s' (" SHIM_MODEL_ID "): " SHIM_FAST_MODULE ".shim_interface() gave "
                 "no slave; every call goes through pythonfmu", s->name);
    }
    if (iface) py.DecRef(iface);
    if (name) py.DecRef(name);
    if (fn) py.DecRef(fn);
    if (module) py.DecRef(module);
    py.GILRelease(g);
}

static void fast_release(shim_instance *s)
{
    if (!py.ok || !(s->do_step || s->slots)) return;
    int g = py.GILEnsure();
    fast_drop(s);
    py.GILRelease(g);
}

#define SERVED(s) ((s)->do_step && (s)->mode == M_INITIALIZED)

/* 1 if `vr` are all in the slave's lists (and settable ones, for a set). */
static int fast_covers(const shim_instance *s, const fmi2ValueReference vr[], size_t n, int for_set)
{
    for (size_t i = 0; i < n; i++)
        if (vr[i] >= s->nslots || !s->slots[vr[i]].list || (for_set && !s->slots[vr[i]].settable)) return 0;
    return 1;
}

/* fmi2GetReal served: 1 done, 0 not served (nothing to undo). */
static int fast_get(shim_instance *s, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{
    if (!SERVED(s) || s->dirty || !fast_covers(s, vr, n, 0)) return 0;
    int g = py.GILEnsure(), done = 1;
    for (size_t i = 0; i < n && done; i++) {
        const fast_slot *slot = &s->slots[vr[i]];
        PyObj *item = py.ListGetItem(slot->list, slot->index);
        double x = item ? py.FloatAsDouble(item) : -1.0;
        if (x == -1.0 && py.ErrOccurred()) {
            py.ErrClear();
            done = 0;
        }
        v[i] = x;
    }
    py.GILRelease(g);
    return done;
}

/* fmi2SetReal served: 1 done, 0 not served (pythonfmu then sets every value again). */
static int fast_set(shim_instance *s, const fmi2ValueReference vr[], size_t n, const fmi2Real v[])
{
    if (!SERVED(s) || !fast_covers(s, vr, n, 1)) return 0;
    int g = py.GILEnsure(), done = 1;
    for (size_t i = 0; i < n && done; i++) {
        const fast_slot *slot = &s->slots[vr[i]];
        PyObj *x = py.FloatFromDouble(v[i]);
        if (!x || py.ListSetItem(slot->list, slot->index, x) != 0) { /* SetItem takes x even on failure */
            py.ErrClear();
            done = 0;
        }
    }
    py.GILRelease(g);
    return done;
}

static int category_enabled(const shim_instance *s, const char *category)
{
    if (!s->log_on) return 0;
    if (s->ncategories == 0) return 1;
    for (size_t k = 0; k < s->ncategories; k++)
        if (strcmp(s->categories[k], category) == 0) return 1;
    return 0;
}

/* Forwards and empties the slave's pending log messages (GIL held). */
static void fast_flush_log(shim_instance *s)
{
    if (py.ListSize(s->log_queue) <= 0) return;
    PyObj *messages = py.CallNoArgs(s->drain_log);
    ptrdiff_t n = messages ? py.ListSize(messages) : -1;
    for (ptrdiff_t k = 0; k < n; k++) {
        PyObj *m = py.ListGetItem(messages, k);
        fmi2Status status = (fmi2Status)py.LongAsLong(py.TupleGetItem(m, 0));
        const char *category = py.UnicodeAsUTF8(py.TupleGetItem(m, 1));
        const char *text = py.UnicodeAsUTF8(py.TupleGetItem(m, 2));
        if (category && text && category_enabled(s, category))
            emit(s, status, *category ? category : NULL, text);
    }
    if (messages) py.DecRef(messages);
    if (py.ErrOccurred()) py.ErrClear();
}

/* "Type: text" of the pending exception, which is cleared (GIL held). */
static void fast_exception_text(char *buf, size_t len)
{
    PyObj *type = NULL, *value = NULL, *tb = NULL;
    py.ErrFetch(&type, &value, &tb);
    py.ErrNormalize(&type, &value, &tb);
    PyObj *name = type ? py.GetAttrString(type, "__name__") : NULL;
    PyObj *text = value ? py.Str(value) : NULL;
    const char *n = name ? py.UnicodeAsUTF8(name) : NULL, *t = text ? py.UnicodeAsUTF8(text) : NULL;
    snprintf(buf, len, "%s: %s", n ? n : "exception", t ? t : "?");
    if (py.ErrOccurred()) py.ErrClear();
    PyObj *held[] = {name, text, type, value, tb};
    for (size_t k = 0; k < sizeof held / sizeof *held; k++)
        if (held[k]) py.DecRef(held[k]);
}

/* fmi2DoStep served (the caller checked the calling sequence and time). */
static fmi2Status fast_do_step(shim_instance *s, fmi2Real t, fmi2Real h)
{
    char why[2048] = "";
    int g = py.GILEnsure();
    PyObj *pt = py.FloatFromDouble(t), *ph = py.FloatFromDouble(h);
    PyObj *r = pt && ph ? py.CallFunctionObjArgs(s->do_step, pt, ph, NULL) : NULL;
    int truth = r ? py.IsTrue(r) : -1;
    if (truth < 0) fast_exception_text(why, sizeof why);
    if (r) py.DecRef(r);
    if (pt) py.DecRef(pt);
    if (ph) py.DecRef(ph);
    fast_flush_log(s);
    py.GILRelease(g);
    if (truth < 0) {
        s->mode = M_FATAL;
        s->fatal_served = 1;
        shim_log(s, fmi2Fatal, "fmi2DoStep(t = %.17g, h = %.17g) failed with fmi2Fatal for instance '%s' "
                 "(" SHIM_MODEL_ID "): the Python slave raised %s; the instance is unusable, only "
                 "fmi2FreeInstance may be called", t, h, s->name, why);
        return fmi2Fatal;
    }
    if (truth == 0) return fmi2Discard; /* the slave kept its state and time, and logged why */
    s->dirty = 0;
    return fmi2OK;
}
#else
#define SERVED(s) 0
static void fast_claim(shim_instance *s) { (void)s; }
static void fast_release(shim_instance *s) { (void)s; }
static int fast_get(shim_instance *s, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{ (void)s; (void)vr; (void)n; (void)v; return 0; }
static int fast_set(shim_instance *s, const fmi2ValueReference vr[], size_t n, const fmi2Real v[])
{ (void)s; (void)vr; (void)n; (void)v; return 0; }
static fmi2Status fast_do_step(shim_instance *s, fmi2Real t, fmi2Real h) { (void)s; (void)t; (void)h; return fmi2Error; }
#endif

/* Mirrors pythonfmu's debug-logging switch (for the served doStep's messages). */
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

#define INSTANCE_OR_ERROR(func)                    \
    shim_instance *s = instance_of(c, func);       \
    if (!s) return fmi2Error;                      \
    fmi2Status refused_;                           \
    (void)refused_
#define REQUIRE(func, allowed) \
    if (check_mode(s, func, (allowed), &refused_)) return refused_

/* ------------------------------------------------------------ exported FMI API */
FMI2_EXPORT const char *fmi2GetTypesPlatform(void) { return LOADED() ? real.fmi2GetTypesPlatform() : "default"; }

FMI2_EXPORT const char *fmi2GetVersion(void) { return LOADED() ? real.fmi2GetVersion() : "2.0"; }

FMI2_EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                          fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn)
{
    char err[4096] = "";
    int warned = 0;
    /* pythonfmu dereferences all of these unchecked */
    if (!functions || !functions->logger || !functions->allocateMemory || !functions->freeMemory ||
        !instanceName || !fmuResourceLocation) {
        report(functions, instanceName, fmi2Error, "logStatusError",
               "fmi2Instantiate refused: instanceName, fmuResourceLocation and the callbacks logger, "
               "allocateMemory and freeMemory must not be NULL");
        return NULL;
    }
#ifdef SHIM_GUID
    if (!fmuGUID || strcmp(fmuGUID, SHIM_GUID) != 0) {
        snprintf(err, sizeof err, "fmi2Instantiate refused: GUID '%.200s' does not match the model description's "
                 "'%s' of " SHIM_MODEL_ID, fmuGUID ? fmuGUID : "(null)", SHIM_GUID);
        report(functions, instanceName, fmi2Error, "logStatusError", err);
        return NULL;
    }
#endif
    if (ensure_loaded(err, sizeof err, &warned) != 0) {
        report(functions, instanceName, fmi2Error, "logStatusError", err);
        return NULL;
    }
    if (warned)
        report(functions, instanceName, fmi2Warning, "logStatusWarning",
               "not every site dir of the build environment is usable on this machine: " SHIM_PY_SITE_DIRS
               "; imports of the FMU's packages may fail");
    shim_instance *s = calloc(1, sizeof *s);
    char *name = strdup(instanceName);
    if (!s || !name) {
        free(s);
        free(name);
        report(functions, instanceName, fmi2Error, "logStatusError", "fmi2Instantiate: out of memory");
        return NULL;
    }
    purge_other_extractions(fmuResourceLocation);
    fmi2Component r = real.fmi2Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation, functions,
                                           visible, loggingOn);
    if (!r) {
        free(s);
        free(name);
        return NULL;
    }
    s->magic = SHIM_MAGIC;
    s->real = r;
    s->name = name;
    s->logger = functions->logger;
    s->env = functions->componentEnvironment;
    s->mode = M_INSTANTIATED;
    remember_logging(s, loggingOn, 0, NULL);
    fast_claim(s);
    return s;
}

FMI2_EXPORT void fmi2FreeInstance(fmi2Component c)
{
    shim_instance *s = (shim_instance *)c;
    if (!s) return; /* FMI 2.0: a NULL component is ignored */
    if (s->magic != SHIM_MAGIC) {
        fprintf(stderr, SHIM_MODEL_ID ": fmi2FreeInstance called with an unknown or freed component %p: "
                "ignored\n", c);
        return;
    }
    fast_release(s);
    if (s->mode == M_FATAL && !s->fatal_served) {
        /* pythonfmu released its Python objects when the exception happened; its
         * destructor would release them again (crash).  Leak its component. */
        shim_log(s, fmi2Warning, "fmi2FreeInstance: instance '%s' (" SHIM_MODEL_ID ") is in the fatal state; "
                 "pythonfmu's part of it cannot be released safely and is left allocated", s->name);
    } else {
        for (size_t k = 0; k < s->nstates; k++) { /* pythonfmu does not free them with the instance */
            fmi2FMUstate st = s->states[k].state;
            real.fmi2FreeFMUstate(s->real, &st);
        }
        real.fmi2FreeInstance(s->real);
    }
    s->magic = 0;
    remember_logging(s, 0, 0, NULL);
    free(s->states);
    free(s->name);
    free(s);
}

FMI2_EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[])
{
    INSTANCE_OR_ERROR("fmi2SetDebugLogging");
    REQUIRE("fmi2SetDebugLogging", ANY_BUT_FATAL);
    if (n > 0 && !cat) return refuse(s, "fmi2SetDebugLogging", "nCategories = %zu with categories = NULL", n);
    fmi2Status st = track(s, "fmi2SetDebugLogging", real.fmi2SetDebugLogging(s->real, on, n, cat));
    if (st <= fmi2Warning) remember_logging(s, on, n, cat);
    return st;
}

FMI2_EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0,
                                           fmi2Boolean stopDef, fmi2Real t1)
{
    INSTANCE_OR_ERROR("fmi2SetupExperiment");
    REQUIRE("fmi2SetupExperiment", BIT(M_INSTANTIATED));
    if (!isfinite(t0)) return refuse(s, "fmi2SetupExperiment", "startTime = %.17g is not finite", t0);
    if (stopDef && !(t1 >= t0))
        return refuse(s, "fmi2SetupExperiment", "stopTime = %.17g is before startTime = %.17g", t1, t0);
    fmi2Status st = track(s, "fmi2SetupExperiment", real.fmi2SetupExperiment(s->real, tolDef, tol, t0, stopDef, t1));
    if (st <= fmi2Warning) {
        s->time = t0;
        s->time_known = 1;
    }
    return st;
}

FMI2_EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    INSTANCE_OR_ERROR("fmi2EnterInitializationMode");
    REQUIRE("fmi2EnterInitializationMode", BIT(M_INSTANTIATED));
    fmi2Status st = track(s, "fmi2EnterInitializationMode", real.fmi2EnterInitializationMode(s->real));
    if (st <= fmi2Warning) {
        s->mode = M_INIT;
        if (!s->time_known) { /* fmi2SetupExperiment skipped: start at 0, as pythonfmu does */
            s->time = 0.0;
            s->time_known = 1;
        }
    }
    return st;
}

FMI2_EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    INSTANCE_OR_ERROR("fmi2ExitInitializationMode");
    REQUIRE("fmi2ExitInitializationMode", BIT(M_INIT));
    fmi2Status st = track(s, "fmi2ExitInitializationMode", real.fmi2ExitInitializationMode(s->real));
    if (st <= fmi2Warning) s->mode = M_INITIALIZED;
    return st;
}

FMI2_EXPORT fmi2Status fmi2Terminate(fmi2Component c)
{
    INSTANCE_OR_ERROR("fmi2Terminate");
    if (s->mode == M_TERMINATED) return refuse(s, "fmi2Terminate", "the instance is already terminated");
    REQUIRE("fmi2Terminate", BIT(M_INITIALIZED));
    fmi2Status st = track(s, "fmi2Terminate", real.fmi2Terminate(s->real));
    if (st <= fmi2Warning) s->mode = M_TERMINATED;
    return st;
}

FMI2_EXPORT fmi2Status fmi2Reset(fmi2Component c)
{
    INSTANCE_OR_ERROR("fmi2Reset");
    REQUIRE("fmi2Reset", ANY_BUT_FATAL);
    fmi2Status st = track(s, "fmi2Reset", real.fmi2Reset(s->real));
    if (st <= fmi2Warning) {
        s->mode = M_INSTANTIATED;
        s->time = 0.0;
        s->time_known = 0;
        s->dirty = 0;
        fast_claim(s); /* pythonfmu made a new slave object */
    }
    return st;
}

FMI2_EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    INSTANCE_OR_ERROR("fmi2DoStep");
    const char *f = "fmi2DoStep";
    switch (s->mode) {
    case M_INITIALIZED: break;
    case M_INSTANTIATED:
    case M_INIT:
        return refuse(s, f, "fmi2DoStep(t = %.17g, h = %.17g) called before the initialization mode was left "
                      "(state: %s)", t, h, mode_names[s->mode]);
    case M_TERMINATED:
        return refuse(s, f, "fmi2DoStep(t = %.17g, h = %.17g) called after fmi2Terminate", t, h);
    default:
        REQUIRE(f, BIT(M_INITIALIZED));
    }
    if (!(isfinite(h) && h > 0.0))
        return refuse(s, f, "step size h = %.17g must be positive and finite (t = %.17g)", h, t);
    if (!isfinite(t) || (s->time_known && fabs(t - s->time) > 1e-9 * fmax(1.0, fabs(s->time))))
        return refuse(s, f, "communication point t = %.17g differs from the FMU's own time %.17g (h = %.17g)",
                      t, s->time, h);
    fmi2Status st = SERVED(s) ? fast_do_step(s, t, h)
                              : track(s, "fmi2DoStep", real.fmi2DoStep(s->real, t, h, noSetPrior));
    if (st <= fmi2Warning) {
        s->time = t + h;
        s->time_known = 1;
    }
    return st; /* fmi2Discard: the slave kept its state and time */
}

/* SERVE(...) is the served path (fast_get/fast_set, 1 if it answered) or 0. */
#define GET_FN(name, type, SERVE)                                                                            \
    FMI2_EXPORT fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t n, type v[])          \
    {                                                                                                        \
        INSTANCE_OR_ERROR(#name);                                                                            \
        REQUIRE(#name, ANY_BUT_FATAL);                                                                       \
        if (n == 0) return fmi2OK;                                                                           \
        if (!vr || !v) return refuse(s, #name, "nvr = %zu with a NULL vr or value array", n);                \
        if (SERVE) return fmi2OK;                                                                            \
        return track(s, #name, real.name(s->real, vr, n, v));                                                \
    }
#define SET_FN(name, type, SERVE)                                                                            \
    FMI2_EXPORT fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t n, const type v[])    \
    {                                                                                                        \
        INSTANCE_OR_ERROR(#name);                                                                            \
        REQUIRE(#name, BIT(M_INSTANTIATED) | BIT(M_INIT) | BIT(M_INITIALIZED));                              \
        if (n == 0) return fmi2OK;                                                                           \
        if (!vr || !v) return refuse(s, #name, "nvr = %zu with a NULL vr or value array", n);                \
        if (SERVE) return fmi2OK;                                                                            \
        s->dirty = 1;                                                                                        \
        return track(s, #name, real.name(s->real, vr, n, v));                                                \
    }
GET_FN(fmi2GetReal, fmi2Real, fast_get(s, vr, n, v))
GET_FN(fmi2GetInteger, fmi2Integer, 0)
GET_FN(fmi2GetBoolean, fmi2Boolean, 0)
GET_FN(fmi2GetString, fmi2String, 0)
SET_FN(fmi2SetReal, fmi2Real, fast_set(s, vr, n, v))
SET_FN(fmi2SetInteger, fmi2Integer, 0)
SET_FN(fmi2SetBoolean, fmi2Boolean, 0)
SET_FN(fmi2SetString, fmi2String, 0)
#undef GET_FN
#undef SET_FN

FMI2_EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    INSTANCE_OR_ERROR("fmi2GetFMUstate");
    REQUIRE("fmi2GetFMUstate", BIT(M_INSTANTIATED) | BIT(M_INIT) | BIT(M_INITIALIZED) | BIT(M_TERMINATED));
    if (!state) return refuse(s, "fmi2GetFMUstate", "FMUstate = NULL");
    saved_state *old = find_state(s, *state); /* a state of ours to overwrite, else ignored */
    fmi2FMUstate fresh = NULL;
    fmi2Status st = track(s, "fmi2GetFMUstate", real.fmi2GetFMUstate(s->real, &fresh));
    if (st > fmi2Warning) return st;
    if (old) { /* pythonfmu always makes a new state: release the one being overwritten */
        fmi2FMUstate gone = old->state;
        forget_state(s, old);
        real.fmi2FreeFMUstate(s->real, &gone);
    }
    if (remember_state(s, fresh, s->time, s->time_known, s->mode) != 0) {
        real.fmi2FreeFMUstate(s->real, &fresh);
        return refuse(s, "fmi2GetFMUstate", "out of memory");
    }
    *state = fresh;
    return st;
}

#define UNKNOWN_STATE "unknown FMUstate %p (not made by fmi2GetFMUstate or fmi2DeSerializeFMUstate of this " \
                      "instance, or already freed)"

FMI2_EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    INSTANCE_OR_ERROR("fmi2SetFMUstate");
    REQUIRE("fmi2SetFMUstate", ANY_BUT_FATAL);
    saved_state *rec = find_state(s, state);
    if (!rec) return refuse(s, "fmi2SetFMUstate", UNKNOWN_STATE, state);
    saved_state saved = *rec;
    s->dirty = 1;
    fmi2Status st = track(s, "fmi2SetFMUstate", real.fmi2SetFMUstate(s->real, state));
    if (st <= fmi2Warning) {
        s->mode = saved.mode;
        s->time = saved.time;
        s->time_known = saved.time_known;
    }
    return st;
}

FMI2_EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    INSTANCE_OR_ERROR("fmi2FreeFMUstate");
    REQUIRE("fmi2FreeFMUstate", ANY_BUT_FATAL);
    if (!state || !*state) return fmi2OK; /* FMI 2.0: a NULL state is ignored */
    saved_state *rec = find_state(s, *state);
    if (!rec) return refuse(s, "fmi2FreeFMUstate", UNKNOWN_STATE, *state);
    forget_state(s, rec);
    fmi2Status st = track(s, "fmi2FreeFMUstate", real.fmi2FreeFMUstate(s->real, state));
    *state = NULL;
    return st;
}

FMI2_EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    INSTANCE_OR_ERROR("fmi2SerializedFMUstateSize");
    REQUIRE("fmi2SerializedFMUstateSize", ANY_BUT_FATAL);
    if (!find_state(s, state)) return refuse(s, "fmi2SerializedFMUstateSize", UNKNOWN_STATE, state);
    if (!size) return refuse(s, "fmi2SerializedFMUstateSize", "size = NULL");
    size_t n = 0;
    fmi2Status st = track(s, "fmi2SerializedFMUstateSize", real.fmi2SerializedFMUstateSize(s->real, state, &n));
    if (st <= fmi2Warning) *size = n + STATE_HEADER_SIZE;
    return st;
}

FMI2_EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size)
{
    INSTANCE_OR_ERROR("fmi2SerializeFMUstate");
    REQUIRE("fmi2SerializeFMUstate", ANY_BUT_FATAL);
    saved_state *rec = find_state(s, state);
    if (!rec) return refuse(s, "fmi2SerializeFMUstate", UNKNOWN_STATE, state);
    size_t n = 0;
    fmi2Status st = track(s, "fmi2SerializedFMUstateSize", real.fmi2SerializedFMUstateSize(s->real, state, &n));
    if (st > fmi2Warning) return st;
    if (!bytes || size != n + STATE_HEADER_SIZE)
        return refuse(s, "fmi2SerializeFMUstate", "size = %zu, but fmi2SerializedFMUstateSize gives %zu", size,
                      n + STATE_HEADER_SIZE);
    int32_t mode = rec->mode, known = rec->time_known, zero = 0;
    memcpy(bytes, state_magic, 8);
    memcpy(bytes + 8, &mode, 4);
    memcpy(bytes + 12, &known, 4);
    memcpy(bytes + 16, &rec->time, 8);
    memcpy(bytes + 24, &zero, 4);
    memcpy(bytes + 28, &zero, 4);
    return track(s, "fmi2SerializeFMUstate", real.fmi2SerializeFMUstate(s->real, state, bytes + STATE_HEADER_SIZE, n));
}

FMI2_EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                               fmi2FMUstate *state)
{
    INSTANCE_OR_ERROR("fmi2DeSerializeFMUstate");
    REQUIRE("fmi2DeSerializeFMUstate", ANY_BUT_FATAL);
    if (!bytes || !state) return refuse(s, "fmi2DeSerializeFMUstate", "serializedState or FMUstate is NULL");
    int32_t mode = M_INITIALIZED, known = 0;
    double time = 0.0;
    size_t skip = 0;
    if (size >= STATE_HEADER_SIZE && memcmp(bytes, state_magic, 8) == 0) {
        memcpy(&mode, bytes + 8, 4);
        memcpy(&known, bytes + 12, 4);
        memcpy(&time, bytes + 16, 8);
        skip = STATE_HEADER_SIZE;
        if (mode < M_INSTANTIATED || mode > M_TERMINATED || !isfinite(time))
            return refuse(s, "fmi2DeSerializeFMUstate", "corrupt state header (state %d, time %.17g)", (int)mode,
                          time);
    } /* else: bytes of an FMU without the shim; time taken from the next fmi2DoStep */
    saved_state *old = find_state(s, *state);
    fmi2FMUstate fresh = NULL;
    fmi2Status st = track(s, "fmi2DeSerializeFMUstate", real.fmi2DeSerializeFMUstate(s->real, bytes + skip, size - skip, &fresh));
    if (st > fmi2Warning) return st;
    if (old) {
        fmi2FMUstate gone = old->state;
        forget_state(s, old);
        real.fmi2FreeFMUstate(s->real, &gone);
    }
    if (remember_state(s, fresh, time, known, mode) != 0) {
        real.fmi2FreeFMUstate(s->real, &fresh);
        return refuse(s, "fmi2DeSerializeFMUstate", "out of memory");
    }
    *state = fresh;
    return st;
}

/* Not supported by pythonfmu (capability flags false): forwarded, the state is unchanged. */
#define PASS_FN(name, params, args)                          \
    FMI2_EXPORT fmi2Status name params                       \
    {                                                        \
        INSTANCE_OR_ERROR(#name);                            \
        REQUIRE(#name, ANY_BUT_FATAL);                       \
        return real.name args;                               \
    }
PASS_FN(fmi2GetDirectionalDerivative,
        (fmi2Component c, const fmi2ValueReference vu[], size_t nu, const fmi2ValueReference vk[], size_t nk,
         const fmi2Real dvk[], fmi2Real dvu[]),
        (s->real, vu, nu, vk, nk, dvk, dvu))
PASS_FN(fmi2SetRealInputDerivatives,
        (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[], const fmi2Real v[]),
        (s->real, vr, n, order, v))
PASS_FN(fmi2GetRealOutputDerivatives,
        (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[], fmi2Real v[]),
        (s->real, vr, n, order, v))
PASS_FN(fmi2CancelStep, (fmi2Component c), (s->real))
PASS_FN(fmi2GetStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Status *v), (s->real, k, v))
PASS_FN(fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Integer *v), (s->real, k, v))
PASS_FN(fmi2GetBooleanStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v), (s->real, k, v))
PASS_FN(fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind k, fmi2String *v), (s->real, k, v))
#undef PASS_FN

/* fmi2LastSuccessfulTime is the shim's own time; the rest goes to pythonfmu. */
FMI2_EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v)
{
    INSTANCE_OR_ERROR("fmi2GetRealStatus");
    REQUIRE("fmi2GetRealStatus", ANY_BUT_FATAL);
    if (k == fmi2LastSuccessfulTime && v && s->time_known) {
        *v = s->time;
        return fmi2OK;
    }
    return real.fmi2GetRealStatus(s->real, k, v);
}
