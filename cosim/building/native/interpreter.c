/*
 * interpreter.c -- where this process runs slaves, and the Python the FMU carries.
 *
 * At the first fmi2Instantiate of the process (once, for every FMU of the process that
 * uses this layer):
 *   1. a Python in the process (dlsym(RTLD_DEFAULT, "Py_IsInitialized")): the host's.
 *      Of the FMU's major.minor it runs the slaves in this process (the host's
 *      configuration is left alone; the slave's resources come first on sys.path); of
 *      another version the slaves run in child processes (child_client.c), each with
 *      the bundled Python: its bytecode and the bundle's stdlib could not run here;
 *   2. no Python: the bundle (binaries/linux64/python/, cosim/building/bundle.py) is
 *      loaded here: glibc's pre-2.34 libraries (libpthread, libdl, libutil, librt: on an
 *      older glibc the bundle's unversioned references are defined there), the bundle's
 *      libraries (the glibc polyfill first, RTLD_GLOBAL; the extension modules'
 *      dependencies, RTLD_LOCAL, found by soname), then libpython (RTLD_NOW |
 *      RTLD_GLOBAL); an isolated interpreter is started (PyConfig: home = the bundle,
 *      module search path = its stdlib zip and lib-dynload, no site, no signal
 *      handlers), the GIL released; it is never finalised.
 * $PUMA_COSIM_FMU_PROCESS=child runs every slave in a child process, =in-process never
 * (the rule of puma_cosim.master.fmu_process, compiled into shim_config.h).
 */
#ifndef SHIM_NO_PYTHON_H
#define PY_SSIZE_T_CLEAN
#include <Python.h> /* types and struct layouts only */
#endif

#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <dlfcn.h>
#include <gnu/libc-version.h>
#include <limits.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <wchar.h>

#include "shim.h"

#define CARRIES "this FMU (" SHIM_MODEL_ID ") carries Python " SHIM_PY_VERSION " for glibc >= " SHIM_GLIBC_FLOOR

static void bundle_path(char *out, size_t len, const char *binaries, const char *rel)
{
    snprintf(out, len, "%s/python/%s", binaries, rel);
}

#ifndef SHIM_NO_PYTHON_H
static int init_interpreter(const char *binaries, char *err, size_t errlen)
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
        snprintf(err, errlen, "the Python in this process lacks the PyConfig API; %s", CARRIES);
        return -1;
    }

    PyStatus st;
    PyPreConfig pre;
    preinit_isolated(&pre);
    pre.utf8_mode = 1; /* UTF-8 paths; does not touch the host's locale */
    st = preinitialize(&pre);
    if (is_exc(st)) goto fail;

    char home[PATH_MAX + 64], paths[2][PATH_MAX + 64];
    bundle_path(home, sizeof home, binaries, "");
    home[strlen(home) - 1] = '\0'; /* no trailing '/' */
    bundle_path(paths[0], sizeof paths[0], binaries, "lib/" SHIM_PY_ZIP);
    bundle_path(paths[1], sizeof paths[1], binaries, "lib/" SHIM_PY_DYNLOAD);

    PyConfig config;
    config_isolated(&config);
    config.install_signal_handlers = 0; /* leave SIGINT & co. to the host */
    config.site_import = 0;             /* the slave needs the stdlib and its resources only */
    config.user_site_directory = 0;
    config.module_search_paths_set = 1;
    wchar_t **fields[] = {&config.home, &config.base_prefix, &config.base_exec_prefix, &config.prefix,
                          &config.exec_prefix};
    for (size_t i = 0; i < sizeof fields / sizeof fields[0]; i++) {
        st = set_bytes(&config, fields[i], home);
        if (is_exc(st)) goto fail_clear;
    }
    for (size_t i = 0; i < 2; i++) {
        wchar_t *w = decode(paths[i], NULL);
        if (!w) continue;
        st = append(&config.module_search_paths, w);
        raw_free(w);
        if (is_exc(st)) goto fail_clear;
    }
    st = init_from_config(&config);
    clear(&config);
    if (is_exc(st)) goto fail;
    return 0;

fail_clear:
    clear(&config);
fail:
    snprintf(err, errlen, "Python initialisation failed in %s: %s; %s", st.func ? st.func : "?",
             st.err_msg ? st.err_msg : "?", CARRIES);
    return -1;
}
#else
/* Fallback without Python.h: PYTHONHOME and PYTHONPATH during Py_InitializeEx(0) only. */
static int init_interpreter(const char *binaries, char *err, size_t errlen)
{
    typedef void (*fn_InitEx)(int);
    fn_InitEx init_ex = (fn_InitEx)py_symbol("Py_InitializeEx");
    static const char *vars[] = {"PYTHONHOME", "PYTHONPATH", "PYTHONNOUSERSITE", "PYTHONSTARTUP"};
    char *saved[4], home[PATH_MAX + 64], path[2 * PATH_MAX + 128];
    if (!init_ex) {
        snprintf(err, errlen, "Py_InitializeEx not found; %s", CARRIES);
        return -1;
    }
    bundle_path(home, sizeof home, binaries, "");
    snprintf(path, sizeof path, "%slib/" SHIM_PY_ZIP ":%slib/" SHIM_PY_DYNLOAD, home, home);
    for (int i = 0; i < 4; i++) {
        const char *v = getenv(vars[i]);
        saved[i] = v ? strdup(v) : NULL;
    }
    setenv("PYTHONHOME", home, 1);
    setenv("PYTHONPATH", path, 1);
    setenv("PYTHONNOUSERSITE", "1", 1);
    unsetenv("PYTHONSTARTUP");
    init_ex(0); /* 0: no signal handlers */
    for (int i = 0; i < 4; i++) {
        if (saved[i]) setenv(vars[i], saved[i], 1); else unsetenv(vars[i]);
        free(saved[i]);
    }
    if (!py.IsInitialized()) {
        snprintf(err, errlen, "Python initialisation failed; %s", CARRIES);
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

/* "X.Y" >= SHIM_GLIBC_FLOOR */
static int glibc_suffices(const char *running)
{
    int a = 0, b = 0, fa = 0, fb = 0;
    sscanf(running, "%d.%d", &a, &b);
    sscanf(SHIM_GLIBC_FLOOR, "%d.%d", &fa, &fb);
    return a > fa || (a == fa && b >= fb);
}

int python_start_bundled(const char *binaries, char *err, size_t errlen)
{
    static const char *const glibc_parts[] = {"libpthread.so.0", "libdl.so.2", "libutil.so.1", "librt.so.1"};
    char path[PATH_MAX + 64], list[] = SHIM_PRELOAD, *save = NULL;
    const char *libc = gnu_get_libc_version();
    if (!glibc_suffices(libc)) {
        snprintf(err, errlen, "this machine has glibc %s; %s", libc, CARRIES);
        return -1;
    }
    for (size_t i = 0; i < sizeof glibc_parts / sizeof *glibc_parts; i++)
        dlopen(glibc_parts[i], RTLD_NOW | RTLD_GLOBAL); /* stubs since glibc 2.34 */
    for (char *name = strtok_r(list, ":", &save); name; name = strtok_r(NULL, ":", &save)) {
        bundle_path(path, sizeof path, binaries, "lib/");
        strncat(path, name, sizeof path - strlen(path) - 1);
        int global = strcmp(name, SHIM_GLIBC_COMPAT) == 0;
        if (!dlopen(path, RTLD_NOW | (global ? RTLD_GLOBAL : RTLD_LOCAL))) {
            const char *why = dlerror();
            snprintf(err, errlen, "cannot load the bundled library '%s' (%s); %s", path, why ? why : "?", CARRIES);
            return -1;
        }
    }
    bundle_path(path, sizeof path, binaries, "lib/" SHIM_LIBPYTHON);
    if (!dlopen(path, RTLD_NOW | RTLD_GLOBAL)) {
        const char *why = dlerror();
        snprintf(err, errlen, "cannot load the bundled libpython '%s' (%s); %s", path, why ? why : "?", CARRIES);
        return -1;
    }
    if (python_api_resolve() != 0) {
        snprintf(err, errlen, "the Python C API is not complete after loading '%s'; %s", path, CARRIES);
        return -1;
    }
    if (init_interpreter(binaries, err, errlen) != 0) return -1;
    py.SaveThread(); /* release the GIL: every call takes it with PyGILState_Ensure */
    return 0;
}

static char binaries_folder[PATH_MAX];

static void find_binaries(void)
{
    Dl_info info;
    if (dladdr((void *)find_binaries, &info) && info.dli_fname && realpath(info.dli_fname, binaries_folder)) {
        char *slash = strrchr(binaries_folder, '/');
        if (slash) *slash = '\0';
    }
}

const char *shim_binaries(void)
{
    static pthread_once_t once = PTHREAD_ONCE_INIT;
    pthread_once(&once, find_binaries);
    return binaries_folder;
}

static pthread_mutex_t start_lock = PTHREAD_MUTEX_INITIALIZER;
static int place = RUN_FAILED, decided; /* decided: set (release) once `place` is final */

/* The index of $PUMA_COSIM_FMU_PROCESS in SHIM_PROCESS_CHOICES ("auto", "child",
 * "in-process": puma_cosim.master.fmu_process, the same rule); unset or empty: 0; -1:
 * another value. */
static int process_choice(const char *wish)
{
    static const char choices[] = SHIM_PROCESS_CHOICES;
    if (!wish || !*wish) return 0;
    int k = 0;
    for (const char *p = choices; p < choices + sizeof choices; p += strlen(p) + 1, k++)
        if (strcmp(p, wish) == 0) return k;
    return -1;
}

static int decide(const char *binaries, char *err, size_t errlen)
{
    const char *wish = getenv(SHIM_PROCESS_VARIABLE);
    int choice = process_choice(wish), child = choice == SHIM_PROCESS_CHILD,
        in_process = choice == SHIM_PROCESS_IN_PROCESS;
    if (choice < 0) {
        snprintf(err, errlen, SHIM_PROCESS_REFUSAL, wish);
        return RUN_FAILED;
    }
    if (!py_symbol("Py_IsInitialized")) { /* no Python here: the bundle's */
        if (child) return RUN_IN_CHILD;
        return python_start_bundled(binaries, err, errlen) == 0 ? RUN_IN_PROCESS : RUN_FAILED;
    }
    if (python_api_resolve() != 0) {
        snprintf(err, errlen, "the Python C API in this process is not complete; %s", CARRIES);
        return RUN_FAILED;
    }
    const char *version = py.GetVersion();
    if (child || !version_matches(version)) {
        if (!in_process) return RUN_IN_CHILD;
        snprintf(err, errlen, "Python version mismatch: the process has Python %.20s and "
                 "PUMA_COSIM_FMU_PROCESS=in-process; %s", version ? version : "?", CARRIES);
        return RUN_FAILED;
    }
    if (!py.IsInitialized()) {           /* a libpython of this version, not started */
        if (init_interpreter(binaries, err, errlen) != 0) return RUN_FAILED;
        py.SaveThread();
    }
    return RUN_IN_PROCESS;
}

int python_start(const char *binaries, char *err, size_t errlen)
{
    if (__atomic_load_n(&decided, __ATOMIC_ACQUIRE)) return place;
    pthread_mutex_lock(&start_lock);
    if (!decided) {
        place = decide(binaries, err, errlen);
        if (place != RUN_FAILED) __atomic_store_n(&decided, 1, __ATOMIC_RELEASE);
    }
    pthread_mutex_unlock(&start_lock);
    return place;
}
