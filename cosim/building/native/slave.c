/*
 * slave.c -- one instance's Python slave: every call from the FMI layer into Python.
 *
 * The instance holds a runtime.Slave (cosim/building/runtime.py, shipped in the FMU as
 * SHIM_RUNTIME_MODULE) made by slave_new: the explicit link between this layer and the
 * Python slave. Each function takes the GIL, calls one of its methods, forwards the
 * log messages the slave queued (with debug logging on, filtered by category, as
 * pythonfmu does) and releases the GIL. A Python exception becomes fmi2Fatal with its
 * text in `why`; the slave's objects stay intact, so the instance can still be freed.
 *
 * One fast path: in the initialized state, the Reals a slave declared with the
 * project's slave_support are read and written in their Python lists directly, and
 * fmi2DoStep calls the slave's do_step; a get after a value was set through Python
 * (until the next doStep: a slave may derive data lazily after a set) goes to Python.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "shim.h"

static const char *const method_names[M_COUNT_] = {
    "setup_experiment", "enter_initialization_mode", "exit_initialization_mode", "terminate",
    "drain_log", "get_real", "get_integer", "get_boolean", "get_string", "set_real",
    "set_integer", "set_boolean", "set_string", "get_state", "set_state"};

static void drop(PyObj **p)
{
    if (*p) py.DecRef(*p);
    *p = NULL;
}

/* The slave's pending log messages to the host (GIL held): warnings and worse always,
 * the others as fmi2SetDebugLogging asked. */
static void forward_log(shim_instance *s)
{
    if (!s->log_queue || py.ListSize(s->log_queue) <= 0) return;
    PyObj *messages = py.CallObject(s->methods[M_DRAIN_LOG], NULL);
    ptrdiff_t n = messages ? py.ListSize(messages) : -1;
    for (ptrdiff_t k = 0; k < n; k++) {
        PyObj *m = py.ListGetItem(messages, k);
        fmi2Status status = (fmi2Status)py.LongAsLong(py.TupleGetItem(m, 0));
        const char *category = py.UnicodeAsUTF8(py.TupleGetItem(m, 1));
        const char *text = py.UnicodeAsUTF8(py.TupleGetItem(m, 2));
        if (category && text && (status >= fmi2Warning || instance_category_enabled(s, category)))
            shim_emit(s, status, *category ? category : NULL, text);
    }
    if (messages) py.DecRef(messages);
    if (py.ErrOccurred()) py.ErrClear();
}

/* After a Python call: fmi2OK, the slave's refusal status if it returned False (it
 * logged why), or fmi2Fatal with the exception's text (GIL held). */
static fmi2Status outcome(shim_instance *s, PyObj *result, char *why, size_t whylen)
{
    fmi2Status st = fmi2OK;
    if (!result) {
        python_error_text(why, whylen);
        st = fmi2Fatal;
    } else {
        if (result == py.False) st = s->refusal;
        py.DecRef(result);
    }
    forward_log(s);
    return st;
}

static void slots_release(shim_instance *s)
{
    for (size_t k = 0; k < s->nslots; k++) drop(&s->slots[k].list);
    free(s->slots);
    s->slots = NULL;
    s->nslots = 0;
}

/* The slave's served Reals, from Slave.slots = ((vr, list, index, settable), ...). */
static int slots_take(shim_instance *s, PyObj *table)
{
    ptrdiff_t n = table ? py.TupleSize(table) : -1;
    size_t top = 0;
    if (n < 0) return -1;
    for (ptrdiff_t k = 0; k < n; k++) {
        long vr = py.LongAsLong(py.TupleGetItem(py.TupleGetItem(table, k), 0));
        if (vr < 0 || vr > 1000000) return -1;
        if ((size_t)vr + 1 > top) top = (size_t)vr + 1;
    }
    s->slots = calloc(top ? top : 1, sizeof *s->slots);
    if (!s->slots) return -1;
    s->nslots = top;
    for (ptrdiff_t k = 0; k < n; k++) {
        PyObj *row = py.TupleGetItem(table, k);
        fast_slot *slot = &s->slots[py.LongAsLong(py.TupleGetItem(row, 0))];
        drop(&slot->list);
        slot->list = py.TupleGetItem(row, 1);
        py.IncRef(slot->list);
        slot->index = py.LongAsLong(py.TupleGetItem(row, 2));
        slot->settable = py.IsTrue(py.TupleGetItem(row, 3)) == 1;
    }
    return py.ErrOccurred() ? -1 : 0;
}

static void slave_release(shim_instance *s)
{
    if (!s->slave) return;
    int g = py.GILEnsure();
    slots_release(s);
    for (int m = 0; m < M_COUNT_; m++) drop(&s->methods[m]);
    drop(&s->do_step);
    drop(&s->log_queue);
    drop(&s->strings);
    drop(&s->slave);
    py.GILRelease(g);
}

static int slave_new(shim_instance *s, char *why, size_t whylen)
{
    slave_release(s);
    int g = py.GILEnsure(), rc = -1;
    PyObj *sys = NULL, *path = NULL, *res = NULL, *module = NULL, *cls = NULL, *name = NULL;
    sys = py.ImportModule("sys");
    path = sys ? py.GetAttrString(sys, "path") : NULL;
    res = path ? py.UnicodeDecodeFSDefault(s->resources) : NULL;
    /* resources first on sys.path, as pythonfmu does: the runtime module is there */
    if (!res || (py.Contains(path, res) != 1 && py.ListInsert(path, 0, res) != 0)) goto out;
    module = py.ImportModule(SHIM_RUNTIME_MODULE);
    cls = module ? py.GetAttrString(module, "Slave") : NULL;
    name = cls ? py.UnicodeFromString(s->name) : NULL;
    s->slave = name ? py.CallFunctionObjArgs(cls, res, name, s->visible ? py.True : py.False,
                                             NULL) : NULL;
    if (!s->slave) goto out;
    for (int m = 0; m < M_COUNT_; m++)
        if (!(s->methods[m] = py.GetAttrString(s->slave, method_names[m]))) goto out;
    s->do_step = py.GetAttrString(s->slave, "do_step");
    s->log_queue = s->do_step ? py.GetAttrString(s->slave, "log_queue") : NULL;
    PyObj *refusal = s->log_queue ? py.GetAttrString(s->slave, "refusal") : NULL;
    s->refusal = refusal ? (fmi2Status)py.LongAsLong(refusal) : fmi2Discard;
    if (refusal) py.DecRef(refusal);
    PyObj *table = refusal ? py.GetAttrString(s->slave, "slots") : NULL;
    int taken = table ? slots_take(s, table) : -1;
    if (table) py.DecRef(table);
    if (taken != 0) goto out;
    forward_log(s);
    rc = 0;
out:
    if (rc != 0) python_error_text(why, whylen);
    PyObj *held[] = {name, cls, module, res, path, sys};
    for (size_t k = 0; k < sizeof held / sizeof *held; k++)
        if (held[k]) py.DecRef(held[k]);
    py.GILRelease(g);
    if (rc != 0) slave_release(s);
    return rc;
}

static fmi2Status slave_setup(shim_instance *s, double start, int stop_defined, double stop,
                       int tol_defined, double tol, char *why, size_t whylen)
{
    int g = py.GILEnsure();
    PyObj *t0 = py.FloatFromDouble(start);
    PyObj *t1 = stop_defined ? py.FloatFromDouble(stop) : (py.IncRef(py.None), py.None);
    PyObj *tl = tol_defined ? py.FloatFromDouble(tol) : (py.IncRef(py.None), py.None);
    PyObj *r = py.CallFunctionObjArgs(s->methods[M_SETUP], t0, t1, tl, NULL);
    py.DecRef(t0);
    py.DecRef(t1);
    py.DecRef(tl);
    fmi2Status st = outcome(s, r, why, whylen);
    py.GILRelease(g);
    return st;
}

static fmi2Status slave_lifecycle(shim_instance *s, enum slave_method m, char *why, size_t whylen)
{
    int g = py.GILEnsure();
    fmi2Status st = outcome(s, py.CallObject(s->methods[m], NULL), why, whylen);
    py.GILRelease(g);
    return st;
}

static fmi2Status slave_do_step(shim_instance *s, double t, double h, char *why, size_t whylen)
{
    int g = py.GILEnsure();
    PyObj *pt = py.FloatFromDouble(t), *ph = py.FloatFromDouble(h);
    PyObj *r = pt && ph ? py.CallFunctionObjArgs(s->do_step, pt, ph, NULL) : NULL;
    int truth = r ? py.IsTrue(r) : -1;
    if (truth < 0) python_error_text(why, whylen);
    if (r) py.DecRef(r);
    if (pt) py.DecRef(pt);
    if (ph) py.DecRef(ph);
    forward_log(s);
    py.GILRelease(g);
    if (truth < 0) return fmi2Fatal;
    if (truth == 0) return s->refusal; /* the slave kept its state and time, and logged why */
    s->dirty = 0;
    return fmi2OK;
}

int slave_serves(const shim_instance *s, const fmi2ValueReference vr[], size_t n, int for_set)
{
    if (s->mode != S_INITIALIZED || (!for_set && s->dirty)) return 0;
    for (size_t i = 0; i < n; i++)
        if (vr[i] >= s->nslots || !s->slots[vr[i]].list || (for_set && !s->slots[vr[i]].settable))
            return 0;
    return 1;
}

static PyObj *vr_list(const fmi2ValueReference vr[], size_t n)
{
    PyObj *list = py.ListNew((ptrdiff_t)n);
    for (size_t i = 0; list && i < n; i++) py.ListSetItem(list, (ptrdiff_t)i, py.LongFromLong((long)vr[i]));
    return list;
}

static fmi2Status slave_get(shim_instance *s, enum slave_method m, const fmi2ValueReference vr[],
                     size_t n, void *out, char *why, size_t whylen)
{
    int g = py.GILEnsure();
    fmi2Status st = fmi2OK;
    if (m == M_GET_REAL && slave_serves(s, vr, n, 0)) {  /* straight from the lists */
        fmi2Real *v = out;
        for (size_t i = 0; i < n; i++) {
            const fast_slot *slot = &s->slots[vr[i]];
            v[i] = py.FloatAsDouble(py.ListGetItem(slot->list, slot->index));
        }
        if (py.ErrOccurred()) {
            python_error_text(why, whylen);
            st = fmi2Fatal;
        }
        py.GILRelease(g);
        return st;
    }
    PyObj *vrs = vr_list(vr, n);
    PyObj *values = vrs ? py.CallFunctionObjArgs(s->methods[m], vrs, NULL) : NULL;
    if (vrs) py.DecRef(vrs);
    ptrdiff_t got = values ? py.ListSize(values) : -1;
    if (values && got != (ptrdiff_t)n) { /* a slave's bug: nothing is filled in */
        py.DecRef(values);
        if (py.ErrOccurred()) py.ErrClear();
        snprintf(why, whylen, "%s of the Python slave returned %zd values for %zu value references",
                 method_names[m], got, n);
        forward_log(s);
        py.GILRelease(g);
        return fmi2Error;
    }
    if (values && m == M_GET_STRING) { /* the pointers stay valid until the next call */
        drop(&s->strings);
        s->strings = values;
        py.IncRef(values);
    }
    for (size_t i = 0; values && i < n; i++) {
        PyObj *x = py.ListGetItem(values, (ptrdiff_t)i);
        if (m == M_GET_REAL) ((fmi2Real *)out)[i] = py.FloatAsDouble(x);
        else if (m == M_GET_STRING) ((fmi2String *)out)[i] = py.BytesAsString(x);
        else ((fmi2Integer *)out)[i] = (fmi2Integer)py.LongAsLong(x);
    }
    if (values && py.ErrOccurred()) {
        py.DecRef(values);
        values = NULL;
    }
    st = outcome(s, values, why, whylen);
    py.GILRelease(g);
    return st;
}

static fmi2Status slave_set(shim_instance *s, enum slave_method m, const fmi2ValueReference vr[],
                     size_t n, const void *values, char *why, size_t whylen)
{
    int g = py.GILEnsure();
    fmi2Status st = fmi2OK;
    if (m == M_SET_REAL && slave_serves(s, vr, n, 1)) {  /* straight into the lists */
        const fmi2Real *v = values;
        for (size_t i = 0; i < n; i++) {
            const fast_slot *slot = &s->slots[vr[i]];
            py.ListSetItem(slot->list, slot->index, py.FloatFromDouble(v[i])); /* steals */
        }
        if (py.ErrOccurred()) {
            python_error_text(why, whylen);
            st = fmi2Fatal;
        }
        py.GILRelease(g);
        return st;
    }
    PyObj *vrs = vr_list(vr, n), *list = py.ListNew((ptrdiff_t)n);
    for (size_t i = 0; list && i < n; i++) {
        PyObj *x;
        if (m == M_SET_REAL) {
            x = py.FloatFromDouble(((const fmi2Real *)values)[i]);
        } else if (m == M_SET_STRING) {
            const char *text = ((const fmi2String *)values)[i] ? ((const fmi2String *)values)[i] : "";
            x = py.BytesFromStringAndSize(text, (ptrdiff_t)strlen(text));
        } else {
            x = py.LongFromLong(((const fmi2Integer *)values)[i]);
        }
        py.ListSetItem(list, (ptrdiff_t)i, x);   /* steals x */
    }
    PyObj *r = vrs && list ? py.CallFunctionObjArgs(s->methods[m], vrs, list, NULL) : NULL;
    if (vrs) py.DecRef(vrs);
    if (list) py.DecRef(list);
    s->dirty = 1;
    st = outcome(s, r, why, whylen);
    py.GILRelease(g);
    return st;
}

static fmi2Status slave_get_state(shim_instance *s, fmi2FMUstate *state, char *why, size_t whylen)
{
    int g = py.GILEnsure();
    PyObj *r = py.CallObject(s->methods[M_GET_STATE], NULL);
    *state = r;
    if (r) py.IncRef(r); /* outcome() drops one reference: the state keeps the other */
    fmi2Status st = outcome(s, r, why, whylen);
    py.GILRelease(g);
    return st;
}

static fmi2Status slave_set_state(shim_instance *s, fmi2FMUstate state, char *why, size_t whylen)
{
    int g = py.GILEnsure();
    PyObj *r = py.CallFunctionObjArgs(s->methods[M_SET_STATE], (PyObj *)state, NULL);
    s->dirty = 1;
    fmi2Status st = outcome(s, r, why, whylen);
    py.GILRelease(g);
    return st;
}

static void slave_free_state(shim_instance *s, fmi2FMUstate state)
{
    (void)s;
    if (!state) return;
    int g = py.GILEnsure();
    py.DecRef((PyObj *)state);
    py.GILRelease(g);
}

static fmi2Status slave_state_bytes(shim_instance *s, fmi2FMUstate state, char **data, size_t *n,
                             char *why, size_t whylen)
{
    int g = py.GILEnsure();
    PyObj *fn = py.GetAttrString(s->slave, "state_to_bytes");
    PyObj *r = fn ? py.CallFunctionObjArgs(fn, (PyObj *)state, NULL) : NULL;
    if (fn) py.DecRef(fn);
    ptrdiff_t size = r ? py.BytesSize(r) : -1;
    *data = size >= 0 ? malloc(size ? (size_t)size : 1) : NULL;
    if (*data) {
        memcpy(*data, py.BytesAsString(r), (size_t)size);
        *n = (size_t)size;
    } else if (r) {
        py.DecRef(r);
        r = NULL;
    }
    fmi2Status st = outcome(s, r, why, whylen);
    py.GILRelease(g);
    return st;
}

static fmi2Status slave_state_from_bytes(shim_instance *s, const fmi2Byte *data, size_t n,
                                  fmi2FMUstate *state, char *why, size_t whylen)
{
    int g = py.GILEnsure();
    PyObj *fn = py.GetAttrString(s->slave, "state_from_bytes");
    PyObj *b = py.BytesFromStringAndSize(data, (ptrdiff_t)n);
    PyObj *r = fn && b ? py.CallFunctionObjArgs(fn, b, NULL) : NULL;
    if (fn) py.DecRef(fn);
    if (b) py.DecRef(b);
    *state = r;
    if (r) py.IncRef(r);
    fmi2Status st = outcome(s, r, why, whylen);
    py.GILRelease(g);
    return st;
}

const struct slave_ops local_slave = {
    slave_new, slave_release, slave_setup, slave_lifecycle, slave_do_step, slave_get, slave_set,
    slave_get_state, slave_set_state, slave_free_state, slave_state_bytes, slave_state_from_bytes,
};
