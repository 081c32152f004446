/* What the system FMU's two API layers share (mgcore_fmi2.c, mgcore_fmi3.c): instantiation
 * from resources/, the experiment's times, the variables, the step and the reset.  Each
 * function's messages start with the calling FMI function's name (fname).
 *
 * Internal step h (the description's "step") and the importer's step H: any H that is a
 * multiple of h, constant or varying from call to call; the importer's communication points
 * must be the FMU's own (the core keeps its time on an integer-nanosecond clock).  The FMU
 * runs to the importer's stop time, else to the description's stop_time, else without end;
 * the step that ends at the stop time may be shorter, a step past it is refused. */
#define _POSIX_C_SOURCE 200809L

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mgcore_impl.h"

void core_fmu_log(const mgc_system *s, int st, const char *cat, const char *fmt, ...) {
    char msg[2 * MGC_MSG];
    va_list ap;
    if (!s || !s->importer_log) return;
    if (st <= fmi2Warning && !s->logging) return;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    s->importer_log(s, st, cat, msg);
}

int core_fmu_refuse(mgc_system *s, const char *fmt, ...) {
    char msg[2 * MGC_MSG];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    core_fmu_log(s, fmi2Error, "logStatusError", "%s", msg);
    if (s->api == 3 && s->state != F_FATAL) s->state = F_ERROR;
    return fmi2Error;
}

int core_fmu_fail(mgc_system *s, const char *fname) {
    int st = s->err_set && s->err_status == fmi2Fatal ? fmi2Fatal : fmi2Error;
    if (s->err_set) {
        core_fmu_log(s, st, "logStatusError", "%s: unit %s: %s at t = %.6f s returned %s%s%s",
                     fname, s->err_unit, s->err_call, s->err_time,
                     core_status_name(s->err_call, s->err_status), s->err_msg[0] ? ": " : "",
                     s->err_msg);
    } else {
        core_fmu_log(s, fmi2Error, "logStatusError", "%s: %s", fname, s->message);
    }
    s->state = st == fmi2Fatal ? F_FATAL : F_ERROR;
    return st;
}

int core_fmu_dead(mgc_system *s, const char *fname) {
    const char *v = s->api == 3 ? "fmi3" : "fmi2";
    core_fmu_log(s, fmi2Fatal, "logStatusError",
                 "%s: a unit returned %sFatal: only %sFreeInstance is allowed", fname, v, v);
    return fmi2Fatal;
}

/* ------------------------------------------------------------ instantiation */

static char *read_file(const char *path, size_t *len) {
    FILE *f = fopen(path, "rb");
    char *buf = NULL;
    long n;
    if (!f) return NULL;
    if (fseek(f, 0, SEEK_END) == 0 && (n = ftell(f)) >= 0 && fseek(f, 0, SEEK_SET) == 0) {
        buf = malloc((size_t)n + 1);
        if (buf && fread(buf, 1, (size_t)n, f) != (size_t)n) {
            free(buf);
            buf = NULL;
        }
        if (buf) {
            buf[n] = 0;
            *len = (size_t)n;
        }
    }
    fclose(f);
    return buf;
}

mgc_system *core_fmu_instantiate(int api, const char *fname, const char *dir, const char *token,
                                 const char *name, int logging, core_log_fn log, void *importer,
                                 char *msg, size_t n) {
    char path[4200], err[2 * MGC_MSG];
    char *text, *blob;
    size_t len = 0, blen = 0;
    mgc_system *s;
    snprintf(path, sizeof path, "%s/system.txt", dir);
    text = read_file(path, &len);
    if (!text) {
        snprintf(msg, n, "%s: cannot read %.2000s", fname, path);
        return NULL;
    }
    snprintf(path, sizeof path, "%s/signals.bin", dir);
    blob = read_file(path, &blen);
    s = core_parse(text, len, blob, blen, dir, 1, err, sizeof err);
    free(text);
    free(blob);
    if (!s) {
        snprintf(msg, n, "%s: resources/system.txt: %s", fname, err);
        return NULL;
    }
    if (!token || !s->guid || strcmp(token, s->guid) != 0) {
        snprintf(msg, n, "%s: %s '%.200s' does not match the system description's guid '%.200s'",
                 fname, api == 3 ? "instantiationToken" : "GUID", token ? token : "(null)",
                 s->guid ? s->guid : "(none)");
        mgc_free(s);
        return NULL;
    }
    s->instance_name = core_strdup(name);
    if (!s->instance_name) {
        snprintf(msg, n, "%s: out of memory", fname);
        mgc_free(s);
        return NULL;
    }
    s->api = api;
    s->importer_log = log;
    s->importer = importer;
    s->logging = logging != 0;
    s->desc_t0 = s->t0;
    s->desc_t1 = s->t1;
    s->desc_has_stop = s->has_stop;
    s->t = s->t0;
    if (core_load_units(s) || core_instantiate(s)) {
        core_fmu_fail(s, fname);
        core_fmu_free(s);
        msg[0] = 0; /* logged */
        return NULL;
    }
    s->state = F_INSTANTIATED;
    return s;
}

void core_fmu_free(mgc_system *s) {
    if (!s) return;
    s->importer_log = NULL; /* the units' last words are not forwarded any more */
    mgc_free(s);
}

/* --------------------------------------------------------------- the run */

int core_fmu_setup(mgc_system *s, const char *fname, double start, int stop_defined,
                   double stop) {
    if (!(start == start) || start > 1e300 || start < -1e300)
        return core_fmu_refuse(s, "%s: startTime = %g is not finite", fname, start);
    if (stop_defined && !(stop >= start))
        return core_fmu_refuse(s, "%s: stopTime = %.17g is before startTime = %.17g", fname, stop,
                               start);
    if (!stop_defined && s->desc_has_stop && !(s->desc_t1 > start))
        return core_fmu_refuse(s, "%s: startTime = %.17g is not before the description's "
                               "stop_time %.17g (and no stopTime is given)", fname, start,
                               s->desc_t1);
    s->t0 = start;
    if (core_grid_range(s, "startTime", start) ||
        (stop_defined && core_grid_range(s, "stopTime", stop))) {
        s->t0 = s->desc_t0;
        return core_fmu_refuse(s, "%s: %s", fname, s->message);
    }
    s->t = start;
    s->stop_by_importer = stop_defined != 0;
    s->has_stop = stop_defined || s->desc_has_stop;
    s->t1 = stop_defined ? stop : s->desc_t1;
    return fmi2OK;
}

int core_fmu_enter_init(mgc_system *s, const char *fname) {
    if (core_build_plan(s) || core_enter_init(s)) return core_fmu_fail(s, fname);
    s->state = F_INIT;
    return fmi2OK;
}

int core_fmu_exit_init(mgc_system *s, const char *fname) {
    if (core_exit_init(s)) return core_fmu_fail(s, fname);
    s->state = F_STEPPING;
    return fmi2OK;
}

int core_fmu_terminate(mgc_system *s, const char *fname) {
    int u;
    fmi2Status worst = fmi2OK;
    for (u = 0; u < s->nunits; u++) { /* those whose state allows it (not an errored one) */
        fmi2Status st = core_terminate_unit(s, u);
        if (st > fmi2Warning && !s->err_set)
            core_fmu_failed(s, u, st, s->units[u].version == 3 ? "fmi3Terminate" : "fmi2Terminate");
        if (st > worst) worst = st;
    }
    if (worst > fmi2Warning) return core_fmu_fail(s, fname);
    s->state = F_TERMINATED;
    return fmi2OK;
}

int core_fmu_reset(mgc_system *s, const char *fname) {
    int i;
    core_free_instances(s);
    for (i = 0; i < s->nfw; i++) core_free_setop(&s->fw[i]);
    s->nfw = 0;
    for (i = 0; i < s->nx; i++) {
        Exposed *x = &s->x[i];
        x->real = x->sent_real = x->start_real;
        x->integer = x->sent_integer = x->start_integer;
        if (x->kind == X_SCHEDULE) s->schedule = x->integer;
        else if (x->kind == X_LINK_DELAY) s->link_delay = x->real;
        else if (x->kind == X_DELAY) s->conns[x->conn].delay = x->real;
    }
    s->t0 = s->desc_t0;
    s->t1 = s->desc_t1;
    s->has_stop = s->desc_has_stop;
    s->stop_by_importer = 0;
    core_sort_deliveries(s);
    core_reset_run(s);
    if (core_instantiate(s)) return core_fmu_fail(s, fname);
    s->state = F_INSTANTIATED;
    return fmi2OK;
}

/* -------------------------------------------------------------- variables */

static Exposed *find_x(mgc_system *s, fmi2ValueReference vr) {
    int i;
    for (i = 0; i < s->nx; i++)
        if (s->x[i].vr == vr) return &s->x[i];
    return NULL;
}

int core_fmu_get(mgc_system *s, const char *fname, int type, const fmi2ValueReference vr[],
                 size_t n, double *real, int *integer, fmi3Boolean *boolean) {
    size_t i;
    if (n && !vr) return core_fmu_refuse(s, "%s: vr is NULL", fname);
    if (n && !real && !integer && !boolean) return core_fmu_refuse(s, "%s: value is NULL", fname);
    for (i = 0; i < n; i++) {
        Exposed *x = find_x(s, vr[i]);
        int iv = 0;
        if (!x) return core_fmu_refuse(s, "%s: no variable has valueReference %u", fname, vr[i]);
        if (x->type != type)
            return core_fmu_refuse(s, "%s: %s is a %s", fname, x->name,
                                   s->api == 3 && x->type == T_REAL      ? "Float64"
                                   : s->api == 3 && x->type == T_INTEGER ? "Int32"
                                                                         : CORE_TYPE_NAMES[x->type]);
        switch (x->kind) {
        case X_OUTPUT:
            real[i] = (x->slot >= 0 && s->bus) ? s->bus[x->slot] : 0.0;
            continue;
        case X_TIME:
            real[i] = s->t;
            continue;
        case X_SCHEDULE:
            iv = s->schedule;
            break;
        case X_LINK_DELAY:
            real[i] = s->link_delay;
            continue;
        case X_DELAY:
            real[i] = s->conns[x->conn].delay;
            continue;
        default:
            if (type == T_REAL) {
                real[i] = x->real;
                continue;
            }
            iv = x->integer;
        }
        if (type == T_BOOLEAN && boolean) boolean[i] = iv != 0;
        else integer[i] = iv;
    }
    return fmi2OK;
}

static int delay_multiple(const mgc_system *s, double d) {
    double n = d / s->h;
    double k = core_round(n);
    return (n - k <= 1e-9 * (n > 1 ? n : 1)) && (k - n <= 1e-9 * (n > 1 ? n : 1));
}

static int set_one(mgc_system *s, const char *fname, Exposed *x, double r, int iv) {
    int running = s->state == F_INIT || s->state == F_STEPPING;
    const char *enter = s->api == 3 ? "fmi3EnterInitializationMode" : "fmi2EnterInitializationMode";
    switch (x->kind) {
    case X_OUTPUT:
        return core_fmu_refuse(s, "%s: %s is an output", fname, x->name);
    case X_TIME:
        return core_fmu_refuse(s, "%s: %s is the independent variable", fname, x->name);
    case X_SCHEDULE:
        if (s->state != F_INSTANTIATED)
            return core_fmu_refuse(s, "%s: %s is read at %s: set it before", fname, x->name,
                                   enter);
        s->schedule = iv != 0;
        x->integer = s->schedule;
        return fmi2OK;
    case X_LINK_DELAY:
        if (!(r >= 0) || r > 1e300)
            return core_fmu_refuse(s, "%s: %s = %g must be finite and >= 0", fname, x->name, r);
        s->link_delay = r;
        x->real = r;
        core_sort_deliveries(s);
        s->fd = 0;
        return fmi2OK;
    case X_DELAY: {
        Conn *cn = &s->conns[x->conn];
        if (!(r >= 0) || r > 1e300)
            return core_fmu_refuse(s, "%s: %s = %g must be finite and >= 0", fname, x->name, r);
        if (!delay_multiple(s, r))
            return core_fmu_refuse(s, "%s: %s = %.17g is not a multiple of the internal step "
                                   "h = %.17g", fname, x->name, r, s->h);
        if (running && ((r == 0) != (cn->delay == 0)))
            return core_fmu_refuse(s, "%s: %s = %g: a delay can change between zero and "
                                   "non-zero only before %s (it changes the call order)", fname,
                                   x->name, r, enter);
        /* a value keeps the delay it was sent with: a lower one lets the next values
         * overtake those in flight */
        if (running && r < cn->delay && cn->line >= 0) s->lines[cn->line].lowered = 1;
        cn->delay = r;
        x->real = r;
        return fmi2OK;
    }
    default:
        break;
    }
    /* a unit's input or parameter */
    if (x->kind == X_PARAMETER && s->state == F_STEPPING &&
        s->units[x->unit].vars[x->var].variability != V_TUNABLE)
        return core_fmu_refuse(s, "%s: %s is not tunable", fname, x->name);
    if (x->type == T_REAL) x->real = r;
    else x->integer = x->type == T_BOOLEAN ? (iv != 0) : iv;
    if (!running) return fmi2OK; /* applied at the initialization */
    if (x->real == x->sent_real && x->integer == x->sent_integer) return fmi2OK;
    x->sent_real = x->real;
    x->sent_integer = x->integer;
    if (core_forward(s, x->unit, x->var, x->type, x->real, x->integer))
        return core_fmu_refuse(s, "%s: %s", fname, s->message);
    return fmi2OK;
}

int core_fmu_set(mgc_system *s, const char *fname, int type, const fmi2ValueReference vr[],
                 size_t n, const double *real, const int *integer, const fmi3Boolean *boolean) {
    size_t i;
    if (s->state == F_ERROR || s->state == F_TERMINATED)
        return core_fmu_refuse(s, "%s: the instance is %s", fname,
                               s->state == F_ERROR ? "in error" : "terminated");
    if (n && (!vr || (!real && !integer && !boolean)))
        return core_fmu_refuse(s, "%s: a NULL array", fname);
    for (i = 0; i < n; i++) {
        Exposed *x = find_x(s, vr[i]);
        int st, iv = boolean ? boolean[i] != 0 : integer ? integer[i] : 0;
        if (!x) return core_fmu_refuse(s, "%s: no variable has valueReference %u", fname, vr[i]);
        if (x->type != type)
            return core_fmu_refuse(s, "%s: %s is a %s", fname, x->name,
                                   s->api == 3 && x->type == T_REAL      ? "Float64"
                                   : s->api == 3 && x->type == T_INTEGER ? "Int32"
                                                                         : CORE_TYPE_NAMES[x->type]);
        st = set_one(s, fname, x, real ? real[i] : 0.0, iv);
        if (st != fmi2OK) return st;
    }
    return fmi2OK;
}

/* ------------------------------------------------------------------ stepping */

/* the end of the step from the FMU's time by H: a regular point, or the stop time; -1 (logged)
 * for a step that is no multiple of h, too short, past the stop time or off the grid's range */
static int step_end(mgc_system *s, const char *fname, double H, double *end) {
    double tol = 1e-6 * s->h, target = s->t + H, k_end, point;
    if (core_grid_range(s, "currentCommunicationPoint + communicationStepSize", target))
        return core_fmu_refuse(s, "%s: %s", fname, s->message), -1;
    if (s->has_stop && target > s->t1 + tol)
        return core_fmu_refuse(s, "%s: the step from %.17g s by %.17g s ends past the stop time "
                               "%.17g s (%s)", fname, s->t, H, s->t1,
                               !s->stop_by_importer ? "the description's stop_time"
                               : s->api == 3       ? "fmi3EnterInitializationMode's stopTime"
                                                   : "fmi2SetupExperiment's stopTime"), -1;
    if (s->has_stop && target >= s->t1 - tol) {
        point = s->t1;
    } else {
        k_end = core_round((target - s->t0) / s->h);
        point = core_regular(s, (long)k_end);
        if (!(target - point <= tol && point - target <= tol))
            return core_fmu_refuse(s, "%s: communicationStepSize = %.17g is not a multiple of the "
                                   "internal step h = %.17g", fname, H, s->h), -1;
    }
    if (!(point - s->t > 1e-9 * s->h))
        return core_fmu_refuse(s, "%s: communicationStepSize = %.17g is shorter than the "
                               "internal step h = %.17g (it must be a multiple of h)", fname, H,
                               s->h), -1;
    *end = point;
    return 0;
}

int core_fmu_do_step(mgc_system *s, const char *fname, double t, double H) {
    double tol = 1e-6 * s->h, target;
    if (!(t - s->t <= tol && s->t - t <= tol))
        return core_fmu_refuse(s, "%s: currentCommunicationPoint = %.17g is not the FMU's time "
                               "%.17g", fname, t, s->t);
    if (!(H > 0) || H > 1e300)
        return core_fmu_refuse(s, "%s: communicationStepSize = %g must be > 0", fname, H);
    if (step_end(s, fname, H, &target)) return fmi2Error;
    if (s->nfw && core_evaluate_now(s)) return core_fmu_fail(s, fname);
    while (s->t < target - 1e-9 * s->h) {
        int rc = core_step(s);
        if (rc == MGC_FINISHED) /* cannot happen: the stop time is a point of the grid */
            return core_fmu_refuse(s, "%s: the grid ended at %.17g s before %.17g s", fname, s->t,
                                   target);
        if (rc) return core_fmu_fail(s, fname);
    }
    return fmi2OK;
}
