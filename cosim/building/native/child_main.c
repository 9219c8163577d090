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
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <unistd.h>

#include "channel.h"
#include "shim.h"

#define CHILD_SPIN_NS 200000L /* the next request of a stepping host comes within it */

static char logs[CHANNEL_DATA / 2];
static size_t log_used;

/* The slave's messages (slave.c's forward_log), kept for the reply. */
void shim_emit(shim_instance *s, fmi2Status status, const char *category, const char *msg)
{
    (void)s;
    size_t a = strlen(category ? category : "") + 1, b = strlen(msg) + 1;
    if (log_used + 4 + a + b > sizeof logs) return;
    int32_t st = status;
    memcpy(logs + log_used, &st, 4);
    memcpy(logs + log_used + 4, category ? category : "", a);
    memcpy(logs + log_used + 4 + a, msg, b);
    log_used += 4 + a + b;
}

static void close_other_fds(int keep1, int keep2)
{
    DIR *d = opendir("/proc/self/fd");
    if (!d) return;
    int mine = dirfd(d), fds[256], n = 0;
    for (struct dirent *e; (e = readdir(d)) && n < 256;) {
        int fd = atoi(e->d_name);
        if (fd > 2 && fd != keep1 && fd != keep2 && fd != mine) fds[n++] = fd;
    }
    closedir(d);
    for (int k = 0; k < n; k++) close(fds[k]);
}

static void reply_handle(struct channel *ch, const void *state)
{
    uint64_t handle = (uint64_t)(uintptr_t)state;
    memcpy(ch->data, &handle, 8);
    ch->len = 8;
}

static fmi2FMUstate request_handle(const struct channel *ch)
{
    uint64_t handle;
    memcpy(&handle, ch->data, 8);
    return (fmi2FMUstate)(uintptr_t)handle;
}

/* The value references of the Reals the layer may queue (fast slots, settable). */
static void reply_settable(shim_instance *s, struct channel *ch)
{
    uint32_t n = 0;
    for (size_t vr = 0; vr < s->nslots && 4 + 4 * (n + 1) <= CHANNEL_DATA / 2; vr++)
        if (s->slots[vr].list && s->slots[vr].settable) {
            uint32_t v = (uint32_t)vr;
            memcpy(ch->data + 4 + 4 * n++, &v, 4);
        }
    memcpy(ch->data, &n, 4);
    ch->len = 4 + 4 * n;
}

static fmi2Status get_values(shim_instance *s, struct channel *ch, char *why, size_t whylen)
{
    uint32_t n;
    memcpy(&n, ch->data, 4);
    fmi2ValueReference *vr = malloc(4 * (n ? n : 1));
    void *out = malloc(8 * (n ? n : 1));
    fmi2Status st = fmi2Error;
    if (vr && out) {
        memcpy(vr, ch->data + 4, 4 * n);
        st = local_slave.get(s, ch->arg, vr, n, out, why, whylen);
    }
    ch->len = 0;
    if (st <= fmi2Warning && ch->arg == M_GET_STRING) {
        for (uint32_t i = 0; i < n; i++) {
            const char *text = ((fmi2String *)out)[i] ? ((fmi2String *)out)[i] : "";
            size_t k = strlen(text) + 1;
            if (ch->len + k > CHANNEL_DATA / 2) {
                snprintf(why, whylen, "the strings of one fmi2GetString exceed %u bytes", CHANNEL_DATA / 2);
                st = fmi2Error;
                break;
            }
            memcpy(ch->data + ch->len, text, k);
            ch->len += k;
        }
    } else if (st <= fmi2Warning) {
        ch->len = (ch->arg == M_GET_REAL ? 8 : 4) * (size_t)n;
        memcpy(ch->data, out, ch->len);
    }
    free(vr);
    free(out);
    return st;
}

static fmi2Status set_values(shim_instance *s, struct channel *ch, char *why, size_t whylen)
{
    uint32_t n;
    memcpy(&n, ch->data, 4);
    const char *values = ch->data + 4 + 4 * (size_t)n;
    fmi2String *texts = NULL;
    if (ch->arg == M_SET_STRING) { /* NUL-separated in the request */
        texts = malloc(sizeof *texts * (n ? n : 1));
        for (uint32_t i = 0; texts && i < n; i++) {
            texts[i] = values;
            values += strlen(values) + 1;
        }
        if (!texts) return fmi2Error;
        values = (const char *)texts;
    }
    fmi2Status st = local_slave.set(s, ch->arg, (const fmi2ValueReference *)(ch->data + 4), n, values, why,
                                    whylen);
    free(texts);
    ch->len = 0;
    return st;
}

static fmi2Status serve(shim_instance *s, struct channel *ch, char *why, size_t whylen)
{
    double v[5];
    fmi2FMUstate state = NULL;
    fmi2Status st = fmi2OK;
    s->mode = ch->mode;
    if (ch->npending) { /* queued Reals first */
        st = local_slave.set(s, M_SET_REAL, ch->pending_vr, ch->npending, ch->pending_value, why, whylen);
        ch->npending = 0;
        if (st > fmi2Warning) return st;
    }
    size_t len = ch->len;
    ch->len = 0;
    switch ((enum channel_op)ch->op) {
    case OP_CREATE: {
        size_t a = strlen(ch->data) + 1;
        s->name = strdup(ch->data);
        s->resources = strndup(ch->data + a, len - a);
        s->visible = (int)ch->arg;
        if (!s->name || !s->resources || local_slave.create(s, why, whylen) != 0) return fmi2Fatal;
        reply_settable(s, ch);
        return fmi2OK;
    }
    case OP_RENEW:
        return local_slave.create(s, why, whylen) == 0 ? fmi2OK : fmi2Fatal;
    case OP_SETUP:
        memcpy(v, ch->data, sizeof v);
        return local_slave.setup(s, v[0], v[1] != 0.0, v[2], v[3] != 0.0, v[4], why, whylen);
    case OP_LIFECYCLE:
        return local_slave.lifecycle(s, ch->arg, why, whylen);
    case OP_DO_STEP:
        memcpy(v, ch->data, 2 * sizeof *v);
        return local_slave.do_step(s, v[0], v[1], why, whylen);
    case OP_GET:
        return get_values(s, ch, why, whylen);
    case OP_SET:
        return set_values(s, ch, why, whylen);
    case OP_GET_STATE:
        st = local_slave.get_state(s, &state, why, whylen);
        reply_handle(ch, state);
        return st;
    case OP_SET_STATE:
        return local_slave.set_state(s, request_handle(ch), why, whylen);
    case OP_FREE_STATE:
        local_slave.free_state(s, request_handle(ch));
        return fmi2OK;
    case OP_STATE_BYTES: {
        char *bytes = NULL;
        size_t n = 0;
        st = local_slave.state_bytes(s, request_handle(ch), &bytes, &n, why, whylen);
        if (st <= fmi2Warning && n > CHANNEL_DATA / 2) {
            snprintf(why, whylen, "a serialized state of %zu bytes exceeds the %u a reply carries", n,
                     CHANNEL_DATA / 2);
            st = fmi2Error;
        } else if (st <= fmi2Warning) {
            memcpy(ch->data, bytes, n);
            ch->len = n;
        }
        free(bytes);
        return st;
    }
    case OP_STATE_FROM_BYTES:
        st = local_slave.state_from_bytes(s, (const fmi2Byte *)ch->data, len, &state, why, whylen);
        reply_handle(ch, state);
        return st;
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
    for (uint32_t seen = 0;;) {
        if (channel_wait(&ch->request, seen, &ch->child_sleeps, sock, CHILD_SPIN_NS) != 0) return 0;
        seen = ch->request;
        if (ch->op == OP_QUIT) return 0;
        char why[2048] = "";
        log_used = 0;
        if (started) {
            ch->status = serve(&s, ch, why, sizeof why);
        } else { /* every request is answered with why the bundled Python did not start */
            ch->status = fmi2Fatal;
            ch->len = ch->npending = 0;
            snprintf(why, sizeof why, "%s", err);
        }
        snprintf(ch->why, sizeof ch->why, "%s", why);
        if (ch->len + log_used > CHANNEL_DATA) log_used = 0;
        memcpy(ch->data + ch->len, logs, log_used);
        ch->log_len = log_used;
        channel_post(&ch->reply, &ch->layer_sleeps);
    }
}
