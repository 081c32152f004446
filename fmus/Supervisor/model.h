/* Supervisor: private data.  The active (committed) FFC filters in controllable canonical
 * form, the operation numbers they were committed with, and the sample counter.  All of it
 * is flat so that fmi2GetFMUstate / fmi2SerializeFMUstate copy it with the rest of the state.
 */
#ifndef MODEL_H
#define MODEL_H

/* One proper, Hurwitz filter y = N(s)/D(s) u realized as
 *   x_k' = x_{k+1} (k < n),  x_n' = u - sum_k a[k] x_{k+1},  y = sum_k c[k] x_{k+1} + d u
 * with the monic denominator s^n + a[n-1] s^(n-1) + ... + a[0]. */
typedef struct {
    int n;             /* order (number of used states), 0..DIM_NC */
    double a[DIM_NC];  /* monic denominator coefficients a_0 .. a_{n-1} */
    double c[DIM_NC];  /* output row */
    double d;          /* feedthrough */
} Filter;

typedef struct {
    Filter fs[DIM_NOP][DIM_G]; /* active S_g(s) of slot j */
    Filter fh[DIM_NOP][DIM_I]; /* active H_i(s) of slot j */
    int op_seen[DIM_NOP];      /* op_id[j] of the active set */
    double next_sample_k;      /* index k of the next sample time t0 + k T_s */
    double t0;                 /* start time (first sample) */
} ModelData;

#endif
