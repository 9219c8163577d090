/*
 * registry.c -- the live instances of this process, by the handle their host holds.
 *
 * A host may call a function with a component it has freed, or with any pointer at
 * all (the standard leaves that undefined; a buggy host does it). The layer never
 * reads through such a pointer: the host holds a handle, a number of this registry
 * never given out before (HANDLE_BASE + 16 k, so it does not look like data and no
 * freed address comes back as a live handle), and every call looks it up here by
 * comparison. Lookups hold a mutex: instances of one process may live in several
 * threads (one instance's functions are not called from two threads at once).
 */
#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

#include "shim.h"

#define HANDLE_BASE ((uintptr_t)0x50554d4100000000ull) /* "PUMA" */

static pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;
static struct entry {
    const void *handle;
    shim_instance *s;
} *live;
static size_t nlive, capacity;
static uintptr_t serial;

void *registry_new_handle(void)
{
    pthread_mutex_lock(&lock);
    void *h = (void *)(HANDLE_BASE + 16 * ++serial);
    pthread_mutex_unlock(&lock);
    return h;
}

void *registry_add(shim_instance *s)
{
    void *h = registry_new_handle();
    pthread_mutex_lock(&lock);
    if (nlive == capacity) {
        size_t cap = capacity ? 2 * capacity : 16;
        struct entry *grown = realloc(live, cap * sizeof *grown);
        if (!grown) {
            pthread_mutex_unlock(&lock);
            return NULL;
        }
        live = grown;
        capacity = cap;
    }
    live[nlive++] = (struct entry){h, s};
    pthread_mutex_unlock(&lock);
    s->handle = h;
    return h;
}

static size_t position(const void *handle) /* lock held; nlive if unknown */
{
    size_t k = 0;
    while (k < nlive && live[k].handle != handle) k++;
    return k;
}

shim_instance *registry_find(const void *handle)
{
    if (!handle) return NULL;
    pthread_mutex_lock(&lock);
    size_t k = position(handle);
    shim_instance *s = k < nlive ? live[k].s : NULL;
    pthread_mutex_unlock(&lock);
    return s;
}

shim_instance *registry_remove(const void *handle)
{
    if (!handle) return NULL;
    pthread_mutex_lock(&lock);
    size_t k = position(handle);
    shim_instance *s = NULL;
    if (k < nlive) {
        s = live[k].s;
        live[k] = live[--nlive];
    }
    pthread_mutex_unlock(&lock);
    return s;
}

shim_instance *instance_of(const void *handle, const char *func)
{
    shim_instance *s = registry_find(handle);
    if (!s)
        fprintf(stderr, SHIM_MODEL_ID ": %s called with %s component %p: refused with fmi2Error\n", func,
                handle ? "an unknown or freed" : "a NULL", handle);
    return s;
}
