/*
 * messages.c -- what an instance tells its host: log messages, refusals of calls the
 * calling rules forbid, and the answers of calls that reached the slave.
 *
 * A call the rules forbid in the current state, or with bad arguments, is answered
 * with fmi2Error / fmi3Error and a message naming the function, the instance and the
 * values; it never reaches the slave. After an error an FMI 2.0 instance is in the
 * error state (FMI 2.0.5 2.1.3), an FMI 3.0 instance terminated (FMI 3.0.2 2.3.1). A
 * Python exception in the slave answers fmi2Fatal / fmi3Fatal; from then on every call
 * but fmi2FreeInstance / fmi3FreeInstance is refused with Fatal.
 */
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "shim.h"

void shim_emit(shim_instance *s, fmi2Status status, const char *category, const char *msg)
{
    if (s->emit)
        s->emit(s, status, category, msg);
    else
        fprintf(stderr, "%s: %s\n", s->name ? s->name : SHIM_MODEL_ID, msg);
}

int instance_category_enabled(const shim_instance *s, const char *category)
{
    if (!s->log_on) return 0;
    if (s->ncategories == 0) return 1;
    for (size_t k = 0; k < s->ncategories; k++)
        if (s->categories[k] && strcmp(s->categories[k], category) == 0) return 1;
    return 0;
}

void shim_log(shim_instance *s, fmi2Status status, const char *fmt, ...)
{
    char msg[4096];
    const char *category = status == fmi2Fatal ? "logStatusFatal"
                           : status == fmi2Error ? "logStatusError"
                           : status == fmi2Warning ? "logStatusWarning" : "logAll";
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    shim_emit(s, status, category, msg);
}

static const char *api(const shim_instance *s) { return s->fmi3 ? "fmi3" : "fmi2"; }

/* Where an error leaves an instance: FMI 2.0's error state, FMI 3.0's Terminated. */
static int error_state(const shim_instance *s) { return s->fmi3 ? S_TERMINATED : S_ERROR; }

fmi2Status refuse(shim_instance *s, const char *func, const char *fmt, ...)
{
    char reason[3072];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(reason, sizeof reason, fmt, ap);
    va_end(ap);
    if (s->mode == S_FATAL) {
        shim_log(s, fmi2Fatal, "%s refused for instance '%s' (" SHIM_MODEL_ID "): %s", func, s->name, reason);
        return fmi2Fatal;
    }
    s->mode = error_state(s);
    if (s->fmi3)
        shim_log(s, fmi2Error, "%s refused with fmi3Error for instance '%s' (" SHIM_MODEL_ID "): %s; the instance "
                 "is now terminated (possible: fmi3Get*, fmi3SetFMUState, fmi3Reset, fmi3FreeInstance)", func,
                 s->name, reason);
    else
        shim_log(s, fmi2Error, "%s refused with fmi2Error for instance '%s' (" SHIM_MODEL_ID "): %s; the instance "
                 "is now in the error state (possible: fmi2SetFMUstate, fmi2Reset, fmi2FreeInstance)", func,
                 s->name, reason);
    return fmi2Error;
}

int check_state(shim_instance *s, const char *func, unsigned allowed, fmi2Status *out)
{
    if (allowed & S_BIT(s->mode)) return 0;
    if (s->mode == S_FATAL)
        *out = refuse(s, func, "the instance is in the fatal state (an earlier call failed with %sFatal); "
                      "only %sFreeInstance may be called", api(s), api(s));
    else
        *out = refuse(s, func, "not allowed in the %s state", fmi_state_names[s->mode]);
    return 1;
}

fmi2Status answered(shim_instance *s, const char *func, fmi2Status st, const char *why)
{
    if (st == fmi2Fatal) {
        s->mode = S_FATAL;
        shim_log(s, fmi2Fatal, "%s (raised by the Python slave in %s: %sFatal for instance '%s' ("
                 SHIM_MODEL_ID "), only %sFreeInstance may be called now)", why, func, api(s), s->name, api(s));
    } else if (st == fmi2Error && s->mode != S_FATAL) {
        s->mode = error_state(s);
        if (why && *why) shim_log(s, fmi2Error, "%s: %s", func, why);
    }
    return st;
}
