/*
 * child.h -- one instance's child process, as the layer sees it (child_client.c,
 * child_spawn.c).
 */
#ifndef CHILD_H
#define CHILD_H

#include <stddef.h>
#include <stdint.h>
#include <sys/types.h>

#include "channel.h"

struct child {
    pid_t pid;                /* 0: reaped */
    int sock;                 /* the layer's end of the socket pair (-1: none) */
    struct channel *ch;       /* the shared channel */
    uint32_t replies;         /* replies seen */
    unsigned char *settable;  /* by value reference: a Real the child may queue */
    size_t nsettable;
    char *strings;            /* the bytes behind the last fmi2GetString's pointers */
    int gone;                 /* the child ended: every call is fmi2Fatal */
};

/* Starts the child executable `program` (through the dynamic loader if it cannot be
 * executed directly) on a new channel; 0, or -1 with a message in why. */
int child_spawn(struct child *c, const char *program, const char *binaries, char *why, size_t whylen);
/* After its socket end closed: reaps the child (killed if it has not ended within
 * 2 s) and says how it ended: "exited with status 3", "killed by signal 9 (Killed)". */
void child_describe_end(struct child *c, char *out, size_t len);
/* Asks the child to quit (unless gone), reaps it, unmaps the channel. */
void child_end(struct child *c);

#endif
