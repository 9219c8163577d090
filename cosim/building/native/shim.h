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
 *   wire.c          the channel's payloads, packed and unpacked for both sides
 *   child_client.c  one instance's slave in a child process: every call forwarded
 *   child_spawn.c   starting and ending that child process
 *   registry.c      the live instances: a host's pointer is looked up, never read through
 *   instance.c      making and freeing an instance (resources folder, logging switch)
 *   messages.c      messages to the host, refusals and the answers of the slave
 *   states.c        an instance's FMUstates and their serialized header
 *   calls.c         the FMI operations both APIs share: arguments, the slave, state and time
 *   fmi2_api.c      the exported FMI 2.0 functions: the calling rules
 *   fmi3_api.c      (an FMI 3.0 FMU's layer instead) the exported FMI 3.0 functions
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

/* One FMUstate of an instance: the host holds `handle` (never a pointer into memory). */
typedef struct {
    fmi2FMUstate handle;
    fmi2FMUstate state; /* the slave's state: its Python object (owned), or the child's handle */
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
    void *handle;       /* what the host holds (registry.c) */
    int fmi3;           /* called through the FMI 3.0 API: a refusal leaves it terminated, not in
                           an error state, and messages name the fmi3 functions */
    const struct slave_ops *ops;
    /* the host's logger, called by messages.c: the FMI 2.0 one of fmi2_api.c, or the
     * child's collector (child_main.c); `msg` is plain text, not a format */
    void (*emit)(struct shim_instance *s, fmi2Status status, const char *category, const char *msg);
    char *name;
    char *resources;    /* the resources folder (a path) */
    int visible;
    fmi2CallbackLogger logger;   /* FMI 2.0: the host's logger */
    void (*logger3)(void);       /* FMI 3.0: its fmi3LogMessageCallback (fmi3_api.c casts it back) */
    fmi2ComponentEnvironment env; /* the host's componentEnvironment / instanceEnvironment */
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

/* registry.c: the live instances, by the handle the host holds. A handle is a number
 * never given out before in this process (no address is reused for it); a lookup
 * compares it with the live ones and reads nothing through it. */
void *registry_add(shim_instance *s);          /* the new handle, NULL: out of memory */
shim_instance *registry_find(const void *handle);
shim_instance *registry_remove(const void *handle); /* the instance, now unknown */
void *registry_new_handle(void);               /* a fresh handle (FMUstates) */
/* The instance behind a host's handle, or NULL (message on stderr: there is no logger). */
shim_instance *instance_of(const void *handle, const char *func);

/* instance.c */
/* A new instance, registered, its slave not yet made; NULL with a message in err. */
shim_instance *instance_new(const char *name, const char *resource_location, int visible, int logging_on,
                            char *err, size_t errlen);
/* Releases the slave (if made), every FMUstate and the instance; unregistered first. */
void instance_free(shim_instance *s);
/* The debug-logging switch and its categories (for the slave's messages); -1: out of memory. */
int instance_set_logging(shim_instance *s, int on, size_t n, const char *const categories[]);
/* The folder of a resource location: a file URI ("file://" [host] path, %XX decoded) or a path. */
char *resource_folder(const char *location);

/* messages.c */
void shim_emit(shim_instance *s, fmi2Status status, const char *category, const char *msg);
void shim_log(shim_instance *s, fmi2Status status, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));
/* Is a message of the slave in `category` wanted (the debug-logging switch)? */
int instance_category_enabled(const shim_instance *s, const char *category);
/* A call that must not reach the slave: fmi2Error and the error state (fmi2Fatal if fatal). */
fmi2Status refuse(shim_instance *s, const char *func, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
/* 0 if `func` may be called in the current state (`allowed`: fmi_rules.h), else the refusal. */
int check_state(shim_instance *s, const char *func, unsigned allowed, fmi2Status *out);
/* The answer of a call that reached the slave: fmi2Fatal sets the fatal state, fmi2Error the error state. */
fmi2Status answered(shim_instance *s, const char *func, fmi2Status st, const char *why);

/* states.c */
saved_state *state_find(shim_instance *s, fmi2FMUstate handle);
/* Keeps the slave's fresh `state` as the host's *target: a handle of this instance is
 * overwritten (its old state freed), another value gets a new handle. -1: out of memory
 * (`state` freed). */
int state_keep(shim_instance *s, fmi2FMUstate *target, fmi2FMUstate state, double time, int known, int mode);
void state_forget(shim_instance *s, saved_state *rec);
void states_clear(shim_instance *s);
/* Serialized FMUstate: STATE_HEADER_SIZE bytes of header, then the slave's bytes. */
#define STATE_HEADER_SIZE 32
void state_header_write(fmi2Byte *bytes, const saved_state *rec);
/* 1: our header read into rec (mode, time); 0: not our header (another layer's bytes);
 * -1: our header, corrupt. */
int state_header_read(const fmi2Byte *bytes, size_t size, saved_state *rec);

/* states.c: the FMUstate calls (FMI 2.0 and 3.0) */
fmi2Status call_get_state(shim_instance *s, const char *func, fmi2FMUstate *handle);
fmi2Status call_set_state(shim_instance *s, const char *func, fmi2FMUstate handle);
fmi2Status call_free_state(shim_instance *s, const char *func, fmi2FMUstate *handle);
fmi2Status call_state_size(shim_instance *s, const char *func, fmi2FMUstate handle, size_t *size);
fmi2Status call_serialize(shim_instance *s, const char *func, fmi2FMUstate handle, fmi2Byte bytes[], size_t size);
fmi2Status call_deserialize(shim_instance *s, const char *func, const fmi2Byte bytes[], size_t size,
                            fmi2FMUstate *handle);

/* calls.c: the operations FMI 2.0 and 3.0 share, on an instance found and state-checked */
/* A new instance (registered, its slave ops chosen), or NULL with a message in err. */
shim_instance *call_new(const char *name, const char *folder, int visible, int logging_on, char *err,
                        size_t errlen);
/* Makes its slave; -1: the instance is freed and err says why (`func` first). */
int call_create(shim_instance *s, const char *func, char *err, size_t errlen);
fmi2Status call_set_logging(shim_instance *s, const char *func, int on, size_t n, const char *const cat[]);
fmi2Status call_setup(shim_instance *s, const char *func, int tol_defined, double tol, double t0,
                      int stop_defined, double t1);
fmi2Status call_enter_initialization(shim_instance *s, const char *func);
fmi2Status call_exit_initialization(shim_instance *s, const char *func);
fmi2Status call_terminate(shim_instance *s, const char *func);
fmi2Status call_reset(shim_instance *s, const char *func);
fmi2Status call_do_step(shim_instance *s, const char *func, double t, double h);
fmi2Status call_get(shim_instance *s, const char *func, enum slave_method m, const fmi2ValueReference vr[],
                    size_t n, void *out);
fmi2Status call_set(shim_instance *s, const char *func, enum slave_method m, const fmi2ValueReference vr[],
                    size_t n, const void *values);

#endif
