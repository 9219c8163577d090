/*
 * instance.c -- making and freeing an instance: its name, resources folder, logging
 * switch and registration (the slave itself is made by its slave_ops).
 */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "shim.h"

static int hex_digit(char c)
{
    return c >= '0' && c <= '9' ? c - '0' : c >= 'a' && c <= 'f' ? c - 'a' + 10 : c >= 'A' && c <= 'F' ? c - 'A' + 10
                                                                                                       : -1;
}

char *resource_folder(const char *location)
{
    const char *p = location;
    if (strncmp(p, "file://", 7) == 0) {
        p += 7;
        if (strncmp(p, "localhost/", 10) == 0) p += 9;
    } else if (strncmp(p, "file:", 5) == 0) {
        p += 5;
    }
    char *out = malloc(strlen(p) + 1), *q = out;
    if (!out) return NULL;
    for (; *p; p++) {
        int hi = p[0] == '%' ? hex_digit(p[1]) : -1, lo = hi >= 0 ? hex_digit(p[2]) : -1;
        if (lo >= 0) {
            *q++ = (char)(16 * hi + lo);
            p += 2;
        } else {
            *q++ = *p;
        }
    }
    *q = '\0';
    size_t n = strlen(out);
    while (n > 1 && out[n - 1] == '/') out[--n] = '\0';
    return out;
}

int instance_set_logging(shim_instance *s, int on, size_t n, const char *const categories[])
{
    for (size_t k = 0; k < s->ncategories; k++) free(s->categories[k]);
    free(s->categories);
    s->categories = NULL;
    s->ncategories = 0;
    s->log_on = on != 0;
    if (n == 0) return 0;
    if (!(s->categories = calloc(n, sizeof *s->categories))) return -1;
    for (size_t k = 0; k < n; k++)
        if (categories[k] && !(s->categories[s->ncategories++] = strdup(categories[k]))) return -1;
    return 0;
}

static void release(shim_instance *s)
{
    instance_set_logging(s, 0, 0, NULL);
    free(s->states);
    free(s->name);
    free(s->resources);
    free(s);
}

shim_instance *instance_new(const char *name, const char *resource_location, int visible, int logging_on,
                            char *err, size_t errlen)
{
    shim_instance *s = calloc(1, sizeof *s);
    if (s && (s->name = strdup(name)) && (s->resources = resource_folder(resource_location)) &&
        registry_add(s)) {
        s->visible = visible != 0;
        s->log_on = logging_on != 0;
        s->mode = S_INSTANTIATED;
        return s;
    }
    snprintf(err, errlen, "out of memory");
    if (s) release(s);
    return NULL;
}

void instance_free(shim_instance *s)
{
    registry_remove(s->handle);
    if (s->ops) {
        states_clear(s);
        s->ops->release(s);
    }
    release(s);
}
