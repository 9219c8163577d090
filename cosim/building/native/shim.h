/*
 * shim.h -- the project's FMI 2.0 co-simulation layer for pythonfmu slaves on Linux.
 *
 * The shared object of an FMU (binaries/linux64/<id>.so) is this layer; it needs
 * nothing of the host but the C library: it runs the slave in the host's Python if the
 * host is a Python of the FMU's version, else in the Python the FMU carries
 * (binaries/linux64/python/, cosim/building/bundle.py): in this process if it has no
 * Python, in a child process (<id>-slave) if it has another one. It calls the slave
 * through the FMU's runtime module (cosim/building/runtime.py). Units:
 *
 *   python_api.c    the Python C API, resolved with dlsym (no Python symbol is linked)
 *   interpreter.c   choosing where the slave runs; loading and starting the bundled Python
 *   slave.c         one instance's Python slave in this process: every call into Python
 *   channel.c       the shared-memory channel between the layer and a child process
 *   child_client.c  one instance's slave in a child process: every call forwarded
 *   fmi2_api.c      the exported FMI 2.0 functions: the calling rules, the FMU's time,
 *                   its states, log forwarding
 *   child_main.c    (the child executable only) serving one instance's calls
 *
 * Two headers are written at build time (cosim/building/shim.py): fmi_rules.h (the
 * calling rules of cosim.master.fmi_rules) and shim_config.h (what the layer must know
 * of the FMU and of the Python it carries).
 */
#ifndef SHIM_H
#define SHIM_H

#include <stddef.h>

#include "fmi2Functions.h"
#include "fmi_rules.h"
#include "shim_config.h"

/* ------------------------------------------------------------ the Python C API */
typedef void PyObj;
struct python_api {
    int (*IsInitialized)(void);
    const char *(*GetVersion)(void);
    int (*GILEnsure)(void);
    void (*GILRelease)(int);
    void *(*SaveThread)(void);
    PyObj *(*ImportModule)(const char *);
    PyObj *(*GetAttrString)(PyObj *, const char *);
    PyObj *(*CallObject)(PyObj *, PyObj *);
    PyObj *(*CallFunctionObjArgs)(PyObj *, ...);
    PyObj *(*FloatFromDouble)(double);
    double (*FloatAsDouble)(PyObj *);
    PyObj *(*LongFromLong)(long);
    long (*LongAsLong)(PyObj *);
    PyObj *(*BoolFromLong)(long);
    PyObj *(*ListNew)(ptrdiff_t);
    ptrdiff_t (*ListSize)(PyObj *);
    PyObj *(*ListGetItem)(PyObj *, ptrdiff_t);
    int (*ListSetItem)(PyObj *, ptrdiff_t, PyObj *);
    int (*ListInsert)(PyObj *, ptrdiff_t, PyObj *);
    ptrdiff_t (*TupleSize)(PyObj *);
    PyObj *(*TupleGetItem)(PyObj *, ptrdiff_t);
    PyObj *(*UnicodeFromString)(const char *);
    PyObj *(*UnicodeDecodeFSDefault)(const char *);
    const char *(*UnicodeAsUTF8)(PyObj *);
    PyObj *(*BytesFromStringAndSize)(const char *, ptrdiff_t);
    char *(*BytesAsString)(PyObj *);
    ptrdiff_t (*BytesSize)(PyObj *);
    int (*IsTrue)(PyObj *);
    PyObj *(*Str)(PyObj *);
    int (*Contains)(PyObj *, PyObj *);
    PyObj *(*ErrOccurred)(void);
    void (*ErrFetch)(PyObj **, PyObj **, PyObj **);
    void (*ErrNormalize)(PyObj **, PyObj **, PyObj **);
    void (*ErrClear)(void);
    void (*IncRef)(PyObj *);
    void (*DecRef)(PyObj *);
    PyObj *None;
    PyObj *True;
    PyObj *False;
};
extern struct python_api py;

void *py_symbol(const char *name);           /* dlsym in the process */
int python_api_resolve(void);                /* 0 when every symbol was found */
void python_error_text(char *buf, size_t len); /* "Type: text" of the pending exception, cleared */

/* ------------------------------------------------------------ the interpreter */
enum slave_place { RUN_FAILED = -1, RUN_IN_PROCESS = 0, RUN_IN_CHILD = 1 };

/* Where this process runs slaves (decided once): RUN_IN_PROCESS with a usable Python
 * (the host's, or the bundled one loaded and started), RUN_IN_CHILD where the host's
 * Python is another version (or $PUMA_COSIM_FMU_PROCESS=child); RUN_FAILED with a
 * message in err. `binaries`: the FMU's binaries/linux64 folder. */
int python_start(const char *binaries, char *err, size_t errlen);
/* Loads and starts the Python of the bundle in `binaries`/python (a process without
 * Python: the child executable); 0 on success, else a message in err. */
int python_start_bundled(const char *binaries, char *err, size_t errlen);
/* binaries/linux64 of this FMU: the folder of the layer's own shared object. */
const char *shim_binaries(void);

/* ------------------------------------------------------------ one instance */
enum slave_method {
    M_SETUP, M_ENTER, M_EXIT, M_TERMINATE, M_DRAIN_LOG,
    M_GET_REAL, M_GET_INTEGER, M_GET_BOOLEAN, M_GET_STRING,
    M_SET_REAL, M_SET_INTEGER, M_SET_BOOLEAN, M_SET_STRING,
    M_GET_STATE, M_SET_STATE, M_COUNT_
};

typedef struct {
    PyObj *list;    /* the slave's list holding the value, NULL: not served */
    long index;
    int settable;   /* an input without an on_set hook */
} fast_slot;

typedef struct {
    fmi2FMUstate state; /* the Python object of the slave's state (owned) */
    double time;
    int time_known;
    int mode;
} saved_state;

struct shim_instance;
struct child;

/* Where an instance's slave runs: in this process (slave.c) or in a child (child_client.c).
 * 0 / fmi2OK on success; on a failure fmi2Fatal (or the slave's refusal) with `why`. */
struct slave_ops {
    int (*create)(struct shim_instance *s, char *why, size_t whylen);
    void (*release)(struct shim_instance *s);
    fmi2Status (*setup)(struct shim_instance *s, double start, int stop_defined, double stop,
                        int tol_defined, double tol, char *why, size_t whylen);
    fmi2Status (*lifecycle)(struct shim_instance *s, enum slave_method m, char *why, size_t whylen);
    fmi2Status (*do_step)(struct shim_instance *s, double t, double h, char *why, size_t whylen);
    fmi2Status (*get)(struct shim_instance *s, enum slave_method m, const fmi2ValueReference vr[],
                      size_t n, void *out, char *why, size_t whylen);
    fmi2Status (*set)(struct shim_instance *s, enum slave_method m, const fmi2ValueReference vr[],
                      size_t n, const void *values, char *why, size_t whylen);
    fmi2Status (*get_state)(struct shim_instance *s, fmi2FMUstate *state, char *why, size_t whylen);
    fmi2Status (*set_state)(struct shim_instance *s, fmi2FMUstate state, char *why, size_t whylen);
    void (*free_state)(struct shim_instance *s, fmi2FMUstate state);
    fmi2Status (*state_bytes)(struct shim_instance *s, fmi2FMUstate state, char **data, size_t *n,
                              char *why, size_t whylen);   /* *data: malloc'd, the caller frees */
    fmi2Status (*state_from_bytes)(struct shim_instance *s, const fmi2Byte *data, size_t n,
                                   fmi2FMUstate *state, char *why, size_t whylen);
};
extern const struct slave_ops local_slave, child_slave;

typedef struct shim_instance {
    unsigned magic;
    const struct slave_ops *ops;
    char *name;
    char *resources;    /* the resources folder (a path) */
    int visible;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    int mode;           /* enum fmi_state */
    double time;
    int time_known;
    saved_state *states;
    size_t nstates, capacity;
    PyObj *slave;       /* runtime.Slave */
    PyObj *methods[16]; /* its bound methods, by enum slave_method */
    PyObj *do_step, *log_queue;
    fmi2Status refusal; /* what a doStep the slave refused answers: runtime.Slave.refusal */
    fast_slot *slots;   /* by value reference */
    size_t nslots;
    int dirty;          /* set through Python since the last doStep: gets go to Python */
    PyObj *strings;     /* the bytes behind the last fmi2GetString's pointers */
    int log_on;         /* the debug-logging switch and categories */
    char **categories;
    size_t ncategories;
    struct child *child; /* the child process serving this instance (child_client.c) */
} shim_instance;

/* slave.c: the local_slave operations (the GIL taken and released in each, the
 * slave's log messages forwarded); and the fast-path test: are these Reals served? */
int slave_serves(const shim_instance *s, const fmi2ValueReference vr[], size_t n, int for_set);
int slave_category_enabled(const shim_instance *s, const char *category);

/* fmi2_api.c: messages through the instance's logger ('%' escaped: the host sees a format) */
void shim_emit(shim_instance *s, fmi2Status status, const char *category, const char *msg);
void shim_log(shim_instance *s, fmi2Status status, const char *fmt, ...);

#endif
