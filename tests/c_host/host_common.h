/*
 * host_common.h -- what the plain C test hosts fmi2_host.c and fmi3_host.c share: their
 * command line, looking up a symbol, checking a status. HOST_NAME names the host in
 * messages. The command line:
 *
 *   HOST [--set VR[:i]=VALUE]... [--ramp VR=RATE]... [--t0 T0]
 *        UNZIPPED_DIR MODEL_IDENTIFIER GUID STEP_SIZE N_STEPS OUT...
 *
 * --set sets a Real (VR=VALUE) or an Integer (VR:i=VALUE) in the initialization mode
 * (inputs keep their value, parameters take it as start value), in the order given;
 * --ramp sets the Real input VR to VALUE + RATE * t before the step from t (VALUE from
 * its --set, else 0); --t0 is the start time (default 0). OUT is name=vr (a Real) or
 * name=vr:i (an Integer). Step k goes from t0 + k*h (computed, not accumulated).
 */
#ifndef HOST_COMMON_H
#define HOST_COMMON_H

#include <dlfcn.h>

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

struct setting {
    uint32_t vr;
    int is_int;
    double value;
};
struct ramp {
    uint32_t vr;
    double base, rate;
};
struct host_args {
    struct setting *settings;
    struct ramp *ramps;
    int nset, nramp, nout;
    double t0, h;
    long n;
    const char *dir, *mid, *guid;
    uint32_t *vrs;
    int *is_int;
    char **names;
};

/* A function of the FMU's library; exit 2 if it has none. */
static void *sym(void *lib, const char *name)
{
    void *p = dlsym(lib, name);
    if (!p) {
        fprintf(stderr, HOST_NAME ": missing symbol %s: %s\n", name, dlerror());
        exit(2);
    }
    return p;
}

/* Returns 4 from main when `call` answers worse than Warning (1: both FMI versions). */
#define CHECK(call, what)                                                               \
    do {                                                                                \
        int st_ = (int)(call);                                                          \
        if (st_ > 1) {                                                                  \
            fprintf(stderr, HOST_NAME ": %s returned %s\n", what, status_name(st_));    \
            return 4;                                                                   \
        }                                                                               \
    } while (0)

/* Parses argv into *a; 0, or 1 (usage) with a message on stderr. */
static int host_args_parse(int argc, char **argv, struct host_args *a)
{
    const char *prog = argv[0];
    memset(a, 0, sizeof *a);
    a->settings = calloc(argc, sizeof *a->settings);
    a->ramps = calloc(argc, sizeof *a->ramps);
    while (argc > 2 && strncmp(argv[1], "--", 2) == 0) {
        char *end;
        if (strcmp(argv[1], "--set") == 0) {
            struct setting *s = &a->settings[a->nset];
            s->vr = (uint32_t)strtoul(argv[2], &end, 10);
            s->is_int = strncmp(end, ":i", 2) == 0;
            if (s->is_int) end += 2;
            if (end == argv[2] || *end != '=') {
                fprintf(stderr, "%s: bad --set %s (VR=VALUE or VR:i=VALUE)\n", prog, argv[2]);
                return 1;
            }
            s->value = strtod(end + 1, NULL);
            a->nset++;
        } else if (strcmp(argv[1], "--ramp") == 0) {
            struct ramp *r = &a->ramps[a->nramp];
            r->vr = (uint32_t)strtoul(argv[2], &end, 10);
            if (end == argv[2] || *end != '=') {
                fprintf(stderr, "%s: bad --ramp %s (VR=RATE)\n", prog, argv[2]);
                return 1;
            }
            r->rate = strtod(end + 1, NULL);
            a->nramp++;
        } else if (strcmp(argv[1], "--t0") == 0) {
            a->t0 = strtod(argv[2], NULL);
        } else {
            fprintf(stderr, "%s: unknown option %s\n", prog, argv[1]);
            return 1;
        }
        argv += 2;
        argc -= 2;
    }
    if (argc < 6) {
        fprintf(stderr, "usage: %s [--set VR[:i]=VALUE]... [--t0 T0] DIR MODEL_IDENTIFIER GUID STEP N_STEPS "
                "[name=vr[:i]]...\n", prog);
        return 1;
    }
    a->dir = argv[1], a->mid = argv[2], a->guid = argv[3];
    a->h = strtod(argv[4], NULL);
    a->n = strtol(argv[5], NULL, 10);
    a->nout = argc - 6;
    a->vrs = calloc(a->nout ? a->nout : 1, sizeof *a->vrs);
    a->is_int = calloc(a->nout ? a->nout : 1, sizeof *a->is_int);
    a->names = calloc(a->nout ? a->nout : 1, sizeof *a->names);
    for (int i = 0; i < a->nout; i++) {
        char *spec = strdup(argv[6 + i]), *eq = strchr(spec, '='), *end;
        if (!eq) {
            fprintf(stderr, "%s: bad output spec %s\n", prog, spec);
            return 1;
        }
        *eq = '\0';
        a->names[i] = spec;
        a->vrs[i] = (uint32_t)strtoul(eq + 1, &end, 10);
        a->is_int[i] = strcmp(end, ":i") == 0;
    }
    for (int j = 0; j < a->nramp; j++) /* the base value: the last --set of that VR */
        for (int i = 0; i < a->nset; i++)
            if (!a->settings[i].is_int && a->settings[i].vr == a->ramps[j].vr) a->ramps[j].base = a->settings[i].value;
    return 0;
}

#endif
