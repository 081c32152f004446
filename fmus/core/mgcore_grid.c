/* The time grid and the events at exact times: their order and applying those due. */
#include <limits.h>
#include <stdlib.h>

#include "mgcore_impl.h"

/* stable sort of the fixed events by time (insertion: they are nearly sorted) */
void core_sort_events(mgc_system *s) {
    int i, j;
    for (i = 1; i < s->nev; i++) {
        SetOp e = s->ev[i];
        for (j = i - 1; j >= 0 && s->ev[j].time > e.time; j--) s->ev[j + 1] = s->ev[j];
        s->ev[j + 1] = e;
    }
}

/* the arrival of every delivery with the present link delay, and their order */
void core_sort_deliveries(mgc_system *s) {
    int i, j;
    for (i = 0; i < s->ndl; i++)
        s->dl[i].arrival = core_quantize(s->dl[i].t_send + s->link_delay + s->dl[i].extra,
                                         s->dl[i].quantum);
    for (i = 0; i < s->ndl; i++) s->dl_order[i] = i;
    for (i = 1; i < s->ndl; i++) {
        int k = s->dl_order[i];
        for (j = i - 1; j >= 0; j--) {
            const Delivery *a = &s->dl[s->dl_order[j]], *b = &s->dl[k];
            if (a->arrival > b->arrival || (a->arrival == b->arrival && a->order > b->order))
                s->dl_order[j + 1] = s->dl_order[j];
            else
                break;
        }
        s->dl_order[j + 1] = k;
    }
}

/* the regular point k: on an integer-nanosecond clock when h and t0 are whole nanoseconds
 * (k within the grid's range: core_grid_range, so the sum stays below 2^53 ns) */
double core_regular(const mgc_system *s, long k) {
    double hn = s->h * 1e9, t0n = s->t0 * 1e9;
    if (hn <= GRID_NS_MAX && core_abs(t0n) <= GRID_NS_MAX &&
        core_abs(hn - core_round(hn)) <= 1e-6 * hn && core_abs(t0n - core_round(t0n)) <= 1e-6)
        return (double)((long long)core_round(t0n) + (long long)core_round(hn) * (long long)k) /
               1e9;
    return s->t0 + s->h * (double)k;
}

int core_grid_range(mgc_system *s, const char *what, double t) {
    if (!(core_abs(t) <= GRID_T_MAX))
        return core_invalid(s, "%s = %.17g s is outside the time grid's range |t| <= "
                            "9007199.254740992 s (2^53 ns, where the grid's nanosecond clock "
                            "is exact)", what, t);
    if (!(core_abs(t - s->t0) / s->h <= GRID_NS_MAX))
        return core_invalid(s, "%s = %.17g s is more than 2^53 steps of h = %.17g s from the "
                            "start time %.17g s", what, t, s->h, s->t0);
    return 0;
}

void core_grid_reset(mgc_system *s) {
    s->g_k = 0;
    s->g_first = 1;
    s->g_t1_done = 0;
    s->g_prev = s->t0;
    s->g_ev = 0;
}

/* The next communication point, as Master._time_grid computes them: the union of the
 * regular points, the stop time and the event times in (t0, t1), sorted, each dropped that is
 * within 1e-9 h of the point before it in the union.  Returns NaN after the last. */
double core_next_point(mgc_system *s, int peek) {
    double tol = 1e-9 * s->h;
    /* t1 is inside the grid's range (core_grid_range): the index fits */
    long n_reg = s->has_stop ? (long)core_floor((s->t1 - s->t0) / s->h + 1e-9) : LONG_MAX;
    long k0 = s->g_k;
    double prev0 = s->g_prev;
    int first0 = s->g_first, t1d0 = s->g_t1_done, ev0 = s->g_ev;
    double out = 0.0 / 0.0;
    for (;;) {
        double c = 1e308, e;
        int which = -1, i;
        if (s->g_k <= n_reg) {
            c = core_regular(s, s->g_k);
            which = 0;
        }
        if (s->has_stop && !s->g_t1_done) {
            if (core_regular(s, n_reg) < s->t1 - 1e-9 * s->h) {
                if (s->t1 < c) {
                    c = s->t1;
                    which = 1;
                }
            } else {
                s->g_t1_done = 1;
            }
        }
        if (s->schedule) {
            while (s->g_ev < s->nev && !(s->ev[s->g_ev].time > s->g_prev || s->g_first)) s->g_ev++;
            if (s->g_ev < s->nev) {
                e = s->ev[s->g_ev].time;
                if (e > s->t0 && e < s->t1 && e < c) {
                    c = e;
                    which = 2;
                } else if (!(e > s->t0)) {
                    s->g_ev++;
                    continue;
                }
            }
            for (i = 0; i < s->ndl; i++) {
                e = s->dl[i].arrival;
                if (s->dl[i].done || !(e > s->g_prev) || !(e > s->t0) || !(e < s->t1)) continue;
                if (e < c) {
                    c = e;
                    which = 3;
                }
            }
        }
        if (which < 0) break;
        if (which == 0) s->g_k++;
        else if (which == 1) s->g_t1_done = 1;
        else if (which == 2) s->g_ev++;
        if (s->g_first) {
            s->g_first = 0;
            s->g_prev = c;
            out = c;
            break;
        }
        if (c - s->g_prev > tol) {
            s->g_prev = c;
            out = c;
            break;
        }
        s->g_prev = c;
    }
    if (peek) {
        s->g_k = k0;
        s->g_prev = prev0;
        s->g_first = first0;
        s->g_t1_done = t1d0;
        s->g_ev = ev0;
    }
    return out;
}

/* ------------------------------------------------------------------ the run */

/* the events due at t: fixed events and deliveries in the order of a stable sort by time
 * (fixed events first at equal times), then the values an importer set */
int core_apply_due(mgc_system *s, double t) {
    double lim = t + 1e-9 * core_max(1.0, core_abs(t));
    int i, applied = s->nfw > 0;
    if (s->schedule) {
        for (;;) {
            int fix = s->fe < s->nev && s->ev[s->fe].time <= lim;
            int del = 0;
            const Delivery *d = NULL;
            while (s->fd < s->ndl && s->dl[s->dl_order[s->fd]].done) s->fd++;
            if (s->fd < s->ndl) {
                d = &s->dl[s->dl_order[s->fd]];
                del = d->arrival <= lim;
            }
            if (fix && del) fix = s->ev[s->fe].time <= d->arrival;
            if (fix || del) applied = 1;
            if (fix) {
                if (core_apply_setop(s, &s->ev[s->fe++])) return -1;
            } else if (del) {
                Delivery *dd = &s->dl[s->dl_order[s->fd++]];
                dd->done = 1;
                for (i = 0; i < dd->nev; i++)
                    if (core_apply_setop(s, &s->dev[dd->first + i])) return -1;
            } else {
                break;
            }
        }
    }
    /* a discontinuity: the input extrapolation restarts (mgcore_extrap.c) */
    if (applied) s->epoch++;
    for (i = 0; i < s->nfw; i++) {
        int rc = core_apply_setop(s, &s->fw[i]);
        if (rc) {
            int j;
            for (j = 0; j < s->nfw; j++) core_free_setop(&s->fw[j]);
            s->nfw = 0;
            return rc;
        }
    }
    for (i = 0; i < s->nfw; i++) core_free_setop(&s->fw[i]);
    s->nfw = 0;
    return 0;
}
