/*
 * child_spawn.c -- starting and ending one instance's child process.
 *
 * The child is started with posix_spawn (no fork of a host that may run many threads:
 * glibc's posix_spawn starts it with vfork semantics and execs at once). It gets the
 * channel's memfd and its end of a socket pair as two descriptors above both (dup2 in
 * the child clears close-on-exec on the copies; the originals close at exec), named on
 * its command line. Ending it: OP_QUIT, then up to 2 s to exit before SIGKILL.
 */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <errno.h>
#include <signal.h>
#include <spawn.h>
#include <stdio.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "child.h"

#define LOADER "/lib64/ld-linux-x86-64.so.2"
#define QUIT_TICKS 200 /* of 10 ms: the time a child has to exit */

extern char **environ;

static int start(struct child *c, const char *program, const char *binaries, int memfd, int sock_child,
                 char *why, size_t whylen)
{
    if (access(program, X_OK) != 0) chmod(program, 0755); /* unzipped without its mode bits */
    int direct = access(program, X_OK) == 0;
    int fd_memfd = (memfd > sock_child ? memfd : sock_child) + 1, fd_sock = fd_memfd + 1;
    char fd_text[2][16];
    snprintf(fd_text[0], sizeof fd_text[0], "%d", fd_memfd);
    snprintf(fd_text[1], sizeof fd_text[1], "%d", fd_sock);
    char *const argv_direct[] = {(char *)program, (char *)binaries, fd_text[0], fd_text[1], NULL};
    char *const argv_loader[] = {LOADER, (char *)program, (char *)binaries, fd_text[0], fd_text[1], NULL};
    posix_spawn_file_actions_t actions;
    posix_spawnattr_t attr;
    sigset_t none;
    sigemptyset(&none);
    int rc = posix_spawn_file_actions_init(&actions);
    if (rc == 0) {
        posix_spawn_file_actions_adddup2(&actions, memfd, fd_memfd);
        posix_spawn_file_actions_adddup2(&actions, sock_child, fd_sock);
        rc = posix_spawnattr_init(&attr);
        if (rc == 0) {
            posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETSIGMASK); /* not the host thread's mask */
            posix_spawnattr_setsigmask(&attr, &none);
            rc = direct ? posix_spawn(&c->pid, program, &actions, &attr, argv_direct, environ)
                        : posix_spawn(&c->pid, LOADER, &actions, &attr, argv_loader, environ);
            posix_spawnattr_destroy(&attr);
        }
        posix_spawn_file_actions_destroy(&actions);
    }
    if (rc != 0) {
        c->pid = 0;
        snprintf(why, whylen, "cannot start the slave process %s: %s", program, strerror(rc));
        return -1;
    }
    return 0;
}

int child_spawn(struct child *c, const char *program, const char *binaries, char *why, size_t whylen)
{
    int memfd = (int)syscall(SYS_memfd_create, "pumacosim-channel", 1u /* MFD_CLOEXEC */), sv[2] = {-1, -1};
    int rc = -1;
    c->ch = NULL;
    if (memfd < 0 || ftruncate(memfd, sizeof(struct channel)) != 0 ||
        socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, sv) != 0) {
        snprintf(why, whylen, "cannot make the channel to a slave process: %s", strerror(errno));
    } else if ((c->ch = mmap(NULL, sizeof(struct channel), PROT_READ | PROT_WRITE, MAP_SHARED, memfd, 0)) ==
               MAP_FAILED) {
        c->ch = NULL;
        snprintf(why, whylen, "cannot map the channel to a slave process: %s", strerror(errno));
    } else if (start(c, program, binaries, memfd, sv[1], why, whylen) == 0) {
        c->sock = sv[0];
        sv[0] = -1;
        rc = 0;
    }
    if (rc != 0 && c->ch) {
        munmap(c->ch, sizeof(struct channel));
        c->ch = NULL;
    }
    int fds[] = {memfd, sv[0], sv[1]};
    for (int k = 0; k < 3; k++)
        if (fds[k] >= 0) close(fds[k]);
    return rc;
}

/* Waits for the child to end (SIGKILL after QUIT_TICKS); 1 if it had to be killed. */
static int reap(struct child *c, int *status)
{
    const struct timespec tick = {0, 10000000L};
    pid_t r = 0;
    for (int k = 0; k < QUIT_TICKS && (r = waitpid(c->pid, status, WNOHANG)) == 0; k++) nanosleep(&tick, NULL);
    int killed = r == 0;
    if (killed) {
        kill(c->pid, SIGKILL);
        r = waitpid(c->pid, status, 0);
    }
    if (r != c->pid) *status = -1; /* reaped elsewhere (SIGCHLD ignored by the host) */
    c->pid = 0;
    return killed;
}

void child_describe_end(struct child *c, char *out, size_t len)
{
    int status = -1;
    int killed = c->pid > 0 && reap(c, &status);
    if (killed)
        snprintf(out, len, "closed its channel but did not end: killed");
    else if (status != -1 && WIFSIGNALED(status))
        snprintf(out, len, "killed by signal %d (%s)", WTERMSIG(status), strsignal(WTERMSIG(status)));
    else if (status != -1 && WIFEXITED(status))
        snprintf(out, len, "exited with status %d%s", WEXITSTATUS(status),
                 WEXITSTATUS(status) == 127 ? " (it could not be started)" : "");
    else
        snprintf(out, len, "ended");
}

void child_end(struct child *c)
{
    if (c->pid > 0 && !c->gone && c->ch) {
        c->ch->op = OP_QUIT;
        channel_post(&c->ch->request, &c->ch->child_sleeps);
    }
    if (c->sock >= 0) close(c->sock);
    c->sock = -1;
    int status;
    if (c->pid > 0) reap(c, &status);
    if (c->ch) munmap(c->ch, sizeof(struct channel));
    c->ch = NULL;
}
