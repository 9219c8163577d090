/*
 * interpreter.c -- find, load and start the Python the FMU was built with.
 *
 * At the first fmi2Instantiate of the process:
 *   1. the Python C API in the process (dlsym(RTLD_DEFAULT, "Py_IsInitialized")): a
 *      Python host's; if absent the libpython the FMU was built against is dlopened
 *      (RTLD_NOW | RTLD_GLOBAL);
 *   2. its major.minor must be the build's (a pure-Python slave could run on another
 *      version, but its bytecode and the recorded stdlib could not);
 *   3. without a running interpreter one is started (PyConfig, isolated: prefix = the
 *      build environment, base prefix = its base, module search path = the recorded
 *      stdlib, no signal handlers), the build environment's site dirs are added with
 *      site.addsitedir (.pth files honoured) and the GIL released; it is never
 *      finalised. In a Python host its configuration is left alone: only recorded site
 *      dirs missing from sys.path are appended (the host's packages win).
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
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <wchar.h>

#include "shim.h"

#define BUILT_AGAINST                                                                              \
    "this FMU (" SHIM_MODEL_ID ") was built against Python " SHIM_PY_VERSION " at prefix " SHIM_PY_HOME \
    " (libpython " SHIM_LIBPYTHON ", build environment " SHIM_BUILD_PREFIX ")"

typedef int (*fn_RunString)(const char *, void *);

static int run_python(const char *code)
{
    fn_RunString run = (fn_RunString)py_symbol("PyRun_SimpleStringFlags");
    return run ? run(code, NULL) : -1;
}

/* Own interpreter: site.addsitedir every recorded dir that exists, then fail (a
 * warning) if one is missing.  Binds no name in __main__. */
static const char own_site_code[] =
    "(lambda site, os, D: ([site.addsitedir(d) for d in D if os.path.isdir(d)], [os.stat(d) for d in D]))"
    "(__import__('site'), __import__('os'), " SHIM_PY_SITE_DIRS ")\n";
static const char host_site_code[] =
    "(lambda sys: [sys.path.append(d) for d in " SHIM_PY_SITE_DIRS " if d not in sys.path])"
    "(__import__('sys'))\n";

#ifndef SHIM_NO_PYTHON_H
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

    fn_PreInit preinit_isolated = (fn_PreInit)py_symbol("PyPreConfig_InitIsolatedConfig");
    fn_PreInitialize preinitialize = (fn_PreInitialize)py_symbol("Py_PreInitialize");
    fn_ConfigInit config_isolated = (fn_ConfigInit)py_symbol("PyConfig_InitIsolatedConfig");
    fn_SetBytes set_bytes = (fn_SetBytes)py_symbol("PyConfig_SetBytesString");
    fn_Append append = (fn_Append)py_symbol("PyWideStringList_Append");
    fn_Decode decode = (fn_Decode)py_symbol("Py_DecodeLocale");
    fn_RawFree raw_free = (fn_RawFree)py_symbol("PyMem_RawFree");
    fn_InitFromConfig init_from_config = (fn_InitFromConfig)py_symbol("Py_InitializeFromConfig");
    fn_Clear clear = (fn_Clear)py_symbol("PyConfig_Clear");
    fn_Exception is_exc = (fn_Exception)py_symbol("PyStatus_Exception");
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
    fn_InitEx init_ex = (fn_InitEx)py_symbol("Py_InitializeEx");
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
    if (!py.IsInitialized()) {
        snprintf(err, errlen, "Python initialisation failed; %s", BUILT_AGAINST);
        return -1;
    }
    return 0;
}
#endif

/* Checks "X.Y" of Py_GetVersion() against SHIM_PY_VERSION. */
static int version_matches(const char *v)
{
    size_t n = strlen(SHIM_PY_VERSION);
    return v && strncmp(v, SHIM_PY_VERSION, n) == 0 && (v[n] < '0' || v[n] > '9');
}

static pthread_mutex_t start_lock = PTHREAD_MUTEX_INITIALIZER;
static int started; /* set (release) once Python is usable */

int python_start(char *err, size_t errlen, int *warned)
{
    int rc = -1;
    if (__atomic_load_n(&started, __ATOMIC_ACQUIRE)) return 0;
    pthread_mutex_lock(&start_lock);
    if (started) {
        rc = 0;
        goto out;
    }
    if (!py_symbol("Py_IsInitialized") && !dlopen(SHIM_LIBPYTHON, RTLD_NOW | RTLD_GLOBAL)) {
        const char *why = dlerror();
        snprintf(err, errlen, "cannot load libpython '%s' (%s); %s. Install Python " SHIM_PY_VERSION
                 " at that prefix (with the build environment's packages) or rebuild the FMU here.",
                 SHIM_LIBPYTHON, why ? why : "?", BUILT_AGAINST);
        goto out;
    }
    if (python_api_resolve() != 0) {
        snprintf(err, errlen, "the Python C API is not complete in this process after loading '%s'; %s",
                 SHIM_LIBPYTHON, BUILT_AGAINST);
        goto out;
    }
    const char *version = py.GetVersion();
    if (!version_matches(version)) {
        snprintf(err, errlen, "Python version mismatch: the process has Python %.20s; %s",
                 version ? version : "?", BUILT_AGAINST);
        goto out;
    }
    if (!py.IsInitialized()) {
        if (init_interpreter(err, errlen) != 0) goto out;
        if (run_python(own_site_code) != 0) *warned = 1;
        py.SaveThread(); /* release the GIL: every call takes it with PyGILState_Ensure */
    } else {
        int g = py.GILEnsure();
        if (run_python(host_site_code) != 0) *warned = 1;
        py.GILRelease(g);
    }
    __atomic_store_n(&started, 1, __ATOMIC_RELEASE);
    rc = 0;
out:
    pthread_mutex_unlock(&start_lock);
    return rc;
}
