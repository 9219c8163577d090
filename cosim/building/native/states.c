/*
 * states.c -- an instance's FMUstates: the host holds a handle (registry.c), the
 * layer the slave's state with the FMU's time and the instance's state when it was
 * taken (restored by fmi2SetFMUstate, carried in the serialized bytes).
 *
 * Serialized: a 32-byte header (magic "PCSHIM01", the state, whether the time is
 * known, the time, 8 bytes zero), then the slave's bytes.
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "shim.h"

static const char state_magic[8] = {'P', 'C', 'S', 'H', 'I', 'M', '0', '1'};

saved_state *state_find(shim_instance *s, fmi2FMUstate handle)
{
    for (size_t k = 0; handle && k < s->nstates; k++)
        if (s->states[k].handle == handle) return &s->states[k];
    return NULL;
}

int state_keep(shim_instance *s, fmi2FMUstate *target, fmi2FMUstate state, double time, int known, int mode)
{
    saved_state *rec = state_find(s, *target);
    if (rec) {
        s->ops->free_state(s, rec->state);
    } else {
        if (s->nstates == s->capacity) {
            size_t cap = s->capacity ? 2 * s->capacity : 8;
            saved_state *grown = realloc(s->states, cap * sizeof *grown);
            if (!grown) {
                s->ops->free_state(s, state);
                return -1;
            }
            s->states = grown;
            s->capacity = cap;
        }
        rec = &s->states[s->nstates++];
        rec->handle = registry_new_handle();
    }
    rec->state = state;
    rec->time = time;
    rec->time_known = known;
    rec->mode = mode;
    *target = rec->handle;
    return 0;
}

void state_forget(shim_instance *s, saved_state *rec)
{
    s->ops->free_state(s, rec->state);
    *rec = s->states[--s->nstates];
}

void states_clear(shim_instance *s)
{
    while (s->nstates) state_forget(s, &s->states[s->nstates - 1]);
}

void state_header_write(fmi2Byte *bytes, const saved_state *rec)
{
    int32_t mode = rec->mode, known = rec->time_known, zero = 0;
    memcpy(bytes, state_magic, 8);
    memcpy(bytes + 8, &mode, 4);
    memcpy(bytes + 12, &known, 4);
    memcpy(bytes + 16, &rec->time, 8);
    memcpy(bytes + 24, &zero, 4);
    memcpy(bytes + 28, &zero, 4);
}

int state_header_read(const fmi2Byte *bytes, size_t size, saved_state *rec)
{
    if (size < STATE_HEADER_SIZE || memcmp(bytes, state_magic, 8) != 0) return 0;
    int32_t mode, known;
    memcpy(&mode, bytes + 8, 4);
    memcpy(&known, bytes + 12, 4);
    memcpy(&rec->time, bytes + 16, 8);
    rec->mode = mode;
    rec->time_known = known;
    return mode < S_INSTANTIATED || mode > S_TERMINATED || !isfinite(rec->time) ? -1 : 1;
}

/* ---------------------------------------------------------------- the calls */
#define UNKNOWN_STATE "unknown FMUstate %p (not made by this instance, or already freed)"

fmi2Status call_get_state(shim_instance *s, const char *func, fmi2FMUstate *handle)
{
    char why[2048] = "";
    if (!handle) return refuse(s, func, "FMUstate = NULL");
    fmi2FMUstate fresh = NULL;
    fmi2Status st = answered(s, func, s->ops->get_state(s, &fresh, why, sizeof why), why);
    if (st > fmi2Warning) return st;
    if (state_keep(s, handle, fresh, s->time, s->time_known, s->mode) != 0) return refuse(s, func, "out of memory");
    return st;
}

fmi2Status call_set_state(shim_instance *s, const char *func, fmi2FMUstate handle)
{
    char why[2048] = "";
    saved_state *rec = state_find(s, handle);
    if (!rec) return refuse(s, func, UNKNOWN_STATE, handle);
    saved_state saved = *rec;
    fmi2Status st = answered(s, func, s->ops->set_state(s, saved.state, why, sizeof why), why);
    if (st <= fmi2Warning) {
        s->mode = saved.mode;
        s->time = saved.time;
        s->time_known = saved.time_known;
    }
    return st;
}

fmi2Status call_free_state(shim_instance *s, const char *func, fmi2FMUstate *handle)
{
    if (!handle || !*handle) return fmi2OK; /* a NULL state is ignored */
    saved_state *rec = state_find(s, *handle);
    if (!rec) return refuse(s, func, UNKNOWN_STATE, *handle);
    state_forget(s, rec);
    *handle = NULL;
    return fmi2OK;
}

/* The slave's bytes of a state of this instance (malloc'd into *data), or the refusal. */
static fmi2Status slave_bytes(shim_instance *s, const char *func, fmi2FMUstate handle, saved_state **rec,
                              char **data, size_t *n)
{
    char why[2048] = "";
    *data = NULL;
    if (!(*rec = state_find(s, handle))) return refuse(s, func, UNKNOWN_STATE, handle);
    return answered(s, func, s->ops->state_bytes(s, (*rec)->state, data, n, why, sizeof why), why);
}

fmi2Status call_state_size(shim_instance *s, const char *func, fmi2FMUstate handle, size_t *size)
{
    if (!size) return refuse(s, func, "size = NULL");
    saved_state *rec;
    char *data;
    size_t n = 0;
    fmi2Status st = slave_bytes(s, func, handle, &rec, &data, &n);
    free(data);
    if (st <= fmi2Warning) *size = n + STATE_HEADER_SIZE;
    return st;
}

fmi2Status call_serialize(shim_instance *s, const char *func, fmi2FMUstate handle, fmi2Byte bytes[], size_t size)
{
    saved_state *rec;
    char *data;
    size_t n = 0;
    fmi2Status st = slave_bytes(s, func, handle, &rec, &data, &n);
    if (st > fmi2Warning) return st;
    if (!bytes || size != n + STATE_HEADER_SIZE) {
        free(data);
        return refuse(s, func, "size = %zu, but the serialized state has %zu bytes", size, n + STATE_HEADER_SIZE);
    }
    state_header_write(bytes, rec);
    memcpy(bytes + STATE_HEADER_SIZE, data, n);
    free(data);
    return st;
}

fmi2Status call_deserialize(shim_instance *s, const char *func, const fmi2Byte bytes[], size_t size,
                            fmi2FMUstate *handle)
{
    char why[2048] = "";
    if (!bytes || !handle) return refuse(s, func, "serializedState or FMUstate is NULL");
    saved_state head = {.mode = S_INITIALIZED};
    int ours = state_header_read(bytes, size, &head); /* else: another layer's bytes; the time comes
                                                        with the next doStep */
    if (ours < 0) return refuse(s, func, "corrupt state header (state %d, time %.17g)", head.mode, head.time);
    size_t skip = ours ? STATE_HEADER_SIZE : 0;
    fmi2FMUstate fresh = NULL;
    fmi2Status st = answered(s, func, s->ops->state_from_bytes(s, bytes + skip, size - skip, &fresh, why,
                                                               sizeof why), why);
    if (st > fmi2Warning) return st;
    if (state_keep(s, handle, fresh, head.time, head.time_known, head.mode) != 0)
        return refuse(s, func, "out of memory");
    return st;
}
