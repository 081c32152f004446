/* Supervisor equations (see README.md in this folder for the math and the protocol).
 *
 *   df      = sum_g w_g (omega_g - 1) / sum_g w_g,  w_g = M_g S_rated_g            (13)
 *   SFC(df) = (s P_f + I_f) / (s (s T_L + 1)) df      states x_I (integral), z (low-pass)
 *   h       = s T_L SFC(df) / (s T_H + 1)             state h
 *   sfc_sg[g] = -alpha_g z_s,   sfc_ig[i] = -(beta_i z_s + gamma_i h_s)               (21)-(23)
 *             (z_s, h_s: z, h sampled and held every T_s, or z, h when sampled = false)
 *   ffc_sg[g] = sum_j (off_sg[j,g] + S_jg(s) nr_j),  ffc_ig[i] likewise with H_ji(s)   (27)-(29)
 *   dFR_sg = sfc_sg + ffc_sg,   dFR_ig = sfc_ig + ffc_ig
 *
 * The FFC filters S_jg(s), H_ji(s) are given by tunable coefficients N(s) = sum b_c s^c
 * (c = 0..NC), D(s) = 1 + sum a_c s^c (c = 1..NC), checked (proper, Hurwitz, finite) and
 * realized in controllable canonical form when slot j is committed (op_id[j] changes).
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "runtime.h"

#if DIM_NC1 != DIM_NC + 1
#error "Supervisor: the dimension NC1 must be NC + 1 (override both together)"
#endif

#define SUM_TOL 1e-9

enum { KIND_S = 0, KIND_H = 1 };

static const char *const KIND_NUM[2] = {"S_num", "H_num"};
static const char *const KIND_DEN[2] = {"S_den", "H_den"};
static const char *const KIND_DG[2] = {"SG", "IG"};

/* number of DGs of a filter kind */
static int n_dg(int kind) { return kind == KIND_S ? DIM_G : DIM_I; }

/* first coefficient of slot j, DG k in the parameter arrays */
static const double *num_of(ModelInstance *comp, int kind, int j, int k) {
    return kind == KIND_S ? &RA(S_num, (j * DIM_G + k) * DIM_NC1)
                          : &RA(H_num, (j * DIM_I + k) * DIM_NC1);
}

static const double *den_of(ModelInstance *comp, int kind, int j, int k) {
    return kind == KIND_S ? &RA(S_den, (j * DIM_G + k) * DIM_NC)
                          : &RA(H_den, (j * DIM_I + k) * DIM_NC);
}

static double *states_of(ModelInstance *comp, int kind, int j, int k) {
    return kind == KIND_S ? &RA(xS, (j * DIM_G + k) * DIM_NC) : &RA(xH, (j * DIM_I + k) * DIM_NC);
}

static double *ders_of(ModelInstance *comp, int kind, int j, int k) {
    return kind == KIND_S ? &RA(der_xS, (j * DIM_G + k) * DIM_NC)
                          : &RA(der_xH, (j * DIM_I + k) * DIM_NC);
}

static double *offset_of(ModelInstance *comp, int kind, int j, int k) {
    return kind == KIND_S ? &RA(off_sg, j * DIM_G + k) : &RA(off_ig, j * DIM_I + k);
}

static Filter *filter_of(ModelInstance *comp, int kind, int j, int k) {
    return kind == KIND_S ? &DATA.fs[j][k] : &DATA.fh[j][k];
}


/* ------------------------------------------------ exact stepping: types */

/* The largest state-space block stepped exactly: an FFC filter (NC) or the SFC (3), plus
 * the two augmented input states of the discretization. */
#define NMAX (DIM_NC > 3 ? DIM_NC : 3)
#define AUG (NMAX + 2)
/* a step within this relative difference of a discretization's step reuses it (the
 * runtime's sub-steps t_end - t differ from the communication step in the last bits) */
#define H_REL 1e-7

/* x(t + dt) = phi x(t) + g0 u(t) + g1 (u(t + dt) - u(t)), exact for u linear over the step;
 * valid for the step dt and the coefficients key[0 .. nkey - 1] it was computed from */
typedef struct {
    int valid, nkey;
    double dt, key[NMAX + 1];
    double phi[NMAX * NMAX], g0[NMAX], g1[NMAX];
} Disc;

/* comp->res: the two most recent discretizations of every filter and of the SFC, and the
 * inputs at the start of the step being taken */
typedef struct {
    Disc fs[DIM_NOP][DIM_G][2], fh[DIM_NOP][ALEN_I][2], sfc[2];
    double df0, nr0[DIM_NOP];
} Stepper;

static int op_id(ModelInstance *comp, int j) { return IA(op_id, j); }

/* Routh-Hurwitz test of p(s) = sum_{k=0}^{n} p[k] s^k with p[n] > 0.  Returns 1 if every
 * root has a negative real part; else 0 with the failing row (row r belongs to s^(n-r))
 * and its first-column value. */
static int hurwitz(const double *p, int n, int *bad_row, double *bad_value) {
    double r[DIM_NC + 1][DIM_NC / 2 + 2];
    const int cols = n / 2 + 1;
    int i, k;
    memset(r, 0, sizeof r);
    for (k = 0; k <= n; k++) r[k % 2][k / 2] = p[n - k];
    for (i = 0; i <= n; i++) {
        if (i >= 2) {
            for (k = 0; k < cols; k++)
                r[i][k] = (r[i - 1][0] * r[i - 2][k + 1] - r[i - 2][0] * r[i - 1][k + 1]) /
                          r[i - 1][0];
        }
        if (!(r[i][0] > 0.0) || !isfinite(r[i][0])) {
            *bad_row = i;
            *bad_value = r[i][0];
            return 0;
        }
    }
    return 1;
}

/* Check the coefficient set of slot j (0-based), DG k (0-based) of a kind and realize it.
 * Returns 1 on success; else logs what is wrong, naming the DG and the coefficient. */
static int build_filter(ModelInstance *comp, int kind, int j, int k, Filter *f, const char *ctx) {
    const double *b = num_of(comp, kind, j, k);
    const double *a = den_of(comp, kind, j, k); /* a[c - 1] is the coefficient of s^c */
    const char *nn = KIND_NUM[kind], *dn = KIND_DEN[kind], *dg = KIND_DG[kind];
    const int J = j + 1, K = k + 1;
    double p[DIM_NC1];
    int c, n = 0, m = -1, row;
    double an, bad;

    for (c = 0; c < DIM_NC1; c++) {
        if (!isfinite(b[c])) {
            log_error(comp,
                      "Supervisor: FFC of %s %d, slot %d: %s[%d,%d,%d] = %g is not finite%s", dg,
                      K, J, nn, J, K, c + 1, b[c], ctx);
            return 0;
        }
        if (b[c] != 0.0) m = c;
    }
    p[0] = 1.0;
    for (c = 1; c <= DIM_NC; c++) {
        p[c] = a[c - 1];
        if (!isfinite(p[c])) {
            log_error(comp,
                      "Supervisor: FFC of %s %d, slot %d: %s[%d,%d,%d] = %g is not finite%s", dg,
                      K, J, dn, J, K, c, p[c], ctx);
            return 0;
        }
        if (p[c] != 0.0) n = c;
    }
    if (m > n) {
        log_error(comp,
                  "Supervisor: FFC of %s %d, slot %d is improper: %s[%d,%d,%d] = %g (coefficient "
                  "of s^%d) is nonzero but the denominator has degree %d%s",
                  dg, K, J, nn, J, K, m + 1, b[m], m, n, ctx);
        return 0;
    }
    /* Hurwitz: all coefficients positive (necessary), then the Routh array */
    for (c = 1; c <= n; c++) {
        if (!(p[c] > 0.0)) {
            log_error(comp,
                      "Supervisor: FFC of %s %d, slot %d is not stable (denominator not Hurwitz): "
                      "%s[%d,%d,%d] = %g (coefficient of s^%d) must be > 0 (the s^0 "
                      "coefficient is 1)%s",
                      dg, K, J, dn, J, K, c, p[c], c, ctx);
            return 0;
        }
    }
    if (!hurwitz(p, n, &row, &bad)) {
        log_error(comp,
                  "Supervisor: FFC of %s %d, slot %d is not stable (denominator %s[%d,%d,1..%d] "
                  "not Hurwitz): the Routh array's first column is %g in the row of s^%d%s",
                  dg, K, J, dn, J, K, n, bad, n - row, ctx);
        return 0;
    }
    /* controllable canonical form of N(s)/D(s), monic denominator */
    an = p[n];
    memset(f, 0, sizeof *f);
    f->n = n;
    f->d = b[n] / an;
    for (c = 0; c < n; c++) {
        f->a[c] = p[c] / an;
        f->c[c] = b[c] / an - f->d * f->a[c];
        if (!isfinite(f->a[c]) || !isfinite(f->c[c])) {
            log_error(comp,
                      "Supervisor: FFC of %s %d, slot %d: the leading denominator coefficient "
                      "%s[%d,%d,%d] = %g is so small that the normalized filter is not finite%s",
                      dg, K, J, dn, J, K, n, an, ctx);
            return 0;
        }
    }
    if (!isfinite(f->d)) {
        log_error(comp,
                  "Supervisor: FFC of %s %d, slot %d: feedthrough %s[%d,%d,%d] / %s[%d,%d,%d] is "
                  "not finite%s",
                  dg, K, J, nn, J, K, n + 1, dn, J, K, n, ctx);
        return 0;
    }
    return 1;
}

/* Output of one filter for input u (offset excluded). */
static double filter_output(const Filter *f, const double *x, double u) {
    double y = f->d * u;
    int c;
    for (c = 0; c < f->n; c++) y += f->c[c] * x[c];
    return y;
}

/* Build every filter of slot j into fs/fh; 1 on success. */
static int build_slot(ModelInstance *comp, int j, Filter *fs, Filter *fh, const char *ctx) {
    int k;
    for (k = 0; k < DIM_G; k++)
        if (!build_filter(comp, KIND_S, j, k, &fs[k], ctx)) return 0;
    for (k = 0; k < DIM_I; k++)
        if (!build_filter(comp, KIND_H, j, k, &fh[k], ctx)) return 0;
    return 1;
}

/* Commit slot j: hand the present output over to the offsets, zero the states, install the
 * new filters. */
static void commit_slot(ModelInstance *comp, int j, const Filter *fs, const Filter *fh) {
    const double u = RA(nr, j);
    int kind, k;
    for (kind = KIND_S; kind <= KIND_H; kind++) {
        for (k = 0; k < n_dg(kind); k++) {
            Filter *f = filter_of(comp, kind, j, k);
            double *x = states_of(comp, kind, j, k);
            *offset_of(comp, kind, j, k) += filter_output(f, x, u);
            memset(x, 0, DIM_NC * sizeof *x);
            *f = kind == KIND_S ? fs[k] : fh[k];
        }
    }
    DATA.op_seen[j] = op_id(comp, j);
    comp->s.states_changed = 1; /* ME importers re-read the zeroed states */
}

Status model_instantiate(ModelInstance *comp) {
    /* the exact stepper's discretizations (derived data, not part of the FMU state) */
    comp->res = model_calloc(comp, 1, sizeof(Stepper));
    if (!comp->res) {
        log_error(comp, "Supervisor: out of memory");
        return Error;
    }
    return OK;
}

void model_free(ModelInstance *comp) {
    model_freemem(comp, comp->res);
    comp->res = NULL;
}

Status model_validate(ModelInstance *comp) {
    const int before_init = (comp->state & (ST_INSTANTIATED | ST_INITIALIZATION)) != 0;
    double sa = 0.0, sb = 0.0, sg = 0.0;
    Filter fs[DIM_G], fh[ALEN_I];
    int k, j;

    for (k = 0; k < DIM_G; k++) sa += RA(alpha, k);
    for (k = 0; k < DIM_I; k++) {
        sb += RA(beta, k);
        sg += RA(gamma, k);
    }
    if (!(fabs(sa + sb - 1.0) <= SUM_TOL)) {
        log_error(comp,
                  "Supervisor: the participation factors must satisfy sum(alpha) + sum(beta) = 1 "
                  "(within %g), got sum(alpha) = %.12g + sum(beta) = %.12g = %.12g",
                  SUM_TOL, sa, sb, sa + sb);
        return Error;
    }
    if (DIM_I > 0 && !(fabs(sg - 1.0) <= SUM_TOL)) { /* (no IG: no gamma) */
        log_error(comp,
                  "Supervisor: the participation factors must satisfy sum(gamma) = 1 (within %g), "
                  "got sum(gamma) = %.12g",
                  SUM_TOL, sg);
        return Error;
    }
    if (!require_positive(comp, "T_L", R(T_L)) || !require_positive(comp, "T_H", R(T_H)) ||
        !require_positive(comp, "T_s", R(T_s)))
        return Error;
    if (!(isfinite(R(P_f)) && R(P_f) >= 0.0 && isfinite(R(I_f)) && R(I_f) >= 0.0)) {
        log_error(comp, "Supervisor: P_f = %g and I_f = %g must be finite and >= 0", R(P_f),
                  R(I_f));
        return Error;
    }

    for (j = 0; j < DIM_NOP; j++) {
        if (before_init) {
            /* every set is checked now; model_initialize installs them */
            if (!build_slot(comp, j, fs, fh, "")) return Error;
        } else if (op_id(comp, j) != DATA.op_seen[j]) {
            char ctx[96];
            snprintf(ctx, sizeof ctx, " (commit of op_id[%d] = %d at t = %.9g rejected)", j + 1,
                     op_id(comp, j), comp->s.time);
            if (!build_slot(comp, j, fs, fh, ctx)) return Error;
            commit_slot(comp, j, fs, fh);
            log_event(comp, "Supervisor: slot %d committed operation %d at t = %.9g", j + 1,
                      op_id(comp, j), comp->s.time);
        }
    }
    return OK;
}

/* centre-of-inertia frequency deviation (13) */
static double coi_deviation(ModelInstance *comp) {
    double num = 0.0, den = 0.0;
    int g;
    for (g = 0; g < DIM_G; g++) {
        const double w = RA(M, g) * RA(S_rated, g);
        num += w * (RA(omega, g) - 1.0);
        den += w;
    }
    return num / den;
}

static void schedule_sample(ModelInstance *comp) {
    if (B(sampled)) {
        comp->s.next_event_time = DATA.t0 + DATA.next_sample_k * R(T_s);
        comp->s.next_event_defined = 1;
    } else {
        comp->s.next_event_defined = 0;
    }
}

Status model_initialize(ModelInstance *comp) {
    int j, kind, k;
    R(x_I) = 0.0;
    R(z) = 0.0;
    R(h) = 0.0;
    for (j = 0; j < DIM_NOP; j++) {
        for (kind = KIND_S; kind <= KIND_H; kind++) {
            for (k = 0; k < n_dg(kind); k++) {
                memset(states_of(comp, kind, j, k), 0, DIM_NC * sizeof(double));
                *offset_of(comp, kind, j, k) = 0.0;
                /* validated just before by model_validate */
                if (!build_filter(comp, kind, j, k, filter_of(comp, kind, j, k), ""))
                    return Error;
            }
        }
        DATA.op_seen[j] = op_id(comp, j);
    }
    /* first sample at the start time */
    R(z_held) = R(z);
    R(h_held) = R(h);
    DATA.t0 = comp->s.time;
    DATA.next_sample_k = 1.0;
    schedule_sample(comp);
    return OK;
}

Status model_derivatives(ModelInstance *comp) {
    const double df = coi_deviation(comp);
    const double w = R(P_f) * df + R(I_f) * R(x_I); /* (s P_f + I_f)/s df */
    int j, kind, k, c;
    R(der_x_I) = df;
    R(der_z) = (w - R(z)) / R(T_L);
    R(der_h) = ((w - R(z)) - R(h)) / R(T_H); /* s T_L z = w - z */
    for (j = 0; j < DIM_NOP; j++) {
        const double u = RA(nr, j);
        for (kind = KIND_S; kind <= KIND_H; kind++) {
            for (k = 0; k < n_dg(kind); k++) {
                const Filter *f = filter_of(comp, kind, j, k);
                const double *x = states_of(comp, kind, j, k);
                double *dx = ders_of(comp, kind, j, k);
                for (c = 0; c < DIM_NC; c++) dx[c] = 0.0;
                if (f->n > 0) {
                    double acc = u;
                    for (c = 0; c + 1 < f->n; c++) dx[c] = x[c + 1];
                    for (c = 0; c < f->n; c++) acc -= f->a[c] * x[c];
                    dx[f->n - 1] = acc;
                }
            }
        }
    }
    return OK;
}

Status model_outputs(ModelInstance *comp) {
    const double df = coi_deviation(comp);
    const double zs = B(sampled) ? R(z_held) : R(z);
    const double hs = B(sampled) ? R(h_held) : R(h);
    int j, g, i;
    R(df) = df;
    R(f_coi) = 1.0 + df;
    for (g = 0; g < DIM_G; g++) {
        double ffc = 0.0;
        for (j = 0; j < DIM_NOP; j++) {
            const double *x = states_of(comp, KIND_S, j, g);
            const double y =
                *offset_of(comp, KIND_S, j, g) + filter_output(&DATA.fs[j][g], x, RA(nr, j));
            RA(ffc_slot_sg, j * DIM_G + g) = y;
            ffc += y;
        }
        RA(sfc_sg, g) = -RA(alpha, g) * zs;
        RA(ffc_sg, g) = ffc;
        RA(dFR_sg, g) = RA(sfc_sg, g) + ffc;
    }
    for (i = 0; i < DIM_I; i++) {
        double ffc = 0.0;
        for (j = 0; j < DIM_NOP; j++) {
            const double *x = states_of(comp, KIND_H, j, i);
            const double y =
                *offset_of(comp, KIND_H, j, i) + filter_output(&DATA.fh[j][i], x, RA(nr, j));
            RA(ffc_slot_ig, j * DIM_I + i) = y;
            ffc += y;
        }
        RA(sfc_ig, i) = -(RA(beta, i) * zs + RA(gamma, i) * hs);
        RA(ffc_ig, i) = ffc;
        RA(dFR_ig, i) = RA(sfc_ig, i) + ffc;
    }
    return OK;
}

/* ------------------------------------------------ exact stepping (Co-Simulation) */

/* c = a b, m x m row-major */
static void mat_mul(int m, const double *a, const double *b, double *c) {
    int i, j, k;
    for (i = 0; i < m; i++) {
        for (j = 0; j < m; j++) {
            double acc = 0.0;
            for (k = 0; k < m; k++) acc += a[i * m + k] * b[k * m + j];
            c[i * m + j] = acc;
        }
    }
}

/* E = e^M (m x m, row-major): scaling and squaring, Taylor series of the scaled matrix
 * (1-norm <= 1/2, terms summed until they are below 1e-18 of the sum) */
static void expm(int m, const double *M, double *E) {
    double S[AUG * AUG], T[AUG * AUG], U[AUG * AUG], norm = 0.0, scale;
    int i, j, k, s = 0;
    for (j = 0; j < m; j++) {
        double col = 0.0;
        for (i = 0; i < m; i++) col += fabs(M[i * m + j]);
        if (col > norm) norm = col;
    }
    while (norm > 0.5 && s < 1000) {
        norm *= 0.5;
        s++;
    }
    scale = ldexp(1.0, -s);
    for (k = 0; k < m * m; k++) {
        S[k] = M[k] * scale;
        T[k] = S[k];
        E[k] = S[k];
    }
    for (i = 0; i < m; i++) E[i * m + i] += 1.0;
    for (k = 2; k <= 40; k++) {
        double tmax = 0.0, emax = 0.0;
        mat_mul(m, T, S, U);
        for (i = 0; i < m * m; i++) {
            T[i] = U[i] / k;
            E[i] += T[i];
            if (fabs(T[i]) > tmax) tmax = fabs(T[i]);
            if (fabs(E[i]) > emax) emax = fabs(E[i]);
        }
        if (tmax <= 1e-18 * emax) break;
    }
    for (k = 0; k < s; k++) {
        mat_mul(m, E, E, U);
        memcpy(E, U, (size_t)(m * m) * sizeof(double));
    }
}

/* The discretization of x' = A x + B u (n states) for a step dt with u linear over it: the
 * exponential of the augmented system [x; u; u'] (u' constant). */
static void discretize(int n, const double *A, const double *B, double dt, Disc *out) {
    const int m = n + 2;
    double M[AUG * AUG], E[AUG * AUG];
    int i, j;
    memset(M, 0, sizeof M);
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++) M[i * m + j] = A[i * n + j] * dt;
        M[i * m + n] = B[i] * dt;
    }
    M[n * m + n + 1] = dt; /* u' = v */
    expm(m, M, E);
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++) out->phi[i * n + j] = E[i * m + j];
        out->g0[i] = E[i * m + n];
        out->g1[i] = E[i * m + n + 1] / dt; /* v = (u(t + dt) - u(t)) / dt */
    }
}

/* The discretization of a filter in controllable canonical form (order n >= 1).  Companion
 * matrices of fast filters have huge entries (a_0 = prod |p|); the exponential is taken of
 * the balanced matrix D^-1 A D, D = diag(w^k), w = a_0^(1/n) (the poles' geometric mean),
 * whose entries are of the order of the poles, and mapped back. */
static void disc_filter(const Filter *f, double dt, Disc *out) {
    const int n = f->n;
    double A[NMAX * NMAX], B[NMAX], d[NMAX], w;
    int i, j;
    w = pow(f->a[0], 1.0 / n);
    if (!(w >= 1e-100 && w <= 1e100)) w = w > 1e100 ? 1e100 : 1e-100;
    d[0] = 1.0;
    for (i = 1; i < n; i++) d[i] = d[i - 1] * w;
    memset(A, 0, sizeof A);
    memset(B, 0, sizeof B);
    for (i = 0; i + 1 < n; i++) A[i * n + i + 1] = w; /* 1 * d[i+1] / d[i] */
    for (j = 0; j < n; j++) A[(n - 1) * n + j] = -f->a[j] * d[j] / d[n - 1];
    B[n - 1] = 1.0 / d[n - 1];
    discretize(n, A, B, dt, out);
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++) out->phi[i * n + j] *= d[i] / d[j];
        out->g0[i] *= d[i];
        out->g1[i] *= d[i];
    }
}

/* The SFC states (x_I, z, h) driven by df (see model_derivatives). */
static void disc_sfc(ModelInstance *comp, double dt, Disc *out) {
    const double tl = R(T_L), th = R(T_H);
    const double A[9] = {0.0,          0.0,       0.0,        R(I_f) / tl, -1.0 / tl,
                         0.0,          R(I_f) / th, -1.0 / th, -1.0 / th};
    const double B[3] = {1.0, R(P_f) / tl, R(P_f) / th};
    discretize(3, A, B, dt, out);
}

/* The entry of pair for (key, dt), made the most recent (pair[0]); NULL if there is none
 * (then pair[0] is free for it and the other one the previous most recent). */
static Disc *find_disc(Disc *pair, const double *key, int nkey, double dt) {
    int e, c;
    for (e = 0; e < 2; e++) {
        Disc *p = &pair[e];
        int same = p->valid && p->nkey == nkey && fabs(p->dt - dt) <= H_REL * dt;
        for (c = 0; same && c < nkey; c++) same = p->key[c] == key[c];
        if (!same) continue;
        if (e == 1) {
            const Disc t = pair[0];
            pair[0] = pair[1];
            pair[1] = t;
        }
        return &pair[0];
    }
    pair[1] = pair[0];
    pair[0].valid = 0;
    return NULL;
}

/* x <- phi x + g0 u0 + g1 du (n states); 0 if a state is not finite */
static int advance(const Disc *D, int n, double *x, double u0, double du) {
    double y[NMAX];
    int i, j;
    for (i = 0; i < n; i++) {
        double acc = D->g0[i] * u0 + D->g1[i] * du;
        for (j = 0; j < n; j++) acc += D->phi[i * n + j] * x[j];
        y[i] = acc;
    }
    for (i = 0; i < n; i++) {
        if (!isfinite(y[i])) return 0;
        x[i] = y[i];
    }
    return 1;
}

/* The runtime's step of the states over [t, t + dt] (MODEL_STEP in model.h): phase 0 takes
 * the inputs at t, phase 1 those at t + dt (linear in between) and advances every state
 * exactly.  A filter at rest (zero states, zero input over the step) stays at rest. */
Status model_step(ModelInstance *comp, double dt, int phase) {
    Stepper *st = (Stepper *)comp->res;
    double du;
    int j, kind, k, c;
    if (phase == 0) {
        st->df0 = coi_deviation(comp);
        for (j = 0; j < DIM_NOP; j++) st->nr0[j] = RA(nr, j);
        return OK;
    }
    {
        const double key[4] = {R(P_f), R(I_f), R(T_L), R(T_H)};
        double x[3];
        Disc *D = find_disc(st->sfc, key, 4, dt);
        if (!D) {
            D = &st->sfc[0];
            disc_sfc(comp, dt, D);
            memcpy(D->key, key, sizeof key);
            D->nkey = 4;
            D->dt = dt;
            D->valid = 1;
        }
        x[0] = R(x_I);
        x[1] = R(z);
        x[2] = R(h);
        du = coi_deviation(comp) - st->df0;
        if (!advance(D, 3, x, st->df0, du)) {
            log_error(comp, "Supervisor: the SFC states are not finite at t = %.9g",
                      comp->s.time);
            return Error;
        }
        R(x_I) = x[0];
        R(z) = x[1];
        R(h) = x[2];
    }
    for (j = 0; j < DIM_NOP; j++) {
        const double u0 = st->nr0[j];
        du = RA(nr, j) - u0;
        for (kind = KIND_S; kind <= KIND_H; kind++) {
            for (k = 0; k < n_dg(kind); k++) {
                const Filter *f = filter_of(comp, kind, j, k);
                double *x = states_of(comp, kind, j, k);
                Disc *pair = kind == KIND_S ? st->fs[j][k] : st->fh[j][k];
                Disc *D;
                int rest = u0 == 0.0 && du == 0.0;
                if (f->n <= 0 || f->n > DIM_NC) continue;
                for (c = 0; rest && c < f->n; c++) rest = x[c] == 0.0;
                if (rest) continue;
                D = find_disc(pair, f->a, f->n, dt);
                if (!D) {
                    D = &pair[0];
                    disc_filter(f, dt, D);
                    memcpy(D->key, f->a, (size_t)f->n * sizeof(double));
                    D->nkey = f->n;
                    D->dt = dt;
                    D->valid = 1;
                }
                if (!advance(D, f->n, x, u0, du)) {
                    log_error(comp, "Supervisor: the states of the FFC of %s %d, slot %d are "
                                    "not finite at t = %.9g",
                              KIND_DG[kind], k + 1, j + 1, comp->s.time);
                    return Error;
                }
            }
        }
    }
    return OK;
}

Status model_event(ModelInstance *comp) {
    double k;
    if (!B(sampled)) return OK;
    R(z_held) = R(z);
    R(h_held) = R(h);
    /* the next sample instant after now (robust against an importer that skipped one) */
    k = floor((comp->s.time - DATA.t0) / R(T_s) + 1e-9) + 1.0;
    DATA.next_sample_k = k > DATA.next_sample_k ? k : DATA.next_sample_k + 1.0;
    schedule_sample(comp);
    return OK;
}

/* A deserialized state: each active filter's order n bounds the loops over its states, so
 * it must lie in 0..NC; its coefficients must be finite and its monic denominator Hurwitz
 * (as a commit makes it); the sample schedule must be finite. */
int model_check_state(ModelInstance *comp, const ModelState *s) {
    const ModelData *d = &s->d;
    int j, k, kind, c, row;
    double bad;
    for (j = 0; j < DIM_NOP; j++) {
        for (kind = KIND_S; kind <= KIND_H; kind++) {
            for (k = 0; k < n_dg(kind); k++) {
                const Filter *f = kind == KIND_S ? &d->fs[j][k] : &d->fh[j][k];
                double p[DIM_NC + 1];
                int ok = f->n >= 0 && f->n <= DIM_NC && isfinite(f->d);
                for (c = 0; ok && c < DIM_NC; c++) ok = isfinite(f->a[c]) && isfinite(f->c[c]);
                if (ok && f->n > 0) {
                    for (c = 0; c < f->n; c++) p[c] = f->a[c];
                    p[f->n] = 1.0;
                    ok = hurwitz(p, f->n, &row, &bad);
                }
                if (!ok) {
                    log_error(comp,
                              "Supervisor: %s: the active FFC of %s %d, slot "
                              "%d is no stable filter of order 0..%d (order %d)", comp->call,
                              KIND_DG[kind], k + 1, j + 1, DIM_NC, f->n);
                    return 0;
                }
            }
        }
    }
    if (!isfinite(d->next_sample_k) || d->next_sample_k < 0.0 || !isfinite(d->t0)) {
        log_error(comp,
                  "Supervisor: %s: sample schedule k = %g, t0 = %g is not "
                  "finite", comp->call, d->next_sample_k, d->t0);
        return 0;
    }
    return 1;
}
