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
 * and then forwards every FMI call to the real binary.  Failures are reported
 * through the logger passed to fmi2Instantiate (fmi2Error, "logStatusError")
 * and fmi2Instantiate returns NULL.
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
 * Compiled with Python.h on the include path (for PyConfig's layout only; no
 * Python symbol is linked: everything is resolved with dlsym).  With
 * -DSHIM_NO_PYTHON_H the shim instead sets PYTHONHOME for the duration of
 * Py_InitializeEx(0) and restores the environment afterwards.
 *
 * cc -shared -fPIC -O2 -fvisibility=hidden -I<python include> -D... fmu_shim.c -ldl -lpthread
 */
#ifndef SHIM_NO_PYTHON_H
#define PY_SSIZE_T_CLEAN
#include <Python.h> /* types and struct layouts only */
#endif

#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stddef.h>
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

/* ------------------------------------------------------------ exported FMI API */
FMI2_EXPORT const char *fmi2GetTypesPlatform(void) { return LOADED() ? real.fmi2GetTypesPlatform() : "default"; }

FMI2_EXPORT const char *fmi2GetVersion(void) { return LOADED() ? real.fmi2GetVersion() : "2.0"; }

FMI2_EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                          fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn)
{
    char err[4096] = "";
    int warned = 0;
    if (ensure_loaded(err, sizeof err, &warned) != 0) {
        report(functions, instanceName, fmi2Error, "logStatusError", err);
        return NULL;
    }
    if (warned)
        report(functions, instanceName, fmi2Warning, "logStatusWarning",
               "not every site dir of the build environment is usable on this machine: " SHIM_PY_SITE_DIRS
               "; imports of the FMU's packages may fail");
    return real.fmi2Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation, functions, visible,
                                loggingOn);
}

FMI2_EXPORT void fmi2FreeInstance(fmi2Component c)
{
    if (LOADED()) real.fmi2FreeInstance(c);
}

#define X_FORWARD(name, ret, params, args, dflt) \
    FMI2_EXPORT ret name params { return LOADED() ? real.name args : (dflt); }
FMI2_FUNCTIONS(X_FORWARD)
#undef X_FORWARD
