/* The mgcore.h API of the compiled engine: create, start, advance, rows (read and cleared in
 * bounded chunks), failure, profile. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mgcore_impl.h"

MGC_API mgc_system *mgc_create(const char *text, size_t text_len, const void *blob,
                               size_t blob_len, const char *base_dir, char *err, size_t errlen) {
    if (!text) {
        if (err && errlen) snprintf(err, errlen, "no description");
        return NULL;
    }
    return core_parse(text, text_len, blob, blob_len, base_dir, 0, err, errlen);
}

MGC_API void mgc_free(mgc_system *s) { core_free_system(s); }

MGC_API const char *mgc_message(const mgc_system *s) { return s ? s->message : ""; }

MGC_API const char *mgc_plan(const mgc_system *s) { return s && s->plan_text ? s->plan_text : ""; }

MGC_API long mgc_grid(mgc_system *s, double *out, long cap) {
    long n = 0;
    double t;
    if (!s || !s->has_stop) {
        if (s) core_invalid(s, "the grid needs a stop_time");
        return -1;
    }
    core_grid_reset(s);
    for (;;) {
        t = core_next_point(s, 0);
        if (t != t) break;
        if (out && n < cap) out[n] = t;
        if (++n > MAX_COUNT * 10) {
            core_grid_reset(s);
            return core_invalid(s, "the run has more than %ld communication points",
                                MAX_COUNT * 10);
        }
    }
    core_grid_reset(s);
    return n;
}

MGC_API int mgc_set_arrivals(mgc_system *s, int k, const double *arrival, long n) {
    int i, m = -1;
    if (!s) return MGC_INVALID;
    for (i = 0; i < s->nlines; i++)
        if (s->conns[s->lines[i].conn].arrivals && ++m == k) {
            Line *l = &s->lines[i];
            free(l->arr);
            l->arr = malloc((size_t)(n > 0 ? n : 1) * sizeof(double));
            if (!l->arr) return core_invalid(s, "out of memory"), MGC_INVALID;
            memcpy(l->arr, arrival, (size_t)n * sizeof(double));
            l->narr = n;
            return MGC_OK;
        }
    core_invalid(s, "there is no arrivals line %d", k);
    return MGC_INVALID;
}

MGC_API void mgc_set_profile(mgc_system *s, int on) {
    if (s) s->profile = on != 0;
}

/* the run has failed: it goes no further (its units' states allow no stepping) */
static int status_of(mgc_system *s) {
    s->state = RUN_FAILED;
    return s->err_set ? MGC_FMU_ERROR : MGC_INVALID;
}

static int refuse_failed(mgc_system *s, const char *fn) {
    char why[sizeof s->message];
    if (s->err_set)
        snprintf(why, sizeof why, "%s: %s returned %s", s->err_unit, s->err_call,
                 core_status_name(s->err_call, s->err_status));
    else
        snprintf(why, sizeof why, "%s", s->message);
    core_invalid(s, "%s: the run failed at t = %.6f s (%s); it cannot go on", fn,
                 s->err_set ? s->err_time : s->t, why);
    return MGC_INVALID;
}

MGC_API int mgc_start(mgc_system *s) {
    int i;
    if (!s) return MGC_INVALID;
    if (s->state == RUN_FAILED) return refuse_failed(s, "mgc_start");
    if (s->state != 0) return core_invalid(s, "mgc_start: already started"), MGC_INVALID;
    if (!s->has_stop) return core_invalid(s, "the run needs a stop_time"), MGC_INVALID;
    for (i = 0; i < s->nlines; i++) {
        const Line *l = &s->lines[i];
        if (s->conns[l->conn].arrivals && !l->arr)
            return core_invalid(s, "connection %d has no arrival times", l->conn + 1), MGC_INVALID;
    }
    if (core_load_units(s)) return status_of(s);
    s->state = 1;
    s->t = s->t0;
    if (core_instantiate(s) || core_enter_init(s) || core_exit_init(s)) return status_of(s);
    return MGC_OK;
}

MGC_API int mgc_advance(mgc_system *s, long max_steps, long *done) {
    long k;
    int rc = MGC_OK;
    if (done) *done = 0;
    if (!s || s->state != 4) {
        if (s && s->state == 5) return MGC_FINISHED;
        if (s && s->state == RUN_FAILED) return refuse_failed(s, "mgc_advance");
        if (s) core_invalid(s, "mgc_advance: not started");
        return MGC_INVALID;
    }
    for (k = 0; k < max_steps; k++) {
        if (core_rows_full(s)) break; /* the caller reads the rows first */
        rc = core_step(s);
        if (rc == MGC_FINISHED) {
            s->state = 5;
            break;
        }
        if (rc) {
            rc = status_of(s);
            break;
        }
        if (done) (*done)++;
    }
    if (rc == MGC_OK && s->state == 4 && core_next_point(s, 1) != core_next_point(s, 1)) {
        s->state = 5;
        rc = MGC_FINISHED;
    }
    return rc;
}

MGC_API void mgc_stop(mgc_system *s) {
    if (s) core_free_instances(s);
}

MGC_API long mgc_steps(const mgc_system *s) { return s ? s->steps : 0; }
MGC_API long mgc_rows(const mgc_system *s) { return s ? s->nrows : 0; }
MGC_API int mgc_columns(const mgc_system *s) { return s ? s->nrec : 0; }
MGC_API const double *mgc_times(const mgc_system *s) { return s ? s->times : NULL; }
MGC_API const double *mgc_values(const mgc_system *s) { return s ? s->rows : NULL; }

MGC_API void mgc_clear_rows(mgc_system *s) {
    if (s) s->nrows = 0;
}

MGC_API int mgc_set_row_capacity(mgc_system *s, long cap) {
    if (!s) return MGC_INVALID;
    return core_set_row_capacity(s, cap) ? MGC_INVALID : MGC_OK;
}

MGC_API int mgc_error_info(const mgc_system *s, const char **unit, const char **call,
                           double *time, int *status, const char **message) {
    if (!s || !s->err_set) return 0;
    if (unit) *unit = s->err_unit;
    if (call) *call = s->err_call;
    if (time) *time = s->err_time;
    if (status) *status = s->err_status;
    if (message) *message = s->err_msg;
    return 1;
}

MGC_API double mgc_profile(const mgc_system *s, int u, int kind, long *calls) {
    double sec = 0;
    long n = 0;
    int i, k;
    if (!s) return 0;
    for (i = 0; i < s->nunits; i++) {
        if (u >= 0 && i != u) continue;
        for (k = 0; k < K_NKINDS; k++) {
            if (kind >= 0 && k != kind) continue;
            sec += s->units[i].prof_s[k];
            n += s->units[i].prof_n[k];
        }
    }
    if (calls) *calls = n;
    return sec;
}

/* the time one empty timed region measures (what profiling adds to each call's time) */
MGC_API double mgc_timer_cost(void) {
    double acc = 0, t;
    int i;
    for (i = 0; i < 100000; i++) {
        t = core_now();
        acc += core_now() - t;
    }
    return acc / 100000;
}

MGC_API int mgc_units(const mgc_system *s) { return s ? s->nunits : 0; }

MGC_API int mgc_unit_counts(const mgc_system *s, int u, long *event_mode, long *updates) {
    if (!s || u < 0 || u >= s->nunits) return 0;
    if (event_mode) *event_mode = s->units[u].n_event_mode;
    if (updates) *updates = s->units[u].n_intermediate;
    return s->units[u].version;
}
MGC_API const char *mgc_unit_name(const mgc_system *s, int u) {
    return (s && u >= 0 && u < s->nunits) ? s->units[u].name : "";
}
