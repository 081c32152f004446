/* Network: the algebraic network of the microgrid (see README.md in this folder).
 *
 * Unknowns: the node voltages V (system pu, positive sequence, frame rotating at f0).  At an
 * energized node i the nodal current balance is
 *
 *     sum_j Y_ij V_j - sum_{DG k at i} I_N,k + I_load,i(V_i) - I_pv,i(V_i) = 0,
 *
 * with Y the bus admittance matrix of the conducting branches (pi models) plus each DG's
 * Norton admittance G_N + jB_N at its node, I_N the DGs' Norton currents (inputs),
 * I_load = conj(S_load / V) of the ZIP load S_load = load_scale (p0 (zp m^2 + ip m + pp)
 * + j q0 (zq m^2 + iq m + pq)), m = |V|, and I_pv = P_pv / conj(V).  Below m = V_lo the
 * load and the PV injection become the constant admittance that draws their power at V_lo.
 * A de-energized node (no path of conducting branches to a DG node) has V = 0.
 *
 * The equations are solved in real form (2 unknowns per node, dense) by Newton's method with
 * a chord variant: the last LU factorization of the Jacobian is reused (also across solves)
 * while each step cuts the mismatch by 100x or more; a step that cuts it less renews the
 * factorization at the new point, a step that does not reduce it is redone with a new one,
 * and a fresh Newton step that does not reduce it is shortened (backtracking).
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "netdata.h"
#include "runtime.h"

#define RESOURCE_FILE "network.txt"
#define MSG 600

typedef struct {
    NetData d;
    char path[1024];
    int n, m;       /* nodes, unknowns (2n) */
    double *Y;      /* m x m, row-major: real form of the bus admittance matrix */
    double *J;      /* m x m: LU factors of the Jacobian */
    int *piv;       /* m */
    double *x, *F, *dx, *xt, *Ft; /* m */
    double *gs, *bs;              /* series admittance of each branch */
    int *closed;                  /* per branch: conducts */
    int *closed_y;                /* the closed[] that Y was built for */
    int *live;                    /* per node: energized */
    int *queue;                   /* BFS order of the energized nodes */
    int *adj_start, *adj;         /* per node: its branches (CSR) */
    double *ap2, *ap1, *ap0, *aq2, *aq1, *aq0; /* per node: aggregated load coefficients */
    double *ppv;                  /* per node: PV injection */
    double gn_y[DIM_N_DG], bn_y[DIM_N_DG];
    int y_valid, j_valid;
} Net;

#define NET ((Net *)comp->res)

/* ------------------------------------------------------------ instantiate */

fmi2Status model_instantiate(ModelInstance *comp) {
    char err[MSG];
    Net *net;
    NetExpect ex;
    int k, n, m, nb;
    net = (Net *)model_calloc(comp, 1, sizeof *net);
    if (!net) {
        log_error(comp, "Network: out of memory");
        return fmi2Error;
    }
    comp->res = net;
    if (resource_path(comp, RESOURCE_FILE, net->path, sizeof net->path) != 0) {
        model_free(comp);
        return fmi2Error;
    }
    ex.count[0] = DIM_N_NODE;
    ex.count[1] = -1;
    ex.count[2] = DIM_N_SW;
    ex.count[3] = DIM_N_DG;
    ex.count[4] = DIM_N_AREA;
    ex.count[5] = DIM_N_PV;
    if (net_read_file(net->path, &ex, &net->d, err, sizeof err) != 0) {
        log_error(comp, "Network: %s: %s", net->path, err);
        model_free(comp);
        return fmi2Error;
    }
    n = net->n = net->d.n_node;
    m = net->m = 2 * n;
    nb = net->d.n_branch;
    net->Y = (double *)model_calloc(comp, (size_t)m * (size_t)m, sizeof(double));
    net->J = (double *)model_calloc(comp, (size_t)m * (size_t)m, sizeof(double));
    net->piv = (int *)model_calloc(comp, (size_t)m, sizeof(int));
    net->x = (double *)model_calloc(comp, (size_t)m * 5, sizeof(double));
    net->gs = (double *)model_calloc(comp, (size_t)nb * 2, sizeof(double));
    net->closed = (int *)model_calloc(comp, (size_t)nb * 2, sizeof(int));
    net->live = (int *)model_calloc(comp, (size_t)n * 2, sizeof(int));
    net->adj_start = (int *)model_calloc(comp, (size_t)n + 1, sizeof(int));
    net->adj = (int *)model_calloc(comp, (size_t)nb * 2, sizeof(int));
    net->ap2 = (double *)model_calloc(comp, (size_t)n * 7, sizeof(double));
    if (!net->Y || !net->J || !net->piv || !net->x || !net->gs || !net->closed || !net->live ||
        !net->adj_start || !net->adj || !net->ap2) {
        log_error(comp, "Network: out of memory for a network of %d nodes", n);
        model_free(comp);
        return fmi2Error;
    }
    net->F = net->x + m;
    net->dx = net->x + 2 * m;
    net->xt = net->x + 3 * m;
    net->Ft = net->x + 4 * m;
    net->bs = net->gs + nb;
    net->closed_y = net->closed + nb;
    net->queue = net->live + n;
    net->ap1 = net->ap2 + n;
    net->ap0 = net->ap2 + 2 * n;
    net->aq2 = net->ap2 + 3 * n;
    net->aq1 = net->ap2 + 4 * n;
    net->aq0 = net->ap2 + 5 * n;
    net->ppv = net->ap2 + 6 * n;
    for (k = 0; k < nb; k++) {
        const NetBranch *b = &net->d.branch[k];
        const double z2 = b->r * b->r + b->x * b->x;
        net->gs[k] = b->r / z2;
        net->bs[k] = -b->x / z2;
        if (!isfinite(net->gs[k]) || !isfinite(net->bs[k])) {
            log_error(comp, "Network: %s: branch %s: the impedance r = %g, x = %g is too small",
                      net->path, b->name, b->r, b->x);
            model_free(comp);
            return fmi2Error;
        }
        net->adj_start[b->from + 1]++;
        net->adj_start[b->to + 1]++;
    }
    for (k = 0; k < n; k++) net->adj_start[k + 1] += net->adj_start[k];
    {
        int *fill = net->queue; /* scratch */
        for (k = 0; k < n; k++) fill[k] = net->adj_start[k];
        for (k = 0; k < nb; k++) {
            net->adj[fill[net->d.branch[k].from]++] = k;
            net->adj[fill[net->d.branch[k].to]++] = k;
        }
    }
    return fmi2OK;
}

void model_free(ModelInstance *comp) {
    Net *net = NET;
    if (!net) return;
    net_release(&net->d);
    model_freemem(comp, net->Y);
    model_freemem(comp, net->J);
    model_freemem(comp, net->piv);
    model_freemem(comp, net->x);
    model_freemem(comp, net->gs);
    model_freemem(comp, net->closed);
    model_freemem(comp, net->live);
    model_freemem(comp, net->adj_start);
    model_freemem(comp, net->adj);
    model_freemem(comp, net->ap2);
    model_freemem(comp, net);
    comp->res = NULL;
}

fmi2Status model_validate(ModelInstance *comp) {
    /* the table checks finiteness, G_N >= 0, 0 < V_lo <= 1, 0 < tol <= 1e-4, max_iter */
    (void)comp;
    return fmi2OK;
}

fmi2Status model_initialize(ModelInstance *comp) {
    DATA.have_solution = 0;
    return fmi2OK;
}

fmi2Status model_derivatives(ModelInstance *comp) {
    (void)comp;
    return fmi2OK;
}

fmi2Status model_event(ModelInstance *comp) {
    (void)comp;
    return fmi2OK;
}

/* ------------------------------------------------------------ the solve */

/* Topology: conducting branches and energized nodes (BFS from the DG nodes). Returns the
 * number of energized nodes; queue[0 .. count-1] lists them in BFS order. */
static int topology(ModelInstance *comp) {
    Net *net = NET;
    const NetData *d = &net->d;
    int k, head = 0, tail = 0;
    for (k = 0; k < d->n_branch; k++) {
        const NetBranch *b = &d->branch[k];
        net->closed[k] = b->in_service && (b->sw < 0 || BA(sw, b->sw));
    }
    memset(net->live, 0, (size_t)net->n * sizeof(int));
    for (k = 0; k < d->n_dg; k++) {
        const int i = d->dg[k].node;
        if (!net->live[i]) {
            net->live[i] = 1;
            net->queue[tail++] = i;
        }
    }
    while (head < tail) {
        const int i = net->queue[head++];
        int a;
        for (a = net->adj_start[i]; a < net->adj_start[i + 1]; a++) {
            const int br = net->adj[a];
            const NetBranch *b = &d->branch[br];
            const int j = b->from == i ? b->to : b->from;
            if (net->closed[br] && !net->live[j]) {
                net->live[j] = 1;
                net->queue[tail++] = j;
            }
        }
    }
    return tail;
}

static void add_y(Net *net, int i, int j, double g, double b) {
    double *Y = net->Y;
    const int m = net->m;
    Y[(2 * i) * m + 2 * j] += g;
    Y[(2 * i) * m + 2 * j + 1] -= b;
    Y[(2 * i + 1) * m + 2 * j] += b;
    Y[(2 * i + 1) * m + 2 * j + 1] += g;
}

/* (Re)build Y when the conducting branches or the Norton admittances changed. */
static void build_y(ModelInstance *comp) {
    Net *net = NET;
    const NetData *d = &net->d;
    int k, same = net->y_valid;
    for (k = 0; same && k < d->n_branch; k++) same = net->closed[k] == net->closed_y[k];
    for (k = 0; same && k < DIM_N_DG; k++)
        same = RA(G_N, k) == net->gn_y[k] && RA(B_N, k) == net->bn_y[k];
    if (same) return;
    memset(net->Y, 0, (size_t)net->m * (size_t)net->m * sizeof(double));
    for (k = 0; k < d->n_branch; k++) {
        const NetBranch *b = &d->branch[k];
        net->closed_y[k] = net->closed[k];
        if (!net->closed[k]) continue;
        add_y(net, b->from, b->from, net->gs[k], net->bs[k] + 0.5 * b->b);
        add_y(net, b->to, b->to, net->gs[k], net->bs[k] + 0.5 * b->b);
        add_y(net, b->from, b->to, -net->gs[k], -net->bs[k]);
        add_y(net, b->to, b->from, -net->gs[k], -net->bs[k]);
    }
    for (k = 0; k < DIM_N_DG; k++) {
        add_y(net, d->dg[k].node, d->dg[k].node, RA(G_N, k), RA(B_N, k));
        net->gn_y[k] = RA(G_N, k);
        net->bn_y[k] = RA(B_N, k);
    }
    net->y_valid = 1;
    net->j_valid = 0;
}

/* Load (minus PV) at one node as a voltage-dependent admittance: I = (gp - j gq) V, with
 * gp = P(m)/m^2, gq = Q(m)/m^2 and their derivatives by m. */
static void load_adm(const Net *net, int i, double m, double vlo, double *gp, double *gq,
                     double *dgp, double *dgq) {
    if (m >= vlo) {
        const double r = 1.0 / m;
        *gp = net->ap2[i] + (net->ap1[i] + net->ap0[i] * r) * r;
        *gq = net->aq2[i] + (net->aq1[i] + net->aq0[i] * r) * r;
        *dgp = -(net->ap1[i] + 2.0 * net->ap0[i] * r) * r * r;
        *dgq = -(net->aq1[i] + 2.0 * net->aq0[i] * r) * r * r;
    } else {
        const double r = 1.0 / vlo;
        *gp = net->ap2[i] + (net->ap1[i] + net->ap0[i] * r) * r;
        *gq = net->aq2[i] + (net->aq1[i] + net->aq0[i] * r) * r;
        *dgp = *dgq = 0.0;
    }
}

/* Mismatch F(x) at energized nodes (F = x at de-energized ones); returns ||F||_2^2 and the
 * largest |F| component in *fmax (at node *imax). */
static double residual(ModelInstance *comp, const double *x, double *F, double *fmax, int *imax) {
    Net *net = NET;
    const int m = net->m;
    const double vlo = R(V_lo);
    double s2 = 0.0;
    int i, j, k;
    *fmax = 0.0;
    *imax = 0;
    for (i = 0; i < net->n; i++) {
        double fr, fi;
        if (!net->live[i]) {
            fr = x[2 * i];
            fi = x[2 * i + 1];
        } else {
            const double *yr = net->Y + (size_t)(2 * i) * (size_t)m;
            const double *yi = yr + m;
            const double vr = x[2 * i], vi = x[2 * i + 1];
            double gp, gq, dgp, dgq;
            fr = fi = 0.0;
            for (j = 0; j < m; j++) {
                fr += yr[j] * x[j];
                fi += yi[j] * x[j];
            }
            load_adm(net, i, sqrt(vr * vr + vi * vi), vlo, &gp, &gq, &dgp, &dgq);
            fr += gp * vr + gq * vi;
            fi += gp * vi - gq * vr;
        }
        F[2 * i] = fr;
        F[2 * i + 1] = fi;
    }
    for (k = 0; k < DIM_N_DG; k++) {
        const int i2 = 2 * NET->d.dg[k].node;
        if (net->live[i2 / 2]) {
            F[i2] -= RA(I_re, k);
            F[i2 + 1] -= RA(I_im, k);
        }
    }
    for (j = 0; j < m; j++) {
        const double a = fabs(F[j]);
        s2 += F[j] * F[j];
        if (a > *fmax || !(a == a)) {
            *fmax = a;
            *imax = j / 2;
        }
    }
    return s2;
}

/* Jacobian at x into J, LU-factorized with partial pivoting.  Returns -1 (node in *bad) if
 * it is singular. */
static int factor(ModelInstance *comp, const double *x, int *bad) {
    Net *net = NET;
    const int m = net->m;
    const double vlo = R(V_lo);
    double *J = net->J;
    double scale = 0.0;
    int i, j, k;
    memcpy(J, net->Y, (size_t)m * (size_t)m * sizeof(double));
    for (i = 0; i < net->n; i++) {
        double *r0 = J + (size_t)(2 * i) * (size_t)m, *r1 = r0 + m;
        if (!net->live[i]) {
            memset(r0, 0, 2 * (size_t)m * sizeof(double));
            r0[2 * i] = 1.0;
            r1[2 * i + 1] = 1.0;
        } else {
            const double vr = x[2 * i], vi = x[2 * i + 1];
            const double mag = sqrt(vr * vr + vi * vi);
            double gp, gq, dgp, dgq;
            load_adm(net, i, mag, vlo, &gp, &gq, &dgp, &dgq);
            r0[2 * i] += gp;
            r0[2 * i + 1] += gq;
            r1[2 * i] -= gq;
            r1[2 * i + 1] += gp;
            if (dgp != 0.0 || dgq != 0.0) {
                const double ar = (dgp * vr + dgq * vi) / mag; /* d(I_re)/dm */
                const double ai = (dgp * vi - dgq * vr) / mag; /* d(I_im)/dm */
                r0[2 * i] += ar * vr;
                r0[2 * i + 1] += ar * vi;
                r1[2 * i] += ai * vr;
                r1[2 * i + 1] += ai * vi;
            }
        }
    }
    for (k = 0; k < m * m; k++)
        if (fabs(J[k]) > scale) scale = fabs(J[k]);
    for (k = 0; k < m; k++) {
        int p = k;
        double best = fabs(J[(size_t)k * m + k]);
        for (i = k + 1; i < m; i++) {
            const double a = fabs(J[(size_t)i * m + k]);
            if (a > best) {
                best = a;
                p = i;
            }
        }
        if (!(best > 1e-13 * scale)) {
            *bad = k / 2;
            return -1;
        }
        net->piv[k] = p;
        if (p != k) {
            double *ra = J + (size_t)k * m, *rb = J + (size_t)p * m;
            for (j = 0; j < m; j++) {
                const double t = ra[j];
                ra[j] = rb[j];
                rb[j] = t;
            }
        }
        {
            const double inv = 1.0 / J[(size_t)k * m + k];
            const double *rk = J + (size_t)k * m;
            for (i = k + 1; i < m; i++) {
                double *ri = J + (size_t)i * m;
                const double l = ri[k] * inv;
                if (l == 0.0) continue;
                ri[k] = l;
                for (j = k + 1; j < m; j++) ri[j] -= l * rk[j];
            }
        }
    }
    return 0;
}

/* dx = -J^{-1} F with the stored factors. */
static void lu_solve(const Net *net, const double *F, double *dx) {
    const int m = net->m;
    const double *J = net->J;
    int i, j;
    for (i = 0; i < m; i++) dx[i] = -F[i];
    for (i = 0; i < m; i++) {
        const int p = net->piv[i];
        if (p != i) {
            const double t = dx[i];
            dx[i] = dx[p];
            dx[p] = t;
        }
        for (j = 0; j < i; j++) dx[i] -= J[(size_t)i * m + j] * dx[j];
    }
    for (i = m - 1; i >= 0; i--) {
        for (j = i + 1; j < m; j++) dx[i] -= J[(size_t)i * m + j] * dx[j];
        dx[i] /= J[(size_t)i * m + i];
    }
}

/* Initial guess: the last solution where there is one, else the voltage of the node that
 * energized it (BFS parent), else (a DG node) the Norton source's open-circuit voltage. */
static void initial_guess(ModelInstance *comp, int n_live, int use_last) {
    Net *net = NET;
    const NetData *d = &net->d;
    int q, k;
    for (k = 0; k < net->m; k++) net->x[k] = 0.0;
    for (q = 0; q < n_live; q++) {
        const int i = net->queue[q];
        double vr = 0.0, vi = 0.0;
        int a, have = 0;
        if (use_last && DATA.have_solution && (DATA.v_re[i] != 0.0 || DATA.v_im[i] != 0.0)) {
            vr = DATA.v_re[i];
            vi = DATA.v_im[i];
            have = 1;
        }
        for (a = net->adj_start[i]; !have && a < net->adj_start[i + 1]; a++) {
            const int br = net->adj[a];
            const int j = d->branch[br].from == i ? d->branch[br].to : d->branch[br].from;
            if (net->closed[br] && (net->x[2 * j] != 0.0 || net->x[2 * j + 1] != 0.0)) {
                vr = net->x[2 * j];
                vi = net->x[2 * j + 1];
                have = 1;
            }
        }
        if (!have) {
            double ir = 0.0, ii = 0.0, g = 0.0, b = 0.0;
            for (k = 0; k < d->n_dg; k++) {
                if (d->dg[k].node != i) continue;
                ir += RA(I_re, k);
                ii += RA(I_im, k);
                g += RA(G_N, k);
                b += RA(B_N, k);
            }
            if (g * g + b * b > 1e-12) { /* E = I_N / Y_N */
                const double y2 = g * g + b * b;
                vr = (ir * g + ii * b) / y2;
                vi = (ii * g - ir * b) / y2;
            } else if (ir * ir + ii * ii > 1e-24) { /* a current source: its angle */
                const double a2 = sqrt(ir * ir + ii * ii);
                vr = ir / a2;
                vi = ii / a2;
            } else {
                vr = 1.0;
                vi = 0.0;
            }
            if (!(vr * vr + vi * vi > 0.01 && vr * vr + vi * vi < 4.0)) {
                const double a2 = sqrt(vr * vr + vi * vi);
                if (a2 > 0.0 && isfinite(a2)) {
                    vr /= a2;
                    vi /= a2;
                } else {
                    vr = 1.0;
                    vi = 0.0;
                }
            }
        }
        net->x[2 * i] = vr;
        net->x[2 * i + 1] = vi;
    }
}

static void make_key(ModelInstance *comp, double *key, int *key_int) {
    int k, p = 0;
    for (k = 0; k < DIM_N_DG; k++) {
        key[p++] = RA(G_N, k);
        key[p++] = RA(B_N, k);
        key[p++] = RA(I_re, k);
        key[p++] = RA(I_im, k);
    }
    key[p++] = R(load_scale);
    for (k = 0; k < DIM_N_PV; k++) key[p++] = RA(P_pv, k);
    key[p++] = R(V_lo);
    key[p++] = R(tol);
    for (k = 0; k < DIM_N_SW; k++) key_int[k] = BA(sw, k) ? 1 : 0;
    key_int[DIM_N_SW] = I(max_iter);
}

/* Newton/chord iteration from net->x.  Returns 0 when converged, 1 when the budget of linear
 * solves is used up, 2 when no step reduces the mismatch, 3 when the Jacobian is singular
 * (node in *bad). */
static int newton(ModelInstance *comp, int budget, int *iter, int *nfac, double *fmax_out,
                  int *imax_out, int *bad) {
    Net *net = NET;
    const int m = net->m;
    const double tol = R(tol);
    int k, used = 0, fresh = 0, imax;
    double s2, fmax;
    s2 = residual(comp, net->x, net->F, &fmax, &imax);
    *fmax_out = fmax;
    *imax_out = imax;
    while (!(fmax <= tol)) {
        double s2t, fmaxt;
        int imaxt;
        if (used >= budget) return 1;
        if (!net->j_valid) {
            if (factor(comp, net->x, bad) != 0) return 3;
            net->j_valid = 1;
            fresh = 1;
            (*nfac)++;
        }
        lu_solve(net, net->F, net->dx);
        used++;
        (*iter)++;
        for (k = 0; k < m; k++) net->xt[k] = net->x[k] + net->dx[k];
        s2t = residual(comp, net->xt, net->Ft, &fmaxt, &imaxt);
        if (fmaxt <= tol || s2t < s2) {
            /* a reused (chord) Jacobian that cuts the mismatch by less than 100x is renewed
             * at the new point, so that the next solves reuse a good one */
            if (!fresh && fmaxt > tol && s2t > 1e-4 * s2) net->j_valid = 0;
            memcpy(net->x, net->xt, (size_t)m * sizeof(double));
            memcpy(net->F, net->Ft, (size_t)m * sizeof(double));
            s2 = s2t;
            fmax = fmaxt;
            imax = imaxt;
            fresh = 0;
        } else if (!fresh) { /* the reused Jacobian is too far off: a new one at x */
            net->j_valid = 0;
        } else { /* a fresh Newton step that does not reduce the mismatch: backtrack */
            double alpha = 0.5;
            int ls, ok = 0;
            for (ls = 0; ls < 30 && !ok; ls++, alpha *= 0.5) {
                for (k = 0; k < m; k++) net->xt[k] = net->x[k] + alpha * net->dx[k];
                s2t = residual(comp, net->xt, net->Ft, &fmaxt, &imaxt);
                ok = s2t < (1.0 - 1e-4 * alpha) * s2;
            }
            if (!ok) return 2;
            memcpy(net->x, net->xt, (size_t)m * sizeof(double));
            memcpy(net->F, net->Ft, (size_t)m * sizeof(double));
            s2 = s2t;
            fmax = fmaxt;
            imax = imaxt;
            net->j_valid = 0;
        }
        *fmax_out = fmax;
        *imax_out = imax;
    }
    *fmax_out = fmax;
    *imax_out = imax;
    return 0;
}

/* Solve from up to three start points: the warm start (last solution, neighbours), zero
 * voltage (the first step is the solution with every load at its constant impedance: exact
 * when all voltages end up below V_lo, the case where the ZIP loads' current hump above V_lo
 * can trap Newton on the other side), and the sources' open-circuit voltages. */
static fmi2Status solve(ModelInstance *comp) {
    Net *net = NET;
    const NetData *d = &net->d;
    static const char *const start_name[] = {"the last solution", "zero voltage",
                                             "the open-circuit voltages"};
    int n_live, k, i, iter = 0, nfac = 0, imax = 0, bad = 0, attempt, st = 1;
    double fmax = 0.0;

    n_live = topology(comp);
    build_y(comp);
    /* aggregated load coefficients of the energized nodes */
    for (i = 0; i < net->n; i++) {
        const NetNode *nd = &d->node[i];
        const double s = R(load_scale);
        net->ppv[i] = 0.0;
        net->ap2[i] = s * nd->p0 * nd->zp;
        net->ap1[i] = s * nd->p0 * nd->ip;
        net->ap0[i] = s * nd->p0 * nd->pp;
        net->aq2[i] = s * nd->q0 * nd->zq;
        net->aq1[i] = s * nd->q0 * nd->iq;
        net->aq0[i] = s * nd->q0 * nd->pq;
    }
    for (k = 0; k < d->n_pv; k++) {
        net->ppv[d->pv[k].node] += RA(P_pv, k);
        net->ap0[d->pv[k].node] -= RA(P_pv, k);
    }
    for (attempt = 0; attempt < 3 && st != 0; attempt++) {
        if (attempt > 0) net->j_valid = 0; /* a fresh Jacobian at the new start point */
        if (attempt == 1) {
            for (k = 0; k < net->m; k++) net->x[k] = 0.0;
        } else {
            initial_guess(comp, n_live, attempt == 0);
        }
        st = newton(comp, I(max_iter), &iter, &nfac, &fmax, &imax, &bad);
        if (st == 3) {
            log_error(comp,
                      "Network: the network matrix is singular at node %s: its energized "
                      "island has no path to ground (Norton admittance, load or line charging)",
                      d->node[bad].id);
            return fmi2Error;
        }
        if (st != 0)
            log_event(comp, "Network: no solution from %s (%s); trying the next start",
                      start_name[attempt], st == 1 ? "iteration limit" : "stalled");
    }
    if (st != 0) {
        log_error(comp,
                  "Network: the network solve did not converge from any start point in %d "
                  "linear solves each (largest current mismatch %g pu at node %s; tol = %g)",
                  I(max_iter), fmax, d->node[imax].id, R(tol));
        return fmi2Error;
    }
    for (i = 0; i < net->n; i++) {
        DATA.v_re[i] = net->x[2 * i];
        DATA.v_im[i] = net->x[2 * i + 1];
    }
    I(n_energized) = n_live;
    I(n_iter) = iter;
    I(n_factor) = nfac;
    R(mismatch) = fmax;
    return fmi2OK;
}

/* Outputs from the stored solution. */
static void outputs(ModelInstance *comp) {
    Net *net = NET;
    const NetData *d = &net->d;
    const double vlo = R(V_lo);
    double pl = 0.0, ql = 0.0, loss = 0.0, ppv = 0.0;
    int i, k, a;
    for (i = 0; i < net->n; i++) {
        const double vr = DATA.v_re[i], vi = DATA.v_im[i];
        const double mag = sqrt(vr * vr + vi * vi);
        RA(Vmag, i) = mag;
        if (net->live[i]) {
            const NetNode *nd = &d->node[i];
            const double s = R(load_scale);
            const double mm = mag >= vlo ? mag : vlo;
            const double f = mag >= vlo ? 1.0 : (mag / vlo) * (mag / vlo);
            pl += s * nd->p0 * (nd->zp * mm * mm + nd->ip * mm + nd->pp) * f;
            ql += s * nd->q0 * (nd->zq * mm * mm + nd->iq * mm + nd->pq) * f;
            ppv += net->ppv[i] * f;
        }
    }
    for (k = 0; k < d->n_branch; k++) {
        const NetBranch *b = &d->branch[k];
        if (net->closed[k]) {
            const double dr = DATA.v_re[b->from] - DATA.v_re[b->to];
            const double di = DATA.v_im[b->from] - DATA.v_im[b->to];
            loss += net->gs[k] * (dr * dr + di * di);
        }
    }
    for (k = 0; k < DIM_N_DG; k++) {
        const int i2 = d->dg[k].node;
        const double vr = DATA.v_re[i2], vi = DATA.v_im[i2];
        /* terminal current I_t = I_N - Y_N V (zero when de-energized: V = 0 and no source) */
        double tr = RA(I_re, k) - (RA(G_N, k) * vr - RA(B_N, k) * vi);
        double ti = RA(I_im, k) - (RA(G_N, k) * vi + RA(B_N, k) * vr);
        if (!net->live[i2]) tr = ti = 0.0;
        RA(V_re, k) = vr;
        RA(V_im, k) = vi;
        RA(P_dg, k) = vr * tr + vi * ti;
        RA(Q_dg, k) = vi * tr - vr * ti;
    }
    for (a = 0; a < d->n_area; a++) {
        int all = 1;
        for (k = 0; k < d->area[a].n; k++) all &= net->live[d->area_node[d->area[a].first + k]];
        BA(energized, a) = all;
    }
    R(P_load) = pl;
    R(Q_load) = ql;
    R(P_loss) = loss;
    R(P_pv_inj) = ppv;
}

fmi2Status model_outputs(ModelInstance *comp) {
    double key[NET_KEY_REALS];
    int key_int[DIM_N_SW + 1];
    int k, same;
    fmi2Status st;
    make_key(comp, key, key_int);
    same = DATA.have_solution;
    for (k = 0; same && k < NET_KEY_REALS; k++) same = key[k] == DATA.key[k];
    for (k = 0; same && k < DIM_N_SW + 1; k++) same = key_int[k] == DATA.key_int[k];
    if (same) return fmi2OK; /* the outputs in the state are those of this solution */
    st = solve(comp);
    if (st != fmi2OK) {
        DATA.have_solution = 0;
        return st;
    }
    memcpy(DATA.key, key, sizeof key);
    memcpy(DATA.key_int, key_int, sizeof key_int);
    DATA.have_solution = 1;
    outputs(comp);
    return fmi2OK;
}
