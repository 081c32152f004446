/* Recording: the chosen variables' row at the points t0 + j decimation h.
 *
 * The rows wait in one buffer until the caller reads them (mgc_rows, mgc_times, mgc_values)
 * and drops them (mgc_clear_rows).  With a capacity set (mgc_set_row_capacity), the buffer
 * never grows past it: mgc_advance returns before a step while it is full, so a long run is
 * written out chunk by chunk in bounded memory. */
#include <stdlib.h>

#include "mgcore_impl.h"

static int recorded(const mgc_system *s, double t) {
    double k = core_round((t - s->t0) / s->h);
    if (!(core_abs(t - (s->t0 + k * s->h)) <= 1e-9 * s->h)) return 0;
    return (long long)k % s->decimation == 0;
}

/* make room for c rows */
static int reserve(mgc_system *s, long c) {
    double *t, *r;
    if (c <= s->caprows) return 0;
    t = realloc(s->times, (size_t)c * sizeof(double));
    if (!t) return core_invalid(s, "out of memory");
    s->times = t;
    r = realloc(s->rows, (size_t)c * (size_t)(s->nrec ? s->nrec : 1) * sizeof(double));
    if (!r) return core_invalid(s, "out of memory");
    s->rows = r;
    s->caprows = c;
    return 0;
}

int core_set_row_capacity(mgc_system *s, long cap) {
    if (cap < 0) return core_invalid(s, "row capacity %ld must be >= 0 (0: unbounded)", cap);
    if (cap > 0 && cap < s->nrows)
        return core_invalid(s, "row capacity %ld is below the %ld rows held", cap, s->nrows);
    s->rowcap = cap;
    return 0;
}

int core_rows_full(const mgc_system *s) { return s->rowcap > 0 && s->nrows >= s->rowcap; }

int core_record(mgc_system *s) {
    int i;
    if (s->fmu_mode || !recorded(s, s->t)) return 0;
    if (s->nrows == s->caprows) {
        long c = s->caprows ? 2 * s->caprows : 1024;
        /* a step records at most one row and mgc_advance stops at a full buffer, so a
         * bounded buffer never grows past its capacity */
        if (s->rowcap > 0 && s->caprows >= s->rowcap)
            return core_invalid(s, "the row buffer is full (%ld rows)", s->rowcap);
        if (s->rowcap > 0 && c > s->rowcap) c = s->rowcap;
        if (reserve(s, c)) return -1;
    }
    s->times[s->nrows] = s->t;
    for (i = 0; i < s->nrec; i++) s->rows[s->nrows * s->nrec + i] = s->bus[s->rec_slot[i]];
    s->nrows++;
    return 0;
}
