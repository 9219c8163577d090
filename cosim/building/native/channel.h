/*
 * channel.h -- one instance's calls between the FMI layer and its child process.
 *
 * A shared page set (memfd) holds one request and its reply at a time: the layer
 * writes the request and bumps `request`; the child serves it, writes the reply and
 * bumps `reply`. Each side waits by yielding its core for a while (a doStep's answer
 * usually comes within it; sched_yield returns at once on an idle core and lets the
 * other process run on a busy one) and then sleeping on the futex of the counter; the
 * waker calls FUTEX_WAKE only if the other side said it sleeps. A socket pair tells either side
 * that the other is gone (its end closes when the process ends, however it ends).
 *
 * Reals set in the initialized state into the slave's fast slots cannot fail: the
 * layer queues them in `pending` and answers fmi2OK; the child applies them before it
 * serves the next request, so every later call sees them.
 */
#ifndef CHANNEL_H
#define CHANNEL_H

#include <stddef.h>
#include <stdint.h>

#define CHANNEL_DATA (1u << 20)  /* bytes of a request's or reply's payload + log records */
#define CHANNEL_PENDING 4096     /* queued Reals */

enum channel_op {
    OP_CREATE, OP_RENEW, OP_SETUP, OP_LIFECYCLE, OP_DO_STEP, OP_GET, OP_SET, OP_GET_STATE,
    OP_SET_STATE, OP_FREE_STATE, OP_STATE_BYTES, OP_STATE_FROM_BYTES, OP_QUIT
};

struct channel {
    _Atomic uint32_t request, reply;          /* counters: the futex words */
    _Atomic uint32_t child_sleeps, layer_sleeps;
    uint32_t op, arg;                         /* request: the operation, its method */
    int32_t mode;                             /* request: the instance's state (fmi_rules.h) */
    int32_t status;                           /* reply: an fmi2Status */
    uint64_t len;                             /* payload bytes in data */
    uint64_t log_len;                         /* reply: log records after the payload */
    uint32_t npending;
    uint32_t pending_vr[CHANNEL_PENDING];
    double pending_value[CHANNEL_PENDING];
    char why[2048];                           /* reply: the message of a failure */
    char data[CHANNEL_DATA];
};

/* Waits until *counter differs from `seen`: 0, or -1 when the peer behind `sock` is gone. */
int channel_wait(_Atomic uint32_t *counter, uint32_t seen, _Atomic uint32_t *sleeps, int sock,
                 long spin_ns);
/* Bumps *counter and wakes the other side if it sleeps. */
void channel_post(_Atomic uint32_t *counter, _Atomic uint32_t *sleeps);

#endif
