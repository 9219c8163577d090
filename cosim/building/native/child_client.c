/*
 * child_client.c -- one instance's slave in a child process (the child_slave operations).
 *
 * Where the host runs another Python (interpreter.c), each instance starts its own
 * child, binaries/linux64/<id>-slave with the bundled Python (child_main.c,
 * child_spawn.c), and forwards every slave operation through a channel (channel.h,
 * payloads in wire.h); the child answers as slave.c does in-process, with the same
 * statuses, messages and values. The slave's log messages come back with each reply
 * and reach the instance's logger here, with the same filter as in-process. FMUstates
 * are the child's: a handle here.
 *
 * The child's end: fmi2FreeInstance asks it to quit and reaps it (SIGKILL after 2 s);
 * a host that exits or is killed closes its socket end, and the child quits on that.
 * A child that dies is fmi2Fatal for its instance, with how it ended.
 */
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "child.h"
#include "shim.h"
#include "wire.h"

#define LAYER_SPIN_NS 2000000L /* a doStep of these slaves takes well under 2 ms */

/* The log records after the reply's payload, to the instance's logger. */
static void emit_logs(shim_instance *s)
{
    wire w = wire_logs_in(s->child->ch);
    int32_t status;
    const char *category, *text;
    while (wire_next_log(&w, &status, &category, &text) == 0)
        if (status >= fmi2Warning || instance_category_enabled(s, category))
            shim_emit(s, (fmi2Status)status, *category ? category : NULL, text);
}

/* One request (its payload in `w`, packed into the channel) and its reply. */
static fmi2Status call(shim_instance *s, enum channel_op op, uint32_t arg, const wire *w, char *why,
                       size_t whylen)
{
    struct child *c = s->child;
    if (c->gone) {
        snprintf(why, whylen, "the slave process of this instance has ended");
        return fmi2Fatal;
    }
    struct channel *ch = c->ch;
    ch->op = op;
    ch->arg = arg;
    ch->mode = s->mode;
    ch->len = w ? w->len : 0;
    channel_post(&ch->request, &ch->child_sleeps);
    if (channel_wait(&ch->reply, c->replies, &ch->layer_sleeps, c->sock, LAYER_SPIN_NS) != 0) {
        char end[128];
        int pid = c->pid;
        child_describe_end(c, end, sizeof end);
        c->gone = 1;
        snprintf(why, whylen, "the slave process (pid %d, %s/" SHIM_MODEL_ID "-slave) %s", pid, shim_binaries(),
                 end);
        return fmi2Fatal;
    }
    c->replies = ch->reply;
    emit_logs(s);
    if (ch->status > fmi2Warning) snprintf(why, whylen, "%s", ch->why);
    return (fmi2Status)ch->status;
}

/* A reply that does not hold what its operation promises (a child of another build?). */
static fmi2Status malformed(shim_instance *s, enum channel_op op, char *why, size_t whylen)
{
    snprintf(why, whylen, "the slave process sent a malformed reply to request %d", (int)op);
    s->child->gone = 1; /* nothing it says can be trusted now */
    return fmi2Fatal;
}

static void child_release(shim_instance *s)
{
    struct child *c = s->child;
    if (!c) return;
    child_end(c);
    free(c->settable);
    free(c->strings);
    free(c);
    s->child = NULL;
}

/* The reply of OP_CREATE: the value references of the Reals that may be queued. */
static int take_settable(struct child *c)
{
    wire w = wire_in(c->ch);
    const char *vrs;
    uint32_t n, top = 0;
    if (wire_take_refs(&w, &vrs, &n) != 0) return -1;
    for (uint32_t k = 0; k < n; k++)
        if (wire_ref(vrs, k) >= top) top = wire_ref(vrs, k) + 1;
    if (top > 1000000 || !(c->settable = calloc(top ? top : 1, 1))) return -1;
    for (uint32_t k = 0; k < n; k++) c->settable[wire_ref(vrs, k)] = 1;
    c->nsettable = top;
    return 0;
}

static int child_create(shim_instance *s, char *why, size_t whylen)
{
    if (s->child) { /* fmi2Reset: a new slave object in the same child */
        s->child->ch->npending = 0;
        return call(s, OP_RENEW, 0, NULL, why, whylen) == fmi2OK ? 0 : -1;
    }
    struct child *c = calloc(1, sizeof *c);
    if (!c) {
        snprintf(why, whylen, "out of memory");
        return -1;
    }
    c->sock = -1;
    s->child = c;
    char program[PATH_MAX + 64];
    snprintf(program, sizeof program, "%s/" SHIM_MODEL_ID "-slave", shim_binaries());
    if (child_spawn(c, program, shim_binaries(), why, whylen) != 0) {
        child_release(s);
        return -1;
    }
    wire w = wire_out(c->ch);
    if (wire_put_create(&w, s->name, s->resources, why, whylen) != 0 ||
        call(s, OP_CREATE, (uint32_t)s->visible, &w, why, whylen) != fmi2OK) {
        child_release(s);
        return -1;
    }
    if (take_settable(c) != 0) {
        malformed(s, OP_CREATE, why, whylen);
        child_release(s);
        return -1;
    }
    return 0;
}

static fmi2Status child_setup(shim_instance *s, double start, int stop_defined, double stop, int tol_defined,
                              double tol, char *why, size_t whylen)
{
    wire w = wire_out(s->child->ch);
    wire_setup a = {start, stop, tol, stop_defined, tol_defined};
    wire_put_setup(&w, &a);
    return call(s, OP_SETUP, 0, &w, why, whylen);
}

static fmi2Status child_lifecycle(shim_instance *s, enum slave_method m, char *why, size_t whylen)
{
    return call(s, OP_LIFECYCLE, m, NULL, why, whylen);
}

static fmi2Status child_do_step(shim_instance *s, double t, double h, char *why, size_t whylen)
{
    wire w = wire_out(s->child->ch);
    wire_put_step(&w, t, h);
    return call(s, OP_DO_STEP, 0, &w, why, whylen);
}

static enum wire_kind kind_of(enum slave_method m)
{
    return m == M_GET_REAL || m == M_SET_REAL ? WIRE_F64 : m == M_GET_STRING || m == M_SET_STRING ? WIRE_STRING
                                                                                                  : WIRE_I32;
}

static fmi2Status child_get(shim_instance *s, enum slave_method m, const fmi2ValueReference vr[], size_t n,
                            void *out, char *why, size_t whylen)
{
    struct child *c = s->child;
    wire w = wire_out(c->ch);
    if (wire_put_refs(&w, vr, n, why, whylen) != 0) return fmi2Error;
    fmi2Status st = call(s, OP_GET, m, &w, why, whylen);
    if (st > fmi2Warning) return st;
    wire r = wire_in(c->ch);
    if (kind_of(m) != WIRE_STRING)
        return wire_take_values(&r, kind_of(m), out, n) == 0 ? st : malformed(s, OP_GET, why, whylen);
    char *copy = malloc(r.len ? r.len : 1); /* valid until the next call */
    if (!copy) {
        snprintf(why, whylen, "out of memory");
        return fmi2Error;
    }
    memcpy(copy, r.data, r.len);
    free(c->strings);
    c->strings = copy;
    r.data = copy; /* the strings point into the copy */
    return wire_take_values(&r, WIRE_STRING, out, n) == 0 ? st : malformed(s, OP_GET, why, whylen);
}

static int queueable(const shim_instance *s, enum slave_method m, const fmi2ValueReference vr[], size_t n)
{
    const struct child *c = s->child;
    if (m != M_SET_REAL || s->mode != S_INITIALIZED || n > CHANNEL_PENDING - c->ch->npending) return 0;
    for (size_t i = 0; i < n; i++)
        if (vr[i] >= c->nsettable || !c->settable[vr[i]]) return 0;
    return 1;
}

static fmi2Status child_set(shim_instance *s, enum slave_method m, const fmi2ValueReference vr[], size_t n,
                            const void *values, char *why, size_t whylen)
{
    struct channel *ch = s->child->ch;
    if (!s->child->gone && queueable(s, m, vr, n)) {
        memcpy(ch->pending_vr + ch->npending, vr, 4 * n);
        memcpy(ch->pending_value + ch->npending, values, 8 * n);
        ch->npending += (uint32_t)n;
        return fmi2OK;
    }
    wire w = wire_out(ch);
    if (wire_put_refs(&w, vr, n, why, whylen) != 0 || wire_put_values(&w, kind_of(m), values, n, why, whylen) != 0)
        return fmi2Error;
    return call(s, OP_SET, m, &w, why, whylen);
}

/* FMUstates: the child's handles (its state objects' addresses), never dereferenced here. */
static fmi2Status handle_reply(shim_instance *s, enum channel_op op, fmi2Status st, fmi2FMUstate *state,
                               char *why, size_t whylen)
{
    uint64_t handle = 0;
    wire r = wire_in(s->child->ch);
    if (st <= fmi2Warning && wire_take_handle(&r, &handle) != 0) return malformed(s, op, why, whylen);
    *state = (fmi2FMUstate)(uintptr_t)handle;
    return st;
}

static fmi2Status child_get_state(shim_instance *s, fmi2FMUstate *state, char *why, size_t whylen)
{
    return handle_reply(s, OP_GET_STATE, call(s, OP_GET_STATE, 0, NULL, why, whylen), state, why, whylen);
}

static fmi2Status state_call(shim_instance *s, enum channel_op op, fmi2FMUstate state, char *why, size_t whylen)
{
    wire w = wire_out(s->child->ch);
    wire_put_handle(&w, (uint64_t)(uintptr_t)state);
    return call(s, op, 0, &w, why, whylen);
}

static fmi2Status child_set_state(shim_instance *s, fmi2FMUstate state, char *why, size_t whylen)
{
    return state_call(s, OP_SET_STATE, state, why, whylen);
}

static void child_free_state(shim_instance *s, fmi2FMUstate state)
{
    char why[256];
    if (state && s->child && !s->child->gone) state_call(s, OP_FREE_STATE, state, why, sizeof why);
}

static fmi2Status child_state_bytes(shim_instance *s, fmi2FMUstate state, char **data, size_t *n, char *why,
                                    size_t whylen)
{
    fmi2Status st = state_call(s, OP_STATE_BYTES, state, why, whylen);
    *data = NULL;
    if (st > fmi2Warning) return st;
    wire r = wire_in(s->child->ch);
    const char *bytes;
    wire_take_bytes(&r, &bytes, n);
    if (!(*data = malloc(*n ? *n : 1))) {
        snprintf(why, whylen, "out of memory");
        return fmi2Error;
    }
    memcpy(*data, bytes, *n);
    return st;
}

static fmi2Status child_state_from_bytes(shim_instance *s, const fmi2Byte *data, size_t n, fmi2FMUstate *state,
                                         char *why, size_t whylen)
{
    wire w = wire_out(s->child->ch);
    if (wire_put_bytes(&w, data, n, why, whylen) != 0) return fmi2Error;
    fmi2Status st = call(s, OP_STATE_FROM_BYTES, 0, &w, why, whylen);
    return handle_reply(s, OP_STATE_FROM_BYTES, st, state, why, whylen);
}

const struct slave_ops child_slave = {
    child_create, child_release, child_setup, child_lifecycle, child_do_step, child_get, child_set,
    child_get_state, child_set_state, child_free_state, child_state_bytes, child_state_from_bytes,
};
