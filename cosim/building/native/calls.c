/*
 * calls.c -- the FMI operations FMI 2.0 and FMI 3.0 share (fmi2_api.c, fmi3_api.c): each
 * checks its arguments, calls the slave, and follows the instance's state and the FMU's
 * time. The instance is found and its state checked by the caller; `func` names the
 * call in messages.
 *
 * The FMU's time t: the start time of the experiment (0 if the host gives none), t + h
 * after a successful doStep(t, h), saved with every FMUstate (and in its serialized
 * bytes) and restored with it, cleared by a reset. doStep(t, h) needs t == the FMU's
 * time (within FMI_TIME_TOLERANCE relative) and a positive finite h.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "shim.h"

shim_instance *call_new(const char *name, const char *folder, int visible, int logging_on, char *err,
                        size_t errlen)
{
    int place = python_start(shim_binaries(), err, errlen);
    shim_instance *s = place == RUN_FAILED ? NULL : instance_new(name, folder, visible, logging_on, err, errlen);
    if (s) s->ops = place == RUN_IN_CHILD ? &child_slave : &local_slave;
    return s;
}

int call_create(shim_instance *s, const char *func, char *err, size_t errlen)
{
    char why[4096] = "";
    if (s->ops->create(s, why, sizeof why) == 0) return 0;
    snprintf(err, errlen, "%s: the Python slave of " SHIM_MODEL_ID " could not be made from '%s': %s", func,
             s->resources, why);
    s->ops = NULL; /* create released what it made */
    instance_free(s);
    return -1;
}

fmi2Status call_set_logging(shim_instance *s, const char *func, int on, size_t n, const char *const cat[])
{
    if (n > 0 && !cat) return refuse(s, func, "nCategories = %zu with categories = NULL", n);
    if (instance_set_logging(s, on, n, cat) != 0) return refuse(s, func, "out of memory");
    return fmi2OK;
}

fmi2Status call_setup(shim_instance *s, const char *func, int tol_defined, double tol, double t0,
                      int stop_defined, double t1)
{
    char why[2048] = "";
    if (!isfinite(t0)) return refuse(s, func, "startTime = %.17g is not finite", t0);
    if (stop_defined && !(t1 >= t0)) return refuse(s, func, "stopTime = %.17g is before startTime = %.17g", t1, t0);
    fmi2Status st = answered(s, func, s->ops->setup(s, t0, stop_defined, t1, tol_defined, tol, why, sizeof why),
                             why);
    if (st <= fmi2Warning) {
        s->time = t0;
        s->time_known = 1;
    }
    return st;
}

/* A lifecycle method of the slave and, on success, the state it leads to. */
static fmi2Status lifecycle(shim_instance *s, const char *func, enum slave_method m, int next)
{
    char why[2048] = "";
    fmi2Status st = answered(s, func, s->ops->lifecycle(s, m, why, sizeof why), why);
    if (st <= fmi2Warning) s->mode = next;
    return st;
}

fmi2Status call_enter_initialization(shim_instance *s, const char *func)
{
    fmi2Status st = lifecycle(s, func, M_ENTER, S_INITIALIZATION);
    if (st <= fmi2Warning && !s->time_known) { /* no start time given: 0 */
        s->time = 0.0;
        s->time_known = 1;
    }
    return st;
}

fmi2Status call_exit_initialization(shim_instance *s, const char *func)
{
    return lifecycle(s, func, M_EXIT, S_INITIALIZED);
}

fmi2Status call_terminate(shim_instance *s, const char *func)
{
    return lifecycle(s, func, M_TERMINATE, S_TERMINATED);
}

fmi2Status call_reset(shim_instance *s, const char *func)
{
    char why[2048] = "";
    if (s->ops->create(s, why, sizeof why) != 0) /* a new slave object, as pythonfmu makes */
        return answered(s, func, fmi2Fatal, why);
    states_clear(s);
    s->mode = S_INSTANTIATED;
    s->time = 0.0;
    s->time_known = 0;
    s->dirty = 0;
    return fmi2OK;
}

fmi2Status call_do_step(shim_instance *s, const char *func, double t, double h)
{
    char why[2048];
    why[0] = '\0'; /* not = "": that zeroes all 2 KB on every call of the step */
    if (!(isfinite(h) && h > 0.0))
        return refuse(s, func, "step size h = %.17g must be positive and finite (t = %.17g)", h, t);
    if (!isfinite(t) || (s->time_known && fabs(t - s->time) > FMI_TIME_TOLERANCE * fmax(1.0, fabs(s->time))))
        return refuse(s, func, "communication point t = %.17g differs from the FMU's own time %.17g (h = %.17g)",
                      t, s->time, h);
    fmi2Status st = s->ops->do_step(s, t, h, why, sizeof why);
    if (st == fmi2Fatal || st == fmi2Error) {
        char call[128];
        snprintf(call, sizeof call, "%s(t = %.17g, h = %.17g)", func, t, h);
        return answered(s, call, st, why);
    }
    if (st <= fmi2Warning) {
        s->time = t + h;
        s->time_known = 1;
    }
    return st; /* Discard: the slave kept its state and time */
}

fmi2Status call_get(shim_instance *s, const char *func, enum slave_method m, const fmi2ValueReference vr[],
                    size_t n, void *out)
{
    char why[2048];
    why[0] = '\0'; /* not = "": that zeroes all 2 KB on every call of the step */
    if (n == 0) return fmi2OK;
    if (!vr || !out) return refuse(s, func, "nvr = %zu with a NULL vr or value array", n);
    return answered(s, func, s->ops->get(s, m, vr, n, out, why, sizeof why), why);
}

fmi2Status call_set(shim_instance *s, const char *func, enum slave_method m, const fmi2ValueReference vr[],
                    size_t n, const void *values)
{
    char why[2048];
    why[0] = '\0'; /* not = "": that zeroes all 2 KB on every call of the step */
    if (n == 0) return fmi2OK;
    if (!vr || !values) return refuse(s, func, "nvr = %zu with a NULL vr or value array", n);
    return answered(s, func, s->ops->set(s, m, vr, n, values, why, sizeof why), why);
}
