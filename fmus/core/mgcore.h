/* mgcore: the compiled co-simulation core of mgcosim.
 *
 * One library, two faces:
 *  - the FMI 2.0 and FMI 3.0 Co-Simulation APIs (mgcore_fmi2.c, mgcore_fmi3.c): the library
 *    is the binary of a system FMU that reads its system description from
 *    resources/system.txt;
 *  - this small C API, for the Python master's compiled engine: the same description as
 *    text, then initialize, advance and read the recorded rows.
 *
 * The system description format is documented in fmus/core/README.md. */
#ifndef MGCORE_H
#define MGCORE_H

#include <stddef.h>

#if defined(_WIN32)
#define MGC_API __declspec(dllexport)
#else
#define MGC_API __attribute__((visibility("default")))
#endif

#ifdef __cplusplus
extern "C" {
#endif

typedef struct mgc_system mgc_system;

/* return codes of the API functions */
enum {
    MGC_OK = 0,        /* done (mgc_advance: steps remain) */
    MGC_FMU_ERROR = 1, /* an FMU call failed: mgc_error_info tells which */
    MGC_INVALID = 2,   /* a bad description or a bad call: mgc_message tells why */
    MGC_FINISHED = 3   /* mgc_advance: the run reached its stop time */
};

/* Parse and check a system description (text of length text_len, with the binary blob of
 * signal tables) and plan its steps; no FMU is loaded yet.  Relative unit folders are taken
 * from base_dir.  Returns NULL with the reason in err when the description is bad. */
MGC_API mgc_system *mgc_create(const char *text, size_t text_len, const void *blob,
                               size_t blob_len, const char *base_dir, char *err, size_t errlen);
MGC_API void mgc_free(mgc_system *s);

/* the reason of the last MGC_INVALID (or "") */
MGC_API const char *mgc_message(const mgc_system *s);
/* the call plan of one communication point, one action per line */
MGC_API const char *mgc_plan(const mgc_system *s);

/* The communication points of the run [start_time, stop_time] (stop_time must be given):
 * writes min(n, cap) points to out (out may be NULL) and returns n, or -1. */
MGC_API long mgc_grid(mgc_system *s, double *out, long cap);
/* Arrival times of the packets sent on line k (the k-th connection declared "arrivals",
 * 0-based) at each communication point (NaN: lost); n must be the number of points. */
MGC_API int mgc_set_arrivals(mgc_system *s, int k, const double *arrival, long n);
/* Time every FMU call (the "FMU floor"); call before mgc_start. */
MGC_API void mgc_set_profile(mgc_system *s, int on);

/* Load, instantiate and initialize the units; record the first row. */
MGC_API int mgc_start(mgc_system *s);
/* Take up to max_steps communication steps; *done gets the number taken.  After a failure
 * (of mgc_start or of a step) the run goes no further: MGC_INVALID, saying why. */
MGC_API int mgc_advance(mgc_system *s, long max_steps, long *done);
/* Terminate and free the unit instances (also done by mgc_free). */
MGC_API void mgc_stop(mgc_system *s);

MGC_API long mgc_steps(const mgc_system *s);
/* The rows recorded since the last mgc_clear_rows (all of them if it is never called). */
MGC_API long mgc_rows(const mgc_system *s);
MGC_API int mgc_columns(const mgc_system *s);
MGC_API const double *mgc_times(const mgc_system *s);
MGC_API const double *mgc_values(const mgc_system *s); /* rows x columns, row-major */
/* Drop the rows held (after reading them): the next row recorded is row 0 again. */
MGC_API void mgc_clear_rows(mgc_system *s);
/* Hold at most cap rows (0, the default: as many as the run records).  mgc_advance then
 * returns MGC_OK before a step while cap rows are held (*done may be below max_steps, even
 * 0): the caller reads them, calls mgc_clear_rows and advances again, so a run of any length
 * is recorded in bounded memory.  MGC_INVALID for cap < 0 or below the rows held. */
MGC_API int mgc_set_row_capacity(mgc_system *s, long cap);

/* The failed FMU call: unit name, call (e.g. "fmi2SetReal(V_re)"), time, FMI status and the
 * unit's last log message.  Returns 0 if nothing failed. */
MGC_API int mgc_error_info(const mgc_system *s, const char **unit, const char **call,
                           double *time, int *status, const char **message);

/* Profile: seconds and calls spent inside unit u's FMI calls of one kind (0 get, 1 set,
 * 2 input derivatives, 3 doStep, 4 events and start values, 5 set-up); u = -1 sums all. */
MGC_API double mgc_profile(const mgc_system *s, int u, int kind, long *calls);
/* seconds one empty timed region measures: what profiling adds to each call's time */
MGC_API double mgc_timer_cost(void);
MGC_API int mgc_units(const mgc_system *s);
/* Unit u's FMI version (0: no such unit), its FMI 3.0 event-mode entries and Intermediate
 * Update callbacks so far. */
MGC_API int mgc_unit_counts(const mgc_system *s, int u, long *event_mode, long *updates);
MGC_API const char *mgc_unit_name(const mgc_system *s, int u);

#ifdef __cplusplus
}
#endif
#endif
