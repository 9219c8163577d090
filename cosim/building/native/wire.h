/*
 * wire.h -- the payloads of the child channel (channel.h): one codec for both sides.
 *
 * Every operation's request (layer -> child) and reply (child -> layer) is packed and
 * unpacked here and nowhere else: child_client.c packs requests and unpacks replies,
 * child_main.c unpacks requests and packs replies. A payload is a sequence of fields in
 * this machine's byte order (both sides are one build of one FMU): u32, u64, f64,
 * NUL-terminated strings and raw bytes, at most WIRE_CAP bytes (the other half of the
 * channel's data carries the reply's log records). A put that would pass the cap, and a
 * take that would read past the payload, fails with -1 and a message; nothing is
 * written or read out of bounds.
 *
 *   operation            request                               reply
 *   OP_CREATE            name, resources (strings); arg: visible  settable Reals: n, vr[n]
 *   OP_RENEW             -                                     -
 *   OP_SETUP             start, stop_defined, stop, tol_defined, tol   -
 *   OP_LIFECYCLE         -; arg: the method                    -
 *   OP_DO_STEP           t, h                                  -
 *   OP_GET               n, vr[n]; arg: the method             n values (f64, i32 or strings)
 *   OP_SET               n, vr[n], n values; arg: the method   -
 *   OP_GET_STATE         -                                     a state handle (u64)
 *   OP_SET_STATE, OP_FREE_STATE, OP_STATE_BYTES   a handle     - ; - ; the bytes
 *   OP_STATE_FROM_BYTES  the bytes                             a handle
 *   log records (after a reply's payload): status (i32), category, text (strings)
 */
#ifndef WIRE_H
#define WIRE_H

#include <stddef.h>
#include <stdint.h>

#include "channel.h"

#define WIRE_CAP (CHANNEL_DATA / 2) /* 512 KiB: one request's or reply's payload */

/* A payload being written or read: `data` of `cap` bytes, `len` used (written) or
 * available (read), `pos` the read position. */
typedef struct {
    char *data;
    size_t cap, len, pos;
} wire;

/* The payload area of a channel: for writing (empty) or reading (its `len` bytes). */
wire wire_out(struct channel *ch);
wire wire_in(struct channel *ch);
/* A reply's log records (log_len bytes after its payload). */
wire wire_logs_in(struct channel *ch);
/* A buffer of `cap` bytes for writing, and for reading the `len` bytes written to it. */
wire wire_buffer(char *data, size_t cap, size_t len);

/* The value methods (enum slave_method of shim.h) by their wire element. */
enum wire_kind { WIRE_F64, WIRE_I32, WIRE_STRING };

typedef struct {
    double start, stop, tol;
    int stop_defined, tol_defined;
} wire_setup;

/* Requests. Each put returns 0, or -1 with a message in why (too big for one call). */
int wire_put_create(wire *w, const char *name, const char *resources, char *why, size_t whylen);
int wire_take_create(wire *w, const char **name, const char **resources);
int wire_put_setup(wire *w, const wire_setup *a);
int wire_take_setup(wire *w, wire_setup *a);
int wire_put_step(wire *w, double t, double h);
int wire_take_step(wire *w, double *t, double *h);
int wire_put_refs(wire *w, const uint32_t vr[], size_t n, char *why, size_t whylen);
/* *vr points into the payload (unaligned-safe: copy with memcpy, or use wire_ref) */
int wire_take_refs(wire *w, const char **vr, uint32_t *n);
uint32_t wire_ref(const char *vr, size_t i);
int wire_put_handle(wire *w, uint64_t handle);
int wire_take_handle(wire *w, uint64_t *handle);

/* Values of one kind, n of them: for OP_SET's request and OP_GET's reply. Strings:
 * `values` is an array of n (const char *), NULL taken as "". */
int wire_put_values(wire *w, enum wire_kind kind, const void *values, size_t n, char *why, size_t whylen);
/* Reads n values into `out` (f64: double[n], i32: int32_t[n], strings: const char *[n]
 * pointing into the payload). */
int wire_take_values(wire *w, enum wire_kind kind, void *out, size_t n);

/* Raw bytes (a serialized state): the rest of the payload. */
int wire_put_bytes(wire *w, const void *bytes, size_t n, char *why, size_t whylen);
void wire_take_bytes(wire *w, const char **bytes, size_t *n);

/* One log record; a record that does not fit is dropped (returns -1). */
int wire_put_log(wire *w, int32_t status, const char *category, const char *text);
/* The next log record, 0; -1 at the end (or a malformed rest). */
int wire_next_log(wire *w, int32_t *status, const char **category, const char **text);

#endif
