/*
 * child_client.c -- one instance's slave in a child process (the child_slave operations).
 *
 * Where the host runs another Python (interpreter.c), each instance starts its own
 * child, binaries/linux64/<id>-slave with the bundled Python (child_main.c), and
 * forwards every slave operation through a channel (channel.h); the child answers as
 * slave.c does in-process, with the same statuses, messages and values. The slave's
 * log messages come back with each reply and reach the instance's logger here, with
 * the same filter as in-process. FMUstates are the child's: a handle here.
 *
 * The child's end: fmi2FreeInstance asks it to quit and reaps it (SIGKILL after 2 s);
 * a host that exits or is killed closes its socket end, and the child quits on that.
 * A child that dies is fmi2Fatal for its instance, with how it ended.
 */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "channel.h"
#include "shim.h"

#define LAYER_SPIN_NS 2000000L /* a doStep of these slaves takes well under 2 ms */
#define LOADER "/lib64/ld-linux-x86-64.so.2"

struct child {
    pid_t pid;
    int sock;
    struct channel *ch;
    uint32_t replies;         /* replies seen */
    unsigned char *settable;  /* by value reference: a Real the child may queue */
    size_t nsettable;
    char *strings;            /* the bytes behind the last fmi2GetString's pointers */
    int gone;
};

/* "exited with status 3", "killed by signal 9" (reaping the child). */
static void describe_end(struct child *c, char *out, size_t len)
{
    int status = 0;
    pid_t r = waitpid(c->pid, &status, 0);
    if (r == c->pid && WIFSIGNALED(status))
        snprintf(out, len, "killed by signal %d (%s)", WTERMSIG(status), strsignal(WTERMSIG(status)));
    else if (r == c->pid && WIFEXITED(status))
        snprintf(out, len, "exited with status %d%s", WEXITSTATUS(status),
                 WEXITSTATUS(status) == 127 ? " (it could not be started)" : "");
    else
        snprintf(out, len, "ended");
    c->pid = 0;
}

/* The log records after the reply's payload, to the instance's logger. */
static void emit_logs(shim_instance *s)
{
    struct channel *ch = s->child->ch;
    const char *p = ch->data + ch->len, *end = p + ch->log_len;
    while (p + 4 < end) {
        int32_t status;
        memcpy(&status, p, 4);
        const char *category = p + 4, *text = category + strlen(category) + 1;
        p = text + strlen(text) + 1;
        if (status >= fmi2Warning || slave_category_enabled(s, category))
            shim_emit(s, (fmi2Status)status, *category ? category : NULL, text);
    }
}

/* One request (its payload already in ch->data, `len` bytes) and its reply. */
static fmi2Status call(shim_instance *s, enum channel_op op, uint32_t arg, size_t len, char *why, size_t whylen)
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
    ch->len = len;
    channel_post(&ch->request, &ch->child_sleeps);
    if (channel_wait(&ch->reply, c->replies, &ch->layer_sleeps, c->sock, LAYER_SPIN_NS) != 0) {
        char end[128];
        int pid = c->pid;
        describe_end(c, end, sizeof end);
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

static int too_big(size_t bytes, char *why, size_t whylen)
{
    if (bytes <= CHANNEL_DATA / 2) return 0;
    snprintf(why, whylen, "%zu bytes in one call: more than the %u a call to the slave process carries", bytes,
             CHANNEL_DATA / 2);
    return 1;
}

/* ---------------------------------------------------------------- the process */
static int spawn(struct child *c, char *why, size_t whylen)
{
    char program[PATH_MAX + 64], fd_text[2][16];
    snprintf(program, sizeof program, "%s/" SHIM_MODEL_ID "-slave", shim_binaries());
    if (access(program, X_OK) != 0) chmod(program, 0755); /* unzipped without its mode bits */
    int direct = access(program, X_OK) == 0;
    int memfd = (int)syscall(SYS_memfd_create, "pumacosim-channel", 1u /* MFD_CLOEXEC */), sv[2] = {-1, -1};
    if (memfd < 0 || ftruncate(memfd, sizeof(struct channel)) != 0 ||
        socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, sv) != 0) {
        snprintf(why, whylen, "cannot make the channel to a slave process: %s", strerror(errno));
        goto fail;
    }
    c->ch = mmap(NULL, sizeof(struct channel), PROT_READ | PROT_WRITE, MAP_SHARED, memfd, 0);
    if (c->ch == MAP_FAILED) {
        c->ch = NULL;
        snprintf(why, whylen, "cannot map the channel to a slave process: %s", strerror(errno));
        goto fail;
    }
    snprintf(fd_text[0], sizeof fd_text[0], "%d", memfd);
    snprintf(fd_text[1], sizeof fd_text[1], "%d", sv[1]);
    char *const argv_direct[] = {program, (char *)shim_binaries(), fd_text[0], fd_text[1], NULL};
    char *const argv_loader[] = {LOADER, program, (char *)shim_binaries(), fd_text[0], fd_text[1], NULL};
    pid_t pid = fork();
    if (pid == 0) { /* only async-signal-safe calls from here on */
        fcntl(memfd, F_SETFD, 0);
        fcntl(sv[1], F_SETFD, 0);
        if (direct) execv(program, argv_direct);
        else execv(LOADER, argv_loader);
        _exit(127);
    }
    if (pid < 0) {
        snprintf(why, whylen, "cannot start a slave process: %s", strerror(errno));
        goto fail;
    }
    close(memfd);
    close(sv[1]);
    c->pid = pid;
    c->sock = sv[0];
    return 0;
fail:
    if (c->ch) munmap(c->ch, sizeof(struct channel));
    c->ch = NULL;
    int fds[] = {memfd, sv[0], sv[1]};
    for (int k = 0; k < 3; k++)
        if (fds[k] >= 0) close(fds[k]);
    return -1;
}

static void child_release(shim_instance *s)
{
    struct child *c = s->child;
    if (!c) return;
    if (c->pid > 0 && !c->gone) { /* ask it to quit, then reap it */
        c->ch->op = OP_QUIT;
        channel_post(&c->ch->request, &c->ch->child_sleeps);
    }
    if (c->sock >= 0) close(c->sock);
    if (c->pid > 0) {
        const struct timespec tick = {0, 10000000L};
        int k = 0;
        while (waitpid(c->pid, NULL, WNOHANG) == 0 && k++ < 200) nanosleep(&tick, NULL);
        if (k > 200) { /* 2 s without quitting */
            kill(c->pid, SIGKILL);
            waitpid(c->pid, NULL, 0);
        }
    }
    if (c->ch) munmap(c->ch, sizeof(struct channel));
    free(c->settable);
    free(c->strings);
    free(c);
    s->child = NULL;
}

static int child_create(shim_instance *s, char *why, size_t whylen)
{
    if (s->child) { /* fmi2Reset: a new slave object in the same child */
        s->child->ch->npending = 0;
        return call(s, OP_RENEW, 0, 0, why, whylen) == fmi2OK ? 0 : -1;
    }
    struct child *c = calloc(1, sizeof *c);
    if (!c) {
        snprintf(why, whylen, "out of memory");
        return -1;
    }
    c->sock = -1;
    s->child = c;
    if (spawn(c, why, whylen) != 0) {
        child_release(s);
        return -1;
    }
    size_t a = strlen(s->name) + 1, b = strlen(s->resources) + 1;
    if (too_big(a + b, why, whylen)) {
        child_release(s);
        return -1;
    }
    memcpy(c->ch->data, s->name, a);
    memcpy(c->ch->data + a, s->resources, b);
    if (call(s, OP_CREATE, (uint32_t)s->visible, a + b, why, whylen) != fmi2OK) {
        child_release(s);
        return -1;
    }
    uint32_t n, vr, top = 0; /* the reply: the value references of the Reals that may be queued */
    memcpy(&n, c->ch->data, 4);
    const char *vrs = c->ch->data + 4;
    for (uint32_t k = 0; k < n; k++) {
        memcpy(&vr, vrs + 4 * k, 4);
        if (vr >= top) top = vr + 1;
    }
    c->settable = calloc(top ? top : 1, 1);
    for (uint32_t k = 0; c->settable && k < n; k++) {
        memcpy(&vr, vrs + 4 * k, 4);
        c->settable[vr] = 1;
    }
    c->nsettable = c->settable ? top : 0;
    return 0;
}

static fmi2Status child_setup(shim_instance *s, double start, int stop_defined, double stop, int tol_defined,
                              double tol, char *why, size_t whylen)
{
    double v[5] = {start, stop_defined, stop, tol_defined, tol};
    memcpy(s->child->ch->data, v, sizeof v);
    return call(s, OP_SETUP, 0, sizeof v, why, whylen);
}

static fmi2Status child_lifecycle(shim_instance *s, enum slave_method m, char *why, size_t whylen)
{
    return call(s, OP_LIFECYCLE, m, 0, why, whylen);
}

static fmi2Status child_do_step(shim_instance *s, double t, double h, char *why, size_t whylen)
{
    double v[2] = {t, h};
    memcpy(s->child->ch->data, v, sizeof v);
    return call(s, OP_DO_STEP, 0, sizeof v, why, whylen);
}

static size_t value_size(enum slave_method m) { return m == M_GET_REAL || m == M_SET_REAL ? 8 : 4; }

static fmi2Status child_get(shim_instance *s, enum slave_method m, const fmi2ValueReference vr[], size_t n,
                            void *out, char *why, size_t whylen)
{
    struct child *c = s->child;
    if (too_big(4 * n + 8 * n, why, whylen)) return fmi2Error;
    uint32_t count = (uint32_t)n;
    memcpy(c->ch->data, &count, 4);
    memcpy(c->ch->data + 4, vr, 4 * n);
    fmi2Status st = call(s, OP_GET, m, 4 + 4 * n, why, whylen);
    if (st > fmi2Warning) return st;
    if (m != M_GET_STRING) {
        memcpy(out, c->ch->data, value_size(m) * n);
        return st;
    }
    char *copy = malloc(c->ch->len ? c->ch->len : 1); /* valid until the next call */
    if (!copy) {
        snprintf(why, whylen, "out of memory");
        return fmi2Error;
    }
    memcpy(copy, c->ch->data, c->ch->len);
    free(c->strings);
    c->strings = copy;
    for (size_t i = 0; i < n; i++) {
        ((fmi2String *)out)[i] = copy;
        copy += strlen(copy) + 1;
    }
    return st;
}

static int queueable(const shim_instance *s, enum slave_method m, const fmi2ValueReference vr[], size_t n)
{
    const struct child *c = s->child;
    if (m != M_SET_REAL || s->mode != S_INITIALIZED || c->ch->npending + n > CHANNEL_PENDING) return 0;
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
    const fmi2String *texts = values;
    size_t bytes = 4 + 4 * n;
    for (size_t i = 0; i < n; i++) bytes += m == M_SET_STRING ? strlen(texts[i] ? texts[i] : "") + 1 : value_size(m);
    if (too_big(bytes, why, whylen)) return fmi2Error;
    uint32_t count = (uint32_t)n;
    char *p = ch->data;
    memcpy(p, &count, 4);
    memcpy(p + 4, vr, 4 * n);
    p += 4 + 4 * n;
    if (m == M_SET_STRING) {
        for (size_t i = 0; i < n; i++) {
            const char *text = texts[i] ? texts[i] : "";
            size_t k = strlen(text) + 1;
            memcpy(p, text, k);
            p += k;
        }
    } else {
        memcpy(p, values, value_size(m) * n);
    }
    return call(s, OP_SET, m, bytes, why, whylen);
}

/* FMUstates: the child's handles (its state objects' addresses), never dereferenced here. */
static fmi2Status child_get_state(shim_instance *s, fmi2FMUstate *state, char *why, size_t whylen)
{
    fmi2Status st = call(s, OP_GET_STATE, 0, 0, why, whylen);
    uint64_t handle = 0;
    if (st <= fmi2Warning) memcpy(&handle, s->child->ch->data, 8);
    *state = (fmi2FMUstate)(uintptr_t)handle;
    return st;
}

static fmi2Status state_call(shim_instance *s, enum channel_op op, fmi2FMUstate state, char *why, size_t whylen)
{
    uint64_t handle = (uint64_t)(uintptr_t)state;
    memcpy(s->child->ch->data, &handle, 8);
    return call(s, op, 0, 8, why, whylen);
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
    struct channel *ch = s->child->ch;
    *data = malloc(ch->len ? ch->len : 1);
    if (!*data) {
        snprintf(why, whylen, "out of memory");
        return fmi2Error;
    }
    memcpy(*data, ch->data, ch->len);
    *n = ch->len;
    return st;
}

static fmi2Status child_state_from_bytes(shim_instance *s, const fmi2Byte *data, size_t n, fmi2FMUstate *state,
                                         char *why, size_t whylen)
{
    if (too_big(n, why, whylen)) return fmi2Error;
    memcpy(s->child->ch->data, data, n);
    fmi2Status st = call(s, OP_STATE_FROM_BYTES, 0, n, why, whylen);
    uint64_t handle = 0;
    if (st <= fmi2Warning) memcpy(&handle, s->child->ch->data, 8);
    *state = (fmi2FMUstate)(uintptr_t)handle;
    return st;
}

const struct slave_ops child_slave = {
    child_create, child_release, child_setup, child_lifecycle, child_do_step, child_get, child_set,
    child_get_state, child_set_state, child_free_state, child_state_bytes, child_state_from_bytes,
};
