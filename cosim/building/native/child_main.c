/*
 * child_main.c -- the child process of one instance: <id>-slave BINARIES MEMFD SOCKET.
 *
 * Started by child_client.c where the host's Python is not the FMU's. It loads the
 * bundled Python (interpreter.c), then serves the channel's requests with the
 * in-process slave (slave.c) until it is asked to quit or the layer's socket end
 * closes (the host ended, however). SIGINT is ignored: a Ctrl-C in the terminal
 * reaches the host's whole process group, and the host decides what it means. The
 * slave's log messages travel back with each reply; the layer filters them as it does
 * for an in-process slave.
 */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <dirent.h>
#include <errno.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/syscall.h>
#include <unistd.h>

#include "channel.h"
#include "shim.h"
#include "wire.h"

#define CHILD_SPIN_NS 200000L /* the next request of a stepping host comes within it */
#ifndef SYS_close_range
#define SYS_close_range 436 /* Linux 5.9; older kernels answer ENOSYS */
#endif

static char logs[WIRE_CAP];
static wire log_out;

/* The slave's messages (slave.c's forward_log), kept for the reply. */
static void collect(shim_instance *s, fmi2Status status, const char *category, const char *msg)
{
    (void)s;
    wire_put_log(&log_out, status, category, msg); /* what does not fit is dropped */
}

static int close_between(unsigned first, unsigned last)
{
    return first > last ? 0 : (int)syscall(SYS_close_range, first, last, 0u);
}

/* Closes every descriptor above 2 but `keep1` and `keep2`: close_range where the
 * kernel has it, else each one /proc/self/fd lists, until none is left. */
static void close_other_fds(int keep1, int keep2)
{
    unsigned lo = (unsigned)(keep1 < keep2 ? keep1 : keep2), hi = (unsigned)(keep1 < keep2 ? keep2 : keep1);
    if (keep1 > 2 && keep2 > 2 && close_between(3, lo - 1) == 0 && close_between(lo + 1, hi - 1) == 0 &&
        close_between(hi + 1, ~0u) == 0)
        return;
    for (int closed = 1; closed;) { /* a pass closes at most 256; the next pass finds the rest */
        DIR *d = opendir("/proc/self/fd");
        if (!d) return;
        int mine = dirfd(d), fds[256], n = 0;
        for (struct dirent *e; (e = readdir(d)) && n < 256;) {
            int fd = atoi(e->d_name);
            if (fd > 2 && fd != keep1 && fd != keep2 && fd != mine) fds[n++] = fd;
        }
        closedir(d);
        for (int k = 0; k < n; k++) close(fds[k]);
        closed = n;
    }
}

static enum wire_kind kind_of(uint32_t method)
{
    return method == M_GET_REAL || method == M_SET_REAL ? WIRE_F64
           : method == M_GET_STRING || method == M_SET_STRING ? WIRE_STRING : WIRE_I32;
}

static fmi2Status bad_request(struct channel *ch, char *why, size_t whylen)
{
    snprintf(why, whylen, "malformed request %u from the FMI layer", ch->op);
    return fmi2Fatal;
}

/* The value references in a request, copied (aligned) into a fresh array. */
static fmi2ValueReference *take_refs(wire *w, uint32_t *n)
{
    const char *raw;
    if (wire_take_refs(w, &raw, n) != 0) return NULL;
    fmi2ValueReference *vr = malloc(4 * (*n ? *n : 1));
    if (vr) memcpy(vr, raw, 4 * (size_t)*n);
    return vr;
}

static fmi2Status get_values(shim_instance *s, struct channel *ch, wire *in, char *why, size_t whylen)
{
    uint32_t n;
    fmi2ValueReference *vr = take_refs(in, &n);
    if (!vr) return bad_request(ch, why, whylen);
    void *out = malloc(8 * (n ? n : 1));
    fmi2Status st = out ? local_slave.get(s, ch->arg, vr, n, out, why, whylen) : fmi2Error;
    if (!out) snprintf(why, whylen, "out of memory");
    wire reply = wire_out(ch);
    if (st <= fmi2Warning && wire_put_values(&reply, kind_of(ch->arg), out, n, why, whylen) != 0)
        st = fmi2Error;
    ch->len = reply.len;
    free(vr);
    free(out);
    return st;
}

static fmi2Status set_values(shim_instance *s, struct channel *ch, wire *in, char *why, size_t whylen)
{
    uint32_t n;
    fmi2ValueReference *vr = take_refs(in, &n);
    void *values = vr ? malloc(8 * (n ? n : 1)) : NULL; /* doubles, int32s or string pointers */
    fmi2Status st = bad_request(ch, why, whylen);
    if (values && wire_take_values(in, kind_of(ch->arg), values, n) == 0)
        st = local_slave.set(s, ch->arg, vr, n, values, why, whylen);
    free(vr);
    free(values);
    return st;
}

static fmi2Status reply_handle(struct channel *ch, fmi2Status st, fmi2FMUstate state)
{
    wire reply = wire_out(ch);
    wire_put_handle(&reply, (uint64_t)(uintptr_t)state);
    ch->len = reply.len;
    return st;
}

static fmi2Status serve(shim_instance *s, struct channel *ch, char *why, size_t whylen)
{
    fmi2FMUstate state = NULL;
    fmi2Status st = fmi2OK;
    s->mode = ch->mode;
    if (ch->npending) { /* queued Reals first */
        st = local_slave.set(s, M_SET_REAL, ch->pending_vr, ch->npending, ch->pending_value, why, whylen);
        ch->npending = 0;
        if (st > fmi2Warning) return st;
    }
    wire in = wire_in(ch);
    ch->len = 0;
    const char *name, *resources, *bytes;
    wire_setup a;
    double t, h;
    uint64_t handle;
    size_t n;
    switch ((enum channel_op)ch->op) {
    case OP_CREATE: {
        if (wire_take_create(&in, &name, &resources) != 0) return bad_request(ch, why, whylen);
        s->name = strdup(name);
        s->resources = strdup(resources);
        s->visible = (int)ch->arg;
        if (!s->name || !s->resources || local_slave.create(s, why, whylen) != 0) return fmi2Fatal;
        uint32_t *vrs = malloc(4 * (s->nslots ? s->nslots : 1)), count = 0;
        for (size_t vr = 0; vrs && vr < s->nslots; vr++)
            if (s->slots[vr].list && s->slots[vr].settable) vrs[count++] = (uint32_t)vr;
        wire reply = wire_out(ch);
        st = vrs && wire_put_refs(&reply, vrs, count, why, whylen) == 0 ? fmi2OK : fmi2Fatal;
        ch->len = reply.len;
        free(vrs);
        return st;
    }
    case OP_RENEW:
        return local_slave.create(s, why, whylen) == 0 ? fmi2OK : fmi2Fatal;
    case OP_SETUP:
        if (wire_take_setup(&in, &a) != 0) return bad_request(ch, why, whylen);
        return local_slave.setup(s, a.start, a.stop_defined, a.stop, a.tol_defined, a.tol, why, whylen);
    case OP_LIFECYCLE:
        return local_slave.lifecycle(s, ch->arg, why, whylen);
    case OP_DO_STEP:
        if (wire_take_step(&in, &t, &h) != 0) return bad_request(ch, why, whylen);
        return local_slave.do_step(s, t, h, why, whylen);
    case OP_GET:
        return get_values(s, ch, &in, why, whylen);
    case OP_SET:
        return set_values(s, ch, &in, why, whylen);
    case OP_GET_STATE:
        st = local_slave.get_state(s, &state, why, whylen);
        return reply_handle(ch, st, state);
    case OP_SET_STATE:
    case OP_FREE_STATE:
    case OP_STATE_BYTES:
        if (wire_take_handle(&in, &handle) != 0) return bad_request(ch, why, whylen);
        state = (fmi2FMUstate)(uintptr_t)handle;
        if (ch->op == OP_SET_STATE) return local_slave.set_state(s, state, why, whylen);
        if (ch->op == OP_FREE_STATE) {
            local_slave.free_state(s, state);
            return fmi2OK;
        }
        char *serialized = NULL;
        st = local_slave.state_bytes(s, state, &serialized, &n, why, whylen);
        wire reply = wire_out(ch);
        if (st <= fmi2Warning && wire_put_bytes(&reply, serialized, n, why, whylen) != 0) st = fmi2Error;
        ch->len = reply.len;
        free(serialized);
        return st;
    case OP_STATE_FROM_BYTES:
        wire_take_bytes(&in, &bytes, &n);
        st = local_slave.state_from_bytes(s, (const fmi2Byte *)bytes, n, &state, why, whylen);
        return reply_handle(ch, st, state);
    default:
        snprintf(why, whylen, "unknown request %u", ch->op);
        return fmi2Fatal;
    }
}

int main(int argc, char **argv)
{
    if (argc != 4) {
        fprintf(stderr, "%s BINARIES MEMFD SOCKET: the slave process of " SHIM_MODEL_ID
                " (started by its FMI layer)\n", argv[0]);
        return 2;
    }
    int memfd = atoi(argv[2]), sock = atoi(argv[3]);
    close_other_fds(memfd, sock);
    signal(SIGINT, SIG_IGN); /* Ctrl-C is for the host, which decides; the child ends with it */
    struct channel *ch = mmap(NULL, sizeof *ch, PROT_READ | PROT_WRITE, MAP_SHARED, memfd, 0);
    if (ch == MAP_FAILED) return 3;
    close(memfd);
    char err[4096] = "";
    int started = python_start_bundled(argv[1], err, sizeof err) == 0;
    shim_instance s = {0};
    s.log_on = 1; /* every message goes back: the layer filters */
    s.emit = collect;
    for (uint32_t seen = 0;;) {
        if (channel_wait(&ch->request, seen, &ch->child_sleeps, sock, CHILD_SPIN_NS) != 0) return 0;
        seen = ch->request;
        if (ch->op == OP_QUIT) return 0;
        char why[2048];
        why[0] = '\0'; /* not = "": that zeroes all 2 KB on every request */
        log_out = wire_buffer(logs, sizeof logs, 0);
        if (started) {
            ch->status = serve(&s, ch, why, sizeof why);
        } else { /* every request is answered with why the bundled Python did not start */
            ch->status = fmi2Fatal;
            ch->len = ch->npending = 0;
            snprintf(why, sizeof why, "%s", err);
        }
        snprintf(ch->why, sizeof ch->why, "%s", why);
        memcpy(ch->data + ch->len, logs, log_out.len); /* payload and logs: at most WIRE_CAP each */
        ch->log_len = log_out.len;
        channel_post(&ch->reply, &ch->layer_sleeps);
    }
}
