/*
 * glibc_compat.c -- the functions the bundled Python needs that glibc <= 2.28 lacks.
 *
 * The bundle (libpython, lib-dynload, Debian's libssl/libexpat/libcrypt/...) is linked
 * on glibc 2.36; cosim/building/glibc_floor.py clears the versions of its references
 * newer than 2.28. Most such symbols exist in an old glibc under an older version; these
 * do not exist there at all (the stat family and mknod were inline wrappers of __xstat
 * and __xmknod in libc_nonshared.a, the rest came in 2.30-2.36). This library defines
 * them with raw x86-64 system calls. The loader dlopens it RTLD_GLOBAL after glibc's
 * pre-2.34 libraries and before the bundle; on a new glibc libc.so.6 comes earlier in
 * the global scope, so glibc's own definitions win and this is used only where glibc
 * lacks a symbol.
 *
 * Built with -nostdlib: its only libc references, __errno_location and sem_timedwait
 * (weak: libpthread.so.0 before glibc 2.34), are unversioned.
 * cc -shared -fPIC -O2 -nostdlib -fno-stack-protector -fno-builtin
 */
#if !defined(__x86_64__) || !defined(__linux__)
#error "glibc_compat.c is for x86-64 Linux"
#endif

#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <semaphore.h>
#include <stddef.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <sys/types.h>
#include <time.h>

#define EXPORT __attribute__((visibility("default")))

extern int sem_timedwait(sem_t *, const struct timespec *) __attribute__((weak));

static long sys4(long n, long a, long b, long c, long d)
{
    long ret;
    register long r10 __asm__("r10") = d;
    __asm__ volatile("syscall" : "=a"(ret) : "a"(n), "D"(a), "S"(b), "d"(c), "r"(r10)
                     : "rcx", "r11", "memory");
    return ret;
}

/* -errno to -1 and errno */
static long ret(long r)
{
    if (r < 0 && r > -4096) {
        errno = (int)-r;
        return -1;
    }
    return r;
}

/* On x86-64 struct stat and struct stat64 are the kernel's struct stat. */
static int do_fstatat(int fd, const char *path, void *buf, int flags)
{
    return (int)ret(sys4(SYS_newfstatat, fd, (long)path, (long)buf, flags));
}

#define NOFOLLOW AT_SYMLINK_NOFOLLOW
EXPORT int fstatat64(int fd, const char *p, struct stat64 *b, int f) { return do_fstatat(fd, p, b, f); }
EXPORT int fstatat(int fd, const char *p, struct stat *b, int f) { return do_fstatat(fd, p, b, f); }
EXPORT int stat64(const char *p, struct stat64 *buf) { return do_fstatat(AT_FDCWD, p, buf, 0); }
EXPORT int stat(const char *p, struct stat *buf) { return do_fstatat(AT_FDCWD, p, buf, 0); }
EXPORT int lstat64(const char *p, struct stat64 *buf) { return do_fstatat(AT_FDCWD, p, buf, NOFOLLOW); }
EXPORT int lstat(const char *p, struct stat *buf) { return do_fstatat(AT_FDCWD, p, buf, NOFOLLOW); }
EXPORT int fstat64(int fd, struct stat64 *buf) { return (int)ret(sys4(SYS_fstat, fd, (long)buf, 0, 0)); }
EXPORT int fstat(int fd, struct stat *buf) { return (int)ret(sys4(SYS_fstat, fd, (long)buf, 0, 0)); }

/* glibc's dev_t is 64-bit, the kernel's 32 (same encoding): as glibc's mknodat. */
static int do_mknodat(int fd, const char *path, mode_t mode, dev_t dev)
{
    unsigned int k_dev = (unsigned int)dev;
    if (k_dev != dev) {
        errno = EINVAL;
        return -1;
    }
    return (int)ret(sys4(SYS_mknodat, fd, (long)path, mode, k_dev));
}

EXPORT int mknodat(int fd, const char *p, mode_t mode, dev_t dev) { return do_mknodat(fd, p, mode, dev); }
EXPORT int mknod(const char *p, mode_t mode, dev_t dev) { return do_mknodat(AT_FDCWD, p, mode, dev); }

/* Linux 5.9; ENOSYS before (Python then closes the descriptors one by one). */
EXPORT int close_range(unsigned int first, unsigned int last, int flags)
{
    return (int)ret(sys4(436 /* SYS_close_range */, first, last, flags, 0));
}

static void now(clockid_t clock, struct timespec *ts)
{
    sys4(SYS_clock_gettime, clock, (long)ts, 0, 0);
}

/* sem_timedwait takes a CLOCK_REALTIME deadline: a CLOCK_MONOTONIC one is converted,
 * and waited for again if the real-time clock stepped forward meanwhile. */
EXPORT int sem_clockwait(sem_t *sem, clockid_t clock, const struct timespec *abstime)
{
    if ((clock != CLOCK_MONOTONIC && clock != CLOCK_REALTIME) || abstime->tv_nsec < 0
        || abstime->tv_nsec >= 1000000000L) {
        errno = EINVAL;
        return -1;
    }
    if (!sem_timedwait) {
        errno = ENOSYS;
        return -1;
    }
    if (clock == CLOCK_REALTIME) return sem_timedwait(sem, abstime);
    for (;;) {
        struct timespec mono, real, until;
        now(CLOCK_MONOTONIC, &mono);
        now(CLOCK_REALTIME, &real);
        long long sec = (long long)abstime->tv_sec - mono.tv_sec;
        long nsec = abstime->tv_nsec - mono.tv_nsec;
        if (nsec < 0) {
            nsec += 1000000000L;
            sec--;
        }
        if (sec < 0) sec = nsec = 0; /* past: sem_timedwait only tries */
        if (sec > (1LL << 40)) sec = 1LL << 40; /* some 35000 years: no overflow */
        until.tv_sec = real.tv_sec + sec;
        until.tv_nsec = real.tv_nsec + nsec;
        if (until.tv_nsec >= 1000000000L) {
            until.tv_nsec -= 1000000000L;
            until.tv_sec++;
        }
        int r = sem_timedwait(sem, &until);
        if (r == 0 || errno != ETIMEDOUT) return r;
        now(CLOCK_MONOTONIC, &mono);
        if (mono.tv_sec > abstime->tv_sec
            || (mono.tv_sec == abstime->tv_sec && mono.tv_nsec >= abstime->tv_nsec))
            return r;
    }
}

/* glibc 2.36 (libexpat, libcrypt of Debian 12 use it): getrandom, else /dev/urandom;
 * like glibc's it cannot fail, so it aborts if no randomness is to be had. */
EXPORT void arc4random_buf(void *buf, size_t n)
{
    unsigned char *p = buf;
    int fd = -1;
    while (n > 0) {
        long r = fd < 0 ? sys4(SYS_getrandom, (long)p, (long)n, 0, 0)
                        : sys4(SYS_read, fd, (long)p, (long)n, 0);
        if (r == -EINTR || r == -EAGAIN) continue;
        if (r == -ENOSYS && fd < 0) {
            fd = (int)sys4(SYS_open, (long)"/dev/urandom", O_RDONLY | O_CLOEXEC, 0, 0);
            if (fd >= 0) continue;
        }
        if (r <= 0) __builtin_trap();
        p += r;
        n -= (size_t)r;
    }
    if (fd >= 0) sys4(SYS_close, fd, 0, 0, 0);
}
