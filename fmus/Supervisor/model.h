/* Supervisor: private data.  The active (committed) FFC filters in controllable canonical
 * form, the operation numbers they were committed with, and the sample counter.  All of it
 * is flat so that the FMU state functions (fmi2/fmi3 Get/Serialize) copy it with the rest of the state.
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
    Filter fh[DIM_NOP][ALEN_I]; /* active H_i(s) of slot j (ALEN_I: at least 1) */
    int op_seen[DIM_NOP];      /* op_id[j] of the active set */
    double next_sample_k;      /* index k of the next sample time t0 + k T_s */
    double t0;                 /* start time (first sample) */
} ModelData;

/* The filters are linear: Co-Simulation steps them exactly (each filter and the SFC
 * discretized once per step size with the matrix exponential, for inputs linear over the
 * step) instead of RK4 sub-steps.  runtime.c calls model_step (in model.c) in place of RK4:
 * phase 0 with the inputs at the step's start, phase 1 with those at its end. */
#define MODEL_STEP 1
struct ModelInstance;
Status model_step(struct ModelInstance *comp, double h, int phase);

#endif
