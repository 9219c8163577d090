/*
 * wire.c -- packing and unpacking the child channel's payloads (wire.h).
 */
#include <stdio.h>
#include <string.h>

#include "wire.h"

wire wire_buffer(char *data, size_t cap, size_t len) { return (wire){data, cap, len, 0}; }

wire wire_out(struct channel *ch) { return wire_buffer(ch->data, WIRE_CAP, 0); }

wire wire_in(struct channel *ch)
{
    return wire_buffer(ch->data, WIRE_CAP, ch->len <= WIRE_CAP ? (size_t)ch->len : 0);
}

wire wire_logs_in(struct channel *ch)
{
    size_t at = ch->len <= WIRE_CAP ? (size_t)ch->len : 0;
    size_t n = ch->log_len <= CHANNEL_DATA - at ? (size_t)ch->log_len : 0;
    return wire_buffer(ch->data + at, CHANNEL_DATA - at, n);
}

/* ---------------------------------------------------------------- fields */
static int room(const wire *w, size_t n) { return w->len <= w->cap && n <= w->cap - w->len; }

static int put(wire *w, const void *p, size_t n)
{
    if (!room(w, n)) return -1;
    memcpy(w->data + w->len, p, n);
    w->len += n;
    return 0;
}

static int take(wire *w, void *p, size_t n)
{
    if (w->pos > w->len || n > w->len - w->pos) return -1;
    memcpy(p, w->data + w->pos, n);
    w->pos += n;
    return 0;
}

static int put_u32(wire *w, uint32_t v) { return put(w, &v, 4); }
static int put_f64(wire *w, double v) { return put(w, &v, 8); }
static int put_str(wire *w, const char *s) { return put(w, s ? s : "", strlen(s ? s : "") + 1); }
static int take_u32(wire *w, uint32_t *v) { return take(w, v, 4); }
static int take_f64(wire *w, double *v) { return take(w, v, 8); }

/* A string in place: its bytes up to a NUL inside the payload. */
static int take_str(wire *w, const char **s)
{
    if (w->pos >= w->len) return -1;
    const char *start = w->data + w->pos, *nul = memchr(start, '\0', w->len - w->pos);
    if (!nul) return -1;
    *s = start;
    w->pos += (size_t)(nul - start) + 1;
    return 0;
}

static int too_big(size_t bytes, char *why, size_t whylen)
{
    snprintf(why, whylen, "%zu bytes in one call: more than the %u a call to the slave process carries", bytes,
             (unsigned)WIRE_CAP);
    return -1;
}

/* ---------------------------------------------------------------- requests */
int wire_put_create(wire *w, const char *name, const char *resources, char *why, size_t whylen)
{
    size_t need = strlen(name) + strlen(resources) + 2;
    if (!room(w, need)) return too_big(need, why, whylen);
    return put_str(w, name) | put_str(w, resources);
}

int wire_take_create(wire *w, const char **name, const char **resources)
{
    return take_str(w, name) != 0 || take_str(w, resources) != 0 ? -1 : 0;
}

int wire_put_setup(wire *w, const wire_setup *a)
{
    return put_f64(w, a->start) | put_u32(w, a->stop_defined != 0) | put_f64(w, a->stop) |
           put_u32(w, a->tol_defined != 0) | put_f64(w, a->tol);
}

int wire_take_setup(wire *w, wire_setup *a)
{
    uint32_t stop_defined, tol_defined;
    if (take_f64(w, &a->start) || take_u32(w, &stop_defined) || take_f64(w, &a->stop) ||
        take_u32(w, &tol_defined) || take_f64(w, &a->tol))
        return -1;
    a->stop_defined = stop_defined != 0;
    a->tol_defined = tol_defined != 0;
    return 0;
}

int wire_put_step(wire *w, double t, double h) { return put_f64(w, t) | put_f64(w, h); }

int wire_take_step(wire *w, double *t, double *h) { return take_f64(w, t) || take_f64(w, h) ? -1 : 0; }

int wire_put_refs(wire *w, const uint32_t vr[], size_t n, char *why, size_t whylen)
{
    if (n > UINT32_MAX || n > (WIRE_CAP - 4) / 4 || !room(w, 4 + 4 * n)) return too_big(4 + 4 * n, why, whylen);
    return put_u32(w, (uint32_t)n) | put(w, vr, 4 * n);
}

int wire_take_refs(wire *w, const char **vr, uint32_t *n)
{
    if (take_u32(w, n) != 0 || w->len - w->pos < 4 * (size_t)*n) return -1;
    *vr = w->data + w->pos;
    w->pos += 4 * (size_t)*n;
    return 0;
}

uint32_t wire_ref(const char *vr, size_t i)
{
    uint32_t v;
    memcpy(&v, vr + 4 * i, 4);
    return v;
}

int wire_put_handle(wire *w, uint64_t handle) { return put(w, &handle, 8); }

int wire_take_handle(wire *w, uint64_t *handle) { return take(w, handle, 8); }

/* ---------------------------------------------------------------- values */
static size_t element(enum wire_kind kind) { return kind == WIRE_F64 ? 8 : 4; }

int wire_put_values(wire *w, enum wire_kind kind, const void *values, size_t n, char *why, size_t whylen)
{
    if (kind != WIRE_STRING) {
        if (n > WIRE_CAP / element(kind) || !room(w, element(kind) * n))
            return too_big(w->len + element(kind) * n, why, whylen);
        return put(w, values, element(kind) * n);
    }
    const char *const *texts = values;
    size_t need = 0;
    for (size_t i = 0; i < n; i++) {
        need += strlen(texts[i] ? texts[i] : "") + 1;
        if (need > WIRE_CAP) break;
    }
    if (!room(w, need)) return too_big(w->len + need, why, whylen);
    for (size_t i = 0; i < n; i++) put_str(w, texts[i]);
    return 0;
}

int wire_take_values(wire *w, enum wire_kind kind, void *out, size_t n)
{
    if (kind != WIRE_STRING) return n > WIRE_CAP / element(kind) ? -1 : take(w, out, element(kind) * n);
    const char **texts = out;
    for (size_t i = 0; i < n; i++)
        if (take_str(w, &texts[i]) != 0) return -1;
    return 0;
}

int wire_put_bytes(wire *w, const void *bytes, size_t n, char *why, size_t whylen)
{
    return room(w, n) ? put(w, bytes, n) : too_big(w->len + n, why, whylen);
}

void wire_take_bytes(wire *w, const char **bytes, size_t *n)
{
    *bytes = w->data + w->pos;
    *n = w->len - w->pos;
    w->pos = w->len;
}

/* ---------------------------------------------------------------- log records */
int wire_put_log(wire *w, int32_t status, const char *category, const char *text)
{
    size_t need = 4 + strlen(category ? category : "") + 1 + strlen(text ? text : "") + 1;
    if (!room(w, need)) return -1;
    return put(w, &status, 4) | put_str(w, category) | put_str(w, text);
}

int wire_next_log(wire *w, int32_t *status, const char **category, const char **text)
{
    if (take(w, status, 4) != 0 || take_str(w, category) != 0 || take_str(w, text) != 0) {
        w->pos = w->len;
        return -1;
    }
    return 0;
}
