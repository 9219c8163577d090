/*
 * channel.c -- waiting and waking on the shared counters of channel.h.
 */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <linux/futex.h>
#include <poll.h>
#include <sched.h>
#include <sys/syscall.h>
#include <time.h>
#include <unistd.h>

#include "channel.h"

#define SLEEP_SLICE_NS 100000000L /* between checks that the peer lives */

static long elapsed_ns(const struct timespec *t0)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (t.tv_sec - t0->tv_sec) * 1000000000L + (t.tv_nsec - t0->tv_nsec);
}

/* The peer never writes: its end readable (EOF), hung up or invalid means it is gone.
 * A failed poll (EINTR: a signal to this thread) says nothing: the wait goes on. */
static int peer_gone(int sock)
{
    struct pollfd p = {sock, POLLIN, 0};
    return poll(&p, 1, 0) > 0 && (p.revents & (POLLIN | POLLHUP | POLLERR | POLLNVAL)) != 0;
}

int channel_wait(_Atomic uint32_t *counter, uint32_t seen, _Atomic uint32_t *sleeps, int sock, long spin_ns)
{
    struct timespec t0;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (unsigned k = 0; *counter == seen; k++) {
        sched_yield(); /* at once if nothing else wants this core; else the other runs */
        if ((k & 7) == 0 && elapsed_ns(&t0) > spin_ns) break;
    }
    while (*counter == seen) {
        const struct timespec slice = {0, SLEEP_SLICE_NS};
        *sleeps = 1;
        if (*counter == seen) syscall(SYS_futex, counter, FUTEX_WAIT, seen, &slice, NULL, 0);
        *sleeps = 0;
        if (*counter == seen && peer_gone(sock)) return -1;
    }
    return 0;
}

void channel_post(_Atomic uint32_t *counter, _Atomic uint32_t *sleeps)
{
    (*counter)++;
    if (*sleeps) syscall(SYS_futex, counter, FUTEX_WAKE, 1, NULL, NULL, 0);
}
